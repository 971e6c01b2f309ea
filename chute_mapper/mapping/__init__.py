"""Mapping: the joint action under the chute budget, the policy interface, heuristics, and the in-process day runner.

ROS-free and torch-free: numpy, ortools and the simulator only.
"""
