<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>gp3_ros</name>
  <version>0.2.1</version>
  <description>GP3Net planner on SUMO: graph-based trajectory prediction, future occupancy masks and a PPO driving policy, as rclpy nodes and an offline training CLI.</description>
  <maintainer email="maintainers@gp3-ros.dev">gp3_ros maintainers</maintainer>
  <license>Apache-2.0</license>

  <!-- Every key below resolves with rosdep on Jazzy (checked against ros/rosdistro: rosdep/*.yaml
       and jazzy/distribution.yaml; test/test_package.py keeps the list). Not in rosdistro, so
       installed with pip (docs/ros.md): SUMO (eclipse-sumo, libsumo, sumolib), mcap, lz4 and
       zstandard. -->
  <exec_depend>rclpy</exec_depend>
  <exec_depend>rcl_interfaces</exec_depend>
  <exec_depend>builtin_interfaces</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>geometry_msgs</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>nav_msgs</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>rosgraph_msgs</exec_depend>
  <exec_depend>visualization_msgs</exec_depend>
  <exec_depend>ament_index_python</exec_depend>
  <exec_depend>rmw_fastrtps_cpp</exec_depend>
  <exec_depend>launch</exec_depend>
  <exec_depend>launch_ros</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <exec_depend>python3-opencv</exec_depend>
  <exec_depend>python3-shapely</exec_depend>
  <exec_depend>python3-matplotlib</exec_depend>
  <exec_depend>python3-tqdm</exec_depend>
  <exec_depend>python3-rich</exec_depend>
  <exec_depend>python3-torch</exec_depend>
  <exec_depend>python3-gymnasium-pip</exec_depend>
  <exec_depend>python3-tensorboard-pip</exec_depend>
  <exec_depend>python3-networkx</exec_depend>
  <exec_depend>python3-rosbags-pip</exec_depend>

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
