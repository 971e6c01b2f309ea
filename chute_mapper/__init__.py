"""chute_mapper: DRMARL chute mapping (learning, joint action under the chute budget, ROS mapper)."""

__version__ = "0.1.0"
