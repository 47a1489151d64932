# rcl's wildcards.yaml "/foo5:" -> "*": shape under "/**": every node in every namespace ("/**/*").
/**:
  "*":
    ros__parameters:
      base_frame: base_footprint
      scan_topic: /scan
      max_laser_range: 8.0
      map_update_interval: 2.0  # robot: faster map updates for the web view
      transform_publish_period: 0.02
