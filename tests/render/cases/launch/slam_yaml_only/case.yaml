description: a slam.yaml override does not touch the launch files (they load slam.yaml)
outcome: noop
patch: {slam: {overrides: {resolution: {value: 0.025, reason: finer grid}}}}
