description: a relative topic resolves under the costmap's namespace in humble
outcome: error
error: "keepout.mask_topic: 'keepout_filter_mask' must start with '/'"
patch: {keepout: {mask_topic: keepout_filter_mask}}
