<?xml version="1.0"?>
<robot name="floating_in_chain">
  <link name="a"/>
  <link name="b"><inertial><mass value="1"/><inertia ixx="0.01" ixy="0" ixz="0" iyy="0.01" iyz="0" izz="0.01"/></inertial></link>
  <link name="c"><inertial><mass value="1"/><inertia ixx="0.01" ixy="0" ixz="0" iyy="0.01" iyz="0" izz="0.01"/></inertial></link>
  <link name="d"><inertial><mass value="1"/><inertia ixx="0.01" ixy="0" ixz="0" iyy="0.01" iyz="0" izz="0.01"/></inertial></link>
  <joint name="j1" type="revolute"><parent link="a"/><child link="b"/></joint>
  <joint name="free_joint" type="floating"><parent link="b"/><child link="c"/></joint>
  <joint name="slide_joint" type="planar"><parent link="c"/><child link="d"/><axis xyz="0 0 1"/></joint>
</robot>
