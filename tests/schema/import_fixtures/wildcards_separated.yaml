# rcl's wildcards.yaml ("/**:" -> "some_node3:") and wildcards_separated.yaml shape: the wildcard
# namespace and the node name are separate keys; rcl joins them to "/**/slam_toolbox".
/**:
  slam_toolbox:
    ros__parameters:
      odom_frame: odom
      map_frame: map
      base_frame: base_link  # robot: no base_footprint frame
      scan_topic: /scan
      mode: mapping
      min_laser_range: 0.15
      max_laser_range: 12.0
      minimum_travel_distance: 0.3  # robot: small rooms
      enable_interactive_mode: false
