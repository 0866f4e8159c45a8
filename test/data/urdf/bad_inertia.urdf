<?xml version="1.0"?>
<!-- elbow_link breaks the triangle inequality (1 + 1 < 3); wrist_link has a negative mass. -->
<robot name="bad_inertia">
  <link name="a"/>
  <link name="elbow_link"><inertial><mass value="1"/><inertia ixx="1" ixy="0" ixz="0" iyy="1" iyz="0" izz="3"/></inertial></link>
  <link name="wrist_link"><inertial><mass value="-2"/><inertia ixx="0.01" ixy="0" ixz="0" iyy="0.01" iyz="0" izz="0.01"/></inertial></link>
  <joint name="j1" type="revolute"><parent link="a"/><child link="elbow_link"/></joint>
  <joint name="j2" type="revolute"><parent link="elbow_link"/><child link="wrist_link"/></joint>
</robot>
