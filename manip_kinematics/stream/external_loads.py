"""
Loads from outside the arm on the node's per-input path (no rclpy).

The ``tool_wrench`` input and the external wrench estimated from measured efforts (issue 14; the
method is :mod:`manip_kinematics.method.external`, the conventions docs/external_loads.md).

    tool_wrench (stamp, frame_id, [F; M]) --ToolWrenchBuffer.offer--> the recent wrenches
    samples, Outputs --ExternalLoads.apply--> Outputs with the tool wrench, one estimate per sample

Rules of the tool wrench, applied by :class:`ToolWrenchBuffer`:

- its ``frame_id`` is ``frame_prefix + name`` with ``name`` the base frame, a link of the chain
  or the gripper frame (:func:`~manip_kinematics.method.external.frame_names`); the moment is about
  that frame's origin, in its axes. Any other frame id, a non-finite component, or a component
  above ``max_abs`` is refused and counted (:data:`REFUSAL_REASONS`);
- a wrench stamped more than ``max_age`` after a sample is refused and counted (``future``)
  when that sample chooses: a wrench stamped hours ahead never locks genuine ones out. (Not at
  its arrival: a wrench sensor with less latency than the joint states is ahead of them);
- the history keeps :data:`TOOL_WRENCH_HISTORY` wrenches. When it is full, the one that leaves
  (counted in ``evicted``) is, in this order: one that no later sample can choose (older than
  the newest wrench at or before the newest sample), else the one stamped furthest after the
  newest sample when it is more than ``max_age`` after it, else the one that arrived first. A
  flood of wrenches stamped ahead, before or after a genuine one, thus never evicts it once a
  sample has come;
- a JointState sample at stamp ``t`` uses the newest accepted wrench stamped at or before ``t``
  when it is at most ``max_age`` older than ``t``; otherwise no wrench (counted by reason,
  :data:`UNUSED_REASONS`): ``none_received``, ``stale`` (the newest one at or before ``t`` is
  older than ``max_age``) or ``ahead`` (every recent wrench is stamped after ``t``).

The estimate (:class:`ExternalLoads`) is made for every sample whose JointState carried a finite
effort for every joint: the efforts become joint torques as the drives say
(:meth:`DriveModel.joint_torque_from_effort <manip_kinematics.method.drive.DriveModel.
joint_torque_from_effort>`: a current times ``sign k_t G``, a gravity-compensated effort plus the
model's gravity torque; ``none``: no estimate at all), and the residual
``tau_meas - tau_drive`` is taken against the drive effort of the model *without* the tool
wrench (the arm's motion, weight and payload, plus friction, armature and offset,
:mod:`manip_kinematics.method.drive`), so that ``gripper/external_wrench`` estimates the whole
external wrench and can be compared with a wrist sensor's reading.

Efforts that do not fit the model get no wrench and no residual (:func:`effort_misfit`, counted,
/diagnostics WARN naming the joints and the likely cause):

- ``zero``: every effort exactly 0.0 while the model needs more than :data:`ZERO_MODEL_EFFORT`
  on some joint (mock hardware, an unfilled interface);
- ``scale``: at rest (every ``|qd| <`` :data:`REST_SPEED`), a joint whose drive effort is above
  :data:`SCALE_MIN_TORQUE` reports a torque whose ratio to it is outside
  ``[1/SCALE_BAND, SCALE_BAND]`` and whose residual is above its Coulomb friction plus
  :data:`STATIC_RESIDUAL_FLOOR` (currents read as N m, a gravity-compensated effort, a wrong
  sign, a missing torque constant, or a contact heavier than the arm's weight).

In motion, a residual that keeps the sign of a joint's velocity (mean ``r_j sign(qd_j)`` above
:data:`FRICTION_HINT`) is friction the drive model lacks: the estimate is published, with a WARN
that names the joints (run ``identify_dynamics``).

With a :class:`~manip_kinematics.method.observer.MomentumObserver` (``external_estimator``
``momentum_observer``, docs/contact.md) the residual is ``-tau_ext`` of the observer instead,
which needs no accelerations: every sample is fed to it (a sample without efforts stops its
joints until the next one with efforts), and a sample gets an estimate when it has efforts and
every joint of the observer runs. A :class:`~manip_kinematics.method.observer.CalibratingDetector`
on the observer's answers counts the contacts (/diagnostics).
"""

from __future__ import annotations

import bisect
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field, fields
import math
import struct
from typing import Protocol, runtime_checkable

from manip_kinematics.arrays import FloatArray
from manip_kinematics.method.drive import DriveModel
from manip_kinematics.method.external import (
    chain_frames,
    ChainFrames,
    describe_direction,
    estimate_external_wrench,
    frame_names,
    gripper_jacobian,
    with_external_wrench,
    wrench_at_gripper,
    WrenchConvention,
    WrenchEstimate,
)
from manip_kinematics.method.kinetostatics import Reactions
from manip_kinematics.method.observer import (
    CalibratingDetector,
    ContactSample,
    ContactThresholds,
    ObserverSample,
)
from manip_kinematics.method.outputs import compute_outputs, Outputs
from manip_kinematics.model.description import RigidBody, Robot
from manip_kinematics.wire.cdr import (
    CDR_HEADER_SIZE,
    CDR_LITTLE_ENDIAN,
    NotAsSerialized,
    terminated_string,
)
import numpy as np
import numpy.typing as npt

#: Longest ``max_age`` (and the stream's ``reset_gap``; s, 317 years) the node and the tools take:
#: above it a value is a typo, and not much further up its nanoseconds overflow int64 (9.2e9 s).
LONGEST_DURATION_S = 1e10
#: Accepted tool wrenches kept for the choice of the one at or before a sample's stamp.
TOOL_WRENCH_HISTORY = 32
#: Distinct frame ids whose lookup is remembered (a hostile stream of names stays bounded).
FRAME_CACHE_LIMIT = 64
#: Why a tool_wrench message is refused (counted in ``ToolWrenchBuffer.refused``).
REFUSAL_REASONS = ('unknown_frame', 'non_finite', 'absurd_magnitude', 'undecodable', 'future')
#: Why a sample uses no tool wrench (counted in ``ToolWrenchBuffer.unused``).
UNUSED_REASONS = ('none_received', 'stale', 'ahead')
#: A fit whose condition number is above this is reported as ill-conditioned on /diagnostics.
ILL_CONDITIONED = 1e3
#: A fit whose noise gain (``WrenchEstimate.noise_gain``: N of wrench per N m of effort noise in
#: its worst direction) is above this is reported near a singularity on /diagnostics: half the
#: most the default damping allows (``1 / SINGULAR_THRESHOLD`` = 40), 1 N of wrench noise from
#: the 0.05 N m of effort noise the damping is chosen for.
NOISE_GAIN_WARN = 20.0
#: Largest |drive effort| (N m or N) for which all-zero efforts could be right (mock hardware).
ZERO_MODEL_EFFORT = 0.05
#: Speed (rad/s or m/s) below which every joint counts as at rest for the static check.
REST_SPEED = 0.01
#: Least |drive effort| (N m or N) of a joint whose measured-to-model ratio is checked at rest.
SCALE_MIN_TORQUE = 1.0
#: A ratio of measured to model torque at rest outside [1/SCALE_BAND, SCALE_BAND] is a misfit.
SCALE_BAND = 4.0
#: Residual (N m or N) beyond the Coulomb friction that a joint at rest may show (stiction, noise).
STATIC_RESIDUAL_FLOOR = 0.5
#: Mean of ``r_j sign(qd_j)`` (N m or N) in motion above which friction is said to be missing.
FRICTION_HINT = 0.3
#: Least speed (rad/s or m/s) of a joint for the friction hint.
FRICTION_HINT_SPEED = 0.05
#: Why a sample's estimate is withheld (counted in ``ExternalLoads.fit.misfit``).
MISFIT_REASONS = ('zero', 'scale')
#: Most bytes after a WrenchStamped's last field (CDR end padding).
_MAX_END_PADDING = 8
_STAMP = struct.Struct('<iI')
_U32 = struct.Struct('<I')


def parse_wrench_stamped(raw: bytes) -> tuple[int, int, str, FloatArray] | None:
    """
    Parse a little-endian CDR geometry_msgs/WrenchStamped.

    Returns ``(sec, nanosec, frame_id, [fx, fy, fz, tx, ty, tz])``, or ``None`` for another
    encoding; ``ValueError`` for bytes that are truncated or inconsistent, and its subclass
    :class:`~manip_kinematics.wire.cdr.NotAsSerialized` for bytes that fit but are not as a
    serializer writes them (a frame_id without its one terminating NUL, stray bytes at the end;
    the node hands those to rclpy). Layout after the encapsulation header: ``int32 sec, uint32
    nanosec, string frame_id`` (uint32 length with the NUL, bytes, NUL), then 6 float64,
    8-aligned from the end of the encapsulation header.
    """
    if raw[:2] != CDR_LITTLE_ENDIAN[:2]:
        return None
    body = memoryview(raw)[CDR_HEADER_SIZE:]
    if len(body) < 12:
        raise ValueError(f'truncated WrenchStamped ({len(raw)} bytes)')
    sec, nanosec = _STAMP.unpack_from(body, 0)
    length = _U32.unpack_from(body, 8)[0]
    try:
        frame_id, odd = terminated_string(body, 12, length, 'WrenchStamped frame_id'), ''
    except NotAsSerialized as error:  # read on: do the numbers fit?
        frame_id, odd = '', str(error)
    start = (12 + length + 7) & ~7
    if len(body) < start + 48:
        raise ValueError(f'truncated WrenchStamped ({len(raw)} bytes)')
    if len(body) - (start + 48) > _MAX_END_PADDING:
        odd = odd or f'WrenchStamped of {len(raw)} bytes does not end after its 6 numbers'
    if odd:
        raise NotAsSerialized(odd)
    values = np.frombuffer(body, dtype='<f8', count=6, offset=start).astype(np.float64)
    return int(sec), int(nanosec), frame_id, values


@dataclass(frozen=True)
class ToolWrench:
    """
    One accepted tool wrench.

    ``stamp`` (ns), ``frame`` (a name of ``frame_names(robot)``, the prefix removed) and
    ``values`` ``[F; M]`` ``(6,)`` as given, before the convention.
    """

    stamp: int
    frame: str
    values: FloatArray


@dataclass
class _Period:
    """Counts since the last diagnostics report (they set its level)."""

    refused: int = 0
    unused: int = 0
    used: int = 0


class ToolWrenchBuffer:
    """
    The recent accepted tool wrenches and the counters of the rules in the module doc.

    Example (a wrench an hour ahead is refused when a sample comes; the genuine one is used)::

        >>> tool = ToolWrenchBuffer(load_description('angular_3dof'), 100_000_000, 1e7)
        >>> tool.offer(10**9 + 3600 * 10**9, 'gripper', [0, 0, 9, 0, 0, 0])
        ''
        >>> tool.offer(10**9 + 1_000_000, 'gripper', [0, 0, 5, 0, 0, 0])
        ''
        >>> tool.select(10**9 + 5_000_000).values[2]
        5.0
        >>> tool.last_refusal
        'future: stamped 3600 s after the sample (more than max_age 0.1 s)'
    """

    def __init__(
        self, robot: Robot, max_age_ns: int, max_abs: float, frame_prefix: str = ''
    ) -> None:
        self.robot = robot
        self.max_age_ns = int(max_age_ns)
        self.max_abs = float(max_abs)
        self.frame_prefix = frame_prefix
        self._known = frame_names(robot)
        self._frames: dict[str, str | None] = {}
        self._stamps: list[int] = []  # sorted
        self._wrenches: list[ToolWrench] = []  # in the order of _stamps
        self._arrivals: list[int] = []  # the arrival number of each, in the order of _stamps
        self._arrived = 0
        self._newest_sample: int | None = None  # the stamp of the last sample that chose
        self.received = 0
        self.used = 0
        self.evicted = 0
        self.refused = dict.fromkeys(REFUSAL_REASONS, 0)
        self.unused = dict.fromkeys(UNUSED_REASONS, 0)
        self.last_refusal = ''
        self.last_age_ns: int | None = None  # sample stamp minus the chosen (or nearest) wrench's
        self.period = _Period()

    @property
    def accepted(self) -> int:
        """Return how many wrenches were taken and not refused since (held, used or evicted)."""
        return self.received - sum(self.refused.values())

    def held(self) -> int:
        """Return how many wrenches the history holds now."""
        return len(self._stamps)

    def start_period(self) -> None:
        """Start a new diagnostics period: its counts go back to zero (in place)."""
        self.period.refused = self.period.unused = self.period.used = 0

    def clear(self) -> None:
        """Forget the held wrenches and the newest sample (in place); the counts stay."""
        self._stamps.clear()
        self._wrenches.clear()
        self._arrivals.clear()
        self._newest_sample = None

    def known_frames(self) -> list[str]:
        """Return the frame ids a tool wrench may carry (prefix applied)."""
        return [self.frame_prefix + name for name in self._known]

    def frame_of(self, frame_id: str) -> str | None:
        """
        Return the frame name (prefix removed) of ``frame_id``.

        ``None`` when it is not one of :meth:`known_frames`.
        """
        if frame_id in self._frames:
            return self._frames[frame_id]
        name = None
        if (
            frame_id.startswith(self.frame_prefix)
            and frame_id[len(self.frame_prefix):] in self._known
        ):
            name = frame_id[len(self.frame_prefix):]
        if len(self._frames) < FRAME_CACHE_LIMIT:
            self._frames[frame_id] = name
        return name

    def refuse(self, reason: str, text: str) -> str:
        """Count a refusal; returns its text (``reason``: one of :data:`REFUSAL_REASONS`)."""
        self.received += 1
        return self._count_refusal(reason, text)

    def _count_refusal(self, reason: str, text: str) -> str:
        self.refused[reason] += 1
        self.period.refused += 1
        self.last_refusal = f'{reason}: {text}'
        return self.last_refusal

    def _future_text(self, stamp_ns: int, sample_ns: int) -> str:
        return (
            f'stamped {(stamp_ns - sample_ns) * 1e-9:.6g} s after the sample '
            f'(more than max_age {self.max_age_ns * 1e-9:g} s)'
        )

    def offer(self, stamp_ns: int, frame_id: str, values: FloatArray) -> str:
        """Take one tool wrench; ``""`` when accepted, else the refusal (reason: text)."""
        frame = self.frame_of(frame_id)
        if frame is None:
            shown = frame_id if len(frame_id) <= 80 else frame_id[:80] + '...'
            return self.refuse(
                'unknown_frame',
                f'frame_id {shown!r} is not one of ' + ', '.join(map(repr, self.known_frames())),
            )
        array = np.asarray(values, dtype=np.float64)
        if array.shape != (6,) or not bool(np.isfinite(array).all()):
            return self.refuse('non_finite', f'components {array.tolist()} are not all finite')
        if float(np.abs(array).max()) > self.max_abs:
            return self.refuse(
                'absurd_magnitude',
                f'a component is above {self.max_abs:g} ' '(limits.max_abs_effort)',
            )
        stamp = int(stamp_ns)
        self.received += 1
        index = bisect.bisect_right(self._stamps, stamp)
        self._stamps.insert(index, stamp)
        self._wrenches.insert(index, ToolWrench(stamp, frame, array.copy()))
        self._arrivals.insert(index, self._arrived)
        self._arrived += 1
        if len(self._stamps) > TOOL_WRENCH_HISTORY:
            self._drop(self._to_evict())
            self.evicted += 1
        return ''

    def _to_evict(self) -> int:
        """Return the index of the wrench that leaves a full history (class doc, in order)."""
        newest = self._newest_sample
        if newest is not None:
            chosen = bisect.bisect_right(self._stamps, newest) - 1
            if chosen > 0:
                return 0  # older than the one the newest sample chose: no later sample wants it
            if self._stamps[-1] - newest > self.max_age_ns:
                return len(self._stamps) - 1
        return self._arrivals.index(min(self._arrivals))

    def _drop(self, index: int) -> None:
        del self._stamps[index], self._wrenches[index], self._arrivals[index]

    def select(self, stamp_ns: int) -> ToolWrench | None:
        """Return the wrench a sample at ``stamp_ns`` uses, or ``None`` (counted by reason)."""
        self._newest_sample = stamp_ns
        while self._stamps and self._stamps[-1] - stamp_ns > self.max_age_ns:
            self._count_refusal('future', self._future_text(self._stamps[-1], stamp_ns))
            self._drop(len(self._stamps) - 1)
        index = bisect.bisect_right(self._stamps, stamp_ns) - 1
        reason = ''
        if not self._stamps:
            reason = 'none_received'
        elif index < 0:
            self.last_age_ns = stamp_ns - self._stamps[0]
            reason = 'ahead'
        else:
            self.last_age_ns = stamp_ns - self._stamps[index]
            if self.last_age_ns > self.max_age_ns:
                reason = 'stale'
        if reason:
            self.unused[reason] += 1
            self.period.unused += 1
            return None
        self.used += 1
        self.period.used += 1
        return self._wrenches[index]


@dataclass(frozen=True)
class SampleEstimate:
    """
    The external wrench estimate of one sample.

    ``wrench`` ``[F; M]`` ``(6,)`` on the gripper (gripper axes, force at M, moment about M),
    ``residual`` ``tau_meas - tau_drive`` ``(n,)`` (both ``None`` when the efforts do not fit
    the model: ``misfit`` says why) and ``drive_effort`` ``tau_drive`` ``(n,)``.
    """

    wrench: FloatArray | None
    residual: FloatArray | None
    drive_effort: FloatArray
    misfit: str = ''


@dataclass(frozen=True)
class Misfit:
    """
    Which samples' efforts do not fit the model, and where (:func:`effort_misfit`).

    ``zero`` ``(N,)``: every effort exactly 0.0 while the model needs some; ``scale`` ``(N,)``:
    at rest, a joint's torque out of scale; ``joints`` ``(N, n)``: the joints concerned;
    ``ratio`` ``(N, n)``: measured over drive torque at rest (NaN where not checked).
    """

    zero: npt.NDArray[np.bool_]
    scale: npt.NDArray[np.bool_]
    joints: npt.NDArray[np.bool_]
    ratio: FloatArray

    @property
    def any(self) -> npt.NDArray[np.bool_]:  # noqa: A003 - as numpy names it
        return self.zero | self.scale


def effort_misfit(drives: DriveModel, effort: FloatArray, torque: FloatArray,
                  drive_effort: FloatArray, qd: FloatArray) -> Misfit:
    """
    Return where the efforts do not fit the model (the rules of the module doc).

    ``effort``: as reported ``(N, n)``; ``torque``: the joint torques they stand for;
    ``drive_effort``: the model's ``tau_drive``; ``qd``: the joint velocities.
    """
    needed = np.abs(drive_effort) > ZERO_MODEL_EFFORT
    zero = np.all(effort == 0.0, axis=1) & needed.any(axis=1)
    rest = np.all(np.abs(qd) < REST_SPEED, axis=1)[:, None]
    checked = rest & (np.abs(drive_effort) > SCALE_MIN_TORQUE)
    with np.errstate(divide='ignore', invalid='ignore'):
        ratio = np.where(checked, torque / drive_effort, np.nan)
    out_of_band = checked & ~((ratio >= 1.0 / SCALE_BAND) & (ratio <= SCALE_BAND))
    large = np.abs(torque - drive_effort) > drives.coulomb + STATIC_RESIDUAL_FLOOR
    bad = out_of_band & large
    scale = bad.any(axis=1) & ~zero
    joints = np.where(zero[:, None], needed, bad)
    return Misfit(zero, scale, joints, ratio)


class JointObserver(Protocol):
    """
    What :class:`ExternalLoads` asks of a momentum observer, one sample per :meth:`push`.

    :class:`~manip_kinematics.method.observer.MomentumObserver` (numpy) and
    :class:`~manip_kinematics.compiled.observer.CompiledMomentumObserver` (C) both are one.
    """

    @property
    def gain(self) -> FloatArray:
        """``K_O`` per joint, 1/s."""

    @property
    def restarts(self) -> Mapping[str, int]:
        """Restarts of every joint per cause."""

    @property
    def stopped(self) -> npt.NDArray[np.int64]:
        """Per joint, the samples with a non-finite effort."""

    def push(self, stamp: int, q: FloatArray, qd: FloatArray,
             tau_joint: FloatArray) -> ObserverSample:
        """Feed one sample (``tau_joint`` after the drive model) and return ``r``."""


@runtime_checkable
class DetectingObserver(JointObserver, Protocol):
    """
    A :class:`JointObserver` that also carries the contact detector's hysteresis.

    (:class:`~manip_kinematics.compiled.observer.CompiledMomentumObserver`): once the thresholds
    are known they go into it, and both the Python and the compiled fast path ask it, so that
    the contact state is one, whichever path took the sample.
    """

    @property
    def thresholds(self) -> ContactThresholds | None:
        """Return the thresholds set, ``None`` before :meth:`set_thresholds`."""

    @property
    def contacts(self) -> int:
        """Contact onsets so far."""

    def set_thresholds(self, thresholds: ContactThresholds) -> None:
        """Detect contact with ``thresholds``."""

    def detect(self, stamp: int) -> ContactSample:
        """Return the detector's answer on the last sample pushed."""

    @property
    def exceeding(self) -> npt.NDArray[np.bool_]:
        """Return, per joint, whether it was in contact at the last :meth:`detect`."""


class WrenchFit(Protocol):
    """
    The external wrench fit of one sample at ``q`` ``(n,)``, as ``estimate_external_wrench``.

    (:meth:`Kernel.external_wrench <manip_kinematics.compiled.kernel.Kernel.external_wrench>`:
    the gripper Jacobian in gripper axes and the damped fit in C, a leading sample axis of 1.)
    """

    def __call__(self, q: FloatArray, effort_residual: FloatArray) -> WrenchEstimate:
        ...


@dataclass(frozen=True)
class ObservedSample:
    """
    The momentum observer's answer for one sample of a batch, and the detector's.

    ``contact``: ``None`` while the detector calibrates its thresholds (or without one);
    ``measured``: the sample carried efforts.
    """

    answer: ObserverSample
    contact: ContactSample | None
    measured: bool


@dataclass
class _Observed:
    """What the momentum observer and the detector did, for /diagnostics and the outputs."""

    not_running: int = 0  # samples with efforts but a joint of the observer not running
    compiled: int = 0  # samples the compiled fast path took, observer and estimate included
    last: ContactSample | None = None
    batch: list[ObservedSample] = field(default_factory=list)  # the last apply's, per sample


@dataclass
class _Fit:
    """The newest fit's figures for /diagnostics."""

    estimate: WrenchEstimate | None = None
    sample: int = 0
    #: the newest fit is the compiled fast path's (ExternalLoads.commit_compiled), read by
    #: ``compiled_fit`` when asked: ``estimate`` is then an older one
    from_compiled: bool = False
    period_max_condition: float = 0.0
    period_max_noise_gain: float = 0.0
    period_damped: int = 0
    estimates: int = 0
    without_efforts: int = 0
    non_finite: int = 0
    damped: int = 0
    ignored: int = 0  # samples with efforts, effort_meaning none
    misfit: dict[str, int] = field(default_factory=lambda: dict.fromkeys(MISFIT_REASONS, 0))
    period_misfit: dict[str, int] = field(
        default_factory=lambda: dict.fromkeys(MISFIT_REASONS, 0))
    period_joints: set[str] = field(default_factory=set)
    period_ratio: dict[str, float] = field(default_factory=dict)  # joint -> newest ratio at rest
    period_model_effort: float = 0.0  # largest |drive effort| of a zero-effort sample
    # friction hint: per joint, sum of r_j sign(qd_j) and count, over the period, in motion
    period_friction_sum: FloatArray = field(default_factory=lambda: np.zeros(0))
    period_friction_count: FloatArray = field(default_factory=lambda: np.zeros(0))


class ExternalLoads:
    """
    Loads from outside the arm, per batch of samples.

    The tool wrench in the reactions and efforts, and the external wrench estimate where the
    efforts were measured (module doc). ``drives``: the joints' drive model, effort meaning
    included (default: the description's, :meth:`DriveModel.from_robot
    <manip_kinematics.method.drive.DriveModel.from_robot>`); ``payload``: the one the outputs
    are computed with (for the gravity torque of gravity-compensated efforts).
    """

    def __init__(
        self,
        robot: Robot,
        tool: ToolWrenchBuffer | None,
        convention: WrenchConvention = WrenchConvention.ON_GRIPPER,
        estimate: bool = True,
        observer: JointObserver | None = None,
        detector: CalibratingDetector | None = None,
        drives: DriveModel | None = None,
        payload: RigidBody | None = None,
        wrench_fit: WrenchFit | None = None,
    ) -> None:
        self.robot = robot
        #: The fit of one sample in place of the numpy one (the compiled kernel's), ``None``:
        #: :func:`~manip_kinematics.method.external.estimate_external_wrench` on the batch.
        self.wrench_fit = wrench_fit
        self.tool = tool
        self.convention = convention
        self.estimate = estimate
        self.observer = observer
        self.detector = detector
        #: The observer that carries the detector's state once the thresholds are known (the
        #: compiled one), else ``None``: the numpy detector's.
        self.shared_detector = (observer if isinstance(observer, DetectingObserver)
                                and detector is not None else None)
        if self.shared_detector is not None and detector is not None \
                and detector.detector is not None:  # thresholds given: in the observer at once
            self.shared_detector.set_thresholds(detector.detector.thresholds)
        self.observed = _Observed()
        self.drives = DriveModel.from_robot(robot) if drives is None else drives
        self.payload = payload
        self.fit = _Fit()
        #: written in place by the compiled fast path (commit_compiled), never replaced
        self.fit.period_friction_sum = np.zeros(robot.dof)
        self.fit.period_friction_count = np.zeros(robot.dof)
        #: the newest fit of the compiled fast path, as a WrenchEstimate (its attach sets it)
        self.compiled_fit: Callable[[], WrenchEstimate] | None = None

    def commit_compiled(self, condition: float, damping: float, noise_gain: float) -> None:
        """
        Count a sample that the compiled fast path took with the observer on.

        It stepped the observer (:attr:`shared_detector`, whose state it is: the contact
        hysteresis and onsets too), found the efforts fit the model, added the friction hint
        into ``fit.period_friction_sum`` and ``period_friction_count`` in place, and fitted the
        wrench (``condition``, ``damping`` ``lambda^2``, ``noise_gain``; the whole fit by
        :attr:`compiled_fit`); this counts the estimate as :meth:`apply` does.
        """
        fit = self.fit
        fit.estimates += 1
        fit.from_compiled = True
        self.observed.compiled += 1
        if condition > fit.period_max_condition:
            fit.period_max_condition = condition
        if noise_gain > fit.period_max_noise_gain:
            fit.period_max_noise_gain = noise_gain
        if damping > 0.0:
            fit.damped += 1
            fit.period_damped += 1

    @property
    def active(self) -> bool:
        """Whether anything is done per sample at all."""
        return self.tool is not None or self.estimate

    def apply(
        self,
        outputs: Outputs,
        q: FloatArray,
        stamps_ns: list[int],
        efforts: list[FloatArray | None],
        qd: FloatArray | None = None,
        qdd: FloatArray | None = None,
    ) -> tuple[Outputs, list[SampleEstimate | None]]:
        """
        Return ``outputs`` with the tool wrench added, and the external wrench estimates.

        For ``N`` samples (joint positions ``q``, velocities ``qd`` and accelerations ``qdd``
        ``(N, n)``, their stamps and measured efforts): the tool wrench is added where one is
        used; the estimate is made for each sample whose efforts were measured (``None``
        elsewhere). ``qd``, ``qdd``: zeros when not given (a drive model without friction or
        armature does not need them); the momentum observer needs ``qd``.
        """
        count = len(stamps_ns)
        chosen = (
            [self.tool.select(s) for s in stamps_ns]
            if self.tool is not None else [None] * count
        )
        measured = [k for k, e in enumerate(efforts) if e is not None] if self.estimate else []
        if self.estimate:
            self.fit.without_efforts += count - len(measured)
            if measured and not self.drives.reads_efforts:
                self.fit.ignored += len(measured)
                measured = []
        estimates: list[SampleEstimate | None] = [None] * count
        observed = None
        self.observed.batch = []
        if self.observer is not None and self.estimate:
            if qd is None:
                raise ValueError('qd: the momentum observer needs the velocities')
            read: list[FloatArray | None] = (
                efforts if self.drives.reads_efforts else [None] * count)
            measured, observed = self._observe(q, qd, stamps_ns, read)
        if not measured and all(w is None for w in chosen):
            return outputs, estimates
        outputs = _first_samples(outputs, count)
        tooled = any(w is not None for w in chosen)
        # the link frames: for the tool wrench, and for the numpy fit's gripper Jacobian
        frames = chain_frames(self.robot, q) if tooled or self.wrench_fit is None else None
        if measured:
            zeros = np.zeros_like(q)
            self._estimate(frames, outputs, measured, efforts, estimates, q,
                           zeros if qd is None else qd, zeros if qdd is None else qdd, observed)
        if tooled:
            assert frames is not None
            external = np.zeros((count, 6))
            for k, wrench in enumerate(chosen):
                if wrench is not None:
                    one = ChainFrames(frames.link[k:k + 1], frames.gripper[k:k + 1])
                    external[k] = wrench_at_gripper(
                        self.robot, one, wrench.values, wrench.frame, self.convention
                    )[0]
            reactions = with_external_wrench(self.robot, outputs.reactions, frames, external)
            outputs = Outputs(outputs.gripper, reactions)
        return outputs, estimates

    def joint_torques(self, effort: FloatArray, q: FloatArray) -> FloatArray:
        """Return the joint torques the reported ``effort`` ``(N, n)`` at ``q`` stands for."""
        gravity = None
        if self.drives.needs_gravity:
            zeros = np.zeros_like(q)
            gravity = compute_outputs(self.robot, q, zeros, zeros,
                                      self.payload).reactions.effort
        return self.drives.joint_torque_from_effort(effort, gravity)

    def _estimate(
        self,
        frames: ChainFrames | None,
        outputs: Outputs,
        measured: list[int],
        efforts: list[FloatArray | None],
        estimates: list[SampleEstimate | None],
        q: FloatArray,
        qd: FloatArray,
        qdd: FloatArray,
        observed: FloatArray | None = None,
    ) -> None:
        """
        Fit the samples ``measured``, against the drive effort without the tool wrench.

        ``observed``: the observer's ``-tau_ext`` of those samples ``(len(measured), n)``, the
        residual to fit instead of ``tau_meas - tau_drive``.
        """
        rows = np.asarray(measured, dtype=np.intp)
        reported = np.array([efforts[k] for k in measured])
        torque = self.joint_torques(reported, q[rows])
        drive = self.drives.drive_effort(qd[rows], qdd[rows], outputs.reactions.effort[rows])
        misfit = effort_misfit(self.drives, reported, torque, drive, qd[rows])
        self._note_misfit(misfit, torque - drive, drive, qd[rows])
        residual = torque - drive if observed is None else observed
        result = self._fit(frames, q[rows], rows, residual)
        fit = self.fit
        for i, k in enumerate(measured):
            wrench, residual = result.wrench[i], result.effort_residual[i]
            if misfit.zero[i] or misfit.scale[i]:
                reason = 'zero' if misfit.zero[i] else 'scale'
                fit.misfit[reason] += 1
                fit.period_misfit[reason] += 1
                if np.isfinite(drive[i]).all():
                    estimates[k] = SampleEstimate(None, None, drive[i], reason)
                continue
            if not (np.isfinite(wrench).all() and np.isfinite(residual).all()
                    and np.isfinite(drive[i]).all()):
                fit.non_finite += 1
                continue
            estimates[k] = SampleEstimate(wrench, residual, drive[i])
            fit.estimates += 1
            fit.estimate, fit.sample, fit.from_compiled = result, i, False
            condition = float(result.condition[i])
            fit.period_max_condition = max(fit.period_max_condition, condition)
            fit.period_max_noise_gain = max(fit.period_max_noise_gain,
                                            float(result.noise_gain[i]))
            if result.damping[i] > 0.0:
                fit.damped += 1
                fit.period_damped += 1

    def _fit(self, frames: ChainFrames | None, q: FloatArray, rows: npt.NDArray[np.intp],
             residual: FloatArray) -> WrenchEstimate:
        """
        Fit the wrench to ``residual`` ``(N, n)`` of the samples ``rows`` at ``q`` ``(N, n)``.

        By :attr:`wrench_fit`, sample by sample, when given; else by the numpy fit on the
        gripper Jacobians from ``frames`` (the batch's link frames).
        """
        fit = self.wrench_fit
        if fit is None:
            assert frames is not None
            picked = ChainFrames(frames.link[rows], frames.gripper[rows])
            jacobian = gripper_jacobian(self.robot, picked, in_gripper_axes=True)
            return estimate_external_wrench(jacobian, residual)
        each = [fit(q[i], residual[i]) for i in range(len(rows))]
        if len(each) == 1:
            return each[0]
        return WrenchEstimate(*(np.concatenate([getattr(e, array.name) for e in each])
                                for array in fields(WrenchEstimate)))

    def _observe(
        self, q: FloatArray, qd: FloatArray, stamps_ns: list[int],
        efforts: list[FloatArray | None],
    ) -> tuple[list[int], FloatArray]:
        """
        Feed every sample to the observer and the detector (module doc).

        Each answer is kept in ``observed.batch`` (the contact outputs). Returns the samples to
        estimate (efforts measured, every joint running) and their residuals ``-tau_ext``.
        """
        observer = self.observer
        assert observer is not None
        missing = np.full(self.robot.dof, np.nan)
        rows, residuals = [], []
        for k, stamp in enumerate(stamps_ns):
            effort = efforts[k]
            torque = missing if effort is None else self._observed_torque(effort, q[k], qd[k])
            answer = observer.push(stamp, q[k], qd[k], torque)
            result = self._detect(answer)
            if result is not None:
                self.observed.last = result
            self.observed.batch.append(ObservedSample(answer, result, effort is not None))
            if effort is None:
                continue
            if not answer.running.all():
                self.observed.not_running += 1
                continue
            rows.append(k)
            residuals.append(-answer.external_torque)
        return rows, np.array(residuals).reshape(len(rows), self.robot.dof)

    def _detect(self, answer: ObserverSample) -> ContactSample | None:
        """
        Return the detector's answer on ``answer`` (``None`` while calibrating, or without one).

        With a :class:`DetectingObserver` the hysteresis is the observer's, from the moment the
        thresholds are known (given, or at the end of the calibration, when every joint leaves
        contact in both): the fast path that feeds the same observer then shares its state.
        """
        detector, shared = self.detector, self.shared_detector
        if detector is None:
            return None
        if shared is not None and shared.thresholds is not None:
            return shared.detect(answer.stamp)
        result = detector.push(answer)
        if shared is not None and detector.detector is not None:  # calibrated on this sample
            shared.set_thresholds(detector.detector.thresholds)
        return result

    @property
    def contacts(self) -> int:
        """Contact onsets so far (the observer's count once it carries the detector)."""
        shared = self.shared_detector
        if shared is not None and shared.thresholds is not None:
            return shared.contacts
        return 0 if self.detector is None else self.detector.contacts

    def _observed_torque(self, effort: FloatArray, q: FloatArray, qd: FloatArray) -> FloatArray:
        """Return the joint torque less the drive model's friction and offset, the observer's."""
        zeros = np.zeros((1, self.robot.dof))
        torque = self.joint_torques(effort[None], q[None])
        less: FloatArray = (torque - self.drives.drive_effort(qd[None], zeros, zeros))[0]
        return less

    def _note_misfit(self, misfit: Misfit, residual: FloatArray, drive: FloatArray,
                     qd: FloatArray) -> None:
        """Keep, for the period's report, the joints that do not fit and the friction hint."""
        fit, names = self.fit, self.robot.joint_names
        for i in np.flatnonzero(misfit.any):
            fit.period_joints.update(n for n, bad in zip(names, misfit.joints[i]) if bad)
            if misfit.zero[i]:
                fit.period_model_effort = max(fit.period_model_effort,
                                              float(np.abs(drive[i]).max()))
            for j in np.flatnonzero(misfit.joints[i] & np.isfinite(misfit.ratio[i])):
                fit.period_ratio[names[j]] = float(misfit.ratio[i, j])
        moving = (np.abs(qd) > FRICTION_HINT_SPEED) & ~misfit.any[:, None]
        with np.errstate(invalid='ignore'):
            signed = np.where(moving, residual * np.sign(qd), 0.0)
        fit.period_friction_sum += np.nan_to_num(signed).sum(axis=0)
        fit.period_friction_count += moving.sum(axis=0)

    # -- diagnostics --------------------------------------------------------------------------

    def report(self) -> tuple[str, list[tuple[str, object]]]:
        """
        Return what /diagnostics says, and start a new period.

        Why the period since the last report deserves a WARN (``""``: it does not) and the
        key-value pairs (lifetime counts, figures of the newest fit).
        """
        warning = self._warning()
        values = self._values()
        fit = self.fit
        fit.period_max_condition, fit.period_damped = 0.0, 0
        fit.period_max_noise_gain = 0.0
        fit.period_misfit = dict.fromkeys(MISFIT_REASONS, 0)
        fit.period_joints, fit.period_ratio, fit.period_model_effort = set(), {}, 0.0
        fit.period_friction_sum[:] = 0.0  # in place: the compiled fast path writes them
        fit.period_friction_count[:] = 0.0
        if self.tool is not None:
            self.tool.start_period()
        return warning, values

    def _values(self) -> list[tuple[str, object]]:
        values: list[tuple[str, object]] = []
        tool = self.tool
        if tool is None:
            values.append(('tool_wrench', 'off (tool_wrench.enabled false)'))
        else:
            age = tool.last_age_ns
            values += [
                ('tool_wrench', f'on, convention {self.convention.value}'),
                ('tool_wrench frames', ', '.join(tool.known_frames())),
                ('tool_wrench received', tool.received),
                ('tool_wrench accepted', tool.accepted),
                ('tool_wrench evicted (history full)', tool.evicted),
                ('samples with tool_wrench', tool.used),
            ]
            values += [(f'samples without tool_wrench: {r}', n) for r, n in tool.unused.items()]
            values += [(f'tool_wrench refused: {r}', n) for r, n in tool.refused.items()]
            values += [
                (
                    'tool_wrench age at the last sample (s)',
                    'none yet' if age is None else f'{age * 1e-9:.4f}',
                ),
                ('tool_wrench last refusal', tool.last_refusal or 'none'),
            ]
        fit = self.fit
        if not self.estimate:
            values.append(
                (
                    'external wrench estimate',
                    'off (publish_external_wrench and ' 'publish_effort_residual false)',
                )
            )
            return values
        values += [
            ('effort meaning', _meanings(self.drives)),
            ('drive model', _drive_summary(self.drives)),
            ('external wrench estimates', fit.estimates),
            ('samples without efforts for every joint', fit.without_efforts),
            ('samples with efforts ignored (effort_meaning none)', fit.ignored),
            ('estimates withheld: efforts all zero', fit.misfit['zero']),
            ('estimates withheld: efforts out of scale at rest', fit.misfit['scale']),
            ('estimates withheld (not finite)', fit.non_finite),
            ('estimates damped (near a singularity)', fit.damped),
        ]
        return values + self._observer_values() + self._fit_values()

    def _observer_values(self) -> list[tuple[str, object]]:
        observer = self.observer
        if observer is None:
            return [('external estimator', 'residual (measured minus model efforts)')]
        names = self.robot.joint_names
        values: list[tuple[str, object]] = [
            ('external estimator',
             'momentum_observer (K_O ' + ', '.join(f'{k:g}' for k in observer.gain) + ' 1/s)'),
            ('observer restarts', ', '.join(f'{c} {n}' for c, n in observer.restarts.items())),
            ('observer samples stopped (non-finite effort)',
             ', '.join(f'{name} {n}' for name, n in zip(names, observer.stopped.tolist()))),
            ('estimates withheld (observer restarting)', self.observed.not_running),
            ('observer samples by the compiled fast path', self.observed.compiled),
        ]
        detector = self.detector
        if detector is None:
            return values
        last, shared = self.observed.last, self.shared_detector
        exceeding = (shared.exceeding if shared is not None and shared.thresholds is not None
                     else None if last is None or not last.contact else last.exceeding)
        if detector.detector is None:
            state = 'calibrating the thresholds'
        elif exceeding is not None and exceeding.any():
            state = 'in contact: ' + ', '.join(n for n, on in zip(names, exceeding) if on)
        else:
            state = 'no contact'
        high = detector.detector.thresholds.high if detector.detector is not None else ()
        values += [
            ('contact', state),
            ('contacts', self.contacts),
            ('contact thresholds', ', '.join(f'{h:.4g}' for h in high) or 'not set yet'),
        ]
        return values

    def _fit_values(self) -> list[tuple[str, object]]:
        fit, dof = self.fit, self.robot.dof
        estimate, i = fit.estimate, fit.sample
        if fit.from_compiled and self.compiled_fit is not None:
            estimate, i = self.compiled_fit(), 0
        if estimate is None:
            seen = (
                'none yet'
                if dof >= 6
                else f'at least {6 - dof} of 6 (the efforts of '
                f'{dof} joints cannot see every wrench direction); none estimated yet'
            )
            return [('fit condition (last)', 'none yet'), ('unobservable directions', seen)]
        unseen = estimate.unobservable(i)
        text = 'none'
        if len(unseen):
            text = f'{len(unseen)} of 6 (gripper axes, {dof} joints): ' + '; '.join(
                describe_direction(d) for d in unseen
            )
        shown = estimate.singular_values[i][: min(dof, 6)]
        return [
            ('fit condition (last)', _number(float(estimate.condition[i]))),
            ('fit condition (max of period)', _number(fit.period_max_condition)),
            ('fit noise gain, N per N m of effort noise (max of period)',
             _number(fit.period_max_noise_gain)),
            ('fit damping lambda^2 (last)', f'{float(estimate.damping[i]):.3g}'),
            ('fit singular values (last)', ', '.join(f'{v:.3g}' for v in shown)),
            ('unobservable directions', text),
        ]

    def _warning(self) -> str:
        notes = []
        tool = self.tool
        if tool is not None:
            if tool.period.refused:
                notes.append(f'{tool.period.refused} tool_wrench refused ({tool.last_refusal})')
            if tool.period.unused:
                notes.append(f'{tool.period.unused} samples without a fresh tool_wrench')
        notes += self._effort_warnings()
        if (
            self.estimate
            and self.robot.dof >= 6
            and self.fit.period_max_condition > ILL_CONDITIONED
        ):
            notes.append(
                'external wrench fit ill-conditioned (condition '
                f'{_number(self.fit.period_max_condition)})'
            )
        if self.estimate and self.fit.period_max_noise_gain > NOISE_GAIN_WARN:
            notes.append(
                'external wrench fit near a singularity: up to '
                f'{_number(self.fit.period_max_noise_gain)} N (N m) of wrench per N m of effort '
                f'noise in its worst direction (above {NOISE_GAIN_WARN:g}); the estimate is '
                'noisy there')
        return '; '.join(notes)

    def _effort_warnings(self) -> list[str]:
        """Return what the period's efforts say about the model (module doc), one note each."""
        fit, names = self.fit, self.robot.joint_names
        notes = []
        unknown = self.drives.unknown_scales()
        if unknown and self.estimate:
            notes.append('effort_meaning current without a torque constant for '
                         f"{', '.join(unknown)}: no external wrench or residual (give "
                         'drive.torque_constant and gear_ratio in the description, or run '
                         'identify_dynamics)')
        joints = [n for n in names if n in fit.period_joints]
        if fit.period_misfit['zero']:
            notes.append(
                f"{fit.period_misfit['zero']} samples with every effort exactly 0.0 while the "
                f'model needs up to {fit.period_model_effort:.3g} N m (joints '
                f"{', '.join(joints)}): mock hardware or an effort interface that is not "
                'filled; no external wrench or residual published (effort_meaning none to '
                'ignore these efforts)')
        if fit.period_misfit['scale']:
            ratios = ', '.join(f'{n} (measured/model {fit.period_ratio[n]:.3g})'
                               for n in joints if n in fit.period_ratio)
            notes.append(
                f"{fit.period_misfit['scale']} samples at rest with efforts out of scale with "
                f'the model on {ratios}: a wrong effort_meaning (currents read as N m? '
                'gravity-compensated efforts?), a missing torque constant or sign, or a '
                "contact heavier than the arm's weight; no external wrench or residual "
                'published')
        count = fit.period_friction_count
        with np.errstate(invalid='ignore', divide='ignore'):
            mean = np.where(count > 0, fit.period_friction_sum / np.maximum(count, 1), 0.0)
        missing = [f'{n} ({m:.2g} N m)' for n, m, c in zip(names, mean, count)
                   if c > 0 and m > FRICTION_HINT]
        if missing:
            notes.append(
                f"residual follows the sign of the velocity on {', '.join(missing)}: "
                'friction missing from the drive model (identify_dynamics); the external '
                'wrench carries it')
        return notes


def _meanings(drives: DriveModel) -> str:
    """Return the joints' effort meanings, one word when they agree."""
    meanings = {m.value for m in drives.meaning}
    if len(meanings) == 1:
        text = meanings.pop()
    else:
        text = ', '.join(f'{n}: {m.value}' for n, m in zip(drives.joint_names, drives.meaning))
    unknown = drives.unknown_scales()
    return text + (f" (no torque constant: {', '.join(unknown)})" if unknown else '')


def _drive_summary(drives: DriveModel) -> str:
    """Return the drive model in one line (largest terms over the joints)."""
    if drives.rigid:
        return 'rigid body only (no friction, armature or offset)'
    return (f'Coulomb up to {float(drives.coulomb.max()):.3g}, viscous up to '
            f'{float(drives.viscous.max()):.3g}, armature up to '
            f'{float(drives.armature.max()):.3g}, |offset| up to '
            f'{float(np.abs(drives.offset).max()):.3g} (SI, per joint)')


def _first_samples(outputs: Outputs, count: int) -> Outputs:
    """
    Return ``outputs`` with reactions of the first ``count`` samples only.

    The compiled path hands out views of a buffer with room for more rows than the batch has.
    """
    r = outputs.reactions
    if r.effort.shape[0] == count:
        return outputs
    arrays = (r.force, r.moment, r.force_local, r.moment_local, r.effort)
    return Outputs(outputs.gripper, Reactions(*(a[:count] for a in arrays)))


def _number(value: float) -> str:
    return 'inf' if not math.isfinite(value) else f'{value:.4g}'
