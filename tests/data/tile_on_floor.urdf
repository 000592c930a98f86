<?xml version="1.0"?>
<!-- A ceramic tile (the bundled scene's, 20 x 20 x 0.8 cm) lying on a floor:
     the smallest scene that breaks, for replay and bag tests (this project). -->
<robot name="tile_on_floor">
  <material name="floor_grey"><color rgba="0.55 0.55 0.52 1"/></material>
  <material name="terracotta"><color rgba="0.78 0.45 0.32 1"/></material>
  <link name="world"/>
  <link name="floor">
    <visual>
      <origin xyz="0 0 -0.01"/>
      <geometry><box size="2 2 0.02"/></geometry>
      <material name="floor_grey"/>
    </visual>
  </link>
  <joint name="floor_joint" type="fixed">
    <parent link="world"/><child link="floor"/>
  </joint>
  <link name="tile">
    <visual>
      <origin xyz="0 0 0.004"/>
      <geometry><box size="0.2 0.2 0.008"/></geometry>
      <material name="terracotta"/>
    </visual>
    <shatter material="ceramic_tile" thickness="0.004"/>
  </link>
  <joint name="tile_joint" type="floating">
    <parent link="floor"/><child link="tile"/>
    <origin xyz="0 0 0"/>
  </joint>
</robot>
