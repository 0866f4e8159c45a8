"""
``propose_excitation``: an excitation trajectory for ``identify_dynamics``, within the limits.

    propose_excitation --description D -o TRAJ.yaml [--urdf URDF] [--limits LIMITS.yaml]
                       [--max-velocity V] [--max-acceleration A] [--position-margin M]
                       [--velocity-scale S] [--acceleration-scale S]
                       [--parameters drives|payload|links] [--period T] [--periods P]
                       [--harmonics H] [--rate R] [--evaluations N] [--seed S] [--quiet] [--force]

A finite Fourier series per joint, at rest at its start and its end
(:mod:`manip_kinematics.method.excitation`), chosen for the smallest condition number of the
regressor ``identify_dynamics`` fits, with the columns scaled to unit norm over one period:

- ``drives`` (default): each joint's ``tanh(qd/eps), qd, 1, qdd`` (friction, viscous, offset,
  armature; ``eps`` the description's ``coulomb_smoothing``);
- ``payload``: those and the payload's 10 parameters (``identify_payload``'s rows);
- ``links``: those and the links' base parameters (``identify_dynamics --links``; the armature
  of a joint that the links' inertia about its axis cannot be told from is left out, as there).

**Limits**, per joint (the description holds none): ``lower``, ``upper`` (rad or m), ``velocity``
(rad/s or m/s) and ``acceleration`` (rad/s^2 or m/s^2), from ``--urdf`` (its ``<limit lower
upper velocity>``; URDF has no acceleration limit) and then ``--limits``, a YAML mapping::

    shoulder_pan_joint: {lower: -3.14, upper: 3.14, velocity: 1.0, acceleration: 2.0}

whose values replace the URDF's. ``--max-velocity`` and ``--max-acceleration`` give every joint
that limit where none is given, and tighten those given; ``--position-margin`` keeps that far
from each position limit, ``--velocity-scale`` and ``--acceleration-scale`` use that share of
the limits. A joint without a velocity or an acceleration limit, or whose range leaves nothing
after the margin, is refused with the key or option that would give it. Without position limits
(a continuous joint) the joint turns about 0.

The trajectory is ``--periods`` periods of ``--period`` s, written as a
trajectory_msgs/JointTrajectory in YAML (the format ``trajectory_loads`` reads: positions,
velocities and accelerations at ``--rate`` points per second), with the report as comments:
the condition number and the limits' margins, taken on the quintic interpolation of the written
points at 1 kHz (as ``trajectory_loads`` and a controller interpolate them), scaled down where
that interpolation would pass a limit. Check its loads with ``trajectory_loads`` before playing
it; the robot must start at rest at its first point. Self-collision is not checked: tighten the
position limits (``--limits``) to the region that is free.
"""

from __future__ import annotations

import argparse
from collections.abc import Sequence
from dataclasses import dataclass, replace
import math
from pathlib import Path
import sys
from typing import Any

from manip_kinematics.arrays import FloatArray
from manip_kinematics.method.base_parameters import base_parameters
from manip_kinematics.method.drive import DriveModel
from manip_kinematics.method.excitation import (
    ExcitationProblem,
    FourierExcitation,
    JointLimits,
    optimise,
    Regressor,
)
from manip_kinematics.method.link_regressor import link_regressor
from manip_kinematics.method.payload_regressor import effort_rows
from manip_kinematics.model.bounded_input import (
    DESCRIPTION_BYTES,
    InputError,
    load_yaml,
    read_bounded,
    URDF_BYTES,
)
from manip_kinematics.model.description import load_description, Robot
from manip_kinematics.model.urdf_tree import parse_xml
from manip_kinematics.timestamps import NS_PER_S
from manip_kinematics.tools.common import run_tool, ToolError
from manip_kinematics.tools.identify_payload import check_output_file, write_file_atomic
from manip_kinematics.tools.trajectory_loads import interpolate, Trajectory
import numpy as np

PARAMETER_SETS = ('drives', 'payload', 'links')
DEFAULT_PERIOD = 10.0
"""Seconds of one period (the lowest harmonic 0.1 Hz)."""
DEFAULT_PERIODS = 6
"""Periods written: 60 s, the issue's longest recording."""
DEFAULT_HARMONICS = 5
DEFAULT_RATE = 50.0
"""Points per second written."""
DEFAULT_EVALUATIONS = 300
"""Condition numbers the optimiser evaluates."""
CHECK_RATE = 1000.0
"""Samples per second of the final check on the interpolated points."""
MAX_POINTS = 200_000
"""Most points written (a guard against a typo in --period, --periods or --rate)."""
LIMIT_KEYS = ('lower', 'upper', 'velocity', 'acceleration')


# --- limits -------------------------------------------------------------------------------------


@dataclass(frozen=True)
class LimitOptions:
    """The limits' sources and how to tighten them (module doc)."""

    urdf: Path | None = None
    limits: Path | None = None
    max_velocity: float | None = None
    max_acceleration: float | None = None
    position_margin: float = 0.0
    velocity_scale: float = 1.0
    acceleration_scale: float = 1.0


def _number(value: Any, path: str, problems: list[str]) -> float | None:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        problems.append(f'{path}: expected a finite number, got {value!r}')
        return None
    return float(value)


def _urdf_limits(path: Path, robot: Robot) -> dict[str, dict[str, float]]:
    """Return the ``<limit lower upper velocity>`` of the description's joints in a URDF."""
    try:
        root = parse_xml(read_bounded(path, URDF_BYTES, 'URDF file'))
    except InputError as exc:
        raise ToolError(f'--urdf: {exc}') from None
    found: dict[str, dict[str, float]] = {}
    problems: list[str] = []
    names = set(robot.joint_names)
    for element in root.findall('joint'):
        name = element.attrib.get('name', '')
        limit = element.find('limit')
        if name not in names or limit is None:
            continue
        values: dict[str, float] = {}
        for key in ('lower', 'upper', 'velocity'):
            if key in limit.attrib:
                try:
                    number = float(limit.attrib[key])
                except ValueError:
                    number = math.nan
                checked = _number(number, f'--urdf {path}: joint {name!r} <limit {key}>',
                                  problems)
                if checked is not None:
                    values[key] = checked
        if element.attrib.get('type') == 'continuous':
            values.pop('lower', None)
            values.pop('upper', None)
        found[name] = values
    if problems:
        raise ToolError('; '.join(problems))
    return found


def _file_limits(path: Path, robot: Robot) -> dict[str, dict[str, float]]:
    """Return the ``--limits`` file's values, every problem named with its key."""
    try:
        data = load_yaml(read_bounded(path, DESCRIPTION_BYTES, 'limits file'), str(path))
    except InputError as exc:
        raise ToolError(f'--limits: {exc}') from None
    if not isinstance(data, dict):
        raise ToolError(f'--limits {path}: expected a mapping of joint names to limits')
    problems: list[str] = []
    found: dict[str, dict[str, float]] = {}
    for name, block in data.items():
        if name not in robot.joint_names:
            problems.append(f'--limits {path}: {name}: no such joint in the description '
                            f"(joints: {', '.join(robot.joint_names)})")
            continue
        if not isinstance(block, dict):
            problems.append(f'--limits {path}: {name}: expected a mapping of {LIMIT_KEYS}')
            continue
        values = {}
        for key, value in block.items():
            if key not in LIMIT_KEYS:
                problems.append(f'--limits {path}: {name}.{key}: unknown key '
                                f"(known: {', '.join(LIMIT_KEYS)})")
                continue
            checked = _number(value, f'--limits {path}: {name}.{key}', problems)
            if checked is not None:
                values[key] = checked
        found[str(name)] = values
    if problems:
        raise ToolError('; '.join(problems))
    return found


def joint_limits(robot: Robot, options: LimitOptions) -> JointLimits:
    """Return every joint's limits from ``options`` (module doc), or refuse naming the key."""
    problems = []
    if not options.position_margin >= 0.0:
        problems.append(f'--position-margin must be >= 0, got {options.position_margin:g}')
    for option, share in (('--velocity-scale', options.velocity_scale),
                          ('--acceleration-scale', options.acceleration_scale)):
        if not 0.0 < share <= 1.0:
            problems.append(f'{option} must be in (0, 1], got {share:g}')
    for option, given in (('--max-velocity', options.max_velocity),
                          ('--max-acceleration', options.max_acceleration)):
        if given is not None and not (math.isfinite(given) and given > 0.0):
            problems.append(f'{option} must be > 0, got {given:g}')
    if problems:
        raise ToolError('; '.join(problems))
    merged: dict[str, dict[str, float]] = {name: {} for name in robot.joint_names}
    if options.urdf is not None:
        for name, values in _urdf_limits(options.urdf, robot).items():
            merged[name].update(values)
    if options.limits is not None:
        for name, values in _file_limits(options.limits, robot).items():
            merged[name].update(values)
    rows: dict[str, list[float]] = {key: [] for key in LIMIT_KEYS}
    for name in robot.joint_names:
        values = merged[name]
        for key, option, scale, given in (
                ('velocity', '--max-velocity', options.velocity_scale, options.max_velocity),
                ('acceleration', '--max-acceleration', options.acceleration_scale,
                 options.max_acceleration)):
            value: float | None = values.get(key)
            if given is not None:
                value = given if value is None else min(value, given)
            if value is None:
                problems.append(f'joint {name}: no {key} limit: give {option}, or {name}.{key} '
                                f'in --limits' + (', or --urdf with <limit velocity>'
                                                  if key == 'velocity' else ''))
                value = math.nan
            elif not value > 0.0:
                problems.append(f'joint {name}: {key} limit {value:g} is not positive')
            rows[key].append(scale * value)
        lower, upper = values.get('lower', -math.inf), values.get('upper', math.inf)
        if (math.isfinite(lower)) != (math.isfinite(upper)):
            problems.append(f'joint {name}: give both lower and upper position limits, or '
                            'neither (a continuous joint)')
        lower, upper = lower + options.position_margin, upper - options.position_margin
        if math.isfinite(lower) and not upper > lower:
            problems.append(f'joint {name}: position limits [{values["lower"]:g}, '
                            f'{values["upper"]:g}] leave no range with --position-margin '
                            f'{options.position_margin:g}')
        rows['lower'].append(lower)
        rows['upper'].append(upper)
    if problems:
        raise ToolError('; '.join(problems))
    return JointLimits(*(np.array(rows[key]) for key in LIMIT_KEYS))


# --- the regressor ------------------------------------------------------------------------------


def identification_rows(robot: Robot, parameters: str) -> Regressor:
    """
    Return the regressor ``(q, qd, qdd) -> (N, n, p)`` of ``parameters`` (module doc).

    >>> from manip_kinematics.model.description import load_description
    >>> rows = identification_rows(load_description('ur5e'), 'drives')
    >>> rows(np.zeros((2, 6)), np.ones((2, 6)), np.ones((2, 6))).shape
    (2, 6, 24)
    """
    if parameters not in PARAMETER_SETS:
        raise ToolError(f"--parameters must be one of {', '.join(PARAMETER_SETS)}, got "
                        f'{parameters!r}')
    drives = DriveModel.from_robot(robot)
    n = robot.dof
    base = base_parameters(robot) if parameters == 'links' else None
    dropped = {4 * j + 3 for j in base.inseparable_armature} if base is not None else set()
    kept_drive = [c for c in range(4 * n) if c not in dropped]

    def rows(q: FloatArray, qd: FloatArray, qdd: FloatArray) -> FloatArray:
        drive = np.zeros(q.shape + (4 * n,))
        columns = drives.regressor(qd, qdd)
        for j in range(n):
            drive[:, j, 4 * j:4 * (j + 1)] = columns[:, j]
        parts = [drive[..., kept_drive]]
        if parameters == 'payload':
            parts.append(effort_rows(robot, q, qd, qdd).regressor)
        if base is not None:
            parts.append(base.columns(link_regressor(robot, q, qd, qdd)))
        stacked: FloatArray = np.concatenate(parts, axis=-1)
        return stacked

    return rows


# --- the trajectory -----------------------------------------------------------------------------


@dataclass(frozen=True)
class Proposal:
    """The trajectory written, its condition number and how near it comes to each limit."""

    robot: Robot
    trajectory: Trajectory
    condition: float
    evaluations: int
    limits: JointLimits
    peaks: dict[str, FloatArray]
    settings: dict[str, Any]


def _points(excitation: FourierExcitation, duration: float, rate: float) -> Trajectory:
    count = int(round(duration * rate)) + 1
    if count > MAX_POINTS:
        raise ToolError(f'--period x --periods x --rate gives {count} points, more than '
                        f'{MAX_POINTS}; lower --rate')
    time_ns = np.round(np.linspace(0.0, duration, count) * NS_PER_S).astype(np.int64)
    t = time_ns / NS_PER_S
    q, qd, qdd = excitation.evaluate(t)
    qd[0] = qdd[0] = qd[-1] = qdd[-1] = 0.0  # at rest: zero up to rounding, written as zero
    return Trajectory(t, time_ns, q, qd, qdd)


def dense_peaks(trajectory: Trajectory, rate: float = CHECK_RATE) -> dict[str, FloatArray]:
    """Return the lowest and highest ``q``, the peak ``|qd|``, ``|qdd|`` of the interpolation."""
    t = np.union1d(np.arange(trajectory.time[0], trajectory.time[-1], 1.0 / rate),
                   trajectory.time)
    q, qd, qdd = interpolate(trajectory, t)
    return {'lowest': q.min(axis=0), 'highest': q.max(axis=0),
            'velocity': np.abs(qd).max(axis=0), 'acceleration': np.abs(qdd).max(axis=0)}


def _usage(peaks: dict[str, FloatArray], limits: JointLimits) -> FloatArray:
    """Return the largest share of a limit each joint uses (1: at a limit)."""
    middle = limits.middle
    half = np.where(limits.bounded, 0.5 * np.where(limits.bounded, limits.upper - limits.lower,
                                                   1.0), np.inf)
    reach = np.maximum(peaks['highest'] - middle, middle - peaks['lowest']) / half
    usage: FloatArray = np.maximum.reduce([reach, peaks['velocity'] / limits.velocity,
                                           peaks['acceleration'] / limits.acceleration])
    return usage


def propose_excitation(
    description: str,
    options: LimitOptions = LimitOptions(),
    *,
    parameters: str = 'drives',
    period: float = DEFAULT_PERIOD,
    periods: int = DEFAULT_PERIODS,
    harmonics: int = DEFAULT_HARMONICS,
    rate: float = DEFAULT_RATE,
    evaluations: int = DEFAULT_EVALUATIONS,
    seed: int = 0,
) -> Proposal:
    """
    Return the excitation trajectory (module doc).

    >>> from manip_kinematics.tools.propose_excitation import LimitOptions
    >>> proposal = propose_excitation('ur5e', LimitOptions(
    ...     max_velocity=1.0, max_acceleration=2.0), evaluations=20)  # doctest: +SKIP
    >>> proposal.condition  # doctest: +SKIP
    9.7
    """
    problems = []
    if not (math.isfinite(period) and period > 0.0):
        problems.append(f'--period must be > 0 s, got {period:g}')
    if periods < 1:
        problems.append(f'--periods must be >= 1, got {periods}')
    if harmonics < 2:
        problems.append(f'--harmonics must be >= 2 (one is taken by starting at rest), got '
                        f'{harmonics}')
    if not (math.isfinite(rate) and rate > 0.0):
        problems.append(f'--rate must be > 0, got {rate:g}')
    elif math.isfinite(period) and harmonics >= 2 and rate < 4.0 * harmonics / period:
        problems.append(f'--rate {rate:g} is below 4 points per period of the highest harmonic '
                        f'({4.0 * harmonics / period:g}/s)')
    if evaluations < 1:
        problems.append(f'--evaluations must be >= 1, got {evaluations}')
    if problems:
        raise ToolError('; '.join(problems))
    robot = load_description(description)
    limits = joint_limits(robot, options)
    regressor = identification_rows(robot, parameters)
    problem = ExcitationProblem(robot.dof, period, harmonics, limits, regressor)
    found = optimise(problem, evaluations, seed)
    excitation = found.trajectory
    duration = period * periods
    trajectory = _points(excitation, duration, rate)
    peaks = dense_peaks(trajectory)
    for _ in range(8):  # the interpolation between points may pass a limit the series keeps
        usage = _usage(peaks, limits)
        if (usage <= 1.0).all():
            break
        shrink = np.where(usage > 1.0, 0.999 / usage, 1.0)
        middle = limits.middle
        excitation = replace(excitation, scale=excitation.scale * shrink,
                             centre=middle + (excitation.centre - middle) * shrink)
        trajectory = _points(excitation, duration, rate)
        peaks = dense_peaks(trajectory)
    else:
        raise ToolError('the interpolated points pass a limit: raise --rate')
    condition = problem.condition(excitation)
    settings = {'description': description, 'parameters': parameters, 'period': period,
                'periods': periods, 'harmonics': harmonics, 'rate': rate, 'seed': seed}
    return Proposal(robot, trajectory, condition, found.evaluations, limits, peaks, settings)


def report_lines(proposal: Proposal) -> list[str]:
    """Return the report (printed, and the comments of TRAJ)."""
    s = proposal.settings
    limits, peaks = proposal.limits, proposal.peaks
    lines = [f"propose_excitation: {s['description']}, for the {s['parameters']} parameters; "
             f"{s['periods']} x {s['period']:g} s, {s['harmonics']} harmonics, "
             f"{len(proposal.trajectory.time)} points ({s['rate']:g}/s), at rest at both ends",
             f'condition number {proposal.condition:.4g} (columns scaled to unit norm; '
             f'{proposal.evaluations} evaluated)',
             'margins on the quintic interpolation at 1 kHz (limit - peak; lower, upper, '
             'velocity, acceleration):']
    for j, name in enumerate(proposal.robot.joint_names):
        lower = peaks['lowest'][j] - limits.lower[j]
        upper = limits.upper[j] - peaks['highest'][j]
        lines.append(f'  {name}: {lower:.4g}, {upper:.4g}, '
                     f"{limits.velocity[j] - peaks['velocity'][j]:.4g} "
                     f"({peaks['velocity'][j] / limits.velocity[j]:.1%} used), "
                     f"{limits.acceleration[j] - peaks['acceleration'][j]:.4g} "
                     f"({peaks['acceleration'][j] / limits.acceleration[j]:.1%} used)")
    lines.append('start the robot at rest at the first point; check the loads with '
                 'trajectory_loads before playing it')
    return lines


def trajectory_yaml(proposal: Proposal) -> str:
    """Return TRAJ: the JointTrajectory YAML, the report as comments."""
    trajectory = proposal.trajectory

    def flow(values: FloatArray) -> str:
        return '[' + ', '.join(repr(float(v)) for v in values) + ']'  # repr: exact round trip

    lines = [f'# {line}' for line in report_lines(proposal)]
    lines.append('joint_names: [' + ', '.join(proposal.robot.joint_names) + ']')
    lines.append('points:')
    for k, stamp in enumerate(trajectory.time_ns):
        lines.append(f'  - positions: {flow(trajectory.q[k])}')
        lines.append(f'    velocities: {flow(trajectory.qd[k])}')
        lines.append(f'    accelerations: {flow(trajectory.qdd[k])}')
        lines.append(f'    time_from_start: {{sec: {int(stamp // NS_PER_S)}, '
                     f'nanosec: {int(stamp % NS_PER_S)}}}')
    return '\n'.join(lines) + '\n'


# --- command line -------------------------------------------------------------------------------


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog='propose_excitation',
        description='Propose an excitation trajectory (a Fourier series per joint, at rest at '
                    'both ends) within the joint limits, chosen for a well conditioned '
                    'identification by identify_dynamics; written as a JointTrajectory YAML '
                    'that trajectory_loads reads.')
    parser.add_argument('-o', '--output', type=Path, required=True,
                        help='trajectory YAML file to write')
    parser.add_argument('--description', required=True,
                        help='bundled description name or YAML path')
    parser.add_argument('--urdf', type=Path, help='URDF whose <limit> elements give the '
                        'position and velocity limits')
    parser.add_argument('--limits', type=Path, help='YAML: joint name -> {lower, upper, '
                        'velocity, acceleration}; replaces the URDF values')
    parser.add_argument('--max-velocity', type=float, help='velocity limit of every joint '
                        'without one, and a cap on the others (rad/s or m/s)')
    parser.add_argument('--max-acceleration', type=float, help='acceleration limit of every '
                        'joint without one, and a cap on the others (rad/s^2 or m/s^2)')
    parser.add_argument('--position-margin', type=float, default=0.0,
                        help='distance kept from each position limit (rad or m; default 0)')
    parser.add_argument('--velocity-scale', type=float, default=1.0,
                        help='share of the velocity limits used, in (0, 1] (default 1)')
    parser.add_argument('--acceleration-scale', type=float, default=1.0,
                        help='share of the acceleration limits used, in (0, 1] (default 1)')
    parser.add_argument('--parameters', choices=PARAMETER_SETS, default='drives',
                        help='what the recording is to identify (default drives)')
    parser.add_argument('--period', type=float, default=DEFAULT_PERIOD,
                        help=f'seconds of one period (default {DEFAULT_PERIOD:g})')
    parser.add_argument('--periods', type=int, default=DEFAULT_PERIODS,
                        help=f'periods written (default {DEFAULT_PERIODS})')
    parser.add_argument('--harmonics', type=int, default=DEFAULT_HARMONICS,
                        help=f'harmonics per joint (default {DEFAULT_HARMONICS})')
    parser.add_argument('--rate', type=float, default=DEFAULT_RATE,
                        help=f'points per second written (default {DEFAULT_RATE:g})')
    parser.add_argument('--evaluations', type=int, default=DEFAULT_EVALUATIONS,
                        help=f'condition numbers evaluated (default {DEFAULT_EVALUATIONS})')
    parser.add_argument('--seed', type=int, default=0, help='seed of the search (default 0)')
    parser.add_argument('--quiet', action='store_true', help='no report on stdout')
    parser.add_argument('--force', action='store_true', help='replace an existing output file')
    return parser


def _main(argv: Sequence[str] | None) -> int:
    args = build_parser().parse_args(argv)
    protected = [p for p in (args.urdf, args.limits) if p is not None]
    if Path(args.description).exists():
        protected.append(Path(args.description))
    check_output_file(args.output, args.force, protected)
    options = LimitOptions(args.urdf, args.limits, args.max_velocity, args.max_acceleration,
                           args.position_margin, args.velocity_scale, args.acceleration_scale)
    proposal = propose_excitation(
        args.description, options, parameters=args.parameters, period=args.period,
        periods=args.periods, harmonics=args.harmonics, rate=args.rate,
        evaluations=args.evaluations, seed=args.seed)
    if not args.quiet:
        print('\n'.join(report_lines(proposal)))
    write_file_atomic(args.output, trajectory_yaml(proposal))
    if not args.quiet:
        print(f'propose_excitation: wrote {args.output}', file=sys.stderr)
    return 0


def main(argv: Sequence[str] | None = None) -> int:
    """
    Run ``propose_excitation`` (module doc); return the exit code.

    >>> main(['--description', 'ur5e', '-o', 'excitation.yaml', '--max-velocity', '1',
    ...       '--max-acceleration', '2'])  # doctest: +SKIP
    0
    """
    return run_tool('propose_excitation', _main, argv)


if __name__ == '__main__':
    sys.exit(main())
