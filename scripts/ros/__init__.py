"""The ROS 2 Humble build (test scaffolding): rosbuild.py, its patches, ignore and package lists."""
