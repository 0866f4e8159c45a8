# sensor_msgs/msg/JointState for the bundled cylindrical_3dof description (YAML for ros2 topic pub):
#   ros2 topic pub -r 100 /joint_states sensor_msgs/msg/JointState "$(cat cylindrical_3dof.yaml)"
# Zero stamp: the node uses the receive time. Published repeatedly, the velocities are
# constant, so the estimated acceleration is 0. Expected outputs, by Pinocchio:
# cylindrical_3dof.expected.yaml (written by test/generate_msg_examples.py; do not edit by hand).
header:
  stamp: {sec: 0, nanosec: 0}
  frame_id: ''
name: [phi, z, r]
position: [0.7, 0.3, 0.45]
velocity: [-0.4, 0.1, 0.25]
effort: []
