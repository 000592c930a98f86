# ROS 2 interface package `shatter`: only the message definitions in msg/.
# The node itself is a Rust binary built by cargo (Cargo.toml beside this
# file); this file builds nothing of it and installs nothing but the
# generated interfaces, so a colcon workspace holding this repository builds
# it as a plain ament_cmake interface package. tests/ros/provision.sh builds
# it the same way against the ROS wheels from PyPI (no ROS installation).
cmake_minimum_required(VERSION 3.16)
project(shatter C CXX)

find_package(ament_cmake REQUIRED)
find_package(rosidl_default_generators REQUIRED)
find_package(builtin_interfaces REQUIRED)
find_package(geometry_msgs REQUIRED)
find_package(std_msgs REQUIRED)

rosidl_generate_interfaces(${PROJECT_NAME}
  msg/Impact.msg
  msg/Projectile.msg
  msg/Fragment.msg
  msg/FragmentArray.msg
  msg/FractureEvent.msg
  DEPENDENCIES std_msgs geometry_msgs builtin_interfaces
)

ament_export_dependencies(rosidl_default_runtime)
ament_package()
