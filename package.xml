<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypelocation="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>shatter</name>
  <version>0.1.0</version>
  <description>Breakable objects for ROS 2: thick shells, mass-spring fracture, rigid fragments. The node is a Rust binary (cargo); this package carries its bundled scene and its message definitions (msg/: Impact, Projectile, Fragment, FragmentArray, FractureEvent).</description>
  <maintainer email="shatter@example.org">shatter developers</maintainer>
  <license>Apache-2.0</license>

  <buildtool_depend>ament_cmake</buildtool_depend>
  <buildtool_depend>rosidl_default_generators</buildtool_depend>
  <build_depend>rosidl_default_generators</build_depend>

  <depend>builtin_interfaces</depend>
  <depend>geometry_msgs</depend>
  <depend>std_msgs</depend>

  <exec_depend>rosidl_default_runtime</exec_depend>

  <member_of_group>rosidl_interface_packages</member_of_group>

  <export>
    <build_type>ament_cmake</build_type>
  </export>
</package>
