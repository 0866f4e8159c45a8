# Outputs of kinematics_node (description: angular_3dof) for angular_3dof.yaml published repeatedly
# (constant velocities, so qdd = 0), computed by PINOCCHIO with test/generate_msg_examples.py.
# Vectors in SI units; wrenches: on the link by the previous one, link axes, about the joint origin.
description: angular_3dof
message: angular_3dof.yaml
computed_by: Pinocchio on test/independent_model.py's model of the YAML, via test/generate_msg_examples.py
wrench_frame: link
tolerance: 1.0e-09
joints: [phi, theta1, theta2]
q: [0.5, 0.6, 0.9]
qd: [0.3, -0.4, 0.6]
qdd: [0.0, 0.0, 0.0]
outputs:
  gripper/twist:
    type: geometry_msgs/msg/Twist
    linear: [-0.18768805289649296, 0.0769719029133718, 0.030493096546962424]
    angular: [-0.09588510772084058, 0.1755165123780745, 0.3]
  gripper/accel:
    type: geometry_msgs/msg/Accel
    linear: [-0.046926949534686915, -0.11301917578371543, -0.05367032577423187]
    angular: [-0.052654953713422326, -0.028765532316252156, 4.336808689942018e-18]
  gripper/twist_local:
    type: geometry_msgs/msg/Twist
    linear: [-0.03945759492330633, 0.15753164560176913, -0.12533230554039737]
    angular: [-0.2992484959812163, 0.19999999999999996, 0.021221160500310865]
  gripper/accel_local:
    type: geometry_msgs/msg/Accel
    linear: [0.04678991788096572, -0.07668567977129181, -0.09892414598509791]
    angular: [-0.004244232100062169, 0.0, -0.05984969919624322]
  gripper/twist_stamped:
    type: geometry_msgs/msg/TwistStamped
    frame_id: gripper_base_axes
    linear: [-0.18768805289649296, 0.0769719029133718, 0.030493096546962424]
    angular: [-0.09588510772084058, 0.1755165123780745, 0.3]
  gripper/accel_stamped:
    type: geometry_msgs/msg/AccelStamped
    frame_id: gripper_base_axes
    linear: [-0.046926949534686915, -0.11301917578371543, -0.05367032577423187]
    angular: [-0.052654953713422326, -0.028765532316252156, 4.336808689942018e-18]
  gripper/twist_local_stamped:
    type: geometry_msgs/msg/TwistStamped
    frame_id: gripper
    linear: [-0.03945759492330633, 0.15753164560176913, -0.12533230554039737]
    angular: [-0.2992484959812163, 0.19999999999999996, 0.021221160500310865]
  gripper/accel_local_stamped:
    type: geometry_msgs/msg/AccelStamped
    frame_id: gripper
    linear: [0.04678991788096572, -0.07668567977129181, -0.09892414598509791]
    angular: [-0.004244232100062169, 0.0, -0.05984969919624322]
  reactions/phi:
    type: geometry_msgs/msg/WrenchStamped
    frame_id: column
    force: [-0.4399314756786765, -0.46877231211187775, 176.20056412318263]
    torque: [0.37574536996782726, -21.171265096191043, -0.15369623341966282]
  reactions/theta1:
    type: geometry_msgs/msg/WrenchStamped
    frame_id: upper_arm
    force: [-44.48090233791753, -0.46877231211187775, 64.23842186194764]
    torque: [0.20345221512669626, -20.951299358351704, -0.047033559138332286]
  reactions/theta2:
    type: geometry_msgs/msg/WrenchStamped
    frame_id: forearm
    force: [-38.9385100018464, -0.3103078740492195, 2.433494189183667]
    torque: [0.060116595123922034, -7.593297123496478, -0.00012568436831211075]
  joint_efforts:
    type: sensor_msgs/msg/JointState
    frame_id: base
    name: [phi, theta1, theta2]
    position: [0.5, 0.6, 0.9]
    velocity: [0.3, -0.4, 0.6]
    effort: [-0.15369623341966282, -20.951299358351704, -7.593297123496478]
