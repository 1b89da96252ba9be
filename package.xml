<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>bellshadow_ros</name>
  <version>0.1.0</version>
  <description>Bell violation shadows of a satellite constellation as a ROS 2 node graph: ephemerides (Skyfield/SGP4), per-link photon and click emulation, CHSH statistics, whole-Earth shadows, and a Rerun recorder.</description>
  <maintainer email="maintainers@bellshadow.dev">bellshadow maintainers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>rclpy</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>builtin_interfaces</exec_depend>
  <exec_depend>rosgraph_msgs</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>bellshadow_msgs</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <exec_depend>python3-scipy</exec_depend>
  <exec_depend>python3-pydantic</exec_depend>
  <exec_depend>python3-matplotlib</exec_depend>
  <exec_depend>python3-tqdm</exec_depend>
  <!-- rosdep has no key for skyfield (and skyfield-data) or rerun-sdk: install them with pip
       (README, "In a ROS 2 workspace"; pinned versions in requirements.txt) -->
  <exec_depend>python3-rosbags-pip</exec_depend>
  <exec_depend>rcl_interfaces</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>visualization_msgs</exec_depend>

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
