"""
Real JointState streams to joint vectors ``q, qd, qdd`` in the robot's joint order (no ROS).

:class:`JointStream` takes the fields of each sensor_msgs/JointState message (already unpacked by
the node) and returns a :class:`Sample` when every configured joint is known and fresh and the
estimator is warm; otherwise ``None``, with the reason in ``stats().waiting``. Invalid messages
raise :class:`~manip_kinematics.errors.JointStateError` with one of :data:`REJECTION_REASONS`,
counted in ``stats().rejected``. Nothing else is ever raised and no output is non-finite.

Time is integer nanoseconds throughout (``sec * 10**9 + nanosec`` of a header stamp, and the
node clock's ``nanoseconds``): a sample's ``stamp`` is exactly the input stamp it comes from, on
any timeline. Floats appear only inside the estimator, as seconds from the first sample of the
current estimator window. Durations of :class:`StreamConfig` are seconds, rounded once to ns.

Rules, in the order they are applied to a message:

0. ``undecodable``: the bytes are not a JointState; found by the node before the fields reach
   :meth:`JointStream.push`, and counted here by :meth:`JointStream.refuse`.
1. Rejections (the message changes nothing but the counters): ``negative_stamp`` (a stamp before
   1970: rclcpp cannot represent it, so it is never republished), ``empty`` (no names),
   ``length_mismatch`` (``position`` not one value per name, or a non-empty
   ``velocity``/``effort`` not one per name), ``duplicate_name`` (a name twice), ``non_finite``
   (a stamp or receive time that is not an integer, a position of a *configured* joint that is
   NaN/inf, a velocity or effort of one that is +-inf, or any of these not a number),
   ``absurd_magnitude`` (a finite such value above ``max_abs_*``), ``missing_joints`` (the
   message names none of the configured joints). Names that are not configured joints (or not
   strings) are ignored, values included.
   A NaN velocity or effort is what ros2_control's joint_state_broadcaster sends for an interface
   the hardware lacks: not a rejection. A NaN velocity means the joint has no measured velocity
   in this message (rule 5 estimates it from positions); a NaN effort is ignored. An infinite
   value is no such marker (the broadcaster copies what the hardware reports), so it rejects.
2. Time: the time used is the header ``stamp``, or ``receive_time`` when the stamp is exactly 0
   (:data:`ZERO_STAMP`, the ROS convention for "unset"; counted in :attr:`JointStream.zero_stamps`,
   so the node can warn once; this is the one place of the rule). A time within
   :data:`SAME_STAMP_TOLERANCE` of the previous one is the same sample: its values are merged
   into the estimator's newest sample (no division by a zero time step). A *late* message (older
   than the newest time by at most ``max_age``, yet newer than the last value of each of its
   joints: another source, delivered out of order) is merged without a sample of its own
   (``None``, counted in ``stats().late_merges``). Any other time older than the previous one
   goes backwards: the estimator resets and the merged values are forgotten (a new timeline,
   e.g. a replayed bag). A gap longer than ``reset_gap`` resets the estimator.
3. Merge: each configured joint in the message takes the message's values and time; joints not
   in it keep theirs (several sources or partial messages combine by name, newest wins).
4. Readiness: every configured joint must have a value whose time is within ``max_age`` of the
   current time. Otherwise nothing is computed, the estimator resets (the held values would make
   a spike) and ``waiting`` names the missing or stale joints.
5. Estimation (:class:`~manip_kinematics.stream.estimation.CausalSavitzkyGolay`): where a joint's
   message carried a velocity (a number, not NaN), ``qd`` is the measured velocity and ``qdd``
   its derivative by a fit of ``order`` over ``window`` samples; where it did not (no
   ``velocity`` array, or NaN for that joint), ``qd`` and ``qdd`` are derivatives of positions by
   a fit of ``order + 1``, joint by joint (so both paths are exact for the same motions: cubic
   positions with the default ``order = 2``). A change of which joints have measured velocities
   resets the estimator. Until the window is full, samples are *held back* (``None``), never
   published with a partial estimate.
"""

from __future__ import annotations

from collections import deque
from collections.abc import Callable, Sequence
import dataclasses
from dataclasses import dataclass, field
import math
from typing import Protocol

from manip_kinematics.arrays import FloatArray
from manip_kinematics.errors import JointStateError, Problem
from manip_kinematics.stream.estimation import CausalKalman, CausalSavitzkyGolay
from manip_kinematics.stream.rules import (
    BoolArray,
    Columns,
    is_integer,
    JointStateRules,
    MessageLayout,
    REJECTION_REASONS,
    RESET_REASONS,
    SAME_STAMP_TOLERANCE,
    Values,
    ZERO_STAMP,
)
from manip_kinematics.timestamps import NS_PER_S
import numpy as np
import numpy.typing as npt

__all__ = ['ESTIMATORS', 'Fit', 'JointStream', 'KALMAN_WARMUP', 'NEVER', 'Sample', 'SteadyState',
           'StreamConfig', 'StreamStats']

#: ``StreamConfig.estimator``: the causal Savitzky-Golay fit or the Kalman filter
#: (docs/estimation.md).
ESTIMATORS = ('savgol', 'kalman')
#: Samples the Kalman filter takes before its first estimate, at least (``window`` when larger):
#: its estimates start from an exact polynomial through ``order + 2`` samples, whose derivatives
#: carry the full encoder noise; 50 samples is what bench/estimator_accuracy.py --arm measured.
KALMAN_WARMUP = 50

#: Receive times kept for the input-rate estimate.
RATE_HISTORY = 64
#: The time of a joint never received: older than any stamp, yet ``time - NEVER`` fits in int64
#: for every stamp (int32 seconds, below 2**62 ns).
NEVER = -(2**62)
#: ``waiting`` after an estimate that is not finite.
NON_FINITE_ESTIMATE_WAITING = 'estimate not finite (estimator reset)'


def _seconds_to_ns(seconds: float) -> int:
    return round(seconds * NS_PER_S)


class Fit(Protocol):
    """What :class:`JointStream` uses of its estimators (:class:`CausalSavitzkyGolay`)."""

    @property
    def count(self) -> int: ...

    def reset(self) -> None: ...

    def update_finite(
        self, t: float, values: FloatArray
    ) -> tuple[FloatArray, FloatArray] | None: ...


@dataclass(frozen=True)
class StreamConfig:
    """Parameters of :class:`JointStream` (units: s, rad or m)."""

    window: int = 15  # samples in the estimator's fit
    order: int = 2  # polynomial order of the fit to velocities (positions: order + 1)
    max_age: float = 0.1  # s, every joint's value must be this fresh
    reset_gap: float = 0.25  # s, a longer gap between samples resets the estimator
    max_abs_position: float = 1e4  # rad or m; larger is absurd
    max_abs_velocity: float = 1e4  # rad/s or m/s
    max_abs_effort: float = 1e7  # N m or N
    estimator: str = 'savgol'  # one of ESTIMATORS: the Savitzky-Golay fit or the Kalman filter
    process_noise: float = 10.0  # rad^2/s^7 (m^2/s^7): the Kalman filter's jerk-rate density
    position_noise: float = 2e-6  # rad or m: the Kalman filter's position noise (1 sigma)
    velocity_noise: float = 1e-3  # rad/s or m/s: the Kalman filter's measured-velocity noise

    def problems(self) -> list[Problem]:
        """Every invalid field, its name the path (``Problem('order', 'must be ...')``)."""
        found = []
        if self.estimator not in ESTIMATORS:
            found.append(Problem('estimator', f"must be one of {', '.join(ESTIMATORS)}, "
                                              f'got {self.estimator!r}'))
        low = 2 if self.estimator == 'kalman' else 1
        if not (is_integer(self.order) and self.order >= low):
            why = ' with the kalman estimator' if low == 2 else ''
            found.append(Problem('order', f'must be an integer >= {low}{why}, '
                                          f'got {self.order!r}'))
        elif not (is_integer(self.window) and self.window >= int(self.order) + 2):
            found.append(Problem('window', f'must be an integer >= order + 2 = '
                                           f'{self.order + 2}, got {self.window!r}'))
        for name in ('max_age', 'reset_gap', 'max_abs_position', 'max_abs_velocity',
                     'max_abs_effort', 'process_noise', 'position_noise', 'velocity_noise'):
            value = getattr(self, name)
            number = not isinstance(value, bool) and isinstance(value, (int, float))
            if not (number and math.isfinite(value) and value > 0):
                found.append(Problem(name, f'must be a finite number > 0, got {value!r}'))
        return found


@dataclass(frozen=True)
class Sample:
    """One estimated joint state, arrays ``(n,)`` in the robot's joint order."""

    stamp: int  # ns, the time used: header stamp, or receive time for a zero stamp
    q: FloatArray
    qd: FloatArray
    qdd: FloatArray
    velocity_estimated: bool  # True when qd of at least one joint came from positions
    estimated_joints: tuple[str, ...] = ()  # the joints whose qd came from positions
    #: The message's efforts in the robot's joint order when it carries a finite effort for every
    #: configured joint (N m or N); ``None`` otherwise (issue 14: the external wrench estimate).
    effort: FloatArray | None = None


@dataclass(frozen=True)
class StreamStats:
    """Snapshot of a :class:`JointStream`'s counters and state."""

    received: int  # push() calls
    processed: int  # samples returned
    rejected: dict[str, int]  # by reason, every key of REJECTION_REASONS
    waiting: str  # why no sample is returned now; "" when publishing
    estimator_state: str  # "warming i/N", "warm" or "reset: <why>"
    input_rate_hz: float  # accepted messages per second of receive time, recent
    resets: dict[str, int]  # estimator resets by reason, every key of RESET_REASONS
    zero_stamps: int = 0  # messages whose zero stamp was replaced by the receive time
    late_merges: int = 0  # out-of-order messages from another source, merged without a sample
    last_receive_time: int | None = None  # ns, receive time of the newest accepted message
    last_stamp: int | None = None  # ns, time used for the newest accepted message
    estimated_joints: tuple[str, ...] = ()  # joints whose qd came from positions, newest sample

    def freshest_age(self, now: int) -> float | None:
        """Return the seconds from the newest accepted receive time to ``now`` (ns), or None."""
        if self.last_receive_time is None:
            return None
        return (int(now) - self.last_receive_time) / NS_PER_S


def _fits(dof: int, config: StreamConfig,
          fit: Callable[[int, int, int], Fit] | None) -> tuple[Fit, Fit]:
    """Return the fits ``(positions, velocities)`` of ``config`` (``fit``: the given class)."""
    window, order = int(config.window), int(config.order)
    if fit is not None:
        return fit(dof, window, order + 1), fit(dof, window, order)
    if config.estimator == 'kalman':
        warmup = max(window, KALMAN_WARMUP)
        return (CausalKalman(dof, order + 1, config.position_noise, config.process_noise, warmup),
                CausalKalman(dof, order, config.velocity_noise, config.process_noise, warmup))
    return CausalSavitzkyGolay(dof, window, order + 1), CausalSavitzkyGolay(dof, window, order)


def _with_effort(sample: Sample, effort: FloatArray | None) -> Sample:
    """``sample`` carrying ``effort`` (:attr:`Sample.effort`)."""
    if effort is None:
        return sample
    return dataclasses.replace(sample, effort=effort)


@dataclass
class _Merged:
    """
    The newest value of every configured joint (time :data:`NEVER`: never received).

    The arrays are made once and only ever written in place (:meth:`clear` too), so a compiled
    path holding them (:meth:`JointStream.steady_state`) never points at a replaced array.
    """

    size: int
    q: FloatArray = field(init=False)
    qd: FloatArray = field(init=False)
    measured: npt.NDArray[np.bool_] = field(init=False)
    time: npt.NDArray[np.int64] = field(init=False)

    def __post_init__(self) -> None:
        self.q = np.zeros(self.size)
        self.qd = np.zeros(self.size)
        self.measured = np.zeros(self.size, dtype=bool)
        self.time = np.full(self.size, NEVER, dtype=np.int64)

    def clear(self) -> None:
        self.q.fill(0.0)
        self.qd.fill(0.0)
        self.measured.fill(False)
        self.time.fill(NEVER)


@dataclass(frozen=True)
class SteadyState:
    """
    What a compiled path needs to take the stream's next common message itself.

    From :meth:`JointStream.steady_state`: the last accepted message's ``layout``, the
    measured-velocity flags of the fits in use (``mask``, one byte per joint), the estimators'
    time origin and the newest time (ns), and the stream's merged arrays ``q``, ``qd``,
    ``measured``, ``time`` themselves (not copies: the taker merges into them in place, as
    :meth:`JointStream.push` would, then reports by :meth:`JointStream.commit_sample`).
    """

    layout: MessageLayout
    mask: bytes
    origin: int
    last_time: int
    q: FloatArray
    qd: FloatArray
    measured: npt.NDArray[np.bool_]
    time: npt.NDArray[np.int64]


class JointStream:
    """Merge, validate and differentiate a JointState stream (see the module docstring)."""

    def __init__(self, joint_names: Sequence[str], config: StreamConfig = StreamConfig(),
                 fit: Callable[[int, int, int], Fit] | None = None) -> None:
        """
        Set up the stream of ``joint_names`` by ``config``.

        ``fit``: the estimator class, ``fit(dof, window, order)`` (the compiled path passes
        :class:`~manip_kinematics.compiled.kernel.CompiledCausalSavitzkyGolay`, the same fits in
        C); ``None``: ``config.estimator``'s, :class:`CausalSavitzkyGolay` or
        :class:`CausalKalman` (positions: ``position_noise``, velocities: ``velocity_noise``,
        both ``process_noise``; the first estimate after :data:`KALMAN_WARMUP` samples, or
        ``window`` when larger).

        Example: ``JointStream(['j'], StreamConfig(estimator='kalman')).estimators[0]`` is a
        ``CausalKalman`` of order 3 (positions are fitted with ``order + 1``).
        """
        names = list(joint_names)
        if not names or not all(isinstance(n, str) and n for n in names):
            raise ValueError(f'joint_names must be non-empty strings, got {names!r}')
        if len(set(names)) != len(names):
            raise ValueError(f'joint_names must be unique, got {names!r}')
        problems = config.problems()
        if problems:
            raise ValueError('invalid StreamConfig: '
                             + '; '.join(f'{p.path} {p.message}' for p in problems))
        self.joint_names = tuple(names)
        self.config = config
        self._rules = JointStateRules(names, config)
        n = len(names)
        self._positions, self._velocities = _fits(n, config, fit)
        #: samples before the first estimate (what "warming i/N" counts to)
        self._warmup = int(config.window)
        if fit is None and config.estimator == 'kalman':
            self._warmup = max(self._warmup, KALMAN_WARMUP)
        self._merged = _Merged(n)
        self._max_age = _seconds_to_ns(config.max_age)
        self._reset_gap = _seconds_to_ns(config.reset_gap)
        self._origin: int | None = None  # ns, time 0.0 of the estimators' samples
        self._received = 0
        self._processed = 0
        self._zero_stamps = 0
        self._late_merges = 0
        self._rejected = dict.fromkeys(REJECTION_REASONS, 0)
        self._resets = dict.fromkeys(RESET_REASONS, 0)
        self._waiting = 'no message yet'
        self._reset_note = ''
        self._last_time: int | None = None
        self._last_receive: int | None = None
        self._receive_times: deque[int] = deque(maxlen=RATE_HISTORY)
        self._mask: bytes | None = None  # measured-velocity flags of the fits in use, as bytes
        self._mask_use = (False, False)  # (any velocity measured, any estimated) under the mask
        self._estimated_joints: tuple[str, ...] = ()  # joints with estimated qd under the mask

    # -- public -------------------------------------------------------------------------------

    def push(
        self,
        stamp: int,
        receive_time: int,
        names: Sequence[str],
        position: Values,
        velocity: Values,
        effort: Values,
    ) -> Sample | None:
        """
        Take one JointState message; return the new :class:`Sample`, or ``None`` (not ready).

        The header ``stamp`` and ``receive_time`` are integer nanoseconds; why it is not ready
        is in ``stats().waiting``. Raises ``JointStateError(reason, detail)`` when the message is
        rejected, ``reason`` one of :data:`REJECTION_REASONS`.
        """
        self._received += 1
        try:
            time, columns, pos, vel, measured = self._rules.validate(
                stamp, receive_time, names, position, velocity, effort)
        except JointStateError as error:
            self._rejected[error.reason] += 1
            raise
        self._last_receive = receive_time
        self._receive_times.append(receive_time)
        if stamp == ZERO_STAMP:
            self._zero_stamps += 1
        if self._is_late(time, columns):
            self._late_merges += 1
            self._merge(time, columns, pos, vel, measured)  # used by the next in-order sample
            return None
        time = self._advance_time(time)
        self._merge(time, columns, pos, vel, measured)
        if not self._ready(time):
            return None
        sample = self._estimate(time)
        if sample is None or not len(effort):
            return sample
        return _with_effort(sample, self._rules.chain_efforts(effort))

    def set_process_noise(self, value: float) -> None:
        """
        Give the Kalman filters the process noise density ``value`` (rad^2/s^7) from now on.

        Their state is kept (no reset). Raises ``ValueError`` naming ``process_noise`` when the
        value is not a finite number > 0 or the stream's estimator is not the Kalman filter.
        """
        fits = (self._positions, self._velocities)
        if not all(isinstance(f, CausalKalman) for f in fits):
            raise ValueError('process_noise applies to the kalman estimator only; this stream '
                             f'differentiates by {self.config.estimator}')
        config = dataclasses.replace(self.config, process_noise=value)
        problems = [p for p in config.problems() if p.path == 'process_noise']
        if problems:
            raise ValueError(f'process_noise {problems[0].message}')
        for kalman in fits:
            assert isinstance(kalman, CausalKalman)
            kalman.set_process_noise(value)
        self.config = config

    @property
    def estimators(self) -> tuple[Fit, Fit]:
        """
        Return the stream's fits ``(positions, velocities)`` (the fit of order + 1, of order).

        For a compiled path that updates them in place (:meth:`steady_state`); they stay the
        stream's.
        """
        return self._positions, self._velocities

    @property
    def reset_gap_ns(self) -> int:
        """Return ``config.reset_gap`` in ns: a longer step between samples resets."""
        return self._reset_gap

    def steady_state(self) -> SteadyState | None:
        """
        Return the stream's steady state after a sample, or ``None`` when it is not steady.

        Steady: a message was accepted, its sample estimated (the fits in use and their
        measured-velocity flags known). A compiled path arms on it (see :class:`SteadyState`).
        """
        layout, mask = self._rules.layout, self._mask
        if layout is None or mask is None or self._origin is None or self._last_time is None:
            return None
        merged = self._merged
        return SteadyState(layout, mask, self._origin, self._last_time, merged.q, merged.qd,
                           merged.measured, merged.time)

    def commit_sample(self, time: int, receive_time: int, estimate_finite: bool) -> None:
        """
        Count a message that a compiled path took from the :meth:`steady_state` it armed on.

        It merged the message's values (``time``, ns) into the merged arrays and updated the fits
        itself, as :meth:`push` would; this records the rest as :meth:`push` does: the message
        received at ``receive_time``, a sample processed, or, when the estimate was not finite,
        the estimators reset.
        """
        self._received += 1
        self._last_receive = receive_time
        self._receive_times.append(receive_time)
        self._last_time = time
        if estimate_finite:
            self._processed += 1
            self._waiting = ''
        else:
            self._reset_estimators('non_finite_estimate')
            self._waiting = NON_FINITE_ESTIMATE_WAITING

    @property
    def zero_stamps(self) -> int:
        """Return the count of accepted messages whose zero stamp became the receive time."""
        return self._zero_stamps

    def refuse(self, error: JointStateError) -> None:
        """
        Count a message that the caller found invalid before it could be pushed.

        That is rule 0 (``undecodable``), counted as :meth:`push` counts its own rejections.
        """
        if error.reason not in self._rejected:
            raise ValueError(f'unknown rejection reason {error.reason!r}')
        self._received += 1
        self._rejected[error.reason] += 1

    def reset(self) -> None:
        """Forget merged values, estimator state and timeline (counters are kept)."""
        self._merged.clear()
        self._reset_estimators('requested')
        self._last_time = None
        self._waiting = 'no message since reset'

    def stats(self) -> StreamStats:
        """Return a snapshot of counters and state."""
        count = self._warm_count()
        if count >= self._warmup:
            state = 'warm'
        elif self._reset_note and count <= 1:
            state = f'reset: {self._reset_note}'
        else:
            state = f'warming {count}/{self._warmup}'
        return StreamStats(
            received=self._received,
            processed=self._processed,
            rejected=dict(self._rejected),
            waiting=self._waiting,
            estimator_state=state,
            input_rate_hz=self._input_rate(),
            resets=dict(self._resets),
            zero_stamps=self._zero_stamps,
            late_merges=self._late_merges,
            last_receive_time=self._last_receive,
            last_stamp=self._last_time,
            estimated_joints=self._estimated_joints,
        )

    # -- steps --------------------------------------------------------------------------------

    def _merge(self, time: int, columns: Columns, pos: FloatArray, vel: FloatArray | None,
               measured: BoolArray | None) -> None:
        merged = self._merged
        merged.q[columns] = pos
        if vel is None:
            merged.measured[columns] = False
        elif measured is None:
            merged.qd[columns] = vel
            merged.measured[columns] = True
        else:  # some velocities NaN: those joints keep their last qd, unused while estimated
            qd = merged.qd[columns]
            qd[measured] = vel[measured]
            merged.qd[columns] = qd
            merged.measured[columns] = measured
        merged.time[columns] = time

    def _is_late(self, time: int, columns: Columns) -> bool:
        """
        Whether a message older than the newest time is a *late* one from another source.

        No older than ``max_age`` and, for each of its joints, newer than that joint's last value.
        """
        last = self._last_time
        if last is None or time >= last - SAME_STAMP_TOLERANCE or time < last - self._max_age:
            return False
        previous = self._merged.time[columns]  # NEVER (never received) is older than any time
        return not bool((previous > time + SAME_STAMP_TOLERANCE).any())

    def _advance_time(self, time: int) -> int:
        """
        Apply the time rules before merging a message taken at ``time``.

        Return the time to use (the previous one when within :data:`SAME_STAMP_TOLERANCE` of
        it).
        """
        last = self._last_time
        if last is not None:
            if time < last - SAME_STAMP_TOLERANCE:
                self._merged.clear()  # a new timeline: values from the old one are not fresh
                self._reset_estimators('stamp_backwards')
            elif time - last > self._reset_gap:
                self._reset_estimators('gap')
            elif time - last <= SAME_STAMP_TOLERANCE:
                time = last  # the same sample: the estimator merges it, no zero time step
        self._last_time = time
        return time

    def _ready(self, time: int) -> bool:
        """Whether every joint has a fresh value; else set ``waiting`` and reset the estimator."""
        times = self._merged.time
        if time - int(times.min()) <= self._max_age:  # False when any time is NEVER
            return True
        ages = time - times
        missing = [self.joint_names[i] for i in np.flatnonzero(times == NEVER)]
        if missing:
            self._waiting = 'missing joints: ' + ', '.join(missing)
            return False
        stale = np.flatnonzero(ages > self._max_age)
        self._waiting = 'stale joints: ' + ', '.join(
            f'{self.joint_names[i]} ({ages[i] / NS_PER_S:.3g} s)' for i in stale)
        if self._positions.count or self._velocities.count:
            self._reset_estimators('stale_joints')
        return False

    def _estimate(self, time: int) -> Sample | None:
        merged = self._merged
        measured = merged.measured
        mask = measured.tobytes()
        if mask != self._mask:
            if self._mask is not None:
                self._reset_estimators('velocity_source_changed')
            self._mask = mask
            self._mask_use = (bool(measured.any()), not bool(measured.all()))
            self._estimated_joints = tuple(
                name for name, m in zip(self.joint_names, measured.tolist()) if not m)
        any_measured, any_estimated = self._mask_use
        if self._origin is None or not (self._positions.count or self._velocities.count):
            self._origin = time  # empty fits: seconds count from here
        seconds = (time - self._origin) / NS_PER_S  # the only float time, exact to ~1e-16 of it
        # Only the fits in use are fed; a change of which are in use resets both (above).
        from_velocities = from_positions = None
        if any_measured:
            from_velocities = self._velocities.update_finite(seconds, merged.qd)
        if any_estimated:
            from_positions = self._positions.update_finite(seconds, merged.q)
        if ((any_measured and from_velocities is None)
                or (any_estimated and from_positions is None)):
            self._waiting = f'estimator warming {self._warm_count()}/{self._warmup}'
            return None
        if from_positions is None:  # every velocity measured: qdd = d(qd)/dt
            assert from_velocities is not None
            qd, qdd = merged.qd.copy(), from_velocities[0]
        elif from_velocities is None:  # none measured: qd = dq/dt, qdd = d2q/dt2
            qd, qdd = from_positions
        else:
            qd, qdd = merged.qd.copy(), from_velocities[0].copy()
            estimated = ~measured
            qd[estimated] = from_positions[0][estimated]
            qdd[estimated] = from_positions[1][estimated]
        if not math.isfinite(float(qd.sum() + qdd.sum())):  # NaN and inf propagate through sums
            self._reset_estimators('non_finite_estimate')
            self._waiting = NON_FINITE_ESTIMATE_WAITING
            return None
        self._waiting = ''
        self._processed += 1
        return Sample(stamp=time, q=merged.q.copy(), qd=qd, qdd=qdd,
                      velocity_estimated=any_estimated, estimated_joints=self._estimated_joints)

    def _reset_estimators(self, reason: str) -> None:
        if reason in self._resets:
            self._resets[reason] += 1
        self._reset_note = reason
        self._positions.reset()
        self._velocities.reset()
        self._mask = None

    def _warm_count(self) -> int:
        """Return the samples held by the fits in use (the larger count when both are idle)."""
        if self._mask is None:
            return max(self._positions.count, self._velocities.count)
        any_measured, any_estimated = self._mask_use
        counts = []
        if any_measured:
            counts.append(self._velocities.count)
        if any_estimated:
            counts.append(self._positions.count)
        return min(counts)

    def _input_rate(self) -> float:
        times = self._receive_times
        if len(times) < 2 or times[-1] <= times[0]:
            return 0.0
        return (len(times) - 1) * NS_PER_S / (times[-1] - times[0])
