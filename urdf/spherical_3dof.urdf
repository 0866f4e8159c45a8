<?xml version="1.0"?>
<!-- spherical_3dof: generated from config/robots/spherical_3dof.yaml
     by scripts/yaml_to_urdf.py; do not edit by hand.
     Frames, masses and inertias are the YAML's (checked by test/test_bundled_urdf.py);
     joint limits are URDF-only (see LIMITS in the script). -->
<robot name="spherical_3dof">
  <material name="grey"><color rgba="0.6 0.6 0.65 1"/></material>
  <material name="orange"><color rgba="1.0 0.55 0.1 1"/></material>
  <link name="base"/>
  <joint name="phi" type="revolute">
    <parent link="base"/>
    <child link="turret"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-3.141592653589793" upper="3.141592653589793" effort="100" velocity="2"/>
  </joint>
  <link name="turret">
    <visual>
      <origin xyz="0 0 -0.15" rpy="-3.141592653589793 0 0"/>
      <geometry><cylinder radius="0.03" length="0.3"/></geometry>
      <material name="grey"/>
    </visual>
    <inertial>
      <origin xyz="0 0 -0.15" rpy="0 0 0"/>
      <mass value="8"/>
      <inertia ixx="0.08" ixy="0" ixz="0" iyy="0.08" iyz="0" izz="0.04"/>
    </inertial>
  </link>
  <joint name="theta" type="revolute">
    <parent link="turret"/>
    <child link="arm_housing"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-1.5707963267948966" upper="1.5707963267948966" effort="150" velocity="2"/>
  </joint>
  <link name="arm_housing">
    <visual>
      <origin xyz="0 0 0.1" rpy="0 0 0"/>
      <geometry><cylinder radius="0.03" length="0.2"/></geometry>
      <material name="grey"/>
    </visual>
    <inertial>
      <origin xyz="0 0 0.1" rpy="0 0 0"/>
      <mass value="5"/>
      <inertia ixx="0.03" ixy="0" ixz="0" iyy="0.03" iyz="0" izz="0.01"/>
    </inertial>
  </link>
  <joint name="r" type="prismatic">
    <parent link="arm_housing"/>
    <child link="ram"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="0.1" upper="0.8" effort="200" velocity="0.5"/>
  </joint>
  <link name="ram">
    <visual>
      <origin xyz="0 0 -0.2" rpy="-3.141592653589793 0 0"/>
      <geometry><cylinder radius="0.03" length="0.4"/></geometry>
      <material name="grey"/>
    </visual>
    <inertial>
      <origin xyz="0 0 -0.2" rpy="0 0 0"/>
      <mass value="2"/>
      <inertia ixx="0.027" ixy="0" ixz="0" iyy="0.027" iyz="0" izz="0.0005"/>
    </inertial>
  </link>
  <joint name="gripper_joint" type="fixed">
    <parent link="ram"/>
    <child link="gripper"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
  </joint>
  <link name="gripper">
    <visual>
      <origin xyz="0 0 -0.03" rpy="0 0 0"/>
      <geometry><box size="0.06 0.12 0.06"/></geometry>
      <material name="orange"/>
    </visual>
    <inertial>
      <origin xyz="0 0 0.02" rpy="0 0 0"/>
      <mass value="0.5"/>
      <inertia ixx="0.0002" ixy="0" ixz="0" iyy="0.0002" iyz="0" izz="0.0002"/>
    </inertial>
  </link>
</robot>
