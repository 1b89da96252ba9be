%YAML 1.1
# The repositories of ROS 2 Kilted whose packages bellshadow's package.xml files name, as
# ros/rosdistro's kilted/distribution.yaml lists them (commit 8468e88ccd). See README.md here.
---
release_platforms:
  debian:
  - bookworm
  rhel:
  - '9'
  ubuntu:
  - noble
repositories:
  ament_cmake:
    release:
      packages:
      - ament_cmake
      - ament_cmake_auto
      - ament_cmake_core
      - ament_cmake_export_definitions
      - ament_cmake_export_dependencies
      - ament_cmake_export_include_directories
      - ament_cmake_export_interfaces
      - ament_cmake_export_libraries
      - ament_cmake_export_link_flags
      - ament_cmake_export_targets
      - ament_cmake_gen_version_h
      - ament_cmake_gmock
      - ament_cmake_google_benchmark
      - ament_cmake_gtest
      - ament_cmake_include_directories
      - ament_cmake_libraries
      - ament_cmake_pytest
      - ament_cmake_python
      - ament_cmake_target_dependencies
      - ament_cmake_test
      - ament_cmake_vendor_package
      - ament_cmake_version
      tags:
        release: release/kilted/{package}/{version}
      url: https://github.com/ros2-gbp/ament_cmake-release.git
      version: 2.7.5-1
    source:
      test_pull_requests: true
      type: git
      url: https://github.com/ament/ament_cmake.git
      version: kilted
    status: developed
  ament_index:
    release:
      packages:
      - ament_index_cpp
      - ament_index_python
      tags:
        release: release/kilted/{package}/{version}
      url: https://github.com/ros2-gbp/ament_index-release.git
      version: 1.11.4-1
    source:
      test_pull_requests: true
      type: git
      url: https://github.com/ament/ament_index.git
      version: kilted
    status: maintained
  common_interfaces:
    release:
      packages:
      - actionlib_msgs
      - common_interfaces
      - diagnostic_msgs
      - geometry_msgs
      - nav_msgs
      - sensor_msgs
      - sensor_msgs_py
      - shape_msgs
      - std_msgs
      - std_srvs
      - stereo_msgs
      - trajectory_msgs
      - visualization_msgs
      tags:
        release: release/kilted/{package}/{version}
      url: https://github.com/ros2-gbp/common_interfaces-release.git
      version: 5.5.3-1
    source:
      test_pull_requests: true
      type: git
      url: https://github.com/ros2/common_interfaces.git
      version: kilted
    status: maintained
  launch:
    release:
      packages:
      - launch
      - launch_pytest
      - launch_testing
      - launch_testing_ament_cmake
      - launch_xml
      - launch_yaml
      tags:
        release: release/kilted/{package}/{version}
      url: https://github.com/ros2-gbp/launch-release.git
      version: 3.8.8-1
    source:
      test_pull_requests: true
      type: git
      url: https://github.com/ros2/launch.git
      version: kilted
    status: developed
  launch_ros:
    release:
      packages:
      - launch_ros
      - launch_testing_ros
      - ros2launch
      tags:
        release: release/kilted/{package}/{version}
      url: https://github.com/ros2-gbp/launch_ros-release.git
      version: 0.28.6-1
    source:
      test_pull_requests: true
      type: git
      url: https://github.com/ros2/launch_ros.git
      version: kilted
    status: maintained
  rcl_interfaces:
    release:
      packages:
      - action_msgs
      - builtin_interfaces
      - composition_interfaces
      - lifecycle_msgs
      - rcl_interfaces
      - rosgraph_msgs
      - service_msgs
      - statistics_msgs
      - test_msgs
      - type_description_interfaces
      tags:
        release: release/kilted/{package}/{version}
      url: https://github.com/ros2-gbp/rcl_interfaces-release.git
      version: 2.3.2-1
    source:
      test_pull_requests: true
      type: git
      url: https://github.com/ros2/rcl_interfaces.git
      version: kilted
    status: maintained
  rclpy:
    release:
      tags:
        release: release/kilted/{package}/{version}
      url: https://github.com/ros2-gbp/rclpy-release.git
      version: 9.1.6-1
    source:
      test_pull_requests: true
      type: git
      url: https://github.com/ros2/rclpy.git
      version: kilted
    status: maintained
  rosidl_defaults:
    release:
      packages:
      - rosidl_default_generators
      - rosidl_default_runtime
      tags:
        release: release/kilted/{package}/{version}
      url: https://github.com/ros2-gbp/rosidl_defaults-release.git
      version: 1.7.2-1
    source:
      test_pull_requests: true
      type: git
      url: https://github.com/ros2/rosidl_defaults.git
      version: kilted
    status: maintained
type: distribution
version: 2
