"""
Write the URDF of a YAML robot description: the bundled arms' ``urdf/<name>.urdf``.

    python scripts/yaml_to_urdf.py                 # rewrite urdf/*.urdf for every bundled arm
    python scripts/yaml_to_urdf.py --check         # exit 1 if a committed URDF differs
    python scripts/yaml_to_urdf.py my_arm.yaml -o my_arm.urdf

The URDF has the same frames as the YAML model (URDF semantics, ``description.py``): link ``i``
is the child of joint ``i`` with ``<origin>`` the joint's placement in link ``i-1`` (in the base
frame for the first) and ``<axis>`` its axis; the link's ``<inertial>`` has the centre of mass as
``origin xyz`` (``rpy`` zero) and the inertia about it in link axes. The gripper frame is a link
of its own on a fixed joint (origin: ``gripper.origin``), so robot_state_publisher publishes it;
it carries the payload as its ``<inertial>``. The root link is ``base_frame``. So every frame_id
the node publishes for the YAML is a link of this URDF. URDF needs ``<limit>`` on revolute and
prismatic joints, which the YAML does not have: they come from :data:`LIMITS` (ur5e: Universal
Robots' published limits; the paper's arms: ranges chosen here that contain the demo's motion).
Simple cylinders make the arm visible in RViz. Numbers are written in Python's shortest
round-trip form (integral values without a decimal point); below 1e-15 in magnitude as 0.

The committed files are checked against the YAML by an independent path (Pinocchio's URDF parser
and this package's URDF loader, ``test/test_bundled_urdf.py``), so a bug here shows there.
"""

from __future__ import annotations

import argparse
from collections.abc import Sequence
import math
from pathlib import Path
import sys
from xml.sax.saxutils import quoteattr

REPO = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(REPO))

from manip_kinematics.model.description import (  # noqa: E402
    combine_bodies, JointType, load_description, RigidBody, Robot,
)
from manip_kinematics.model.urdf import rotation_rpy  # noqa: E402
import numpy as np  # noqa: E402

URDF_DIR = REPO / 'urdf'
BUNDLED = ('angular_3dof', 'spherical_3dof', 'cylindrical_3dof', 'cartesian_3dof', 'ur5e')
TINY = 1e-15
"""Values smaller than this in magnitude are written as 0."""

Limit = tuple[float, float, float, float]
"""``(lower, upper, effort, velocity)``: rad or m; N m or N; rad/s or m/s."""

_PI, _TAU = math.pi, 2.0 * math.pi
LIMITS: dict[str, dict[str, Limit]] = {
    # The paper gives no limits: plausible ranges chosen here (the demo swings revolute joints
    # over [-0.1, 0.9] rad and prismatic ones over [0.25, 0.55] m).
    'angular_3dof': {
        'phi': (-_PI, _PI, 100.0, 2.0),
        'theta1': (-_PI / 2, _PI / 2, 200.0, 2.0),
        'theta2': (-2.5, 2.5, 100.0, 2.0),
    },
    'spherical_3dof': {
        'phi': (-_PI, _PI, 100.0, 2.0),
        'theta': (-_PI / 2, _PI / 2, 150.0, 2.0),
        'r': (0.1, 0.8, 200.0, 0.5),
    },
    'cylindrical_3dof': {
        'phi': (-_PI, _PI, 100.0, 2.0),
        'z': (0.0, 0.8, 400.0, 0.5),
        'r': (0.1, 0.8, 200.0, 0.5),
    },
    'cartesian_3dof': {
        'x': (0.0, 1.0, 500.0, 0.5),
        'y': (0.0, 1.0, 300.0, 0.5),
        'z': (0.0, 0.6, 200.0, 0.5),
    },
    # Universal Robots' ur5e joint_limits.yaml (Universal_Robots_ROS2_Description, from the
    # UR5e user manual): +-360 deg (elbow +-180 deg), 180 deg/s, 150 N m (wrists 28 N m).
    'ur5e': {
        'shoulder_pan_joint': (-_TAU, _TAU, 150.0, _PI),
        'shoulder_lift_joint': (-_TAU, _TAU, 150.0, _PI),
        'elbow_joint': (-_PI, _PI, 150.0, _PI),
        'wrist_1_joint': (-_TAU, _TAU, 28.0, _PI),
        'wrist_2_joint': (-_TAU, _TAU, 28.0, _PI),
        'wrist_3_joint': (-_TAU, _TAU, 28.0, _PI),
    },
}
DEFAULT_REVOLUTE: Limit = (-_PI, _PI, 100.0, 2.0)
DEFAULT_PRISMATIC: Limit = (0.0, 1.0, 100.0, 0.5)

LINK_RADIUS = 0.03  # m, radius of the cylinders drawn for the links
SHORT = 0.01  # m, a segment shorter than this is drawn as a ball
GRIPPER_BOX = (2 * LINK_RADIUS, 4 * LINK_RADIUS, 2 * LINK_RADIUS)  # m, drawn at the gripper frame


def number(value: float) -> str:
    value = float(value)
    if abs(value) < TINY:
        return '0'
    return str(int(value)) if value.is_integer() and abs(value) < 1e15 else repr(value)


def numbers(values: Sequence[float] | np.ndarray) -> str:
    return ' '.join(number(v) for v in values)


def origin(t: np.ndarray) -> str:
    return f'<origin xyz="{numbers(t[:3, 3])}" rpy="{numbers(rotation_rpy(t[:3, :3]))}"/>'


def inertial(body: RigidBody, indent: str) -> list[str]:
    i = body.inertia
    terms = {
        'ixx': i[0, 0],
        'ixy': i[0, 1],
        'ixz': i[0, 2],
        'iyy': i[1, 1],
        'iyz': i[1, 2],
        'izz': i[2, 2],
    }
    inertia = ' '.join(f'{k}="{number(v)}"' for k, v in terms.items())
    return [
        f'{indent}<inertial>',
        f'{indent}  <origin xyz="{numbers(body.com)}" rpy="0 0 0"/>',
        f'{indent}  <mass value="{number(body.mass)}"/>',
        f'{indent}  <inertia {inertia}/>',
        f'{indent}</inertial>',
    ]


def visual(segment: np.ndarray, material: str, indent: str) -> list[str]:
    """Return a cylinder from the link origin to ``segment`` (link axes), or a ball if short."""
    length = float(np.linalg.norm(segment))
    if length < SHORT:
        geometry, placement = f'<sphere radius="{number(1.5 * LINK_RADIUS)}"/>', np.eye(4)
    else:
        direction = segment / length
        # Rotate z onto the segment: about the axis z x d by the angle between them.
        axis = np.cross([0.0, 0.0, 1.0], direction)
        sine, cosine = float(np.linalg.norm(axis)), float(direction[2])
        rotation = np.eye(3)
        if sine > 1e-12:
            k = axis / sine
            kx = np.array([[0.0, -k[2], k[1]], [k[2], 0.0, -k[0]], [-k[1], k[0], 0.0]])
            rotation = np.eye(3) + sine * kx + (1.0 - cosine) * kx @ kx
        elif cosine < 0.0:
            rotation = np.diag([1.0, -1.0, -1.0])
        placement = np.eye(4)
        placement[:3, :3], placement[:3, 3] = rotation, segment / 2.0
        geometry = f'<cylinder radius="{number(LINK_RADIUS)}" length="{number(length)}"/>'
    return [
        f'{indent}<visual>',
        f'{indent}  {origin(placement)}',
        f'{indent}  <geometry>{geometry}</geometry>',
        f'{indent}  <material name="{material}"/>',
        f'{indent}</visual>',
    ]


def robot_urdf(robot: Robot, limits: dict[str, Limit], source: str) -> str:
    """Return the URDF text of ``robot`` (see the module docstring)."""
    gripper_is_last_link = robot.gripper.name == robot.joints[-1].link.name
    lines = [
        '<?xml version="1.0"?>',
        f'<!-- {robot.name}: generated from {source}',
        '     by scripts/yaml_to_urdf.py; do not edit by hand.',
        "     Frames, masses and inertias are the YAML's (checked by test/test_bundled_urdf.py);",
        '     joint limits are URDF-only (see LIMITS in the script). -->',
        f'<robot name={quoteattr(robot.name)}>',
        '  <material name="grey"><color rgba="0.6 0.6 0.65 1"/></material>',
        '  <material name="orange"><color rgba="1.0 0.55 0.1 1"/></material>',
        f'  <link name={quoteattr(robot.base_frame)}/>',
    ]
    parent = robot.base_frame
    for k, joint in enumerate(robot.joints):
        lower, upper, effort, velocity = limits.get(
            joint.name, DEFAULT_REVOLUTE if joint.type is JointType.REVOLUTE else DEFAULT_PRISMATIC
        )
        lines += [
            f'  <joint name={quoteattr(joint.name)} type={quoteattr(joint.type.value)}>',
            f'    <parent link={quoteattr(parent)}/>',
            f'    <child link={quoteattr(joint.link.name)}/>',
            f'    {origin(joint.origin)}',
            f'    <axis xyz="{numbers(joint.axis)}"/>',
            f'    <limit lower="{number(lower)}" upper="{number(upper)}" '
            f'effort="{number(effort)}" '
            f'velocity="{number(velocity)}"/>',
            '  </joint>',
        ]
        body = joint.link.body
        last = k + 1 == robot.dof
        if last and gripper_is_last_link:
            body = combine_bodies(body, robot.payload)  # the payload is fixed in this same frame
        following = robot.gripper.origin if last else robot.joints[k + 1].origin
        segment = following[:3, 3]
        if float(np.linalg.norm(segment)) < SHORT:
            segment = 2.0 * body.com  # no offset to the next frame: draw the link around its COM
        lines += [f'  <link name={quoteattr(joint.link.name)}>', *visual(segment, 'grey', '    ')]
        if body.mass > 0.0:
            lines += inertial(body, '    ')
        lines.append('  </link>')
        parent = joint.link.name
    if not gripper_is_last_link:
        joint_names = set(robot.joint_names)
        fixed = robot.gripper.name + '_joint'
        while fixed in joint_names:
            fixed += '_'
        lines += [
            f'  <joint name={quoteattr(fixed)} type="fixed">',
            f'    <parent link={quoteattr(parent)}/>',
            f'    <child link={quoteattr(robot.gripper.name)}/>',
            f'    {origin(robot.gripper.origin)}',
            '  </joint>',
            f'  <link name={quoteattr(robot.gripper.name)}>',
            '    <visual>',
            f'      <origin xyz="0 0 {number(-LINK_RADIUS)}" rpy="0 0 0"/>',
            f'      <geometry><box size="{numbers(GRIPPER_BOX)}"/>' '</geometry>',
            '      <material name="orange"/>',
            '    </visual>',
        ]
        if robot.payload.mass > 0.0:
            lines += inertial(robot.payload, '    ')
        lines.append('  </link>')
    lines += ['</robot>', '']
    return '\n'.join(lines)


def bundled_urdf(name: str) -> str:
    return robot_urdf(load_description(name), LIMITS.get(name, {}), f'config/robots/{name}.yaml')


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument(
        'description', nargs='?', help='a YAML description (default: every bundled arm)'
    )
    parser.add_argument(
        '-o', '--output', help='output URDF (with a description; default: standard output)'
    )
    parser.add_argument(
        '--check', action='store_true', help='compare the bundled URDFs, write nothing'
    )
    args = parser.parse_args(argv)
    if args.description is not None:
        text = robot_urdf(load_description(args.description), {}, Path(args.description).name)
        if args.output:
            Path(args.output).write_text(text, encoding='utf-8')
        else:
            sys.stdout.write(text)
        return 0
    stale = []
    for name in BUNDLED:
        path, text = URDF_DIR / f'{name}.urdf', bundled_urdf(name)
        if args.check:
            if not path.is_file() or path.read_text(encoding='utf-8') != text:
                stale.append(str(path.relative_to(REPO)))
        else:
            URDF_DIR.mkdir(exist_ok=True)
            path.write_text(text, encoding='utf-8')
            print(f'wrote {path.relative_to(REPO)}')
    if stale:
        print(
            'out of date (run python scripts/yaml_to_urdf.py): ' + ', '.join(stale),
            file=sys.stderr,
        )
        return 1
    return 0


if __name__ == '__main__':
    sys.exit(main())
