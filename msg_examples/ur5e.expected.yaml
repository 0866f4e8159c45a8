# Outputs of kinematics_node (description: ur5e) for ur5e.yaml published repeatedly
# (constant velocities, so qdd = 0), computed by PINOCCHIO with test/generate_msg_examples.py.
# Vectors in SI units; wrenches: on the link by the previous one, link axes, about the joint origin.
description: ur5e
message: ur5e.yaml
computed_by: Pinocchio on test/independent_model.py's model of the YAML, via test/generate_msg_examples.py
wrench_frame: link
tolerance: 1.0e-09
joints: [shoulder_pan_joint, shoulder_lift_joint, elbow_joint, wrist_1_joint, wrist_2_joint, wrist_3_joint]
q: [0.2, -1.1, 1.4, -1.6, -1.57, 0.3]
qd: [0.2, -0.3, 0.4, 0.5, -0.6, 0.8]
qdd: [0.0, 0.0, 0.0, 0.0, 0.0, 0.0]
outputs:
  gripper/twist:
    type: geometry_msgs/msg/Twist
    linear: [0.23443044435259283, -0.02147090789031017, -0.021334971616877103]
    angular: [0.8956721297700064, -0.43129159619588964, -0.41034700674810154]
  gripper/accel:
    type: geometry_msgs/msg/Accel
    linear: [0.02049946904685617, 0.09077212845335396, 0.045785355205360326]
    angular: [0.3499057017644502, 0.7223408865110965, 0.4749120363608287]
  gripper/twist_local:
    type: geometry_msgs/msg/Twist
    linear: [-0.0020130475875411447, 0.22208124532724347, 0.08093010720487316]
    angular: [-0.3802259332092217, 0.8016695905605811, 0.6077662200457269]
  gripper/accel_local:
    type: geometry_msgs/msg/Accel
    linear: [0.09554816687148672, 0.021716193478167126, -0.033986188882449975]
    angular: [0.7857189690862557, 0.380550487930439, -0.32799211345280066]
  gripper/twist_stamped:
    type: geometry_msgs/msg/TwistStamped
    frame_id: tool0_base_axes
    linear: [0.23443044435259283, -0.02147090789031017, -0.021334971616877103]
    angular: [0.8956721297700064, -0.43129159619588964, -0.41034700674810154]
  gripper/accel_stamped:
    type: geometry_msgs/msg/AccelStamped
    frame_id: tool0_base_axes
    linear: [0.02049946904685617, 0.09077212845335396, 0.045785355205360326]
    angular: [0.3499057017644502, 0.7223408865110965, 0.4749120363608287]
  gripper/twist_local_stamped:
    type: geometry_msgs/msg/TwistStamped
    frame_id: tool0
    linear: [-0.0020130475875411447, 0.22208124532724347, 0.08093010720487316]
    angular: [-0.3802259332092217, 0.8016695905605811, 0.6077662200457269]
  gripper/accel_local_stamped:
    type: geometry_msgs/msg/AccelStamped
    frame_id: tool0
    linear: [0.09554816687148672, 0.021716193478167126, -0.033986188882449975]
    angular: [0.7857189690862557, 0.380550487930439, -0.32799211345280066]
  reactions/shoulder_pan_joint:
    type: geometry_msgs/msg/WrenchStamped
    frame_id: shoulder_link
    force: [0.38453366412907286, 0.5537598458477463, 173.30303020809248]
    torque: [-13.82834313968873, 37.96820085288358, -0.16876735461518333]
  reactions/shoulder_lift_joint:
    type: geometry_msgs/msg/WrenchStamped
    frame_id: upper_arm_link
    force: [-121.40428075276247, 62.22238170723965, -0.5534694966477984]
    torque: [-6.089790771477025, -12.337040479540091, -37.96820085288358]
  reactions/elbow_joint:
    type: geometry_msgs/msg/WrenchStamped
    frame_id: forearm_link
    force: [17.273822917381064, 54.88203793572117, -0.33380690430970444]
    torque: [-4.453827664829187, 1.2846451039791242, -19.14451579705319]
  reactions/wrist_1_joint:
    type: geometry_msgs/msg/WrenchStamped
    frame_id: wrist_1_link
    force: [-28.589783794904243, 8.123065194388474, -0.19328686350318025]
    torque: [0.018453251900191044, 0.027773869026115044, -1.6013318712803044]
  reactions/wrist_2_joint:
    type: geometry_msgs/msg/WrenchStamped
    frame_id: wrist_2_link
    force: [0.10351778739018486, -15.704110736936208, -4.474553354146904]
    torque: [-0.17491333261873843, -0.0008752294663458922, -0.004325791453463989]
  reactions/wrist_3_joint:
    type: geometry_msgs/msg/WrenchStamped
    frame_id: wrist_3_link
    force: [0.31514641245840636, 0.9235919505626148, -3.4610572586549244]
    torque: [0.0011643362462825972, -0.0003199415206886724, -4.333339555156493e-05]
  joint_efforts:
    type: sensor_msgs/msg/JointState
    frame_id: base
    name: [shoulder_pan_joint, shoulder_lift_joint, elbow_joint, wrist_1_joint, wrist_2_joint, wrist_3_joint]
    position: [0.2, -1.1, 1.4, -1.6, -1.57, 0.3]
    velocity: [0.2, -0.3, 0.4, 0.5, -0.6, 0.8]
    effort: [-0.16876735461518333, -37.96820085288358, -19.14451579705319, -1.6013318712803044, -0.004325791453463989,
      -4.333339555156493e-05]
