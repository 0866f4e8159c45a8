# Cartesian (gantry) arm, Fig. 1a: three prismatic joints along x, y and z:
#   x = x0 + q_x,  y = q_y,  z = 1.0 - q_z  (the z slide points down).
# Plausible masses chosen here; the paper gives none.
name: cartesian_3dof
base_frame: base
gravity: [0.0, 0.0, -9.80665]
joints:
  - name: x
    type: prismatic
    origin: {xyz: [0.0, 0.0, 1.0]}
    axis: [1.0, 0.0, 0.0]
    link:
      name: bridge
      mass: 20.0
      com: [0.0, 0.5, 0.0]
      inertia: {ixx: 1.7, iyy: 0.05, izz: 1.7}
  - name: y
    type: prismatic
    axis: [0.0, 1.0, 0.0]
    link:
      name: carriage
      mass: 6.0
      com: [0.0, 0.0, 0.0]
      inertia: {ixx: 0.02, iyy: 0.02, izz: 0.02}
  - name: z
    type: prismatic
    axis: [0.0, 0.0, -1.0]
    link:
      name: quill
      mass: 3.0
      com: [0.0, 0.0, 0.2]
      inertia: {ixx: 0.04, iyy: 0.04, izz: 0.001}
gripper:
  name: gripper
payload:
  mass: 1.0
