"""
``process_bag``: a recorded JointState rosbag2 to the node's outputs, a CSV.

A peak-load report and plots, offline.

    process_bag INPUT_BAG_DIR -o OUT_DIR [--topic /joint_states] [--description NAME_OR_PATH]
                [--wrench-frame link|base] [--differentiator savgol|central] [--window N]
                [--order P] [--chunk N] [--max-abs-position X] [--max-abs-velocity V]
                [--no-plots] [--no-csv] [--quiet] [--force] [--frame-prefix PREFIX]
                [--tool-wrench FX FY FZ TX TY TZ [--tool-wrench-frame F] | --tool-wrench-topic T]
    process_bag --report-only OUTPUTS_BAG_DIR -o OUT_DIR [--description ...] [--namespace /]
    process_bag --from-parquet OUT_DIR/outputs.parquet --time-window START END -o WINDOW_DIR
                [--description ...] [--frame-prefix PREFIX]

The whole series is known, so the derivatives are *non-causal*
(:func:`manip_kinematics.stream.estimation.smooth_derivatives`): ``savgol`` fits a polynomial of
order ``P`` to the ``N`` samples centred on each sample (exact for polynomials of order <= P);
``central`` is second-order central differences. Where the messages carry velocities, ``qd`` is the
measured velocity and ``qdd = d qd / dt``; otherwise ``qd = dq/dt`` and ``qdd = d2q/dt2``. The time
of a sample is its header stamp (the bag time when the stamp is 0), as in the live node.

A sample the live node would reject (its rules, joint_state_broadcaster NaN = absent velocity:
``docs/offline.md``; non-finite, or above ``--max-abs-position`` /
``--max-abs-velocity``) is skipped, counted and located in the summary, and the run goes on.
The bag is read in chunks of ``--chunk`` samples; each chunk is differentiated together with
``halo`` neighbouring samples on each side (``window`` for savgol, 4 for central), more than the
estimator's reach, so the result does not depend on the chunk size. Output (in OUT_DIR, written
into a temporary directory next to it and renamed at the end; removed on failure):

- ``outputs_bag/``: MCAP rosbag2 of every output topic (``output_topics``), input stamps as header
  stamps and the input bag times as bag timestamps;
- ``loads.csv``, ``summary.md``, ``summary.json``, ``gripper.png``, ``joint_<token>.png``, and
  the manifest ``.manip_kinematics-output`` (what ``--force`` may replace later).

``--report-only`` reads a bag of the node's *outputs* (e.g. made by ``record_outputs``) and writes
the report, CSV and plots from the recorded values (:func:`report_from_outputs_bag`).
``--from-parquet`` writes ``WINDOW_DIR/outputs_bag/`` for the samples between ``START`` and
``END`` seconds of an earlier run's Parquet file, the messages that run's bag has for them
(:func:`window_from_parquet`, :mod:`manip_kinematics.tools.parquet_window`).
"""

from __future__ import annotations

import argparse
from collections.abc import Iterator, Sequence
from contextlib import ExitStack
from dataclasses import dataclass
import math
from pathlib import Path
import sys
from typing import Any

from manip_kinematics.arrays import FloatArray
from manip_kinematics.compiled.kernel import make_computer, PREFER_CHOICES
from manip_kinematics.errors import Problem
from manip_kinematics.method.dynamics import DynamicsModel
from manip_kinematics.method.external import ChainFrames
from manip_kinematics.method.observer import (
    CalibratingDetector,
    ContactThresholds,
    DEFAULT_GAIN,
    DEFAULT_RELEASE_RATIO,
    DEFAULT_THRESHOLD_FACTOR,
    MomentumObserver,
    observe,
    ObserverConfig,
    ObserverSample,
)
from manip_kinematics.method.outputs import compute_outputs, make_workspace, Outputs, WrenchFrame
from manip_kinematics.model.description import EffortMeaning, load_description, Robot
from manip_kinematics.stream.estimation import KALMAN_HALO, OFFLINE_METHODS, smooth_derivatives
from manip_kinematics.stream.joint_stream import StreamConfig
from manip_kinematics.timestamps import NS_PER_S
from manip_kinematics.tools.bag.common import (
    BagError,
    DEFAULT_CHUNK,
    DEFAULT_DESCRIPTION,
    IntArray,
    JointSamples,
    ReadStats,
)
from manip_kinematics.tools.bag.reader import JointStateBag
from manip_kinematics.tools.bag.writer import OutputBagWriter, RawBagWriter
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
from manip_kinematics.tools.external_estimate import (
    add_effort_meaning_argument,
    ContactWriter,
    drive_model,
    effort_meaning_option,
    observer_torques,
)
from manip_kinematics.tools.external_io import (
    add_tool_wrench_arguments,
    OfflineExternal,
    ToolWrenchOptions,
)
from manip_kinematics.tools.parquet_output import file_metadata, PARQUET_NAME, ParquetOutputWriter
from manip_kinematics.tools.parquet_window import WindowBag, write_window_bag
from manip_kinematics.tools.report.duty import (
    DEFAULT_LIMIT_FRACTION,
    DutyTracker,
    effort_limits_from_urdf,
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
from manip_kinematics.tools.report.recorded import (
    report_from_outputs_bag as report_from_outputs_bag,
)
import numpy as np

DEFAULT_TOPIC = '/joint_states'
DEFAULT_METHOD = 'savgol'
DEFAULT_WINDOW = 15
DEFAULT_ORDER = 3
#: Halo of a central-difference chunk: d2x/dt2 at the ends uses 4 samples (edge_order=2, twice).
CENTRAL_HALO = 4
OUTPUT_BAG = 'outputs_bag'
#: What ``--format`` writes: the Parquet file for analysis, the MCAP bag for replay, or both.
FORMATS = ('parquet', 'bag', 'both')
#: Both by default: the bag is what RViz, Foxglove and ``ros2 bag play`` replay after a single
#: recording (and what this tool wrote before ``--format``), the Parquet file is what analysis
#: reads. process_fleet, where throughput and size matter, writes Parquet only by default.
DEFAULT_FORMAT = 'both'


@dataclass(frozen=True)
class Differentiator:
    """Which non-causal derivative estimator, with its window and polynomial order."""

    method: str = DEFAULT_METHOD
    window: int = DEFAULT_WINDOW
    order: int = DEFAULT_ORDER

    def problems(self) -> list[Problem]:
        """Return what is wrong with these settings, each under its option's name."""
        found = []
        if self.method not in OFFLINE_METHODS:
            found.append(Problem('differentiator', f"must be one of {', '.join(OFFLINE_METHODS)}, "
                                 f'got {self.method!r}'))
        elif self.method == 'savgol':
            if self.order < 2:
                found.append(Problem('order', f'must be >= 2 for savgol, got {self.order}'))
            if self.window % 2 == 0 or self.window <= self.order:
                found.append(Problem(
                    'window', f'must be odd and > --order = {self.order}, got {self.window}'))
        return found

    @property
    def halo(self) -> int:
        """Return the neighbours each side a chunk needs (>= the estimator's reach)."""
        return {'savgol': self.window, 'kalman': KALMAN_HALO}.get(self.method, CENTRAL_HALO)

    def derivatives(
        self, t: FloatArray, position: FloatArray, velocity: FloatArray | None
    ) -> tuple[FloatArray, FloatArray]:
        """
        ``(qd, qdd)``: measured ``qd`` and ``d qd/dt``, or ``dq/dt`` and ``d2q/dt2``.

        Sample by sample and joint by joint: where ``velocity`` is NaN (not measured, the
        broadcaster's mark) ``qd``, ``qdd`` come from positions, and ``d qd/dt`` of a measured
        neighbour takes that ``dq/dt`` in the NaN's place.
        """
        try:
            if velocity is not None:
                absent = np.isnan(velocity)
                if not absent.any():
                    return (
                        velocity,
                        smooth_derivatives(t, velocity, self.method, self.window, self.order)[0],
                    )
                qd_p, qdd_p = smooth_derivatives(t, position, self.method, self.window, self.order)
                qd = np.where(absent, qd_p, velocity)
                qdd = smooth_derivatives(t, qd, self.method, self.window, self.order)[0]
                return qd, np.where(absent, qdd_p, qdd)
            return smooth_derivatives(t, position, self.method, self.window, self.order)
        except ValueError as error:
            raise ToolError(f'differentiator {self.method!r}: {error}') from None


@dataclass(frozen=True)
class Processed:
    """One chunk, differentiated: times ``t`` (s from the first sample) and joint state."""

    samples: JointSamples
    t: FloatArray
    qd: FloatArray
    qdd: FloatArray


def differentiate_chunks(
    chunks: Iterator[JointSamples], differentiator: Differentiator, first_ns: list[int]
) -> Iterator[Processed]:
    """
    Differentiate a chunked series so that each sample's result equals that of the whole series.

    Each sample is emitted once ``halo`` later samples are buffered; the computation runs over the
    buffer, which also keeps up to ``halo`` already-emitted samples in front. ``first_ns[0]`` is
    set to the first time (the origin of ``t``).
    """
    halo = differentiator.halo
    buffer: JointSamples | None = None
    context = 0  # leading samples of the buffer already emitted

    def compute(buf: JointSamples, start: int, stop: int) -> Processed:
        t = (buf.time_ns - first_ns[0]).astype(np.float64) / NS_PER_S
        qd, qdd = differentiator.derivatives(t, buf.position, buf.velocity)
        part = _slice(buf, start, stop)
        return Processed(part, t[start:stop], np.array(qd[start:stop]), np.array(qdd[start:stop]))

    for chunk in chunks:
        if not first_ns:
            first_ns.append(int(chunk.time_ns[0]))
        buffer = chunk if buffer is None else _concat(buffer, chunk)
        ready = len(buffer) - context - halo
        if ready <= 0:
            continue
        yield compute(buffer, context, context + ready)
        keep_from = max(0, context + ready - halo)
        buffer = _slice(buffer, keep_from, len(buffer))
        context = context + ready - keep_from
    if buffer is not None and len(buffer) > context:
        yield compute(buffer, context, len(buffer))


def _finite_outputs_only(
    robot: Robot, part: Processed, outputs: Outputs, series: Any, stats: ReadStats,
    frames: ChainFrames | None = None,
) -> tuple[Processed, Outputs, Any, ChainFrames | None]:
    """
    Return ``part``, its outputs, series and frames without the samples of non-finite outputs.

    They are counted as ``non_finite_output`` and noted with their stamps; the node withholds
    such outputs.
    """
    finite = np.isfinite(series.columns()).all(axis=1)
    if finite.all():
        return part, outputs, series, frames
    stats.skipped['non_finite_output'] = stats.skipped.get('non_finite_output', 0) + int(
        (~finite).sum()
    )
    for row in np.flatnonzero(~finite):
        stats.note(
            None,
            int(part.samples.time_ns[row]),
            'non_finite_output',
            'outputs not finite, withheld',
        )
    keep = np.flatnonzero(finite)
    s = part.samples
    samples = JointSamples(
        s.time_ns[keep],
        s.bag_ns[keep],
        s.position[keep],
        None if s.velocity is None else s.velocity[keep],
        None if s.effort is None else s.effort[keep],
    )
    part = Processed(samples, part.t[keep], part.qd[keep], part.qdd[keep])
    outputs = compute_outputs(robot, samples.position, part.qd, part.qdd)
    kept = None if frames is None else ChainFrames(frames.link[keep], frames.gripper[keep])
    return part, outputs, load_series(outputs, part.t, samples.time_ns), kept


def _slice(s: JointSamples, start: int, stop: int) -> JointSamples:
    return JointSamples(s.time_ns[start:stop], s.bag_ns[start:stop], s.position[start:stop],
                        None if s.velocity is None else s.velocity[start:stop],
                        None if s.effort is None else s.effort[start:stop])


def _concat(a: JointSamples, b: JointSamples) -> JointSamples:
    velocity = None
    if a.velocity is not None or b.velocity is not None:  # None: no velocity measured, NaN
        velocity = np.concatenate([np.full(s.position.shape, np.nan) if s.velocity is None
                                   else s.velocity for s in (a, b)])
    effort = None
    if a.effort is not None and b.effort is not None:  # a reader made with efforts=True
        effort = np.concatenate([a.effort, b.effort])
    return JointSamples(
        np.concatenate([a.time_ns, b.time_ns]),
        np.concatenate([a.bag_ns, b.bag_ns]),
        np.concatenate([a.position, b.position]),
        velocity,
        effort,
    )


DEFAULT_CALIBRATION_S = 2.0
"""Free motion at the start of a recording whose residuals set the contact thresholds, s."""


@dataclass(frozen=True)
class ContactOptions:
    """
    Collision detection offline: the momentum observer on the measured efforts (docs/contact.md).

    ``gain``: ``K_O`` (1/s), one for every joint or one per joint; ``threshold``: ``high`` per
    joint (N m or N; one for every joint, or one per joint; ``low = high / 2``), or ``()`` to set
    them from the first ``calibration`` s of the recording (``high = max(factor * rms(r),
    floor)``), which must then be free of contact.
    """

    gain: tuple[float, ...] = (DEFAULT_GAIN,)
    threshold: tuple[float, ...] = ()
    calibration: float = DEFAULT_CALIBRATION_S
    factor: float = DEFAULT_THRESHOLD_FACTOR
    floor: float = 0.0

    @staticmethod
    def _each(values: tuple[float, ...], dof: int) -> tuple[float, ...]:
        return values * dof if len(values) == 1 else values

    def config(self, dof: int) -> ObserverConfig:
        """Return the observer's parameters for ``dof`` joints."""
        return ObserverConfig(self._each(self.gain, dof))

    def thresholds(self, dof: int) -> ContactThresholds | None:
        """Return the thresholds given by hand, or ``None`` (set from the calibration)."""
        if not self.threshold:
            return None
        high = self._each(self.threshold, dof)
        return ContactThresholds(high, tuple(DEFAULT_RELEASE_RATIO * h for h in high))

    def problems(self, dof: int) -> list[Problem]:
        """Return what is wrong, each under its option's name (``observer_gain[2]``)."""
        found = self.config(dof).problems(dof, prefix='observer_')
        found = [p for p in found if not p.path.startswith('observer_reset_gap')]
        given = self.thresholds(dof)
        if given is not None:
            found += [Problem(p.path.replace('contact_high', 'contact_threshold'), p.message)
                      for p in given.problems(dof, prefix='contact_')
                      if not p.path.startswith('contact_low')]  # low = high / 2
        elif not (math.isfinite(self.calibration) and self.calibration > 0.0):
            found.append(Problem('contact_calibration', f'must be > 0 s, got {self.calibration}'))
        if not (math.isfinite(self.factor) and self.factor > 0.0):
            found.append(Problem('contact_factor', f'must be > 0, got {self.factor}'))
        if not (math.isfinite(self.floor) and self.floor >= 0.0):
            found.append(Problem('contact_floor', f'must be >= 0, got {self.floor}'))
        return found


class OfflineContact:
    """
    The observer and the detector over a recording, chunk by chunk, and its contact intervals.

    The efforts are the samples' own (the one read pass), made joint torques as the drives say
    (``effort_meaning``, else the description's: a current times ``sign k_t G``, a
    gravity-compensated effort plus ``g(q)``) less the drive model's friction and offset, as the
    node feeds its observer (:func:`observer_torques`); a sample without a finite effort for
    every joint stops the observer's joints until the next one, and with ``effort_meaning``
    ``none`` no effort is read. Without
    thresholds by hand, the first ``calibration`` seconds set them and see no contact. With a
    ``bag`` (the outputs bag), ``joint_external_torques``, ``gripper/contact`` and
    ``contact/<joint>`` go into it (:class:`ContactWriter`).
    """

    def __init__(self, robot: Robot, options: ContactOptions, bag: RawBagWriter | None = None,
                 frame_prefix: str = '', effort_meaning: EffortMeaning | None = None) -> None:
        self.robot, self.options = robot, options
        self.writer = (ContactWriter(bag, robot, frame_prefix=frame_prefix)
                       if bag is not None else None)
        self.drives = drive_model(robot, effort_meaning)
        # the momentum holds the drives' armature, as the node's observer (p = (M + I_a) qd)
        self.observer = MomentumObserver(DynamicsModel.build(robot), options.config(robot.dof),
                                         self.drives.armature)
        self.detector = CalibratingDetector(robot.dof, options.thresholds(robot.dof),
                                            options.calibration, options.factor,
                                            floor=options.floor)
        self._first_ns: int | None = None
        self._open: tuple[int, int, set[int]] | None = None  # first, last stamp, joints
        self.intervals: list[tuple[int, int, set[int]]] = []

    def add(self, time_ns: IntArray, q: FloatArray, qd: FloatArray,
            bag_ns: IntArray | None = None, effort: FloatArray | None = None) -> None:
        """
        Run the observer over one chunk's samples and the detector over its answers.

        ``effort``: the samples' reported efforts ``(N, n)`` (NaN where not measured; ``None``:
        none). And write them into the outputs bag (``bag_ns``: the input's bag times), when
        there is one.
        """
        torques = np.full(q.shape, np.nan)
        found = np.zeros(len(time_ns), dtype=bool)
        if effort is not None and self.drives.reads_efforts:
            found = np.asarray(np.isfinite(effort).all(axis=1), dtype=np.bool_)
            if found.any():
                torques[found] = observer_torques(self.robot, self.drives, effort[found],
                                                  q[found], qd[found])
        trace = observe(self.observer, time_ns, q, qd, torques)
        if self._first_ns is None:
            self._first_ns = int(time_ns[0])
        contact = np.zeros(len(time_ns), dtype=bool)
        exceeding = np.zeros((len(time_ns), self.robot.dof), dtype=bool)
        for k, stamp in enumerate(trace.stamps.tolist()):
            result = self.detector.push(ObserverSample(
                stamp, trace.external_torque[k], trace.running[k], trace.restarts[k]))
            if result is not None:
                contact[k], exceeding[k] = result.contact, result.exceeding
            if result is not None and result.contact:
                joints = set(np.flatnonzero(result.exceeding).tolist())
                if self._open is None:
                    self._open = (stamp, stamp, joints)
                else:
                    self._open = (self._open[0], stamp, self._open[2] | joints)
            elif self._open is not None:
                self.intervals.append(self._open)
                self._open = None
        if self.writer is not None:
            self.writer.write(time_ns, time_ns if bag_ns is None else bag_ns, q, qd,
                              trace.external_torque, found & trace.running.all(axis=1),
                              contact, exceeding)

    def notes(self) -> dict[str, Any]:
        """Return the summary's notes: the estimator, the thresholds, the contact intervals."""
        self.detector.finish()
        if self._open is not None:
            self.intervals.append(self._open)
            self._open = None
        origin = self._first_ns or 0
        names = self.robot.joint_names
        shown = [
            f'{(first - origin) / NS_PER_S:.3f}-{(last - origin) / NS_PER_S:.3f} s '
            f'(stamps {first}-{last} ns): ' + ', '.join(names[j] for j in sorted(joints))
            for first, last, joints in self.intervals
        ]
        detector = self.detector.detector
        high = detector.thresholds.high if detector is not None else ()
        source = ('given' if self.options.threshold else
                  f'{self.options.factor:g} x rms of the first {self.options.calibration:g} s'
                  + (f', at least {self.options.floor:g}' if self.options.floor > 0.0 else ''))
        return {
            'external estimator': 'momentum_observer (K_O '
                                  + ', '.join(f'{k:g}' for k in self.observer.gain) + ' 1/s)',
            'contact thresholds': ', '.join(f'{h:.4g}' for h in high) + f' ({source})',
            'contacts': len(self.intervals),
            'contact intervals': shown or ['none'],
            'observer restarts': {c: n for c, n in self.observer.restarts.items() if n},
            'observer samples without efforts (per joint)': self.observer.stopped.tolist(),
            **self._written(),
        }

    def _written(self) -> dict[str, str]:
        if self.writer is None:
            return {}
        return {'contact topics written (samples; with joint_external_torques)':
                f'{self.writer.samples}; {self.writer.torques}'}


def process_bag(
    bag: Path | str,
    out_dir: Path | str,
    *,
    topic: str = DEFAULT_TOPIC,
    description: str = DEFAULT_DESCRIPTION,
    wrench_frame: WrenchFrame = WrenchFrame.LINK,
    differentiator: Differentiator = Differentiator(),
    chunk: int = DEFAULT_CHUNK,
    plots: bool = True,
    csv: bool = False,
    progress: bool = True,
    force: bool = False,
    limits: StreamConfig = StreamConfig(),
    tool_wrench: ToolWrenchOptions | None = None,
    frame_prefix: str = '',
    contact: ContactOptions | None = None,
    effort_meaning: EffortMeaning | None = None,
    output_format: str = DEFAULT_FORMAT,
    effort_limits: Path | str | None = None,
    limit_fraction: float = DEFAULT_LIMIT_FRACTION,
    kernel: str = 'auto',
) -> Summary:
    """
    Process a JointState bag into ``out_dir`` (module doc); returns the summary.

    ``output_format``: one of :data:`FORMATS` (``outputs_bag/``, ``outputs.parquet`` or both);
    ``csv``: also write ``loads.csv`` (for spreadsheets);
    ``kernel``: the batch path: ``auto`` (the compiled kernel's ``compute_many`` when it is
    built, else numpy), ``compiled`` or ``numpy`` (the two are held equal by the tests);
    ``effort_limits``: a URDF whose ``<limit effort>`` the drive duty's ``time above`` uses
    (``limit_fraction`` of it; the YAML descriptions carry no effort limits);
    ``limits``: the magnitude limits a sample must keep (the node's ``limits.max_abs_*``);
    ``tool_wrench``: a constant wrench on the gripper or a bag topic (tools/external_io.py);
    ``frame_prefix``: prepended to every frame id of the output bag (the node's ``frame_prefix``);
    ``effort_meaning``: what the bag's efforts are (``None``: the description's, docs/drives.md).
    ``contact``: run the momentum observer and collision detection on the measured efforts and
    report the contact intervals in the summary (:class:`ContactOptions`).

    Example: ``process_bag('run1', 'out', description='ur5e', contact=ContactOptions())
    .notes['contact intervals']``.
    """
    problems = differentiator.problems() + (
        [Problem('chunk', f'must be >= 1, got {chunk}')] if chunk < 1 else [])
    if not 0 < limit_fraction <= 1:
        problems.append(Problem('limit_fraction', f'must be in (0, 1], got {limit_fraction:g}'))
    if kernel not in PREFER_CHOICES:
        problems.append(Problem('kernel', f"must be one of {', '.join(PREFER_CHOICES)}, "
                                f'got {kernel!r}'))
    if output_format not in FORMATS:
        problems.append(Problem('format', f"must be one of {', '.join(FORMATS)}, "
                                f'got {output_format!r}'))
    problems += [p for p in limits.problems() if p.path.startswith('max_abs')]
    if problems:
        raise ToolError('; '.join(map(option_problem, problems)))
    robot = load_description(description)
    if contact is not None and contact.problems(robot.dof):
        raise ToolError('; '.join(map(option_problem, contact.problems(robot.dof))))
    if contact is not None and output_format == 'parquet':
        raise ToolError('--contact writes its topics into the outputs bag: use --format bag or '
                        'both with it')
    limits_found = (effort_limits_from_urdf(effort_limits, robot.joint_names)
                    if effort_limits is not None else {})
    duty = DutyTracker(robot, limits_found, limit_fraction)
    workspace = make_workspace(robot)  # the batch path's plan and link bodies, for every chunk
    computer = make_computer(robot, prefer=kernel)
    batch = computer.kernel.outputs_and_frames if computer.kernel is not None else None
    bag, out_dir = Path(bag), Path(out_dir)
    inputs = input_paths(bag, description, *([effort_limits] if effort_limits else []))
    with (
        JointStateBag(bag, topic, robot.joint_names, description, limits, efforts=True) as source,
        staged_directory(out_dir, force, inputs, 'process_bag') as stage,
    ):
        bar = Progress('process_bag', source.message_count, progress)
        first_ns: list[int] = []
        csv_file = (stage / CSV_NAME).open('w', encoding='utf-8', newline='') if csv else None
        try:
            report = LoadReport(robot, source.message_count, wrench_frame, csv_file)
            with ExitStack() as outputs_files:
                writer = (outputs_files.enter_context(OutputBagWriter(
                    stage / OUTPUT_BAG, robot, wrench_frame, frame_prefix=frame_prefix))
                    if output_format != 'parquet' else None)
                external = outputs_files.enter_context(OfflineExternal(
                    bag, source.topic, robot, description, tool_wrench,
                    writer.bag if writer is not None else None, frame_prefix, effort_meaning,
                    efforts_in_samples=True, kernel=computer.kernel))
                contacts = (OfflineContact(robot, contact, writer.bag, frame_prefix,
                                           effort_meaning)
                            if writer is not None and contact is not None else None)
                table = (outputs_files.enter_context(ParquetOutputWriter(
                    stage / PARQUET_NAME, robot,
                    file_metadata(robot, description, 'process_bag', wrench_frame.value, str(bag)),
                    external.estimates)) if output_format != 'bag' else None)
                for part in differentiate_chunks(source.chunks(chunk), differentiator, first_ns):
                    s = part.samples
                    frames: ChainFrames | None = None  # the kernel's, for the external loads
                    if batch is not None:
                        outputs, frames = batch(s.position, part.qd, part.qdd)
                    else:
                        outputs = compute_outputs(workspace, s.position, part.qd, part.qdd)
                    series = load_series(outputs, part.t, s.time_ns)
                    part, outputs, series, frames = _finite_outputs_only(
                        robot, part, outputs, series, source.stats, frames
                    )
                    if len(part.samples) == 0:
                        continue
                    s = part.samples
                    outputs = external.apply(outputs, s.position, part.qd, s.time_ns, s.bag_ns,
                                             part.qdd, s.effort, frames)
                    if external.changes_outputs:
                        series = load_series(outputs, part.t, s.time_ns)
                    if writer is not None:
                        writer.write(outputs, s.position, part.qd, s.time_ns, s.bag_ns)
                    if contacts is not None:
                        contacts.add(s.time_ns, s.position, part.qd, s.bag_ns, s.effort)
                    if table is not None:
                        table.write(outputs, s.position, part.qd, part.qdd, s.time_ns, s.bag_ns,
                                    external.last_estimate)
                    duty.add(part.t, outputs.reactions.effort, part.qd,
                             outputs.reactions.force_local, outputs.reactions.moment_local)
                    report.add(
                        series,
                        (
                            CsvColumns.of(outputs, wrench_frame, s.position, part.qd, part.qdd)
                            if csv
                            else None
                        ),
                    )
                    bar.advance(len(s))
        finally:
            if csv_file is not None:
                csv_file.close()
            bar.close()
        if report.samples == 0:
            stats = source.stats
            skipped = {k: v for k, v in stats.skipped.items() if v}
            raise BagError(
                f'topic {source.topic} in bag {str(bag)!r} has no usable JointState samples: '
                f'{stats.messages} message(s), '
                + (f"skipped {', '.join(f'{v} {k}' for k, v in skipped.items())}"
                   if skipped else 'none skipped')
                + (f" (first: {'; '.join(stats.skipped_at[:3])})" if stats.skipped_at else '')
            )
        stats = source.stats
        settings = {
            'topic': source.topic,
            'description': description,
            'differentiator': differentiator.method,
            'window': differentiator.window if differentiator.method == 'savgol' else '-',
            'order': differentiator.order if differentiator.method == 'savgol' else '-',
            'velocity source': stats.velocity_source,
            'format': output_format,
            'batch path': computer.path,
            'limits': f'|position| <= {limits.max_abs_position:g}, '
                      f'|velocity| <= {limits.max_abs_velocity:g}',
        }
        notes: dict[str, Any] = {
            'messages read': stats.messages,
            'skipped': dict(stats.skipped),
            'zero stamps (bag time used)': stats.zero_stamps,
        }
        if stats.skipped_at:
            notes['skipped samples (first ones)'] = list(stats.skipped_at)
        notes.update(external.notes())
        if contacts is not None:
            notes.update(contacts.notes())
        summary = report.summary('process_bag', str(bag), settings, notes)
        summary.duty = [d.to_dict() for d in duty.result()]
        summary.duty_limits = _limits_text(robot, effort_limits, limits_found)
        write_summary(summary, stage)
        if plots:
            write_plots(report, summary, stage)
    return summary


def window_from_parquet(parquet: Path | str, out_dir: Path | str, start_s: float, end_s: float,
                        *, description: str | None = None, frame_prefix: str = '',
                        force: bool = False) -> WindowBag:
    """
    Write ``out_dir/outputs_bag/``: the samples ``start_s <= t <= end_s`` of a Parquet file.

    ``t`` in seconds from its first sample; the bag holds the messages the run that wrote the
    file wrote for them (:func:`~manip_kinematics.tools.parquet_window.write_window_bag`).
    ``out_dir`` is staged and replaced as process_bag's (``force``).

    Example: ``window_from_parquet('out/outputs.parquet', 'peak', 118.0, 120.0).samples``.
    """
    with staged_directory(Path(out_dir), force, input_paths(parquet), 'process_bag') as stage:
        return write_window_bag(parquet, stage / OUTPUT_BAG, start_s, end_s, description,
                                frame_prefix)


def _limits_text(robot: Robot, urdf: Path | str | None, found: dict[str, float]) -> str:
    """Say where the effort limits of the duty come from, and which joints have none."""
    if urdf is None:
        return ('none: the description has no effort limits (--effort-limits URDF reads its '
                '<limit effort>)')
    missing = [name for name in robot.joint_names if name not in found]
    text = f'<limit effort> of {urdf}'
    return text + (f" (none for {', '.join(missing)})" if missing else '')


# --- command line -------------------------------------------------------------------------------


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog='process_bag',
        description="Compute the node's outputs, a peak-load report, a CSV and plots from a "
        'rosbag2 of sensor_msgs/JointState (sqlite3 or mcap), offline.',
    )
    parser.add_argument('bag', type=Path, nargs='?',
                        help='input rosbag2 directory (none with --from-parquet)')
    parser.add_argument('-o', '--output', type=Path, required=True, help=OUTPUT_HELP)
    parser.add_argument(
        '--topic', default=DEFAULT_TOPIC, help=f'JointState topic (default {DEFAULT_TOPIC})'
    )
    parser.add_argument(
        '--description', default=None,
        help=f'bundled description name or YAML path (default {DEFAULT_DESCRIPTION}; with '
             "--from-parquet the file's)")
    parser.add_argument(
        '--wrench-frame',
        choices=[f.value for f in WrenchFrame],
        default='link',
        help="axes of the reaction wrenches (as the node's wrench_frame parameter)",
    )
    parser.add_argument('--differentiator', choices=OFFLINE_METHODS, default=DEFAULT_METHOD,
                        help='non-causal derivative estimator (default savgol)')
    parser.add_argument(
        '--window', type=int, default=DEFAULT_WINDOW, help='savgol window, odd (default 15)'
    )
    parser.add_argument(
        '--order', type=int, default=DEFAULT_ORDER, help='savgol polynomial order (default 3)'
    )
    parser.add_argument(
        '--chunk', type=int, default=DEFAULT_CHUNK, help='samples per processing chunk'
    )
    defaults = StreamConfig()
    parser.add_argument(
        '--max-abs-position',
        type=float,
        default=defaults.max_abs_position,
        help="skip samples with a larger |position| (the node's limits.max_abs_position, "
        f'default {defaults.max_abs_position:g})',
    )
    parser.add_argument(
        '--max-abs-velocity',
        type=float,
        default=defaults.max_abs_velocity,
        help="skip samples with a larger |velocity| (the node's limits.max_abs_velocity, "
        f'default {defaults.max_abs_velocity:g})',
    )
    parser.add_argument('--format', choices=FORMATS, default=DEFAULT_FORMAT,
                        help=f'{PARQUET_NAME} (one row per sample, for analysis), '
                             f'{OUTPUT_BAG}/ (MCAP, for replay) or both '
                             f'(default {DEFAULT_FORMAT})')
    parser.add_argument('--effort-limits', type=Path, metavar='URDF',
                        help="a URDF whose joints' <limit effort> the drive duty compares with")
    parser.add_argument('--limit-fraction', type=float, default=DEFAULT_LIMIT_FRACTION,
                        help='the drive duty counts the time above this fraction of the effort '
                             f'limit (default {DEFAULT_LIMIT_FRACTION:g})')
    parser.add_argument('--kernel', choices=PREFER_CHOICES, default='auto',
                        help='batch path: the compiled kernel when built (auto), or force one')
    parser.add_argument('--no-plots', action='store_true', help='do not write PNG plots')
    parser.add_argument('--csv', action='store_true',
                        help=f'also write {CSV_NAME} (for spreadsheets; Parquet is smaller and '
                             'faster)')
    parser.add_argument('--no-csv', action='store_true',
                        help='no CSV (the default; kept for existing scripts)')
    parser.add_argument('--quiet', action='store_true', help='no progress bar')
    parser.add_argument('--force', action='store_true', help=FORCE_HELP)
    parser.add_argument(
        '--report-only',
        action='store_true',
        help="the bag holds the node's outputs (record_outputs): only report, CSV and plots",
    )
    parser.add_argument(
        '--namespace', default='/', help='namespace of the output topics for --report-only'
    )
    parser.add_argument('--frame-prefix', default='',
                        help="prepended to every frame id of the output bag, as the node's "
                             "frame_prefix parameter (plain concatenation, e.g. 'robot1/')")
    add_tool_wrench_arguments(parser, topic=True)
    add_effort_meaning_argument(parser)
    parser.add_argument('--from-parquet', type=Path, metavar='PARQUET',
                        help=f'write OUT_DIR/{OUTPUT_BAG}/ for --time-window of the '
                             f'{PARQUET_NAME} of an earlier run (the messages its bag has; no '
                             'input bag)')
    parser.add_argument('--time-window', type=float, nargs=2, metavar=('START', 'END'),
                        help='with --from-parquet: seconds from the first sample')
    parser.add_argument('--contact', action='store_true',
                        help='run the momentum observer on the measured efforts and report the '
                             'contact intervals in the summary (docs/contact.md)')
    parser.add_argument('--observer-gain', type=float, nargs='+', default=[DEFAULT_GAIN],
                        metavar='K', help='observer gain K_O (1/s): one for every joint or one '
                                          f'per joint (default {DEFAULT_GAIN:g})')
    parser.add_argument('--contact-threshold', type=float, nargs='+', default=[], metavar='H',
                        help='contact thresholds (N m or N): one for every joint or one per '
                             'joint (default: from the calibration window)')
    parser.add_argument('--contact-calibration', type=float, default=DEFAULT_CALIBRATION_S,
                        metavar='S', help='free motion at the start that sets the thresholds, s '
                                          f'(default {DEFAULT_CALIBRATION_S:g})')
    parser.add_argument('--contact-factor', type=float, default=DEFAULT_THRESHOLD_FACTOR,
                        help='threshold = factor x rms of the calibration window '
                             f'(default {DEFAULT_THRESHOLD_FACTOR:g})')
    parser.add_argument('--contact-floor', type=float, default=0.0, metavar='H',
                        help='lowest threshold the calibration sets, N m or N (default 0: '
                             'none); e.g. for friction peaks at velocity reversals')
    return parser


def _main(argv: Sequence[str] | None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    frame = WrenchFrame(args.wrench_frame)
    if args.from_parquet is not None or args.time_window is not None:
        if args.from_parquet is None or args.time_window is None or args.bag is not None:
            parser.error('--from-parquet PARQUET and --time-window START END go together, '
                         'without an input bag')
        window = window_from_parquet(args.from_parquet, args.output, *args.time_window,
                                     description=args.description,
                                     frame_prefix=args.frame_prefix, force=args.force)
        if not args.quiet:
            print(f'process_bag: {window.samples} samples ({window.estimates} with estimates) '
                  f'-> {args.output / OUTPUT_BAG}', file=sys.stderr)
        return 0
    if args.bag is None:
        parser.error('the input bag is required (or --from-parquet with --time-window)')
    description = DEFAULT_DESCRIPTION if args.description is None else args.description
    if args.report_only:
        summary = report_from_outputs_bag(
            args.bag,
            args.output,
            description=description,
            wrench_frame=frame,
            namespace=args.namespace,
            plots=not args.no_plots,
            csv=not args.no_csv,
            progress=not args.quiet,
            force=args.force,
        )
    else:
        summary = process_bag(
            args.bag,
            args.output,
            topic=args.topic,
            description=description,
            wrench_frame=frame,
            differentiator=Differentiator(args.differentiator, args.window, args.order),
            chunk=args.chunk,
            plots=not args.no_plots,
            csv=args.csv and not args.no_csv,
            progress=not args.quiet,
            force=args.force,
            output_format=args.format,
            effort_limits=args.effort_limits,
            limit_fraction=args.limit_fraction,
            kernel=args.kernel,
            limits=StreamConfig(
                max_abs_position=args.max_abs_position, max_abs_velocity=args.max_abs_velocity
            ),
            tool_wrench=ToolWrenchOptions.from_args(args),
            frame_prefix=args.frame_prefix,
            effort_meaning=effort_meaning_option(args.effort_meaning),
            contact=ContactOptions(tuple(args.observer_gain), tuple(args.contact_threshold),
                                   args.contact_calibration, args.contact_factor,
                                   args.contact_floor)
            if args.contact else None,
        )
    skipped = summary.notes.get('skipped', {})
    if sum(skipped.values()):
        counts = ', '.join(f'{count} {reason}' for reason, count in skipped.items() if count)
        print(f'process_bag: warning: skipped {counts} (summary.md says where)', file=sys.stderr)
        for where in summary.notes.get('skipped samples (first ones)', []):
            print(f'process_bag:   {where}', file=sys.stderr)
    if not args.quiet:
        print(f'process_bag: {summary.samples} samples -> {args.output}', file=sys.stderr)
    return 0


def main(argv: Sequence[str] | None = None) -> int:
    return run_tool('process_bag', _main, argv)


if __name__ == '__main__':
    sys.exit(main())
