<?xml version="1.0"?>
<robot name="unknown_geometry">
  <link name="cone_link">
    <visual><geometry><cone radius="0.1" length="0.3"/></geometry></visual>
  </link>
</robot>
