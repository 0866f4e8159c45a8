# Outputs of kinematics_node (description: cylindrical_3dof) for cylindrical_3dof.yaml published repeatedly
# (constant velocities, so qdd = 0), computed by PINOCCHIO with test/generate_msg_examples.py.
# Vectors in SI units; wrenches: on the link by the previous one, link axes, about the joint origin.
description: cylindrical_3dof
message: cylindrical_3dof.yaml
computed_by: Pinocchio on test/independent_model.py's model of the YAML, via test/generate_msg_examples.py
wrench_frame: link
tolerance: 1.0e-09
joints: [phi, z, r]
q: [0.7, 0.3, 0.45]
qd: [-0.4, 0.1, 0.25]
qdd: [0.0, 0.0, 0.0]
outputs:
  gripper/twist:
    type: geometry_msgs/msg/Twist
    linear: [0.3071697305239065, 0.02338282809821482, 0.1]
    angular: [0.0, 0.0, -0.4]
  gripper/accel:
    type: geometry_msgs/msg/Accel
    linear: [0.07377489996305503, -0.19935211093801147, 0.0]
    angular: [0.0, 0.0, 0.0]
  gripper/twist_local:
    type: geometry_msgs/msg/Twist
    linear: [0.25, -0.18000000000000002, 0.1]
    angular: [0.0, 0.0, -0.4]
  gripper/accel_local:
    type: geometry_msgs/msg/Accel
    linear: [-0.07200000000000001, -0.2, 0.0]
    angular: [0.0, 0.0, 0.0]
  gripper/twist_stamped:
    type: geometry_msgs/msg/TwistStamped
    frame_id: gripper_base_axes
    linear: [0.3071697305239065, 0.02338282809821482, 0.1]
    angular: [0.0, 0.0, -0.4]
  gripper/accel_stamped:
    type: geometry_msgs/msg/AccelStamped
    frame_id: gripper_base_axes
    linear: [0.07377489996305503, -0.19935211093801147, 0.0]
    angular: [0.0, 0.0, 0.0]
  gripper/twist_local_stamped:
    type: geometry_msgs/msg/TwistStamped
    frame_id: gripper
    linear: [0.25, -0.18000000000000002, 0.1]
    angular: [0.0, 0.0, -0.4]
  gripper/accel_local_stamped:
    type: geometry_msgs/msg/AccelStamped
    frame_id: gripper
    linear: [-0.07200000000000001, -0.2, 0.0]
    angular: [0.0, 0.0, 0.0]
  reactions/phi:
    type: geometry_msgs/msg/WrenchStamped
    frame_id: column
    force: [-0.1, -0.5, 181.423025]
    torque: [0.3, -6.18915625, -0.12499999999999999]
  reactions/z:
    type: geometry_msgs/msg/WrenchStamped
    frame_id: carriage
    force: [-0.1, -0.5, 63.743224999999995]
    torque: [0.0, -6.12915625, -0.12499999999999999]
  reactions/r:
    type: geometry_msgs/msg/WrenchStamped
    frame_id: ram
    force: [-0.1, -0.5, 24.516624999999998]
    torque: [0.0, 4.903325, 0.10000000000000002]
  joint_efforts:
    type: sensor_msgs/msg/JointState
    frame_id: base
    name: [phi, z, r]
    position: [0.7, 0.3, 0.45]
    velocity: [-0.4, 0.1, 0.25]
    effort: [-0.12499999999999999, 63.743224999999995, -0.1]
