description: keepout disabled keeps the servers' file but gives no costmap the filter
outcome: change
patch: {keepout: {enabled: false}}
