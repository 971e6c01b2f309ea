# Example parameters of the simulator node `sim_node` (installed as share/chute_mapper/params/sim_node.yaml).
# Keyed by the node's name, which is its executable's name. Every parameter, with its type, default and
# description: `sim_node --help` (or docs/topics.md). Use it as
#   sim_node --ros-args --params-file sim_node.yaml [-p name:=value ...]
# (the params file first: a -p given before it would lose to the file), or through
#   ros2 launch chute_mapper sim_and_mapper.launch.py sim_params:=FILE
sim_node:
  ros__parameters:
    scenario: large_scale        # preset (simplified, large_scale) or a scenario YAML file
    source: group                # group: sample each day from the group's distribution; history: replay history days
    group: 1                     # induction group, numbered from 1
    seed: 0                      # seed of the day sampler
    start_date: "2025-01-06"     # date of day 0
    days: 1                      # days to run at start-up (0: wait for sim/start_day)
    exit_when_done: true         # exit after those days (the launch file then shuts everything down)
    mode: lockstep               # lockstep: wait for each answer; realtime: one step every step_period_s
    assignment_timeout_s: 2.0    # lockstep: seconds to wait for each answer
    step_period_s: 1.0           # realtime: seconds of wall time per step
    fallback: reactive           # what a step without a usable answer applies: reactive or none
    wait_for_mapper_s: 10.0      # seconds to wait for a mapper before a lockstep day
    wait_for_subscribers: ["recorder"]  # the recorder hears the day from its first message
    wait_for_subscribers_s: 10.0 # then the day starts anyway, with a warning
