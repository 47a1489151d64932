# "/**:" alone: the block applies to every node of the launch (rcl wildcards.yaml, first block).
/**:
  ros__parameters:
    use_sim_time: false
    base_frame: base_link
    scan_topic: /scan
    max_laser_range: 6.0
    loop_search_maximum_distance: 4.0
