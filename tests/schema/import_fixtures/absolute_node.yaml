/slam_toolbox:
  ros__parameters:
    base_frame: base_link
    scan_topic: /lidar/scan
    min_laser_range: 0.1
    max_laser_range: 16.0
    throttle_scans: 2  # robot: 20 Hz lidar, every second scan is enough
    do_loop_closing: true
