# yaml-language-server: $schema=../mapkeeper/schema/robot.schema.json
# The ROSOrin robot of the seed field report (chapter 17): slam_toolbox 2.6.10 on ROS 2 Humble,
# a COIN-D6 lidar, no base_footprint frame, one kept graph for one room.
spec_version: 1

robot:
  name: rosorin
  host: rosorin-wifi
  user: burgerbarn
  home: /home/burgerbarn
  ros_distro: humble
  workspace: /home/burgerbarn/ros2_ws
  package: rosorin_base
  ros_domain_id: 0                     # every unit that runs ROS gets ROS_DOMAIN_ID and RMW_IMPLEMENTATION
  rmw_implementation: rmw_fastrtps_cpp # Humble's default (the seed names none)

lidar:
  model: COIN-D6
  scan_topic: /scan
  range_min: 0.12     # the reader's range_min: self-returns of the body at 5-11 cm (chapter 14)
  range_max: 7.94     # the COIN-D6 reaches about 7.94 m (hardware.md)

frames:
  map: map
  odom: odom
  base: base_link     # this robot has no base_footprint

slam:
  version: "2.6.10"
  mapping_node: async_slam_toolbox_node
  kept_map_node: map_and_localization_slam_toolbox_node
  start_order: safe
  overrides:
    base_frame:
      reason: no base_footprint frame
    min_laser_range:
      reason: = lidar_reader range_min (self-return mask)
    max_laser_range:
      value: 8.0
      reason: COIN-D6 max ~7.94 m (hardware.md)
    enable_interactive_mode:
      value: false
      reason: no RViz on robot
    minimum_travel_distance:
      value: 0.2
      reason: small rooms, slow robot
    minimum_travel_heading:
      value: 0.3
      reason: or after 0.3 rad of turning
  kept_map_parameters:
    mode:
      value: localization
      reason: as in the seed's nav.launch.py; only the Ceres solver reads it, the supervisor still calls set_localization_mode

maps:
  directory: /home/burgerbarn/maps
  original: room_20260928
  kept: room
  live: room_live
  live_formats: [pgm, png]   # save_map writes PGM; the GPU localizer could not read PGM (2026-10-05)
  history: 10
  home_pose: home_pose.json
  last_pose: last_pose.json

keepout:
  enabled: true
  home: [-0.17, 0.07]
  free_rule: pixel
  free_min: 250
  connectivity: 4
  mask:
    mode: scale
    negate: 0
    occupied_thresh: 0.65
    free_thresh: 0.25
  costmaps: [global_costmap]
  filter_info_topic: /costmap_filter_info
  mask_topic: /keepout_filter_mask

keeping:
  mapping:
    require_confirmed_pose: true
    require_unplugged: true
    confirm_fit: 0.7
    lost_fit: 0.5
  save_after_drive:
    enabled: true
    stood_s: 5.0
  periodic_save_s: 600.0
  growth_guard:
    min_ratio: 0.5
    bytes_per_metre: 262144
    bytes_per_radian: 131072
    slack_bytes: 1048576

services:
  base: rosorin-base
  navigation: rosorin-nav
  exploration: rosorin-explore
  supervisor: rosorin-mapkeeper
  watchdog_s: 30.0
  supervisor_backend: ros2

topics:
  pose: /amcl_pose
  initialpose: /initialpose
  map: /map
  driver_state: /rosorin_board_driver/state
  status: /nav/status
  cmd_vel: /cmd_vel

navigation:
  # The seed's own config/nav2.yaml is in the field report only with its keepout lines (filters:
  # [keepout_filter] on the global costmap), which render merges from keepout: above. Nav2 nodes not named
  # in nav2_params run with nav2_bringup humble's params/nav2_params.yaml block; put the robot's own in with
  # `mapkeeper import --nav2 config/nav2.yaml`.
  nav2_params: {}
  autostart: true          # "Nav2 started straight away (autostart: True)"
  respawn_delay_s: 2.0     # a died node is started again after 2 s (nav2_bringup's respawn_delay)
  service_timeout_s: 60.0
  explore_timeout_s: 3600.0
