# UR5e-class 6-joint arm, placed by standard Denavit-Hartenberg rows
# (T_i = Rz(theta_i + q_i) Tz(d_i) Tx(a_i) Rx(alpha_i)).
# Sources:
#  - DH parameters, masses and centres of mass (in the DH frames): Universal Robots,
#    "DH parameters for calculations of kinematics and dynamics", support article, UR5e row.
#  - Inertia tensors about the centres of mass, in the same DH-frame axes: the ur5e
#    physical_parameters.yaml of UniversalRobots/Universal_Robots_ROS2_Description.
# With DH rows the link com and inertia are read in DH frame i; the loader moves them into the
# link frame (joint frame after its motion). The gripper frame is the tool flange (DH frame 6).
name: ur5e
base_frame: base
gravity: [0.0, 0.0, -9.80665]
joints:
  - name: shoulder_pan_joint
    type: revolute
    dh: {a: 0.0, alpha: 1.570796326794897, d: 0.1625, theta: 0.0}
    link:
      name: shoulder_link
      mass: 3.761
      com: [0.0, -0.02561, 0.00193]
      inertia: {ixx: 0.00700210, ixy: 0.00000073, ixz: -0.00001053, iyy: 0.00648091, iyz: 0.00049994, izz: 0.00657286}
  - name: shoulder_lift_joint
    type: revolute
    dh: {a: -0.425, alpha: 0.0, d: 0.0, theta: 0.0}
    link:
      name: upper_arm_link
      mass: 8.058
      com: [0.2125, 0.0, 0.11336]
      inertia: {ixx: 0.01505885, ixy: -0.00005400, ixz: 0.00000563, iyy: 0.33388086, iyz: -0.00000181, izz: 0.33247207}
  - name: elbow_joint
    type: revolute
    dh: {a: -0.3922, alpha: 0.0, d: 0.0, theta: 0.0}
    link:
      name: forearm_link
      mass: 2.846
      com: [0.15, 0.0, 0.0265]
      inertia: {ixx: 0.00399632, ixy: -0.00001365, ixz: 0.00137272, iyy: 0.07879254, iyz: -0.00000660, izz: 0.07848510}
  - name: wrist_1_joint
    type: revolute
    dh: {a: 0.0, alpha: 1.570796326794897, d: 0.1333, theta: 0.0}
    link:
      name: wrist_1_link
      mass: 1.37
      com: [0.0, -0.0018, 0.01634]
      inertia: {ixx: 0.00165491, ixy: -0.00000282, ixz: -0.00000438, iyy: 0.00135962, iyz: 0.00010157, izz: 0.00126279}
  - name: wrist_2_joint
    type: revolute
    dh: {a: 0.0, alpha: -1.570796326794897, d: 0.0997, theta: 0.0}
    link:
      name: wrist_2_link
      mass: 1.3
      com: [0.0, 0.0018, 0.01634]
      inertia: {ixx: 0.00135617, ixy: -0.00000274, ixz: 0.00000444, iyy: 0.00127827, iyz: -0.00005048, izz: 0.00096614}
  - name: wrist_3_joint
    type: revolute
    dh: {a: 0.0, alpha: 0.0, d: 0.0996, theta: 0.0}
    link:
      name: wrist_3_link
      mass: 0.365
      com: [0.0, 0.0, -0.001159]
      inertia: {ixx: 0.00018694, ixy: 0.00000006, ixz: -0.00000017, iyy: 0.00018908, iyz: -0.00000092, izz: 0.00025756}
gripper:
  name: tool0
  origin: {xyz: [0.0, 0.0, 0.0], rpy: [0.0, 0.0, 0.0]}
payload:
  mass: 0.0
