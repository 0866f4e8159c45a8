<?xml version="1.0"?>
<!-- Hand-written chain exercising the URDF mapping rules (expected values in test/test_urdf.py).
     world -fixed-> base -continuous j1-> link1 -fixed-> mid -revolute j2-> link2 -prismatic j3-> link3
     -fixed-> tool; off the chain: link3 -fixed-> sensor, link3 -prismatic-> finger -fixed-> pad. -->
<robot name="features">
  <link name="world"/>
  <link name="base">
    <inertial><mass value="5"/><inertia ixx="1" ixy="0" ixz="0" iyy="1" iyz="0" izz="1"/></inertial>
  </link>
  <joint name="world_joint" type="fixed">
    <parent link="world"/><child link="base"/>
    <origin xyz="0 0 1"/>
  </joint>
  <!-- no <origin>, no <axis>: identity and (1, 0, 0) -->
  <joint name="j1" type="continuous">
    <parent link="base"/><child link="link1"/>
  </joint>
  <link name="link1">
    <visual><geometry><box size="1 1 1"/></geometry></visual>
    <collision><geometry><box size="1 1 1"/></geometry></collision>
    <inertial>
      <origin xyz="0.1 0 0" rpy="0 0 1.5707963267948966"/>
      <mass value="1"/>
      <inertia ixx="0.01" ixy="0" ixz="0" iyy="0.02" iyz="0" izz="0.025"/>
    </inertial>
  </link>
  <joint name="mid_joint" type="fixed">
    <parent link="link1"/><child link="mid"/>
    <origin xyz="0 0 0.5" rpy="0 0 1.5707963267948966"/>
  </joint>
  <link name="mid">
    <inertial>
      <origin xyz="0.2 0 0"/>
      <mass value="2"/>
      <inertia ixx="0.003" ixy="0" ixz="0" iyy="0.004" iyz="0" izz="0.005"/>
    </inertial>
  </link>
  <joint name="j2" type="revolute">
    <parent link="mid"/><child link="link2"/>
    <origin xyz="0.1 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-1" upper="1" effort="10" velocity="1"/>
  </joint>
  <link name="link2"/>
  <joint name="j3" type="prismatic">
    <parent link="link2"/><child link="link3"/>
    <origin xyz="0 0 0.3" rpy="1.5707963267948966 0 0"/>
    <axis xyz="0 2 0"/>
    <limit lower="0" upper="0.5" effort="10" velocity="1"/>
  </joint>
  <link name="link3">
    <inertial>
      <origin xyz="0 0 0.05"/>
      <mass value="1.5"/>
      <inertia ixx="0.002" ixy="0" ixz="0" iyy="0.002" iyz="0" izz="0.001"/>
    </inertial>
  </link>
  <joint name="tool_joint" type="fixed">
    <parent link="link3"/><child link="tool"/>
    <origin xyz="0 0 0.1"/>
  </joint>
  <link name="tool">
    <inertial><mass value="0.25"/><inertia ixx="0.0001" ixy="0" ixz="0" iyy="0.0001" iyz="0" izz="0.0001"/></inertial>
  </link>
  <joint name="sensor_joint" type="fixed">
    <parent link="link3"/><child link="sensor"/>
    <origin xyz="0.05 0 0"/>
  </joint>
  <link name="sensor">
    <inertial><mass value="0.5"/><inertia ixx="0.0002" ixy="0" ixz="0" iyy="0.0002" iyz="0" izz="0.0002"/></inertial>
  </link>
  <joint name="finger_joint" type="prismatic">
    <parent link="link3"/><child link="finger"/>
    <origin xyz="0 0.02 0.1"/>
    <axis xyz="0 1 0"/>
  </joint>
  <link name="finger">
    <inertial><mass value="0.1"/><inertia ixx="0.00001" ixy="0" ixz="0" iyy="0.00001" iyz="0" izz="0.00001"/></inertial>
  </link>
  <joint name="pad_joint" type="fixed">
    <parent link="finger"/><child link="pad"/>
    <origin xyz="0 0 0.03"/>
  </joint>
  <link name="pad">
    <inertial><mass value="0.05"/><inertia ixx="0.00001" ixy="0" ixz="0" iyy="0.00001" iyz="0" izz="0.00001"/></inertial>
  </link>
  <transmission name="t1"><joint name="j1"><hardwareInterface>x</hardwareInterface></joint></transmission>
</robot>
