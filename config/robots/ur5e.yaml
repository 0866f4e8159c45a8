# UR5e 6-joint arm, placed by standard Denavit-Hartenberg rows
# (T_i = Rz(theta_i + q_i) Tz(d_i) Tx(a_i) Rx(alpha_i)).
# Sources:
#  - DH parameters, masses and centres of mass (in the DH frames): Universal Robots,
#    "DH parameters for calculations of kinematics and dynamics", support article, UR5e row.
#  - Inertia tensors about the centres of mass: UniversalRobots/Universal_Robots_ROS2_Description
#    (commit 2221ec0f, 2.4.5), config/ur5e/physical_parameters.yaml `tensor`, which its
#    urdf/ur_macro.xacro places at each centre of mass in a frame turned by `rotation`
#    (pitch pi/2 for the upper arm and the forearm: cylinder approximations along the link).
#    Here that tensor is turned into the DH-frame axes (the URDF's link frames map to the DH
#    frames by fixed quarter turns), so the upper arm's and forearm's axial moment is ixx and
#    the shoulder's and wrists' 1 and 2 is iyy. UR's URDF of this arm, expanded by xacro, is
#    test/data/vendor/ur5e.urdf; test/model/test_vendor_urdfs.py holds the two to the same loads.
# With DH rows the link com and inertia are read in DH frame i; the loader moves them into the
# link frame (joint frame after its motion). The gripper frame is the tool flange (DH frame 6,
# UR's tool0).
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
      inertia: {ixx: 0.010267499999999999, ixy: 0.0, ixz: 0.0, iyy: 0.00666, iyz: 0.0, izz: 0.010267499999999999}
  - name: shoulder_lift_joint
    type: revolute
    dh: {a: -0.425, alpha: 0.0, d: 0.0, theta: 0.0}
    link:
      name: upper_arm_link
      mass: 8.058
      com: [0.2125, 0.0, 0.11336]
      inertia: {ixx: 0.0151074, ixy: 0.0, ixz: 0.0, iyy: 0.13388583541666665, iyz: 0.0, izz: 0.13388583541666665}
  - name: elbow_joint
    type: revolute
    dh: {a: -0.3922, alpha: 0.0, d: 0.0, theta: 0.0}
    link:
      name: forearm_link
      mass: 2.846
      com: [0.15, 0.0, 0.0265]
      inertia: {ixx: 0.004095, ixy: 0.0, ixz: 0.0, iyy: 0.03120936758333333, iyz: 0.0, izz: 0.03120936758333333}
  - name: wrist_1_joint
    type: revolute
    dh: {a: 0.0, alpha: 1.570796326794897, d: 0.1333, theta: 0.0}
    link:
      name: wrist_1_link
      mass: 1.37
      com: [0.0, -0.0018, 0.01634]
      inertia: {ixx: 0.0025599, ixy: 0.0, ixz: 0.0, iyy: 0.0021942, iyz: 0.0, izz: 0.0025599}
  - name: wrist_2_joint
    type: revolute
    dh: {a: 0.0, alpha: -1.570796326794897, d: 0.0997, theta: 0.0}
    link:
      name: wrist_2_link
      mass: 1.3
      com: [0.0, 0.0018, 0.01634]
      inertia: {ixx: 0.0025599, ixy: 0.0, ixz: 0.0, iyy: 0.0021942, iyz: 0.0, izz: 0.0025599}
  - name: wrist_3_joint
    type: revolute
    dh: {a: 0.0, alpha: 0.0, d: 0.0996, theta: 0.0}
    link:
      name: wrist_3_link
      mass: 0.365
      com: [0.0, 0.0, -0.001159]
      inertia: {ixx: 9.890414008333333e-05, ixy: 0.0, ixz: 0.0, iyy: 9.890414008333333e-05, iyz: 0.0, izz: 0.0001321171875}
gripper:
  name: tool0
  origin: {xyz: [0.0, 0.0, 0.0], rpy: [0.0, 0.0, 0.0]}
payload:
  mass: 0.0
