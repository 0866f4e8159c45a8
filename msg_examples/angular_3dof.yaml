# sensor_msgs/msg/JointState for the bundled angular_3dof description (YAML for ros2 topic pub):
#   ros2 topic pub -r 100 /joint_states sensor_msgs/msg/JointState "$(cat angular_3dof.yaml)"
# Zero stamp: the node uses the receive time. Published repeatedly, the velocities are
# constant, so the estimated acceleration is 0. Expected outputs, by Pinocchio:
# angular_3dof.expected.yaml (written by test/generate_msg_examples.py; do not edit by hand).
header:
  stamp: {sec: 0, nanosec: 0}
  frame_id: ''
name: [phi, theta1, theta2]
position: [0.5, 0.6, 0.9]
velocity: [0.3, -0.4, 0.6]
effort: []
