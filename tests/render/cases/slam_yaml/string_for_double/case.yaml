description: a string where a double is due kills the node at start
outcome: error
error: "slam.overrides.minimum_travel_heading.value: declared as a double, got a string '0.3'"
patch: {slam: {overrides: {minimum_travel_heading: {value: "0.3"}}}}
