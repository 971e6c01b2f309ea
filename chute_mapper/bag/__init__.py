"""Bags: rosbag2-compatible MCAP directories, read and written without ROS (mcap and the topic contract only)."""
