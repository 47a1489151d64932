description: keepout settings do not touch the scripts
outcome: noop
patch: {keepout: {connectivity: 8}}
