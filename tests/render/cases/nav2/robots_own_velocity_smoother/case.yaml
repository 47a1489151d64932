description: a node named in navigation.nav2_params gets exactly the robot's own block (nested or joined keys)
outcome: change
patch:
  navigation:
    nav2_params:
      velocity_smoother:
        smoothing_frequency: 20.0
        scale_velocities: false
        feedback: OPEN_LOOP
        max_velocity: [0.2, 0, 0.8]
        min_velocity: [-0.2, 0.0, -0.8]
        max_accel: [1.0, 0.0, 2.0]
        max_decel: [-1.0, 0.0, -2.0]
        odom_topic: /odometry/filtered
        odom_duration: 0.1
        deadband_velocity: [0.0, 0.0, 0.0]
        velocity_timeout: 1.0
      local_costmap:
        width: 3
        height: 3
        resolution: 0.05
        robot_radius: 0.15
        plugins: [obstacle_layer, inflation_layer]
        obstacle_layer:
          plugin: nav2_costmap_2d::ObstacleLayer
          observation_sources: scan
          scan.topic: /scan
          scan.data_type: LaserScan
        inflation_layer.plugin: nav2_costmap_2d::InflationLayer
        inflation_layer.inflation_radius: 0.3
