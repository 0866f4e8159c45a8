"""One-joint test arms with closed-form loads, shared by the offline-tool tests."""

GRAVITY = 9.80665
"""Standard gravity (m/s^2), the description default."""

PENDULUM_MASS, PENDULUM_COM = 2.0, 0.25
PENDULUM = (
    f"""
name: pendulum
base_frame: base
joints:
  - name: swing
    type: revolute
    axis: [0.0, 1.0, 0.0]
    link: {{name: rod, mass: {PENDULUM_MASS}, com: [0.0, 0.0, {PENDULUM_COM}], """
    f"""inertia: {{ixx: 0.01, iyy: 0.01, izz: 0.001}}}}
gripper: {{name: tip, origin: {{xyz: [0.0, 0.0, 0.5]}}}}
"""
)
"""A rod swinging about the horizontal y axis; its static effort is -m g c sin(q)."""

TURNTABLE_RADIUS = 0.4
TURNTABLE = (
    f"""
name: turntable
base_frame: base
joints:
  - name: turn
    type: revolute
    axis: [0.0, 0.0, 1.0]
    link: {{name: table, mass: 1.0, com: [0.0, 0.0, 0.0], """
    f"""inertia: {{ixx: 0.1, iyy: 0.1, izz: 0.1}}}}
gripper: {{name: tip, origin: {{xyz: [{TURNTABLE_RADIUS}, 0.0, 0.0]}}}}
"""
)
"""A table turning about the vertical; M moves on a circle of radius TURNTABLE_RADIUS."""
