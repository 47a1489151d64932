description: a slam parameter does not touch the units
outcome: noop
patch: {slam: {overrides: {resolution: {value: 0.025, reason: finer grid}}}}
