description: how the mask is made does not change how Nav2 serves it
outcome: noop
patch: {keepout: {connectivity: 8, free_min: 240, home: [0.5, 0.5]}}
