<?xml version="1.0"?>
<robot name="unknown_type">
  <link name="a"/>
  <link name="b"><inertial><mass value="1"/><inertia ixx="0.01" ixy="0" ixz="0" iyy="0.01" iyz="0" izz="0.01"/></inertial></link>
  <joint name="twist_joint" type="helical"><parent link="a"/><child link="b"/></joint>
</robot>
