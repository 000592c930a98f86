<?xml version="1.0"?>
<robot name="nan_scale">
  <link name="scaled_link">
    <visual><geometry><mesh filename="tetra.obj" scale="nan 1 1"/></geometry></visual>
  </link>
</robot>
