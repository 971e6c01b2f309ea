"""ROS adapters: the mapper and recorder nodes. With sim_node's node modules, the only code that imports rclpy."""
