description: an integer where Nav2 declares a double would kill the planner at configure
outcome: error
patch: {navigation: {nav2_params: {global_costmap: {robot_radius: 1}}}}
error: "navigation.nav2_params.global_costmap.robot_radius: 1 is an integer, but Nav2 declares robot_radius a double"
