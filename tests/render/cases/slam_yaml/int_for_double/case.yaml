description: an int given where slam_toolbox declares a double is written as a float
outcome: change
patch: {slam: {overrides: {minimum_travel_distance: {value: 1, reason: bigger rooms}}}}
