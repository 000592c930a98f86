<?xml version="1.0"?>
<robot name="missing_mesh">
  <link name="cup">
    <visual><geometry><mesh filename="meshes/no_such_cup.stl"/></geometry></visual>
  </link>
</robot>
