<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>bellshadow_ros</name>
  <version>0.1.0</version>
  <description>Bell violation shadows of a satellite constellation as a ROS 2 node graph: ephemerides (Skyfield/SGP4), per-link photon and click emulation, CHSH statistics, whole-Earth shadows, and a Rerun recorder.</description>
  <maintainer email="maintainers@bellshadow.dev">bellshadow maintainers</maintainer>
  <license>Apache-2.0</license>

  <!-- the interfaces: their own package (msg_defs/), built before this one -->
  <depend>bellshadow_msgs</depend>

  <exec_depend>rclpy</exec_depend>
  <exec_depend>ament_index_python</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>builtin_interfaces</exec_depend>
  <exec_depend>rosgraph_msgs</exec_depend>
  <exec_depend>rcl_interfaces</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>geometry_msgs</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>visualization_msgs</exec_depend>
  <!-- launch/bellshadow.launch.py (ros2 launch); `bellshadow launch` needs neither -->
  <exec_depend>launch</exec_depend>
  <exec_depend>launch_ros</exec_depend>

  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <exec_depend>python3-scipy</exec_depend>
  <!-- pydantic 2 (AfterValidator, model_validate): Debian bookworm and Ubuntu noble ship 1.10,
       and rosdep does not check versions; there: pip install "pydantic>=2" (docs/workspace.md) -->
  <exec_depend version_gte="2.0">python3-pydantic</exec_depend>
  <exec_depend>python3-matplotlib</exec_depend>
  <exec_depend>python3-tqdm</exec_depend>
  <exec_depend>python3-rosbags-pip</exec_depend>
  <!-- rosdep has no key for skyfield (and skyfield-data) or rerun-sdk: install them with pip
       (docs/workspace.md; pinned versions in requirements.txt) -->

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
