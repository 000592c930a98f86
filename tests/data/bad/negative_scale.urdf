<?xml version="1.0"?>
<robot name="negative_scale">
  <link name="scaled_link">
    <visual><geometry><mesh filename="tetra.obj" scale="1 -1 1"/></geometry></visual>
  </link>
</robot>
