<?xml version="1.0"?>
<robot name="nan_mass">
  <link name="a"/>
  <link name="forearm"><inertial><mass value="NaN"/><inertia ixx="0.01" ixy="0" ixz="0" iyy="0.01" iyz="0" izz="0.01"/></inertial></link>
  <joint name="j" type="revolute"><parent link="a"/><child link="forearm"/></joint>
</robot>
