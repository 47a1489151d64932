description: the mapping node is the spec's
outcome: change
patch: {slam: {mapping_node: sync_slam_toolbox_node}}
