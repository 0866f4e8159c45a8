"""
The summary report (markdown + JSON), the CSV and the PNG plots of a motion.

Everything is streamed: a long recording is fed chunk by chunk (:meth:`LoadReport.add`), so
memory stays bounded. The quantities, their exact peaks and the plots' min/max envelope are
:mod:`manip_kinematics.tools.report.peaks`'s; this module writes them out.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import asdict, dataclass, field
import json
from pathlib import Path
from typing import Any, TextIO

from manip_kinematics.arrays import FloatArray
from manip_kinematics.method.outputs import Outputs, wrench_arrays, WrenchFrame
from manip_kinematics.model.description import JointType, Robot
from manip_kinematics.model.names import topic_tokens
from manip_kinematics.tools.common import require
from manip_kinematics.tools.report.peaks import Envelope, LoadSeries, Peak, PeakTracker
import numpy as np

#: Public names; the series, peaks and envelope are re-exported from :mod:`.peaks`.
__all__ = [
    'CSV_DIGITS', 'CSV_NAME', 'FIGURE_DPI', 'FIGURE_SIZE', 'GRIPPER_PLOT', 'SUMMARY_JSON',
    'SUMMARY_MD', 'CsvColumns', 'CsvWriter', 'JointPeaks', 'LoadReport', 'Summary',
    'joint_plot_name', 'units', 'write_plots', 'write_summary',
]

#: Significant digits in the CSV.
CSV_DIGITS = 10
#: Figure size (inches) and resolution of the PNG plots.
FIGURE_SIZE = (10.0, 7.5)
#: Fixed margins (fractions of the figure) instead of ``tight_layout``, which lays every tick
#: label out once more before the figure is drawn (a fifth of the plots' CPU time): room for
#: tick labels of 7 characters and the axis label on the left, the title on top.
FIGURE_MARGINS = {'left': 0.09, 'right': 0.98, 'bottom': 0.07, 'top': 0.93, 'hspace': 0.12}
FIGURE_DPI = 100

SUMMARY_JSON = 'summary.json'
SUMMARY_MD = 'summary.md'
CSV_NAME = 'loads.csv'
GRIPPER_PLOT = 'gripper.png'


def joint_plot_name(token: str) -> str:
    """
    Return the plot file of a joint, named by its topic-name token (``model.names``).

    So that no joint name can make a path (``/``, ``..``) or an unusual file name.
    """
    return f'joint_{token}.png'


def _plain(text: str) -> str:
    """``text`` for a matplotlib label: ``$`` escaped, so a name is never read as mathtext."""
    return text.replace('$', r'\$')


def units(joint_type: JointType) -> tuple[str, str, str, str]:
    """Units of ``(q, qd, qdd, effort)`` for a joint type."""
    if joint_type is JointType.REVOLUTE:
        return 'rad', 'rad/s', 'rad/s^2', 'N m'
    return 'm', 'm/s', 'm/s^2', 'N'


@dataclass
class JointPeaks:
    name: str
    type: str  # noqa: A003 - the joint type, as the description names it
    peak_force: Peak
    peak_moment: Peak
    peak_effort: Peak


@dataclass
class Summary:
    """The report of one motion (written as ``summary.json`` and ``summary.md``)."""

    tool: str
    source: str
    robot: str
    samples: int
    duration_s: float
    start_stamp_ns: int
    wrench_frame: str
    settings: dict[str, Any]
    peak_speed: Peak
    peak_acceleration: Peak
    joints: list[JointPeaks]
    notes: dict[str, Any] = field(default_factory=dict)
    time_origin: str = 'the first sample'
    #: Drive duty per joint (:class:`~manip_kinematics.tools.report.duty.JointDuty` as dicts;
    #: empty where not computed) and the effort limits' source.
    duty: list[dict[str, Any]] = field(default_factory=list)
    duty_limits: str = ''

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)

    def to_json(self) -> str:
        return json.dumps(self.to_dict(), indent=2, sort_keys=False, default=_json_default) + '\n'

    def to_markdown(self) -> str:
        def fmt(peak: Peak) -> str:
            return f'{peak.value:.6g} {peak.unit} at {peak.time_s:.4f} s'

        lines = [
            f'# Loads report: {self.robot}',
            '',
            f'- source: `{self.source}` ({self.tool})',
            f'- samples: {self.samples}, duration {self.duration_s:.4f} s, '
            f'first stamp {self.start_stamp_ns} ns',
            '- settings: ' + ', '.join(f'{k} = {v}' for k, v in self.settings.items()),
        ]
        for key, value in self.notes.items():
            if isinstance(value, dict):
                value = ', '.join(
                    f'{k} = {v:.6g}' if isinstance(v, float) else f'{k} = {v}'
                    for k, v in value.items()
                )
            elif isinstance(value, list):
                value = '; '.join(str(v) for v in value)
            lines.append(f'- {key}: {value}')
        lines += [
            '',
            f'Times are seconds from {self.time_origin}. '
            '|F|, |M|: reaction force and moment on link i',
            'by link i-1 at joint i (moment about the joint origin). Effort: the component along',
            'the joint axis, with its sign, at the largest |effort|.',
            '',
            '## Gripper',
            '',
            '| quantity | peak | time |',
            '|---|---|---|',
            f'| speed \\|v_M\\| | {self.peak_speed.value:.6g} {self.peak_speed.unit} | '
            f'{self.peak_speed.time_s:.4f} s |',
            f'| acceleration \\|a_M\\| | {self.peak_acceleration.value:.6g} '
            f'{self.peak_acceleration.unit} | {self.peak_acceleration.time_s:.4f} s |',
            '',
            '## Joints',
            '',
            '| joint | type | peak \\|F\\| | peak \\|M\\| | peak effort |',
            '|---|---|---|---|---|',
        ]
        for j in self.joints:
            lines.append(
                f'| {j.name} | {j.type} | {fmt(j.peak_force)} | {fmt(j.peak_moment)} | '
                f'{fmt(j.peak_effort)} |'
            )
        if self.duty:
            lines += self._duty_markdown()
        return '\n'.join(lines) + '\n'

    def _duty_markdown(self) -> list[str]:
        def number(value: Any) -> str:
            return '-' if value is None else f'{value:.6g}'

        fraction = self.duty[0]['limit_fraction']
        lines = [
            '',
            '## Drive duty',
            '',
            'Efforts in N m (revolute) or N (prismatic), speeds in rad/s or m/s; forces N, '
            'moments N m.',
            'Axial/radial: the reaction force along / across the joint axis; tilting: the '
            'reaction moment across it.',
            f'Effort limits: {self.duty_limits}.',
            '',
            '| joint | peak \\|effort\\| | rms | cubic mean | speed-weighted cubic mean | '
            f'mean \\|speed\\| | limit | time above {fraction:g} x limit [s] | '
            'peak axial F | peak radial F | peak tilting M |',
            '|---|---|---|---|---|---|---|---|---|---|---|',
        ]
        for d in self.duty:
            values = [d['peak_effort'], d['rms_effort'], d['cubic_mean_effort'],
                      d['speed_weighted_cubic_mean_effort'], d['mean_abs_speed'],
                      d['effort_limit'], d['time_above_limit_s'], d['peak_axial_force'],
                      d['peak_radial_force'], d['peak_tilting_moment']]
            lines.append(f"| {d['joint']} | " + ' | '.join(map(number, values)) + ' |')
        return lines


def _json_default(value: Any) -> Any:
    if isinstance(value, (np.integer,)):
        return int(value)
    if isinstance(value, (np.floating,)):
        return float(value)
    raise TypeError(f'not JSON serialisable: {value!r}')


@dataclass(frozen=True)
class CsvColumns:
    """
    The vectors of ``N`` samples written besides :class:`LoadSeries`.

    The joint state (``qdd`` may be ``None`` when unknown, e.g. from a recording of outputs),
    the gripper motion in base axes and the reaction wrenches ``(N, n, 3)`` in the wrench
    frame's axes.
    """

    q: FloatArray
    qd: FloatArray
    qdd: FloatArray | None
    velocity: FloatArray
    omega: FloatArray
    acceleration: FloatArray
    epsilon: FloatArray
    force: FloatArray
    moment: FloatArray

    @staticmethod
    def of(
        outputs: Outputs,
        wrench_frame: WrenchFrame,
        q: FloatArray,
        qd: FloatArray,
        qdd: FloatArray | None,
    ) -> CsvColumns:
        g = outputs.gripper
        force, moment = wrench_arrays(outputs, wrench_frame)
        return CsvColumns(
            q, qd, qdd, g.velocity, g.omega, g.acceleration, g.epsilon, force, moment
        )


class CsvWriter:
    """
    The CSV: one row per sample; the header gives each column's unit.

    Time, joint state, gripper motion (base axes), reactions (in the wrench frame's axes),
    magnitudes and efforts.
    """

    def __init__(self, stream: TextIO, robot: Robot, with_qdd: bool = True) -> None:
        self.stream = stream
        self.robot = robot
        self.with_qdd = with_qdd
        header = ['time [s]', 'stamp [ns]']
        for j in robot.joints:
            uq, uqd, uqdd, _ = units(j.type)
            header += [f'{j.name}.q [{uq}]', f'{j.name}.qd [{uqd}]'] + (
                [f'{j.name}.qdd [{uqdd}]'] if with_qdd else []
            )
        for name, unit in (
            ('v', 'm/s'),
            ('omega', 'rad/s'),
            ('a', 'm/s^2'),
            ('epsilon', 'rad/s^2'),
        ):
            header += [f'gripper.{name}_{axis} [{unit}]' for axis in 'xyz']
        header += ['gripper.speed [m/s]', 'gripper.acceleration [m/s^2]']
        for j in robot.joints:
            effort_unit = units(j.type)[3]
            header += [f'{j.name}.F_{axis} [N]' for axis in 'xyz']
            header += [f'{j.name}.M_{axis} [N m]' for axis in 'xyz']
            header += [
                f'{j.name}.|F| [N]',
                f'{j.name}.|M| [N m]',
                f'{j.name}.effort [{effort_unit}]',
            ]
        self.columns = header
        stream.write(','.join(header) + '\n')

    def write(self, series: LoadSeries, data: CsvColumns) -> None:
        n = self.robot.dof
        state = [data.q, data.qd] + ([data.qdd] if self.with_qdd and data.qdd is not None else [])
        joint_state = np.stack(state, axis=2).reshape(-1, len(state) * n)
        per_joint = np.concatenate(
            [
                data.force,
                data.moment,
                series.force[:, :, None],
                series.moment[:, :, None],
                series.effort[:, :, None],
            ],
            axis=2,
        ).reshape(-1, 9 * n)
        values = np.column_stack(
            [
                joint_state,
                data.velocity,
                data.omega,
                data.acceleration,
                data.epsilon,
                series.speed,
                series.acceleration,
                per_joint,
            ]
        )
        row = '%.9f,%d,' + ','.join([f'%.{CSV_DIGITS}g'] * values.shape[1])
        lines = [
            row % (t, stamp, *v)
            for t, stamp, v in zip(series.t.tolist(), series.time_ns.tolist(), values.tolist())
        ]
        if lines:
            self.stream.write('\n'.join(lines) + '\n')


class LoadReport:
    """Streams chunks of a motion into peaks, plot envelopes and (optionally) the CSV."""

    def __init__(
        self, robot: Robot, expected_samples: int, wrench_frame: WrenchFrame = WrenchFrame.LINK,
        csv: TextIO | None = None, csv_qdd: bool = True,
    ) -> None:
        self.robot = robot
        self.wrench_frame = wrench_frame
        columns = 2 + 3 * robot.dof
        self.peaks = PeakTracker(columns)
        self.envelope = Envelope(expected_samples, columns)
        self.csv = CsvWriter(csv, robot, csv_qdd) if csv is not None else None
        self.samples = 0
        self.first_ns: int | None = None
        self.first_t = 0.0
        self.last_t = 0.0

    def add(self, series: LoadSeries, columns: CsvColumns | None = None) -> None:
        """Add a chunk; ``columns`` is needed only when writing the CSV."""
        if len(series.t) == 0:
            return
        if self.first_ns is None:
            self.first_ns = int(series.time_ns[0])
        self.peaks.update(series)
        self.envelope.add(series.t, series.columns())
        if self.csv is not None:
            assert columns is not None
            self.csv.write(series, columns)
        if self.samples == 0:
            self.first_t = float(series.t[0])
        self.samples += len(series.t)
        self.last_t = float(series.t[-1])

    def summary(
        self, tool: str, source: str, settings: dict[str, Any], notes: dict[str, Any] | None = None
    ) -> Summary:
        n = self.robot.dof
        joints = []
        for i, j in enumerate(self.robot.joints):
            effort_unit = units(j.type)[3]
            joints.append(
                JointPeaks(
                    j.name,
                    j.type.value,
                    self.peaks.peak(2 + i, 'N'),
                    self.peaks.peak(2 + n + i, 'N m'),
                    self.peaks.peak(2 + 2 * n + i, effort_unit),
                )
            )
        return Summary(
            tool=tool,
            source=source,
            robot=self.robot.name,
            samples=self.samples,
            duration_s=self.last_t - self.first_t,
            start_stamp_ns=self.first_ns or 0,
            wrench_frame=self.wrench_frame.value,
            settings=settings,
            peak_speed=self.peaks.peak(0, 'm/s'),
            peak_acceleration=self.peaks.peak(1, 'm/s^2'),
            joints=joints,
            notes=notes or {},
        )


def write_summary(summary: Summary, out_dir: Path) -> None:
    (out_dir / SUMMARY_JSON).write_text(summary.to_json(), encoding='utf-8')
    (out_dir / SUMMARY_MD).write_text(summary.to_markdown(), encoding='utf-8')


#: zlib level of the PNG files: 1 writes them in half the time of matplotlib's 6, ~15 % larger
#: (plots of lines on white compress well either way).
PNG_COMPRESSION = 1


class _Panel:
    """
    One axes of a figure: a curve, its peak's dot and label, re-aimed at each quantity.

    Made once per figure and filled by :meth:`show` for every plot of that layout (the figure,
    its axes and their ticks are built once, not once per joint).
    """

    def __init__(self, axis: Any, color: str, markers: Sequence[float]) -> None:
        self.axis = axis
        (self.curve,) = axis.plot([], [], color=color, linewidth=0.9)
        (self.dot,) = axis.plot([], [], 'o', color='crimson', markersize=6)
        self.label = axis.annotate(
            '', (0.0, 0.0), textcoords='offset points', xytext=(8, -4), fontsize=9,
            color='crimson',
            bbox={'boxstyle': 'round,pad=0.2', 'fc': 'white', 'ec': 'crimson', 'alpha': 0.8},
        )
        for marker in markers:
            axis.axvline(marker, color='grey', linestyle=':', linewidth=0.7)
        axis.grid(True, alpha=0.3)

    def show(self, times: FloatArray, values: FloatArray, peak: Peak, label: str,
             unit: str) -> None:
        """Draw ``values`` against ``times`` with ``peak`` marked and labelled."""
        self.curve.set_data(times, values)
        marked = peak.sample >= 0
        self.dot.set_data([peak.time_s] if marked else [], [peak.value] if marked else [])
        self.label.set_visible(marked)
        if marked:
            near_right = times.size and peak.time_s > times[0] + 0.75 * (times[-1] - times[0])
            self.label.set_text(f'peak {peak.value:.4g} {unit}\nat {peak.time_s:.3f} s')
            self.label.xy = (peak.time_s, peak.value)
            self.label.xyann = (-8, -4) if near_right else (8, -4)
            self.label.set_horizontalalignment('right' if near_right else 'left')
            self.label.set_verticalalignment('top' if peak.value >= 0 else 'bottom')
        self.axis.set_ylabel(f'{label} [{unit}]')
        self.axis.relim()
        self.axis.autoscale_view()


def write_plots(
    report: LoadReport, summary: Summary, out_dir: Path, markers: Sequence[float] = ()
) -> list[Path]:
    """
    Write ``gripper.png`` and a ``joint_<name>.png`` per joint.

    Speed and acceleration against time, and per joint |F|, |M| and effort, axes with units,
    each peak marked and labelled. ``markers``: times (s) drawn as dotted vertical lines
    (trajectory points). Each curve is the min/max envelope of its samples
    (:class:`~manip_kinematics.tools.report.peaks.Envelope`: at most ``2 PLOT_POINTS`` points,
    the smallest and the largest sample of each block at their own times, so every peak is
    drawn); the joints' figures are one figure re-filled for each joint.
    """
    matplotlib = require('matplotlib')
    matplotlib.use('Agg', force=True)
    pyplot = require('matplotlib.pyplot')
    times, values = report.envelope.curves()
    n = report.robot.dof
    written = []

    def save(figure: Any, name: str) -> None:
        path = out_dir / name
        figure.savefig(path, dpi=FIGURE_DPI, pil_kwargs={'compress_level': PNG_COMPRESSION})
        written.append(path)

    figure, axes = pyplot.subplots(2, 1, sharex=True, figsize=FIGURE_SIZE)
    figure.subplots_adjust(**FIGURE_MARGINS)
    speed, acceleration = (_Panel(a, c, markers) for a, c in zip(axes, ('tab:blue', 'tab:orange')))
    speed.show(times[:, 0], values[:, 0], summary.peak_speed, 'gripper speed |v_M|', 'm/s')
    acceleration.show(times[:, 1], values[:, 1], summary.peak_acceleration,
                      'gripper acceleration |a_M|', 'm/s^2')
    axes[1].set_xlabel('time [s]')
    figure.suptitle(_plain(f'{summary.robot}: gripper centre M'))
    save(figure, GRIPPER_PLOT)
    pyplot.close(figure)

    tokens = topic_tokens([joint.name for joint in summary.joints])
    figure, axes = pyplot.subplots(3, 1, sharex=True, figsize=FIGURE_SIZE)
    figure.subplots_adjust(**FIGURE_MARGINS)
    force, moment, effort = (_Panel(a, c, markers)
                             for a, c in zip(axes, ('tab:green', 'tab:purple', 'tab:brown')))
    axes[2].axhline(0.0, color='black', linewidth=0.5)
    axes[2].set_xlabel('time [s]')
    title = figure.suptitle('')
    for i, joint in enumerate(summary.joints):
        force.show(times[:, 2 + i], values[:, 2 + i], joint.peak_force, '|F|', 'N')
        moment.show(times[:, 2 + n + i], values[:, 2 + n + i], joint.peak_moment, '|M|', 'N m')
        effort.show(times[:, 2 + 2 * n + i], values[:, 2 + 2 * n + i], joint.peak_effort,
                    'effort', joint.peak_effort.unit)
        title.set_text(_plain(f'{summary.robot}: reaction at joint {joint.name} ({joint.type}), '
                              f'on link {report.robot.joints[i].link.name}'))
        save(figure, joint_plot_name(tokens[i]))
    pyplot.close(figure)
    return written
