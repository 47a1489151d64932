description: the costmaps, bt_navigator and behaviors take their frames from frames (as slam_toolbox does)
outcome: change
patch: {frames: {base: base_footprint, odom: wheel_odom}}
