# rcl's multi_ns_correct.yaml shape: namespaces as nested keys, and as one key with a '/'.
robot1:
  slam_toolbox:
    ros__parameters:
      base_frame: robot1/base_link
      odom_frame: robot1/odom
      scan_topic: /robot1/scan
      max_laser_range: 12.0
robot2/slam_toolbox:
  ros__parameters:
    base_frame: robot2/base_link
    max_laser_range: 30.0
