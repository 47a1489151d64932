description: a test robot's supervisor runs the simulator and needs no ROS environment
outcome: change
patch: {services: {supervisor_backend: sim, watchdog_s: 12.5}}
