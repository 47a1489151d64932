description: map_start_at_dock is not supported by the localization node
outcome: error
error: "not supported by localization_slam_toolbox_node"
patch:
  slam:
    kept_map_node: localization_slam_toolbox_node
    start_order: seed
    kept_map_parameters: {map_start_at_dock: {value: true, reason: start at the dock}}
