"""sim_node: the sort-floor simulator (floor dynamics, induction groups, synthetic history, ROS node)."""
