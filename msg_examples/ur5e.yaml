# sensor_msgs/msg/JointState for the bundled ur5e description (YAML for ros2 topic pub):
#   ros2 topic pub -r 100 /joint_states sensor_msgs/msg/JointState "$(cat ur5e.yaml)"
# Zero stamp: the node uses the receive time. Published repeatedly, the velocities are
# constant, so the estimated acceleration is 0. Expected outputs, by Pinocchio:
# ur5e.expected.yaml (written by test/generate_msg_examples.py; do not edit by hand).
header:
  stamp: {sec: 0, nanosec: 0}
  frame_id: ''
name: [elbow_joint, shoulder_lift_joint, shoulder_pan_joint, wrist_1_joint, wrist_2_joint, wrist_3_joint]
position: [1.4, -1.1, 0.2, -1.6, -1.57, 0.3]
velocity: [0.4, -0.3, 0.2, 0.5, -0.6, 0.8]
effort: []
