<?xml version="1.0"?>
<!-- ur5e: generated from config/robots/ur5e.yaml
     by scripts/yaml_to_urdf.py; do not edit by hand.
     Frames, masses and inertias are the YAML's (checked by test/test_bundled_urdf.py);
     joint limits are URDF-only (see LIMITS in the script). -->
<robot name="ur5e">
  <material name="grey"><color rgba="0.6 0.6 0.65 1"/></material>
  <material name="orange"><color rgba="1.0 0.55 0.1 1"/></material>
  <link name="base"/>
  <joint name="shoulder_pan_joint" type="revolute">
    <parent link="base"/>
    <child link="shoulder_link"/>
    <origin xyz="0 0 0.1625" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-6.283185307179586" upper="6.283185307179586" effort="150" velocity="3.141592653589793"/>
  </joint>
  <link name="shoulder_link">
    <visual>
      <origin xyz="0 -0.0019299999999999903 -0.02561" rpy="3.06637364884577 0 0"/>
      <geometry><cylinder radius="0.03" length="0.051365241165597576"/></geometry>
      <material name="grey"/>
    </visual>
    <inertial>
      <origin xyz="0 -0.0019299999999999903 -0.02561" rpy="0 0 0"/>
      <mass value="3.761"/>
      <inertia ixx="0.010267499999999999" ixy="0" ixz="0" iyy="0.010267499999999999" iyz="0" izz="0.00666"/>
    </inertial>
  </link>
  <joint name="shoulder_lift_joint" type="revolute">
    <parent link="shoulder_link"/>
    <child link="upper_arm_link"/>
    <origin xyz="0 0 0" rpy="1.570796326794897 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-6.283185307179586" upper="6.283185307179586" effort="150" velocity="3.141592653589793"/>
  </joint>
  <link name="upper_arm_link">
    <visual>
      <origin xyz="-0.2125 0 0" rpy="0 -1.5707963267948966 0"/>
      <geometry><cylinder radius="0.03" length="0.425"/></geometry>
      <material name="grey"/>
    </visual>
    <inertial>
      <origin xyz="-0.2125 0 0.11336" rpy="0 0 0"/>
      <mass value="8.058"/>
      <inertia ixx="0.0151074" ixy="0" ixz="0" iyy="0.13388583541666665" iyz="0" izz="0.13388583541666665"/>
    </inertial>
  </link>
  <joint name="elbow_joint" type="revolute">
    <parent link="upper_arm_link"/>
    <child link="forearm_link"/>
    <origin xyz="-0.425 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-3.141592653589793" upper="3.141592653589793" effort="150" velocity="3.141592653589793"/>
  </joint>
  <link name="forearm_link">
    <visual>
      <origin xyz="-0.1961 0 0.06665" rpy="0 -1.2431675287828314 0"/>
      <geometry><cylinder radius="0.03" length="0.4142339073518729"/></geometry>
      <material name="grey"/>
    </visual>
    <inertial>
      <origin xyz="-0.2422 0 0.0265" rpy="0 0 0"/>
      <mass value="2.846"/>
      <inertia ixx="0.004095" ixy="0" ixz="0" iyy="0.03120936758333333" iyz="0" izz="0.03120936758333333"/>
    </inertial>
  </link>
  <joint name="wrist_1_joint" type="revolute">
    <parent link="forearm_link"/>
    <child link="wrist_1_link"/>
    <origin xyz="-0.3922 0 0.1333" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-6.283185307179586" upper="6.283185307179586" effort="28" velocity="3.141592653589793"/>
  </joint>
  <link name="wrist_1_link">
    <visual>
      <origin xyz="0 -0.04985 0" rpy="1.570796326794897 0 0"/>
      <geometry><cylinder radius="0.03" length="0.0997"/></geometry>
      <material name="grey"/>
    </visual>
    <inertial>
      <origin xyz="0 -0.01634 -0.0018000000000000062" rpy="0 0 0"/>
      <mass value="1.37"/>
      <inertia ixx="0.0025599" ixy="0" ixz="0" iyy="0.0025599" iyz="0" izz="0.0021942"/>
    </inertial>
  </link>
  <joint name="wrist_2_joint" type="revolute">
    <parent link="wrist_1_link"/>
    <child link="wrist_2_link"/>
    <origin xyz="0 -0.0997 0" rpy="1.570796326794897 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-6.283185307179586" upper="6.283185307179586" effort="28" velocity="3.141592653589793"/>
  </joint>
  <link name="wrist_2_link">
    <visual>
      <origin xyz="0 0.0498 0" rpy="-1.570796326794897 0 0"/>
      <geometry><cylinder radius="0.03" length="0.0996"/></geometry>
      <material name="grey"/>
    </visual>
    <inertial>
      <origin xyz="0 0.01634 -0.0018000000000000062" rpy="0 0 0"/>
      <mass value="1.3"/>
      <inertia ixx="0.0025599" ixy="0" ixz="0" iyy="0.0025599" iyz="0" izz="0.0021942"/>
    </inertial>
  </link>
  <joint name="wrist_3_joint" type="revolute">
    <parent link="wrist_2_link"/>
    <child link="wrist_3_link"/>
    <origin xyz="0 0.0996 0" rpy="-1.570796326794897 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-6.283185307179586" upper="6.283185307179586" effort="28" velocity="3.141592653589793"/>
  </joint>
  <link name="wrist_3_link">
    <visual>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><sphere radius="0.045"/></geometry>
      <material name="grey"/>
    </visual>
    <inertial>
      <origin xyz="0 0 -0.001159" rpy="0 0 0"/>
      <mass value="0.365"/>
      <inertia ixx="9.890414008333333e-05" ixy="0" ixz="0" iyy="9.890414008333333e-05" iyz="0" izz="0.0001321171875"/>
    </inertial>
  </link>
  <joint name="tool0_joint" type="fixed">
    <parent link="wrist_3_link"/>
    <child link="tool0"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
  </joint>
  <link name="tool0">
    <visual>
      <origin xyz="0 0 -0.03" rpy="0 0 0"/>
      <geometry><box size="0.06 0.12 0.06"/></geometry>
      <material name="orange"/>
    </visual>
  </link>
</robot>
