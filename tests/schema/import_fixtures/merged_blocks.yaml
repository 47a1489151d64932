# Several blocks apply to /slam_toolbox; rcl keeps one entry per distinct name in order of first
# appearance (a repeated key merges into it) and rclcpp applies them in that order, later values
# winning. Blocks of other nodes (a nav2 params file) are not slam_toolbox's.
amcl:
  ros__parameters:
    base_frame_id: base_footprint
    max_particles: 2000
slam_toolbox:
  ros__parameters:
    max_laser_range: 9.0
    minimum_travel_heading: 0.4
/**:
  ros__parameters:
    use_sim_time: false
    max_laser_range: 11.0
slam_toolbox:
  ros__parameters:
    minimum_travel_heading: 0.25
    base_frame: base_link
