<?xml version="1.0"?>
<robot name="non_utf8">
  <link name="bad_bytes">
    <visual><geometry><mesh filename="meshes/café.stl"/></geometry></visual>
  </link>
</robot>
