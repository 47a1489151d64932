description: a change to the keeping policy does not touch slam.yaml
outcome: noop
patch: {keeping: {periodic_save_s: 300.0}, services: {watchdog_s: 20.0}}
