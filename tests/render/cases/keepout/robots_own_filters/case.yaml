description: the robot's own global costmap filters stay; the keepout filter is added to them
outcome: change
patch:
  navigation:
    nav2_params:
      global_costmap:
        plugins: [static_layer, inflation_layer]
        static_layer.plugin: nav2_costmap_2d::StaticLayer
        inflation_layer.plugin: nav2_costmap_2d::InflationLayer
        filters: [speed_filter]
        speed_filter: {plugin: "nav2_costmap_2d::SpeedFilter", enabled: true, filter_info_topic: /speed_filter_info, speed_limit_topic: /speed_limit}
