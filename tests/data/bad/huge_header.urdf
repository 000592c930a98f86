<?xml version="1.0"?>
<robot name="huge_header">
  <link name="liar">
    <visual><geometry><mesh filename="huge_header.stl"/></geometry></visual>
  </link>
</robot>
