# Outputs of kinematics_node (description: spherical_3dof) for spherical_3dof.yaml published repeatedly
# (constant velocities, so qdd = 0), computed by PINOCCHIO with test/generate_msg_examples.py.
# Vectors in SI units; wrenches: on the link by the previous one, link axes, about the joint origin.
description: spherical_3dof
message: spherical_3dof.yaml
computed_by: Pinocchio on test/independent_model.py's model of the YAML, via test/generate_msg_examples.py
wrench_frame: link
tolerance: 1.0e-09
joints: [phi, theta, r]
q: [0.4, 0.8, 0.6]
qd: [0.5, -0.3, 0.2]
qdd: [0.0, 0.0, 0.0]
outputs:
  gripper/twist:
    type: geometry_msgs/msg/Twist
    linear: [-0.06716743046450432, 0.20525307126473086, 0.26846543823134716]
    angular: [0.11682550269259512, -0.2763182982008655, 0.5]
  gripper/accel:
    type: geometry_msgs/msg/Accel
    linear: [-0.21882823961626227, -0.0729069195867607, 0.048460568603195794]
    angular: [0.13815914910043275, 0.05841275134629757, 0.0]
  gripper/twist_local:
    type: geometry_msgs/msg/Twist
    linear: [-0.18, 0.21520682726985682, 0.2]
    angular: [-0.3586780454497614, -0.3, 0.3483533546735827]
  gripper/accel_local:
    type: geometry_msgs/msg/Accel
    linear: [-0.19496802022811288, 0.018064010497414823, -0.13118996417259665]
    angular: [0.1045060064020748, 0.0, 0.10760341363492841]
  gripper/twist_stamped:
    type: geometry_msgs/msg/TwistStamped
    frame_id: gripper_base_axes
    linear: [-0.06716743046450432, 0.20525307126473086, 0.26846543823134716]
    angular: [0.11682550269259512, -0.2763182982008655, 0.5]
  gripper/accel_stamped:
    type: geometry_msgs/msg/AccelStamped
    frame_id: gripper_base_axes
    linear: [-0.21882823961626227, -0.0729069195867607, 0.048460568603195794]
    angular: [0.13815914910043275, 0.05841275134629757, 0.0]
  gripper/twist_local_stamped:
    type: geometry_msgs/msg/TwistStamped
    frame_id: gripper
    linear: [-0.18, 0.21520682726985682, 0.2]
    angular: [-0.3586780454497614, -0.3, 0.3483533546735827]
  gripper/accel_local_stamped:
    type: geometry_msgs/msg/AccelStamped
    frame_id: gripper
    linear: [-0.19496802022811288, 0.018064010497414823, -0.13118996417259665]
    angular: [0.1045060064020748, 0.0, 0.10760341363492841]
  reactions/phi:
    type: geometry_msgs/msg/WrenchStamped
    frame_id: turret
    force: [-0.6016927369625549, 0.0221687048350806, 152.11732902508544]
    torque: [-0.02070873232132627, -11.535379831721306, 0.022975079149738453]
  reactions/theta:
    type: geometry_msgs/msg/WrenchStamped
    frame_id: arm_housing
    force: [-53.262615003760644, 0.0221687048350806, 50.89066498028221]
    torque: [-0.030909225717306022, -11.535379831721306, 0.001151356525893734]
  reactions/r:
    type: geometry_msgs/msg/WrenchStamped
    frame_id: ram
    force: [-18.02584110947152, 0.1266747112371554, 16.838195694329144]
    torque: [0.029419700064675994, 2.8063011573981225, 7.532238954444989e-05]
  joint_efforts:
    type: sensor_msgs/msg/JointState
    frame_id: base
    name: [phi, theta, r]
    position: [0.4, 0.8, 0.6]
    velocity: [0.5, -0.3, 0.2]
    effort: [0.022975079149738453, -11.535379831721306, 16.838195694329144]
