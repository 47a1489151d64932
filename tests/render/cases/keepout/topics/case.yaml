description: the mask and filter info topics are the spec's
outcome: change
patch: {keepout: {mask_topic: /room_keepout_mask, filter_info_topic: /room_filter_info}}
