"""
``propose_payload_poses``: static poses that determine a payload's mass and centre of mass well.

They come as a trajectory to record for ``identify_payload``.

    propose_payload_poses --description D -o POSES.yaml [--poses 12] [--limit JOINT=LO:HI ...]
                          [--hold 2.0] [--max-velocity 0.5] [--max-acceleration 1.0]
                          [--candidates 2000] [--seed 0] [--force]

The poses are picked from random candidates within the joint limits to maximise the smallest
singular value of the stacked static regressor (:func:`manip_kinematics.method.payload_poses.
propose_static_poses`). The output is a trajectory_msgs/JointTrajectory in the YAML that
``trajectory_loads`` reads: the first pose at t = 0, then for each pose a rest-to-rest move and a
hold of ``--hold`` s, every point at rest (zero velocity and acceleration); the quintic between
two points at rest peaks at ``1.875 d / h`` and ``5.774 d / h^2`` for a move ``d`` over ``h``, so
``h`` is chosen to keep every joint within ``--max-velocity`` and ``--max-acceleration``. Move the
arm to the first pose before playing it, and check the motion for collisions (``trajectory_loads``,
a simulator): the tool knows the joint limits you give, not the robot's surroundings.

Revolute joints default to ``[-pi, pi]``; prismatic joints need ``--limit``. May overwrite only
its output file, and only with ``--force``. Poses that determine fewer of the mass-and-COM
directions than the arm's static poses can (their stacked regressor's rank against
:data:`~manip_kinematics.method.identification.RANK_TOLERANCE`, e.g. ``--poses 1``) are refused,
nothing written (exit 2).
"""

from __future__ import annotations

import argparse
from collections.abc import Sequence
import math
from pathlib import Path
import sys

from manip_kinematics.arrays import FloatArray
from manip_kinematics.method.payload_poses import (
    LENGTH_SCALE,
    order_poses,
    PoseSet,
    propose_static_poses,
)
from manip_kinematics.model.description import JointType, load_description, Robot
from manip_kinematics.timestamps import NS_PER_S
from manip_kinematics.tools.common import run_tool, ToolError
from manip_kinematics.tools.identify_payload import check_output_file, write_file_atomic
import numpy as np

DEFAULT_POSES = 12
DEFAULT_HOLD_S = 2.0
DEFAULT_MAX_VELOCITY = 0.5
DEFAULT_MAX_ACCELERATION = 1.0
DEFAULT_CANDIDATES = 2000
MIN_MOVE_S = 0.5
"""Shortest move between two poses, s."""
QUINTIC_PEAK_VELOCITY = 1.875
"""Peak of ``ds/dt`` of the rest-to-rest quintic ``10 s^3 - 15 s^4 + 6 s^5`` (at s = 1/2)."""
QUINTIC_PEAK_ACCELERATION = 10.0 / math.sqrt(3.0)
"""Peak of ``d2s/dt2`` of the same quintic (at s = 1/2 -+ sqrt(3)/6): 5.7735."""
TIME_STEP_NS = 100_000_000
"""Times are rounded up to this (0.1 s)."""
SPEED_RANGE = (1e-3, 1e6)
"""Accepted ``--max-velocity`` and ``--max-acceleration`` (rad or m, per s or s^2)."""
LONGEST_HOLD_S = 1e6
"""Longest ``--hold`` (s)."""
MAX_ABS_LIMIT = 1e4
"""Largest ``--limit`` bound (rad or m), the node's ``limits.max_abs_position`` default."""


def parse_limits(robot: Robot, given: Sequence[str]) -> tuple[FloatArray, FloatArray]:
    """
    ``lower``, ``upper`` from ``JOINT=LO:HI`` strings; revolute joints default to ``[-pi, pi]``.

    Every problem is collected into one :class:`ToolError`.
    """
    lower = np.full(robot.dof, -math.pi)
    upper = np.full(robot.dof, math.pi)
    seen: set[str] = set()
    problems: list[str] = []
    for text in given:
        name, _, span = text.partition('=')
        lo_text, _, hi_text = span.partition(':')
        if name not in robot.joint_names:
            problems.append(
                f'--limit {text!r}: unknown joint {name!r} '
                f"(joints: {', '.join(robot.joint_names)})"
            )
            continue
        try:
            lo, hi = float(lo_text), float(hi_text)
        except ValueError:
            problems.append(f'--limit {text!r}: expected JOINT=LO:HI with numbers')
            continue
        if not (-MAX_ABS_LIMIT <= lo < hi <= MAX_ABS_LIMIT):  # also NaN
            problems.append(
                f'--limit {text!r}: need LO < HI within [-{MAX_ABS_LIMIT:g}, {MAX_ABS_LIMIT:g}]')
            continue
        if name in seen:
            problems.append(f'--limit {text!r}: a second --limit for joint {name!r}')
            continue
        k = robot.joint_names.index(name)
        lower[k], upper[k] = lo, hi
        seen.add(name)
    for joint in robot.joints:
        if joint.type is JointType.PRISMATIC and joint.name not in seen:
            problems.append(f'prismatic joint {joint.name!r} needs --limit {joint.name}=LO:HI (m)')
    if problems:
        raise ToolError('; '.join(problems))
    return lower, upper


def move_duration_ns(distance: FloatArray, max_velocity: float, max_acceleration: float) -> int:
    """Duration of a rest-to-rest quintic move of ``distance`` (per joint) within both limits."""
    largest = float(np.max(np.abs(distance)))
    seconds = max(
        QUINTIC_PEAK_VELOCITY * largest / max_velocity,
        math.sqrt(QUINTIC_PEAK_ACCELERATION * largest / max_acceleration),
        MIN_MOVE_S,
    )
    return int(math.ceil(seconds * NS_PER_S / TIME_STEP_NS)) * TIME_STEP_NS


def trajectory_yaml(
    robot: Robot,
    poses: FloatArray,
    hold_s: float,
    max_velocity: float,
    max_acceleration: float,
    header: Sequence[str],
) -> str:
    """Return the JointTrajectory YAML (module doc)."""
    hold_ns = int(round(hold_s * NS_PER_S))
    times: list[int] = [0]
    points: list[FloatArray] = [poses[0]]
    if hold_ns > 0:
        times.append(hold_ns)
        points.append(poses[0])
    for previous, pose in zip(poses[:-1], poses[1:]):
        times.append(times[-1] + move_duration_ns(pose - previous, max_velocity, max_acceleration))
        points.append(pose)
        if hold_ns > 0:
            times.append(times[-1] + hold_ns)
            points.append(pose)
    zeros = '[' + ', '.join(['0.0'] * robot.dof) + ']'
    lines = [f'# {line}' for line in header]
    lines += [
        'header:',
        '  stamp: {sec: 0, nanosec: 0}',
        f'  frame_id: {robot.base_frame}',
        f"joint_names: [{', '.join(robot.joint_names)}]",
        'points:',
    ]
    for time_ns, pose in zip(times, points):
        lines += [
            f"  - positions: [{', '.join(repr(round(float(v), 6)) for v in pose)}]",
            f'    velocities: {zeros}',
            f'    accelerations: {zeros}',
            f'    time_from_start: {{sec: {time_ns // NS_PER_S}, nanosec: {time_ns % NS_PER_S}}}',
        ]
    return '\n'.join(lines) + '\n'


def summary_lines(
    robot: Robot, description: str, chosen: PoseSet, lower: FloatArray, upper: FloatArray
) -> list[str]:
    lines = [
        f'propose_payload_poses: {len(chosen.poses)} static poses for {description!r} '
        f'({robot.dof} joints)',
        'limits: '
        + ', '.join(
            f'{n} [{lo:.4g}, {hi:.4g}]' for n, lo, hi in zip(robot.joint_names, lower, upper)
        ),
        f'static regressor in (m, m c / {LENGTH_SCALE} m): rank {chosen.chosen_rank} of 4 '
        f'(singular values above {chosen.rank_tolerance:g} x the largest), smallest singular '
        f'value {chosen.min_singular_value:.4g}, condition {chosen.condition:.4g}',
    ]
    if chosen.undetermined:
        lines.append('no static pose of this arm determines: ' + '; '.join(chosen.undetermined))
    lines.append(
        'move the arm to the first pose before playing this; check it for collisions first'
    )
    return lines


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog='propose_payload_poses',
        description="Propose static poses that determine a payload's mass and centre of mass, "
        'as a '
        'trajectory_msgs/JointTrajectory YAML (for trajectory_loads, and to record for '
        'identify_payload). May overwrite only its output file, and only with --force.',
    )
    parser.add_argument(
        '--description', required=True, help='bundled description name or YAML path'
    )
    parser.add_argument(
        '-o', '--output', type=Path, required=True, help='trajectory YAML file to write'
    )
    parser.add_argument(
        '--poses',
        type=int,
        default=DEFAULT_POSES,
        help=f'number of poses (default {DEFAULT_POSES})',
    )
    parser.add_argument(
        '--limit',
        action='append',
        default=[],
        metavar='JOINT=LO:HI',
        help='joint limits (rad or m); revolute default [-pi, pi]; required for prismatic joints',
    )
    parser.add_argument(
        '--hold', type=float, default=DEFAULT_HOLD_S,
        help=f'seconds at rest in each pose (default {DEFAULT_HOLD_S:g})'
    )
    parser.add_argument(
        '--max-velocity',
        type=float,
        default=DEFAULT_MAX_VELOCITY,
        help=f'joint speed limit of the moves (rad/s or m/s; default {DEFAULT_MAX_VELOCITY:g})',
    )
    parser.add_argument(
        '--max-acceleration',
        type=float,
        default=DEFAULT_MAX_ACCELERATION,
        help='joint acceleration limit of the moves (rad/s^2 or m/s^2; default '
             f'{DEFAULT_MAX_ACCELERATION:g})',
    )
    parser.add_argument(
        '--candidates', type=int, default=DEFAULT_CANDIDATES,
        help=f'random candidate poses to choose from (default {DEFAULT_CANDIDATES})'
    )
    parser.add_argument('--seed', type=int, default=0,
                        help='random seed of the candidates (default 0)')
    parser.add_argument('--force', action='store_true', help='replace an existing output file')
    return parser


def _main(argv: Sequence[str] | None) -> int:
    args = build_parser().parse_args(argv)
    problems = []
    if not 1 <= args.poses <= 1000:
        problems.append(f'--poses must be in [1, 1000], got {args.poses}')
    if not args.poses <= args.candidates <= 100_000:
        problems.append(f'--candidates must be in [--poses, 100000], got {args.candidates}')
    if not 0.0 <= args.hold <= LONGEST_HOLD_S:  # also NaN
        problems.append(f'--hold must be a number of seconds in [0, {LONGEST_HOLD_S:g}], '
                        f'got {args.hold}')
    low, high = SPEED_RANGE
    for name in ('max_velocity', 'max_acceleration'):
        value = getattr(args, name)
        if not low <= value <= high:  # also NaN
            problems.append(f"--{name.replace('_', '-')} must be in [{low:g}, {high:g}], "
                            f'got {value}')
    if args.seed < 0:
        problems.append(f'--seed must be a whole number >= 0, got {args.seed}')
    if problems:
        raise ToolError('; '.join(problems))
    robot = load_description(args.description)
    lower, upper = parse_limits(robot, args.limit)
    protected = [Path(args.description)] if Path(args.description).exists() else []
    check_output_file(args.output, args.force, protected)
    chosen = propose_static_poses(
        robot, args.poses, lower, upper, seed=args.seed, candidates=args.candidates
    )
    lines = summary_lines(robot, args.description, chosen, lower, upper)
    if not chosen.determines_all_it_can:
        raise ToolError(
            f'--poses {args.poses}: the poses determine {chosen.chosen_rank} of the '
            f'{chosen.rank} mass-and-COM directions that static poses of this arm can (singular '
            'values '
            + ', '.join(f'{v:.3g}' for v in chosen.singular_values)
            + f', at most {chosen.rank_tolerance:g} x the largest counts as none); nothing '
            'written: give more --poses'
        )
    poses = order_poses(chosen.poses)
    write_file_atomic(
        args.output,
        trajectory_yaml(robot, poses, args.hold, args.max_velocity, args.max_acceleration, lines),
    )
    print('\n'.join(lines))
    return 0


def main(argv: Sequence[str] | None = None) -> int:
    return run_tool('propose_payload_poses', _main, argv)


if __name__ == '__main__':
    sys.exit(main())
