"""Process orchestration for the ROS nodes (ROS 2's launch is not on PyPI)."""
