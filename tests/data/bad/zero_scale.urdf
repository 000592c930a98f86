<?xml version="1.0"?>
<robot name="zero_scale">
  <link name="scaled_link">
    <visual><geometry><mesh filename="tetra.obj" scale="1 1 0"/></geometry></visual>
  </link>
</robot>
