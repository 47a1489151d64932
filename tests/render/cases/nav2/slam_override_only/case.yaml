description: a slam_toolbox override leaves Nav2's parameters alone
outcome: noop
patch: {slam: {overrides: {resolution: {value: 0.025, reason: finer}}}}
