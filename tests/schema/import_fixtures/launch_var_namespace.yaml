# A multi-robot file launched with ParameterFile(..., allow_substs=True): launch_ros substitutes
# $(var namespace) in the whole text before rcl parses it.
$(var namespace)/slam_toolbox:
  ros__parameters:
    base_frame: base_link
    odom_frame: odom
    map_frame: map
    scan_topic: scan
    max_laser_range: 10.0
    resolution: 0.025  # robot: fine grid for the narrow hallway
