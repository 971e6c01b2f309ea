# Example parameters of the recorder node `recorder` (installed as share/chute_mapper/params/recorder.yaml).
# Keyed by the node's name, which is its executable's name. Every parameter: `recorder --help` (or
# docs/topics.md). Use it as `recorder --ros-args --params-file recorder.yaml`, or through
#   ros2 launch chute_mapper sim_and_mapper.launch.py recorder_params:=FILE
recorder:
  ros__parameters:
    output: ""            # bag directory, new or empty ("": bags/recording_<time> in the working directory)
    flush_period_s: 1.0   # seconds between flushes of the bag (what a killed recorder loses); at least 0.1
    # topics: the contract topics to record, relative to the node's namespace; the default is all of them
