# Outputs of kinematics_node (description: cartesian_3dof) for cartesian_3dof.yaml published repeatedly
# (constant velocities, so qdd = 0), computed by PINOCCHIO with test/generate_msg_examples.py.
# Vectors in SI units; wrenches: on the link by the previous one, link axes, about the joint origin.
description: cartesian_3dof
message: cartesian_3dof.yaml
computed_by: Pinocchio on test/independent_model.py's model of the YAML, via test/generate_msg_examples.py
wrench_frame: link
tolerance: 1.0e-09
joints: [x, y, z]
q: [0.3, 0.2, 0.4]
qd: [0.1, -0.2, 0.15]
qdd: [0.0, 0.0, 0.0]
outputs:
  gripper/twist:
    type: geometry_msgs/msg/Twist
    linear: [0.1, -0.2, -0.15]
    angular: [0.0, 0.0, 0.0]
  gripper/accel:
    type: geometry_msgs/msg/Accel
    linear: [0.0, 0.0, 0.0]
    angular: [0.0, 0.0, 0.0]
  gripper/twist_local:
    type: geometry_msgs/msg/Twist
    linear: [0.1, -0.2, -0.15]
    angular: [0.0, 0.0, 0.0]
  gripper/accel_local:
    type: geometry_msgs/msg/Accel
    linear: [0.0, 0.0, 0.0]
    angular: [0.0, 0.0, 0.0]
  gripper/twist_stamped:
    type: geometry_msgs/msg/TwistStamped
    frame_id: gripper_base_axes
    linear: [0.1, -0.2, -0.15]
    angular: [0.0, 0.0, 0.0]
  gripper/accel_stamped:
    type: geometry_msgs/msg/AccelStamped
    frame_id: gripper_base_axes
    linear: [0.0, 0.0, 0.0]
    angular: [0.0, 0.0, 0.0]
  gripper/twist_local_stamped:
    type: geometry_msgs/msg/TwistStamped
    frame_id: gripper
    linear: [0.1, -0.2, -0.15]
    angular: [0.0, 0.0, 0.0]
  gripper/accel_local_stamped:
    type: geometry_msgs/msg/AccelStamped
    frame_id: gripper
    linear: [0.0, 0.0, 0.0]
    angular: [0.0, 0.0, 0.0]
  reactions/x:
    type: geometry_msgs/msg/WrenchStamped
    frame_id: bridge
    force: [0.0, 0.0, 294.19949999999994]
    torque: [117.67979999999999, 0.0, 0.0]
  reactions/y:
    type: geometry_msgs/msg/WrenchStamped
    frame_id: carriage
    force: [0.0, 0.0, 98.06649999999999]
    torque: [0.0, 0.0, 0.0]
  reactions/z:
    type: geometry_msgs/msg/WrenchStamped
    frame_id: quill
    force: [0.0, 0.0, 39.2266]
    torque: [0.0, 0.0, 0.0]
  joint_efforts:
    type: sensor_msgs/msg/JointState
    frame_id: base
    name: [x, y, z]
    position: [0.3, 0.2, 0.4]
    velocity: [0.1, -0.2, 0.15]
    effort: [0.0, 0.0, -39.2266]
