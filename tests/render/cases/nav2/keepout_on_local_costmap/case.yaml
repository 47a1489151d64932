description: the robot's own Nav2 file put the keepout filter on the local costmap too (seed, 2026-10-01)
outcome: error
patch:
  navigation:
    nav2_params:
      local_costmap:
        filters: [keepout_filter]
        keepout_filter: {plugin: "nav2_costmap_2d::KeepoutFilter", enabled: true, filter_info_topic: /costmap_filter_info}
error: "navigation.nav2_params.local_costmap.filters: keepout on the local costmap"
