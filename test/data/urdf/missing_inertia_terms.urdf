<?xml version="1.0"?>
<robot name="missing_inertia_terms">
  <link name="a"/>
  <link name="b"><inertial><mass value="1"/><inertia ixx="0.01" iyy="0.01" izz="0.01"/></inertial></link>
  <joint name="j" type="revolute"><parent link="a"/><child link="b"/></joint>
</robot>
