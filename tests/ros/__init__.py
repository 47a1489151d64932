"""Tests against the real ROS 2 Humble nodes (marker ros) and of the build that makes them."""
