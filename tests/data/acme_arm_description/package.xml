<?xml version="1.0"?>
<package format="3">
  <name>acme_arm_description</name>
  <version>1.2.3</version>
  <description>A hand-written description package in the style of ROS 2 arm descriptions (ros2_control, transmissions, gazebo plugins), for shatter's tests.</description>
  <maintainer email="test@localhost">test</maintainer>
  <license>Apache-2.0</license>
  <buildtool_depend>ament_cmake</buildtool_depend>
  <exec_depend>urdf</exec_depend>
  <export><build_type>ament_cmake</build_type></export>
</package>
