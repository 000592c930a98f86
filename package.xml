<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypelocation="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>shatter</name>
  <version>0.1.0</version>
  <description>Breakable objects for ROS 2: thick shells, mass-spring fracture, rigid fragments. The node is a Rust binary (cargo); this package carries its bundled scene and, once the ROS interface lands, its message definitions.</description>
  <maintainer email="shatter@localhost">shatter developers</maintainer>
  <license>Apache-2.0</license>
  <buildtool_depend>ament_cmake</buildtool_depend>
  <export>
    <build_type>ament_cmake</build_type>
  </export>
</package>
