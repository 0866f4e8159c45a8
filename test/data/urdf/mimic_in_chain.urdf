<?xml version="1.0"?>
<robot name="mimic_in_chain">
  <link name="a"/>
  <link name="b"><inertial><mass value="1"/><inertia ixx="0.01" ixy="0" ixz="0" iyy="0.01" iyz="0" izz="0.01"/></inertial></link>
  <link name="c"><inertial><mass value="1"/><inertia ixx="0.01" ixy="0" ixz="0" iyy="0.01" iyz="0" izz="0.01"/></inertial></link>
  <joint name="j1" type="revolute"><parent link="a"/><child link="b"/></joint>
  <joint name="coupled_joint" type="revolute"><parent link="b"/><child link="c"/><mimic joint="j1" multiplier="2"/></joint>
</robot>
