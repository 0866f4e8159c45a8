<?xml version="1.0"?>
<robot name="broken_number">
  <link name="a"/>
  <link name="b"><inertial><mass value="1"/><inertia ixx="0.01" ixy="0" ixz="0" iyy="0.01" iyz="0" izz="0.01"/></inertial></link>
  <joint name="shoulder" type="revolute">
    <parent link="a"/><child link="b"/>
    <origin xyz="1.0 abc 0"/>
  </joint>
</robot>
