# Angular (articulated) arm of the paper, Fig. 3: a column turning by phi about the vertical,
# carrying two links that pitch by theta1 and theta2, both measured from the vertical:
#   x = [l1 sin(theta1) + l2 sin(theta1 + theta2)] cos(phi)
#   y = [l1 sin(theta1) + l2 sin(theta1 + theta2)] sin(phi)
#   z = l + l1 cos(theta1) + l2 cos(theta1 + theta2),   l = 0.5 m, l1 = 0.4 m, l2 = 0.3 m.
# The paper gives no masses: these are plausible values (steel-tube links, slender-rod inertias
# m L^2 / 12 about the centre), chosen here, not taken from the paper.
name: angular_3dof
base_frame: base
gravity: [0.0, 0.0, -9.80665]
joints:
  - name: phi
    type: revolute
    origin: {xyz: [0.0, 0.0, 0.0], rpy: [0.0, 0.0, 0.0]}
    axis: [0.0, 0.0, 1.0]
    link:
      name: column
      mass: 10.0
      com: [0.0, 0.0, 0.25]
      inertia: {ixx: 0.2146, iyy: 0.2146, izz: 0.0125}
  - name: theta1
    type: revolute
    origin: {xyz: [0.0, 0.0, 0.5], rpy: [0.0, 0.0, 0.0]}
    axis: [0.0, 1.0, 0.0]
    link:
      name: upper_arm
      mass: 4.0
      com: [0.0, 0.0, 0.2]
      inertia: {ixx: 0.05333, iyy: 0.05333, izz: 0.002}
  - name: theta2
    type: revolute
    origin: {xyz: [0.0, 0.0, 0.4], rpy: [0.0, 0.0, 0.0]}
    axis: [0.0, 1.0, 0.0]
    link:
      name: forearm
      mass: 3.0
      com: [0.0, 0.0, 0.15]
      inertia: {ixx: 0.0225, iyy: 0.0225, izz: 0.0015}
gripper:
  name: gripper
  origin: {xyz: [0.0, 0.0, 0.3], rpy: [0.0, 0.0, 0.0]}
payload:
  mass: 1.0
  com: [0.0, 0.0, 0.03]
  inertia: {ixx: 0.0006, iyy: 0.0006, izz: 0.0006}
