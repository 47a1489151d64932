description: min/max_laser_range follow the lidar when the overrides give only a reason
outcome: change
patch:
  lidar: {model: RPLIDAR-S2, range_min: 0.15, range_max: 11.8}
  slam:
    overrides:
      min_laser_range: {reason: the S2's own self-return mask}
      max_laser_range: {value: null, reason: RPLIDAR S2 range}
