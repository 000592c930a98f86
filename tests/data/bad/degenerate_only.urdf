<?xml version="1.0"?>
<robot name="degenerate_only">
  <link name="sliver">
    <visual><geometry><mesh filename="degenerate.obj"/></geometry></visual>
    <shatter material="porcelain"/>
  </link>
</robot>
