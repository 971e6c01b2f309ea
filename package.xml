<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>chute_mapper</name>
  <version>0.1.0</version>
  <description>Online chute mapping for robotic sortation floors: DRMARL (distributionally robust VDN) with a
    budget-constrained integer program, a sort-floor simulator, MCAP recording and replay.</description>
  <maintainer email="chute-mapper@example.com">chute_mapper developers</maintainer>
  <license>Apache-2.0</license>

  <!-- ROS packages (from PyPI wheels here: ros-jazzy-rclpy, ros-jazzy-common-interfaces) -->
  <exec_depend>rclpy</exec_depend>
  <exec_depend>rcl_interfaces</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>std_srvs</exec_depend>
  <exec_depend>rosgraph_msgs</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>builtin_interfaces</exec_depend>
  <exec_depend>rmw_fastrtps_cpp</exec_depend>
  <exec_depend>ament_index_python</exec_depend>
  <!-- launch/sim_and_mapper.launch.py (not on PyPI: the launch file is not run in this project) -->
  <exec_depend>launch</exec_depend>
  <exec_depend>launch_ros</exec_depend>

  <!-- Python libraries with a rosdep key -->
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-numba</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <exec_depend>python3-torch</exec_depend>
  <exec_depend>python3-scipy</exec_depend>
  <exec_depend>python3-matplotlib</exec_depend>
  <exec_depend>python3-tqdm</exec_depend>
  <exec_depend>python3-rosbags-pip</exec_depend>
  <exec_depend>python3-gymnasium-pip</exec_depend>

  <!-- No rosdep key (rosdistro's rosdep/python.yaml has none): install these with pip from requirements.txt,
       which pins every dependency: ortools (the integer program's solver), mcap (the bag format), safetensors
       (model files), pettingzoo (the floor as a PettingZoo environment), dacite (scenario files), ray (training
       sweeps). -->

  <test_depend>python3-pytest</test_depend>
  <test_depend>python3-pytest-timeout</test_depend>
  <test_depend>python3-hypothesis</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
