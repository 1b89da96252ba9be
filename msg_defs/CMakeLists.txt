cmake_minimum_required(VERSION 3.16)
project(bellshadow_msgs)

find_package(ament_cmake REQUIRED)
find_package(rosidl_default_generators REQUIRED)
find_package(std_msgs REQUIRED)
find_package(builtin_interfaces REQUIRED)

rosidl_generate_interfaces(${PROJECT_NAME}
  "msg/SatelliteState.msg"
  "msg/Ephemeris.msg"
  "msg/GroundStation.msg"
  "msg/GroundStationArray.msg"
  "msg/LinkGeometry.msg"
  "msg/LinkGeometryArray.msg"
  "msg/DetectorClicks.msg"
  "msg/CoincidenceCounts.msg"
  "msg/DetectorClicksBatch.msg"
  "msg/CoincidenceCountsBatch.msg"
  "msg/LinkCountsBatch.msg"
  "msg/BellTest.msg"
  "msg/BellTestArray.msg"
  "msg/BellShadow.msg"
  "msg/WindowTally.msg"
  "msg/StationPasses.msg"
  "srv/RegisterGroundStation.srv"
  "srv/ComputeShadow.srv"
  DEPENDENCIES std_msgs builtin_interfaces
)

ament_export_dependencies(rosidl_default_runtime)
ament_package()
