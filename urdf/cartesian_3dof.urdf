<?xml version="1.0"?>
<!-- cartesian_3dof: generated from config/robots/cartesian_3dof.yaml
     by scripts/yaml_to_urdf.py; do not edit by hand.
     Frames, masses and inertias are the YAML's (checked by test/test_bundled_urdf.py);
     joint limits are URDF-only (see LIMITS in the script). -->
<robot name="cartesian_3dof">
  <material name="grey"><color rgba="0.6 0.6 0.65 1"/></material>
  <material name="orange"><color rgba="1.0 0.55 0.1 1"/></material>
  <link name="base"/>
  <joint name="x" type="prismatic">
    <parent link="base"/>
    <child link="bridge"/>
    <origin xyz="0 0 1" rpy="0 0 0"/>
    <axis xyz="1 0 0"/>
    <limit lower="0" upper="1" effort="500" velocity="0.5"/>
  </joint>
  <link name="bridge">
    <visual>
      <origin xyz="0 0.5 0" rpy="-1.5707963267948966 0 0"/>
      <geometry><cylinder radius="0.03" length="1"/></geometry>
      <material name="grey"/>
    </visual>
    <inertial>
      <origin xyz="0 0.5 0" rpy="0 0 0"/>
      <mass value="20"/>
      <inertia ixx="1.7" ixy="0" ixz="0" iyy="0.05" iyz="0" izz="1.7"/>
    </inertial>
  </link>
  <joint name="y" type="prismatic">
    <parent link="bridge"/>
    <child link="carriage"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="0" upper="1" effort="300" velocity="0.5"/>
  </joint>
  <link name="carriage">
    <visual>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><sphere radius="0.045"/></geometry>
      <material name="grey"/>
    </visual>
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="6"/>
      <inertia ixx="0.02" ixy="0" ixz="0" iyy="0.02" iyz="0" izz="0.02"/>
    </inertial>
  </link>
  <joint name="z" type="prismatic">
    <parent link="carriage"/>
    <child link="quill"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 -1"/>
    <limit lower="0" upper="0.6" effort="200" velocity="0.5"/>
  </joint>
  <link name="quill">
    <visual>
      <origin xyz="0 0 0.2" rpy="0 0 0"/>
      <geometry><cylinder radius="0.03" length="0.4"/></geometry>
      <material name="grey"/>
    </visual>
    <inertial>
      <origin xyz="0 0 0.2" rpy="0 0 0"/>
      <mass value="3"/>
      <inertia ixx="0.04" ixy="0" ixz="0" iyy="0.04" iyz="0" izz="0.001"/>
    </inertial>
  </link>
  <joint name="gripper_joint" type="fixed">
    <parent link="quill"/>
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
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="1"/>
      <inertia ixx="0" ixy="0" ixz="0" iyy="0" iyz="0" izz="0"/>
    </inertial>
  </link>
</robot>
