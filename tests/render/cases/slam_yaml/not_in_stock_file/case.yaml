description: a parameter the stock file does not set is appended, typed as declared
outcome: change
patch: {slam: {overrides: {scan_queue_size: {value: 3, reason: slow tf on the Jetson}}}}
