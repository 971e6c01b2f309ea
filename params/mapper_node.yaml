# Example parameters of the mapper node `mapper_node` (installed as share/chute_mapper/params/mapper_node.yaml).
# Keyed by the node's name, which is its executable's name. Every parameter: `mapper_node --help` (or
# docs/topics.md). Use it as `mapper_node --ros-args --params-file mapper_node.yaml`, or through
#   ros2 launch chute_mapper sim_and_mapper.launch.py mapper_params:=FILE
mapper_node:
  ros__parameters:
    model: default     # a model directory, or default: the shipped model of the floor's scenario
    solver: dp         # integer program solver: dp or ortools
    torch_threads: 1   # threads of the Q' forward pass (can be set while running)
    guard: tuned_reactive  # when the shift monitor flags the day: off, reactive or tuned_reactive
