"""``ros2 launch chute_mapper sim_and_mapper.launch.py``: the simulator, the mapper and the recorder of the package.

Each node is named after its executable and reads its example params file from ``share/chute_mapper/params/``
(``sim_node.yaml``: one large-scale lockstep day, then the simulator exits and the launch shuts down);
``sim_params:=FILE``, ``mapper_params:=FILE`` and ``recorder_params:=FILE`` give others. DDS stays on loopback:
``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST`` and Fast DDS with the package's profile
(``share/chute_mapper/config/fastdds_localhost.xml``), as every process the project starts.

Written against the standard ``launch`` / ``launch_ros`` API for a full ROS 2 Jazzy install. It is NOT run in this
project: ``launch`` and ``launch_ros`` are not on PyPI. ``test/test_ros_package.py`` checks it without importing
``launch``: it names only the package's installed executables and declared parameters, and its params files load
and pass the nodes' parameter checks. Without a ROS install, ``launch_scripts/sim_and_mapper.py`` does the same
and more (restarts, metrics).
"""

import os

from ament_index_python.packages import get_package_share_directory
from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument, EmitEvent, RegisterEventHandler, SetEnvironmentVariable
from launch.event_handlers import OnProcessExit
from launch.events import Shutdown
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node

PACKAGE = "chute_mapper"


def generate_launch_description() -> LaunchDescription:
    share = get_package_share_directory(PACKAGE)
    profile = os.path.join(share, "config", "fastdds_localhost.xml")
    sim = Node(package=PACKAGE, executable="sim_node", name="sim_node", output="screen",
               parameters=[LaunchConfiguration("sim_params")])
    mapper = Node(package=PACKAGE, executable="mapper_node", name="mapper_node", output="screen",
                  parameters=[LaunchConfiguration("mapper_params")])
    recorder = Node(package=PACKAGE, executable="recorder", name="recorder", output="screen",
                    parameters=[LaunchConfiguration("recorder_params")])
    return LaunchDescription([
        DeclareLaunchArgument("sim_params", default_value=os.path.join(share, "params", "sim_node.yaml"),
                              description="params file of sim_node (keyed sim_node:)"),
        DeclareLaunchArgument("mapper_params", default_value=os.path.join(share, "params", "mapper_node.yaml"),
                              description="params file of mapper_node (keyed mapper_node:)"),
        DeclareLaunchArgument("recorder_params", default_value=os.path.join(share, "params", "recorder.yaml"),
                              description="params file of recorder (keyed recorder:)"),
        # DDS never leaves loopback (the project's rule for every process it starts)
        SetEnvironmentVariable("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST"),
        SetEnvironmentVariable("RMW_IMPLEMENTATION", "rmw_fastrtps_cpp"),
        SetEnvironmentVariable("FASTRTPS_DEFAULT_PROFILES_FILE", profile),
        SetEnvironmentVariable("FASTDDS_DEFAULT_PROFILES_FILE", profile),
        recorder,
        mapper,
        sim,
        # the simulator exits after its days (exit_when_done): then the launch ends, mapper and recorder with it
        RegisterEventHandler(OnProcessExit(target_action=sim, on_exit=[EmitEvent(event=Shutdown())])),
    ])
