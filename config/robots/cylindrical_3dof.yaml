# Cylindrical arm, Fig. 1b: rotation phi about the vertical, lift z along it, radial extension r:
#   x = r cos(phi),  y = r sin(phi),  z = 0.3 + z_lift.
# Plausible masses chosen here; the paper gives none.
name: cylindrical_3dof
base_frame: base
gravity: [0.0, 0.0, -9.80665]
joints:
  - name: phi
    type: revolute
    axis: [0.0, 0.0, 1.0]
    link:
      name: column
      mass: 12.0
      com: [0.0, 0.0, 0.4]
      inertia: {ixx: 0.65, iyy: 0.65, izz: 0.06}
  - name: z
    type: prismatic
    origin: {xyz: [0.0, 0.0, 0.3]}
    axis: [0.0, 0.0, 1.0]
    link:
      name: carriage
      mass: 4.0
      com: [0.0, 0.0, 0.0]
      inertia: {ixx: 0.01, iyy: 0.01, izz: 0.01}
  - name: r
    type: prismatic
    axis: [1.0, 0.0, 0.0]
    link:
      name: ram
      mass: 2.0
      com: [-0.25, 0.0, 0.0]
      inertia: {ixx: 0.0005, iyy: 0.042, izz: 0.042}
gripper:
  name: gripper
payload:
  mass: 0.5
