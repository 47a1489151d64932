"""mapkeeper: one typed spec per ROS 2 robot for slam_toolbox, Nav2 and the map it keeps."""

__version__ = "0.1.0"
__all__ = ["__version__"]
