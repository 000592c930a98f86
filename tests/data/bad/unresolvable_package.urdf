<?xml version="1.0"?>
<robot name="unresolvable">
  <link name="base">
    <visual><geometry><mesh filename="package://no_such_package_xyz/meshes/base.dae"/></geometry></visual>
  </link>
</robot>
