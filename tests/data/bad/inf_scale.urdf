<?xml version="1.0"?>
<robot name="inf_scale">
  <link name="scaled_link">
    <visual><geometry><mesh filename="tetra.obj" scale="1 inf 1"/></geometry></visual>
  </link>
</robot>
