<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>station_demo</name>
  <version>0.1.0</version>
  <description>A station team's own package, downstream of bellshadow: it builds a GroundStation message of bellshadow_msgs (test data of test/test_colcon_workspace.py).</description>
  <maintainer email="maintainers@bellshadow.dev">bellshadow maintainers</maintainer>
  <license>Apache-2.0</license>

  <depend>bellshadow_msgs</depend>
  <exec_depend>rclpy</exec_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
