# Spherical arm of the paper, Fig. 2: rotation phi about the vertical, elevation theta measured
# from the vertical, extension r. The base origin is the centre where the phi and theta axes meet:
#   x = r sin(theta) cos(phi),  y = r sin(theta) sin(phi),  z = r cos(theta).
# The paper gives no masses: these are plausible values chosen here.
name: spherical_3dof
base_frame: base
gravity: [0.0, 0.0, -9.80665]
joints:
  - name: phi
    type: revolute
    axis: [0.0, 0.0, 1.0]
    link:
      name: turret
      mass: 8.0
      com: [0.0, 0.0, -0.15]
      inertia: {ixx: 0.08, iyy: 0.08, izz: 0.04}
  - name: theta
    type: revolute
    axis: [0.0, 1.0, 0.0]
    link:
      name: arm_housing
      mass: 5.0
      com: [0.0, 0.0, 0.1]
      inertia: {ixx: 0.03, iyy: 0.03, izz: 0.01}
  - name: r
    type: prismatic
    axis: [0.0, 0.0, 1.0]
    link:
      name: ram
      mass: 2.0
      com: [0.0, 0.0, -0.2]
      inertia: {ixx: 0.027, iyy: 0.027, izz: 0.0005}
gripper:
  name: gripper
  origin: {xyz: [0.0, 0.0, 0.0], rpy: [0.0, 0.0, 0.0]}
payload:
  mass: 0.5
  com: [0.0, 0.0, 0.02]
  inertia: {ixx: 0.0002, iyy: 0.0002, izz: 0.0002}
