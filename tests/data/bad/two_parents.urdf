<?xml version="1.0"?>
<robot name="two_parents">
  <link name="base"/>
  <link name="arm"/>
  <link name="tool"/>
  <joint name="base_tool" type="fixed"><parent link="base"/><child link="tool"/></joint>
  <joint name="arm_tool" type="fixed"><parent link="arm"/><child link="tool"/></joint>
  <joint name="base_arm" type="fixed"><parent link="base"/><child link="arm"/></joint>
</robot>
