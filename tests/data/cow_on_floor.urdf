<?xml version="1.0"?>
<!-- The paper's cow (cow.obj) scaled to 52 cm, standing on a floor, in
     porcelain: a concave object (its collider is a convex decomposition)
     whose horn chips off (this project). -->
<robot name="cow_on_floor">
  <link name="world"/>
  <link name="floor">
    <visual>
      <origin xyz="0 0 -0.01"/>
      <geometry><box size="4 4 0.02"/></geometry>
    </visual>
  </link>
  <joint name="floor_joint" type="fixed">
    <parent link="world"/><child link="floor"/>
  </joint>
  <link name="cow">
    <visual>
      <origin xyz="0 0 0.182" rpy="1.5708 0 0"/>
      <geometry><mesh filename="cow.obj" scale="0.05 0.05 0.05"/></geometry>
    </visual>
    <shatter material="porcelain" thickness="0.005"/>
  </link>
  <joint name="cow_joint" type="floating">
    <parent link="floor"/><child link="cow"/>
  </joint>
</robot>
