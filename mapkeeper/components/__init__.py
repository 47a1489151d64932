"""Robot-side components: the supervisor that keeps the map, the first-map mapper, slam_toolbox backends.

The supervisor core (:mod:`.supervisor`) is pure Python: events in, decisions out. The backends talk to
slam_toolbox: :mod:`.ros2` over rclpy on the robot (the only module allowed to import rclpy), :mod:`.sim`
a simulator of slam_toolbox 2.6.10 for tests and test robots. :mod:`.notify` is the one systemd module,
:mod:`.runner` the long-running loop that ties them together.
"""
