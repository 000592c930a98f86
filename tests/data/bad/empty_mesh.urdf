<?xml version="1.0"?>
<robot name="empty_mesh">
  <link name="ghost">
    <visual><geometry><mesh filename="empty.obj"/></geometry></visual>
  </link>
</robot>
