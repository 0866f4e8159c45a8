"""
``trajectory_loads``: the loads of a *planned* motion, before the robot moves.

    trajectory_loads TRAJ.yaml -o OUT_DIR [--description NAME_OR_PATH] [--dense-rate 1000]
                     [--max-samples 1000000] [--wrench-frame link|base] [--no-plots] [--quiet]
                     [--force] [--tool-wrench FX FY FZ TX TY TZ [--tool-wrench-frame F]]
                     [--kernel auto|compiled|numpy]

Input: a trajectory_msgs/JointTrajectory in YAML (as ``ros2 topic echo`` prints it; ``header`` is
ignored)::

    joint_names: [phi, theta1, theta2]
    points:
      - positions: [0.0, 0.0, 0.0]       # rad or m, one per joint name
        velocities: [0.0, 0.0, 0.0]      # rad/s or m/s
        accelerations: [0.0, 0.0, 0.0]   # rad/s^2 or m/s^2
        time_from_start: {sec: 0, nanosec: 0}

The loads are computed at the points and densely in between. Between points ``k`` and ``k+1``
(duration ``h``, local time ``s = (t - t_k) / h``) each joint follows the quintic Hermite
polynomial that matches position, velocity and acceleration at both ends,

    q(s) = c0 + c1 s + c2 s^2 + c3 s^3 + c4 s^4 + c5 s^5,
    c0 = q_k, c1 = h qd_k, c2 = h^2 qdd_k / 2, with d = q_{k+1} - q_k:
    c3 = 10 d - (6 qd_k + 4 qd_{k+1}) h - (3 qdd_k - qdd_{k+1}) h^2 / 2
    c4 = -15 d + (8 qd_k + 7 qd_{k+1}) h + (3 qdd_k - 2 qdd_{k+1}) h^2 / 2
    c5 = 6 d - 3 (qd_k + qd_{k+1}) h - (qdd_k - qdd_{k+1}) h^2 / 2,

so the dense ``q, qd = dq/dt, qdd = d2q/dt2`` are consistent and continuous up to
accelerations (any quintic trajectory is reproduced exactly). The dense grid is ``1/dense_rate``
plus every point's time, at most ``--max-samples`` samples (a guard against a typo in a time or
the rate: the tool refuses and says how many it would be), computed and written in chunks with
a progress bar. Output in OUT_DIR: ``loads.csv`` (dense), ``points.csv`` (at the
points), ``summary.md``/``summary.json`` (peaks over the dense series), ``gripper.png`` and
``joint_<name>.png`` with the points marked. The outputs come from the compiled kernel's batch
path when it is built (``--kernel auto``), else from the numpy core; the tests hold the two
equal.
"""

from __future__ import annotations

import argparse
from collections.abc import Iterator, Sequence
from dataclasses import dataclass
import math
from pathlib import Path
import sys
from typing import Any

from manip_kinematics.arrays import FloatArray
from manip_kinematics.compiled.kernel import Computer, make_computer, PREFER_CHOICES
from manip_kinematics.errors import Problem, problem_lines, ProblemsError
from manip_kinematics.method.outputs import (
    compute_outputs,
    make_workspace,
    Outputs,
    Workspace,
    WrenchFrame,
)
from manip_kinematics.model.bounded_input import (
    InputError,
    load_yaml,
    quote,
    read_bounded,
    TRAJECTORY_BYTES,
    TRAJECTORY_NODES,
)
from manip_kinematics.model.description import load_description, Robot
from manip_kinematics.stream.joint_stream import StreamConfig
from manip_kinematics.timestamps import NS_PER_S
from manip_kinematics.tools.common import (
    FORCE_HELP,
    input_paths,
    option_problem,
    OUTPUT_HELP,
    Progress,
    run_tool,
    staged_directory,
    ToolError,
)
from manip_kinematics.tools.external_io import (
    add_tool_wrench_arguments,
    constant_tool_wrench,
    ToolWrenchOptions,
)
from manip_kinematics.tools.report.load_report import (
    CSV_NAME,
    CsvColumns,
    LoadReport,
    Summary,
    write_plots,
    write_summary,
)
from manip_kinematics.tools.report.peaks import load_series
import numpy as np
import numpy.typing as npt

DEFAULT_DENSE_RATE = 1000.0
#: Most dense samples by default (--max-samples): 1000 s at 1 kHz. A guard against a typo in
#: --dense-rate or in the times; the CSV takes ~0.5 kB a sample.
MAX_DENSE_SAMPLES = 1_000_000
#: Dense samples computed at once.
DENSE_CHUNK = 20_000
POINTS_CSV = 'points.csv'
#: builtin_interfaces/Duration.sec is an int32.
MAX_SECONDS = 2**31 - 1
#: Magnitude limits of the points: positions and velocities as the node's JointState limits.
LIMITS = {
    'positions': StreamConfig.max_abs_position,
    'velocities': StreamConfig.max_abs_velocity,
    'accelerations': 1e8,
}


class TrajectoryError(ProblemsError):
    """
    A trajectory file is invalid.

    ``items`` lists each problem as a :class:`~manip_kinematics.errors.Problem` (its key path,
    ``points[2].velocities``, and what is wrong); ``problems`` their lines.
    """

    def __init__(self, problems: Sequence[Problem | str], source: str) -> None:
        self.source = source
        super().__init__(
            problems,
            f'invalid trajectory {source}: {len(problems)} problem(s)\n'
            f'{problem_lines(problems)}'
        )


@dataclass(frozen=True)
class Trajectory:
    """
    Waypoints in the description's joint order.

    ``time`` (s from start, ``(K,)``), ``q``, ``qd``, ``qdd`` (``(K, n)``).
    """

    time: FloatArray
    time_ns: npt.NDArray[np.int64]
    q: FloatArray
    qd: FloatArray
    qdd: FloatArray


def parse_trajectory(data: Any, robot: Robot, source: str = '<trajectory>') -> Trajectory:
    """
    Validate a JointTrajectory mapping (module doc) against ``robot``.

    Every problem is collected and raised together as :class:`TrajectoryError`.
    """
    problems: list[Problem] = []
    if not isinstance(data, dict):
        raise TrajectoryError([Problem('top level', 'expected a mapping with joint_names and '
                                                    f'points, got {type(data).__name__}')], source)
    names = data.get('joint_names')
    points = data.get('points')
    if names is None:
        problems.append(Problem('joint_names', 'missing'))
    elif not isinstance(names, list) or not all(isinstance(n, str) for n in names):
        problems.append(Problem('joint_names', f'expected a list of strings, got {quote(names)}'))
        names = None
    else:
        unknown = [n for n in names if n not in robot.joint_names]
        if unknown:
            problems.append(Problem('joint_names', f'unknown joints {quote(unknown)} (the '
                                    f'description {robot.name!r} has {list(robot.joint_names)})'))
        missing = [n for n in robot.joint_names if n not in names]
        if missing:
            problems.append(Problem('joint_names', f'missing joints {missing} of the '
                                                   f'description {robot.name!r}'))
        if len(set(names)) != len(names):
            problems.append(Problem('joint_names',
                                    f'a name is given more than once: {quote(names)}'))
    if points is None:
        problems.append(Problem('points', 'missing'))
    elif not isinstance(points, list) or len(points) < 2:
        problems.append(Problem('points',
                                f'expected a list of at least 2 points, got {quote(points)}'))
        points = None
    count = len(names) if names is not None else None
    times_ns: list[int | None] = []
    rows: dict[str, list[list[float]]] = {'positions': [], 'velocities': [], 'accelerations': []}
    for k, point in enumerate(points or []):
        path = f'points[{k}]'
        if not isinstance(point, dict):
            problems.append(Problem(path, f'expected a mapping, got {quote(point)}'))
            times_ns.append(None)
            continue
        for key in rows:
            value = point.get(key)
            if value is None or (isinstance(value, list) and not value):
                problems.append(Problem(f'{path}.{key}', 'missing (quintic interpolation needs '
                                        'positions, velocities and accelerations)'))
                continue
            if not isinstance(value, list) or not all(_is_number(v) for v in value):
                problems.append(Problem(f'{path}.{key}',
                                        f'expected a list of numbers, got {quote(value)}'))
                continue
            if count is not None and len(value) != count:
                problems.append(Problem(f'{path}.{key}',
                                        f'{len(value)} values for {count} joint_names'))
                continue
            numbers = [_finite(v) for v in value]
            if not all(v is not None for v in numbers):
                problems.append(Problem(f'{path}.{key}',
                                        f'values must be finite, got {quote(value)}'))
                continue
            if max(abs(v) for v in numbers) > LIMITS[key]:  # type: ignore[arg-type]
                problems.append(Problem(f'{path}.{key}', f'{quote(value)} is absurd: the limit '
                                                         f'is |value| <= {LIMITS[key]:g}'))
                continue
            rows[key].append(numbers)  # type: ignore[arg-type]
        times_ns.append(_time_ns(point.get('time_from_start'), f'{path}.time_from_start',
                                 problems))
    known = [t for t in times_ns if t is not None]
    if len(known) == len(times_ns):
        for k in range(1, len(known)):
            if known[k] <= known[k - 1]:
                problems.append(Problem(
                    f'points[{k}].time_from_start', f'{known[k] / NS_PER_S:.9f} s is not after '
                    f'points[{k - 1}] ({known[k - 1] / NS_PER_S:.9f} s); times must increase'))
    if problems:
        raise TrajectoryError(problems, source)
    assert names is not None and points is not None
    order = [names.index(j) for j in robot.joint_names]
    stamps = np.array(known, dtype=np.int64)
    arrays = {key: np.array(value, dtype=np.float64)[:, order] for key, value in rows.items()}
    return Trajectory(stamps.astype(np.float64) / NS_PER_S, stamps, arrays['positions'],
                      arrays['velocities'], arrays['accelerations'])


def _is_number(value: Any) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool)


def _finite(value: int | float) -> float | None:
    """``float(value)`` when finite (an int beyond the float range is not)."""
    try:
        number = float(value)
    except OverflowError:
        return None
    return number if math.isfinite(number) else None


def _time_ns(value: Any, path: str, problems: list[Problem]) -> int | None:
    if not isinstance(value, dict):
        problems.append(Problem(path,
                                f'missing or not a mapping {{sec, nanosec}}, got {quote(value)}'))
        return None
    sec, nanosec = value.get('sec'), value.get('nanosec', 0)
    bad = False
    if not isinstance(sec, int) or isinstance(sec, bool):
        problems.append(Problem(f'{path}.sec', f'expected an integer, got {quote(sec)}'))
        bad = True
    if not isinstance(nanosec, int) or isinstance(nanosec, bool) or not 0 <= nanosec < NS_PER_S:
        problems.append(Problem(f'{path}.nanosec',
                                f'expected an integer in [0, 1e9), got {quote(nanosec)}'))
        bad = True
    if bad:
        return None
    assert isinstance(sec, int) and isinstance(nanosec, int)
    if not 0 <= sec <= MAX_SECONDS:
        problems.append(Problem(f'{path}.sec', f'must be in [0, {MAX_SECONDS}] (an int32 '
                                               f'Duration), got {quote(sec)}'))
        return None
    return sec * NS_PER_S + nanosec


def load_trajectory(path: Path | str, robot: Robot) -> Trajectory:
    """Read and validate a trajectory YAML file."""
    path = Path(path)
    try:
        data = load_yaml(
            read_bounded(path, TRAJECTORY_BYTES, 'trajectory file'), '', TRAJECTORY_NODES
        )
    except InputError as error:
        raise TrajectoryError([str(error)], str(path)) from None
    return parse_trajectory(data, robot, str(path))


def quintic_coefficients(h: FloatArray, q0: FloatArray, v0: FloatArray, a0: FloatArray,
                         q1: FloatArray, v1: FloatArray, a1: FloatArray) -> FloatArray:
    """``c0..c5`` (module doc) of each segment, ``(6, S, n)``; ``h`` has shape ``(S,)``."""
    h = h[:, None]
    d = q1 - q0
    h2 = h * h
    return np.stack([
        q0,
        h * v0,
        0.5 * h2 * a0,
        10.0 * d - (6.0 * v0 + 4.0 * v1) * h - 0.5 * (3.0 * a0 - a1) * h2,
        -15.0 * d + (8.0 * v0 + 7.0 * v1) * h + 0.5 * (3.0 * a0 - 2.0 * a1) * h2,
        6.0 * d - 3.0 * (v0 + v1) * h - 0.5 * (a0 - a1) * h2,
    ])


def interpolate(
    trajectory: Trajectory, t: FloatArray
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """``q, qd, qdd`` at times ``t`` (within the trajectory) by the quintic Hermite segments."""
    times = trajectory.time
    segment = np.clip(np.searchsorted(times, t, side='right') - 1, 0, len(times) - 2)
    h_all = np.diff(times)
    c = quintic_coefficients(
        h_all, trajectory.q[:-1], trajectory.qd[:-1], trajectory.qdd[:-1],
        trajectory.q[1:], trajectory.qd[1:], trajectory.qdd[1:],
    )[:, segment]  # (6, N, n)
    h = h_all[segment][:, None]
    s = ((t - times[segment]) / h_all[segment])[:, None]
    q = c[0] + s * (c[1] + s * (c[2] + s * (c[3] + s * (c[4] + s * c[5]))))
    dq_ds = c[1] + s * (2.0 * c[2] + s * (3.0 * c[3] + s * (4.0 * c[4] + s * 5.0 * c[5])))
    d2q_ds2 = 2.0 * c[2] + s * (6.0 * c[3] + s * (12.0 * c[4] + s * 20.0 * c[5]))
    return q, dq_ds / h, d2q_ds2 / (h * h)


def dense_count(trajectory: Trajectory, rate: float) -> tuple[int, int]:
    """
    Return ``(grid, total)``: the samples of the grid and of the dense series.

    The grid is ``t_0 + k / rate``, the dense series the grid plus the point times off it;
    counted without making them.
    """
    start, stop = int(trajectory.time_ns[0]), int(trajectory.time_ns[-1])
    step = NS_PER_S / rate
    grid = int(math.floor((stop - start) / step)) + 1
    k = np.round((trajectory.time_ns - start) / step).astype(np.int64)
    on_grid = (k < grid) & (start + np.round(k * step).astype(np.int64) == trajectory.time_ns)
    return grid, grid + int((~on_grid).sum())


def check_dense_count(
    trajectory: Trajectory, rate: float, max_samples: int = MAX_DENSE_SAMPLES
) -> int:
    """
    Return the number of dense samples.

    Raises :class:`ToolError` past ``max_samples``, naming the limit and how to raise it.
    """
    _, total = dense_count(trajectory, rate)
    if total > max_samples:
        duration = (int(trajectory.time_ns[-1]) - int(trajectory.time_ns[0])) / NS_PER_S
        raise ToolError(
            f'--dense-rate {rate:g} Hz over {duration:g} s gives {total} samples, more than the '
            f'limit of {max_samples} (--max-samples); check the times and the rate, lower '
            '--dense-rate or raise --max-samples'
        )
    return total


def dense_time_chunks(
    trajectory: Trajectory, rate: float, chunk: int = DENSE_CHUNK
) -> Iterator[npt.NDArray[np.int64]]:
    """
    Yield the nanosecond times of the dense series, in increasing order.

    The grid ``t_0 + k / rate`` and every point, at most about ``chunk`` grid samples at a
    time.
    """
    start = int(trajectory.time_ns[0])
    step = NS_PER_S / rate
    grid, _ = dense_count(trajectory, rate)
    points = trajectory.time_ns
    for a in range(0, grid, chunk):
        b = min(a + chunk, grid)
        times = start + np.round(np.arange(a, b) * step).astype(np.int64)
        upper = start + round(b * step) if b < grid else int(points[-1]) + 1
        inside = points[(points >= times[0]) & (points < upper)]
        yield np.union1d(times, inside)


def dense_times(
    trajectory: Trajectory, rate: float, max_samples: int = MAX_DENSE_SAMPLES
) -> npt.NDArray[np.int64]:
    """All nanosecond times of the dense series at once (:func:`dense_time_chunks`)."""
    check_dense_count(trajectory, rate, max_samples)
    return np.concatenate(list(dense_time_chunks(trajectory, rate)))


def _batch_outputs(workspace: Workspace, computer: Computer, q: FloatArray, qd: FloatArray,
                   qdd: FloatArray) -> Outputs:
    """Return the outputs of ``(N, n)`` samples by the kernel's batch path, else numpy's."""
    if computer.kernel is not None:
        return computer.kernel.outputs(q, qd, qdd)
    return compute_outputs(workspace, q, qd, qdd)


def _write_series(
    workspace: Workspace, computer: Computer, trajectory: Trajectory, rate: float,
    report: LoadReport, bar: Progress, tool_wrench: ToolWrenchOptions | None = None,
) -> None:
    for stamps in dense_time_chunks(trajectory, rate):
        t = stamps.astype(np.float64) / NS_PER_S
        q, qd, qdd = interpolate(trajectory, t)
        outputs = _batch_outputs(workspace, computer, q, qd, qdd)
        if tool_wrench is not None:
            outputs = constant_tool_wrench(workspace.robot, outputs, q, tool_wrench)
        series = load_series(outputs, t, stamps)
        if not np.isfinite(series.columns()).all():
            raise ToolError('non-finite loads (absurd trajectory values?)')
        report.add(series, CsvColumns.of(outputs, report.wrench_frame, q, qd, qdd))
        bar.advance(len(stamps))


def trajectory_loads(
    trajectory_file: Path | str,
    out_dir: Path | str,
    *,
    description: str = 'angular_3dof',
    dense_rate: float = DEFAULT_DENSE_RATE,
    wrench_frame: WrenchFrame = WrenchFrame.LINK,
    plots: bool = True,
    force: bool = False,
    max_samples: int = MAX_DENSE_SAMPLES,
    progress: bool = True,
    tool_wrench: ToolWrenchOptions | None = None,
    kernel: str = 'auto',
) -> Summary:
    """
    Compute the loads of the planned trajectory in ``trajectory_file`` into ``out_dir``.

    See the module doc; ``tool_wrench``: a constant wrench on the gripper (tools/external_io.py);
    ``kernel``: the batch path, ``auto`` (the compiled kernel when built, else numpy),
    ``compiled`` or ``numpy``.

    Example: ``trajectory_loads('traj.yaml', 'out', description='angular_3dof').settings
    ['batch path']`` is ``'compiled'`` where the kernel is built.
    """
    if not (math.isfinite(dense_rate) and dense_rate > 0):
        raise ToolError(f'--dense-rate must be a positive number of Hz, got {dense_rate}')
    if kernel not in PREFER_CHOICES:
        raise ToolError(f"--kernel must be one of {', '.join(PREFER_CHOICES)}, got {kernel!r}")
    robot = load_description(description)
    trajectory = load_trajectory(trajectory_file, robot)
    problems = tool_wrench.problems(robot) if tool_wrench is not None else []
    if problems:
        raise ToolError('; '.join(map(option_problem, problems)))
    total = check_dense_count(trajectory, dense_rate, max_samples)
    inputs = input_paths(trajectory_file, description)
    workspace = make_workspace(robot)  # the batch path's plan and link bodies, for every chunk
    computer = make_computer(robot, prefer=kernel)
    with staged_directory(Path(out_dir), force, inputs, 'trajectory_loads') as stage:
        with (stage / POINTS_CSV).open('w', encoding='utf-8', newline='') as points_csv:
            at_points = LoadReport(robot, len(trajectory.time), wrench_frame, points_csv)
            outputs = _batch_outputs(workspace, computer, trajectory.q, trajectory.qd,
                                     trajectory.qdd)
            if tool_wrench is not None:
                outputs = constant_tool_wrench(robot, outputs, trajectory.q, tool_wrench)
            at_points.add(
                load_series(outputs, trajectory.time, trajectory.time_ns),
                CsvColumns.of(outputs, wrench_frame, trajectory.q, trajectory.qd, trajectory.qdd),
            )
        with (stage / CSV_NAME).open('w', encoding='utf-8', newline='') as dense_csv:
            report = LoadReport(robot, total, wrench_frame, dense_csv)
            bar = Progress('trajectory_loads', total, progress)
            try:
                _write_series(workspace, computer, trajectory, dense_rate, report, bar,
                              tool_wrench)
            finally:
                bar.close()
        points_summary = at_points.summary('trajectory_loads (at the points)',
                                           str(trajectory_file), {})
        wrench = {'tool wrench': tool_wrench.describe(robot)} if tool_wrench is not None else {}
        peak_efforts = {f'{j.name} |effort| [{j.peak_effort.unit}]': abs(j.peak_effort.value)
                        for j in points_summary.joints}
        summary = report.summary(
            'trajectory_loads', str(trajectory_file),
            {'description': description, 'dense rate [Hz]': dense_rate,
             'interpolation': 'quintic Hermite', 'batch path': computer.path, **wrench},
            {
                'points': len(trajectory.time),
                'peaks at the points only': {
                    'speed [m/s]': points_summary.peak_speed.value,
                    'acceleration [m/s^2]': points_summary.peak_acceleration.value,
                    **peak_efforts,
                },
            },
        )
        summary.time_origin = "the trajectory's start (time_from_start)"
        write_summary(summary, stage)
        if plots:
            write_plots(report, summary, stage, markers=trajectory.time.tolist())
    return summary


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog='trajectory_loads',
        description='Loads (reactions, efforts, gripper speed and acceleration) of a planned '
                    'trajectory_msgs/JointTrajectory given in YAML, at its points and densely.',
    )
    parser.add_argument('trajectory', type=Path, help='JointTrajectory YAML file')
    parser.add_argument('-o', '--output', type=Path, required=True, help=OUTPUT_HELP)
    parser.add_argument('--description', default='angular_3dof',
                        help='bundled description name or YAML path')
    parser.add_argument('--dense-rate', type=float, default=DEFAULT_DENSE_RATE,
                        help='dense samples per second (default 1000)')
    parser.add_argument('--max-samples', type=int, default=MAX_DENSE_SAMPLES,
                        help='refuse a dense series longer than this '
                             f'(default {MAX_DENSE_SAMPLES})')
    parser.add_argument('--quiet', action='store_true', help='no progress bar')
    parser.add_argument('--wrench-frame', choices=[f.value for f in WrenchFrame], default='link',
                        help='axes of the reaction wrench components in the CSV')
    parser.add_argument('--no-plots', action='store_true', help='do not write PNG plots')
    parser.add_argument('--force', action='store_true', help=FORCE_HELP)
    parser.add_argument('--kernel', choices=PREFER_CHOICES, default='auto',
                        help='batch path: the compiled kernel when built (auto), or force one')
    add_tool_wrench_arguments(parser, topic=False)
    return parser


def _main(argv: Sequence[str] | None) -> int:
    args = build_parser().parse_args(argv)
    summary = trajectory_loads(
        args.trajectory, args.output, description=args.description, dense_rate=args.dense_rate,
        wrench_frame=WrenchFrame(args.wrench_frame), plots=not args.no_plots, force=args.force,
        max_samples=args.max_samples, progress=not args.quiet,
        tool_wrench=ToolWrenchOptions.from_args(args), kernel=args.kernel)
    print(f'trajectory_loads: {summary.samples} dense samples -> {args.output}', file=sys.stderr)
    return 0


def main(argv: Sequence[str] | None = None) -> int:
    return run_tool('trajectory_loads', _main, argv)


if __name__ == '__main__':
    sys.exit(main())
