<?xml version="1.0"?>
<robot name="truncated">
  <link name="base">
    <visual><geometry><box size="1 1 1"/></geometry></visual>
  </link>
  <link name="arm">
    <visual>
      <geometry><cylinder radius="0.1" len
