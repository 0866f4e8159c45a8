# A planned pick motion of the bundled angular_3dof arm (trajectory_msgs/JointTrajectory, as
# `ros2 topic echo` prints it): from rest, swing the column by 90 degrees while the arm reaches
# forward and down, pause briefly in motion, and come to rest above the part.
# Loads before running it:
#   trajectory_loads test/data/trajectories/angular_3dof_pick.yaml -o pick_loads
header:
  stamp: {sec: 0, nanosec: 0}
  frame_id: base
joint_names: [phi, theta1, theta2]
points:
  - positions: [0.0, 0.2, 0.4]
    velocities: [0.0, 0.0, 0.0]
    accelerations: [0.0, 0.0, 0.0]
    time_from_start: {sec: 0, nanosec: 0}
  - positions: [0.6, 0.5, 0.9]
    velocities: [1.2, 0.6, 0.8]
    accelerations: [0.0, 0.0, 0.0]
    time_from_start: {sec: 0, nanosec: 800000000}
  - positions: [1.3, 0.8, 1.4]
    velocities: [0.8, 0.3, 0.4]
    accelerations: [-1.5, -0.8, -1.0]
    time_from_start: {sec: 1, nanosec: 500000000}
  - positions: [1.5708, 0.9, 1.5]
    velocities: [0.0, 0.0, 0.0]
    accelerations: [0.0, 0.0, 0.0]
    time_from_start: {sec: 2, nanosec: 300000000}
