"""Real JointState streams to joint vectors ``q, qd, qdd`` in the robot's joint order (no ROS).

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
5. Estimation (:class:`~manip_kinematics.estimation.CausalSavitzkyGolay`): where a joint's
   message carried a velocity (a number, not NaN), ``qd`` is the measured velocity and ``qdd``
   its derivative by a fit of ``order`` over ``window`` samples; where it did not (no
   ``velocity`` array, or NaN for that joint), ``qd`` and ``qdd`` are derivatives of positions by
   a fit of ``order + 1``, joint by joint (so both paths are exact for the same motions: cubic
   positions with the default ``order = 2``). A change of which joints have measured velocities
   resets the estimator. Until the window is full, samples are *held back* (``None``), never
   published with a partial estimate.
"""

from __future__ import annotations

import array
import dataclasses
import math
import numbers
from collections import deque
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Protocol

import numpy as np
import numpy.typing as npt

from manip_kinematics.errors import JointStateError
from manip_kinematics.estimation import CausalSavitzkyGolay

FloatArray = npt.NDArray[np.float64]
#: One JointState field: a list, an ``array('d')`` (rclpy's) or a numpy array of floats.
Values = Sequence[float] | FloatArray

#: Keys of ``StreamStats.rejected``, one per rejection rule, in the order they are checked.
REJECTION_REASONS = (
    "undecodable",
    "negative_stamp",
    "empty",
    "length_mismatch",
    "duplicate_name",
    "non_finite",
    "absurd_magnitude",
    "missing_joints",
)
#: The rule-0 reasons: found by the caller on the wire bytes, counted by ``JointStream.refuse``.
WIRE_REJECTION_REASONS = ("undecodable",)
#: Keys of ``StreamStats.resets``, one per cause of an estimator reset.
RESET_REASONS = (
    "stamp_backwards", "gap", "stale_joints", "velocity_source_changed", "non_finite_estimate",
)
#: Times at most this far apart (ns) are one sample.
SAME_STAMP_TOLERANCE = 1
#: The stamp that means "unset": the receive time is used instead.
ZERO_STAMP = 0
#: Receive times kept for the input-rate estimate.
RATE_HISTORY = 64
NS_PER_S = 1_000_000_000
#: The time of a joint never received: older than any stamp, yet ``time - NEVER`` fits in int64
#: for every stamp (int32 seconds, below 2**62 ns).
NEVER = -(2**62)


def stamp_ns(sec: int, nanosec: int) -> int:
    """Integer nanoseconds of a ROS stamp."""
    return int(sec) * NS_PER_S + int(nanosec)


def _seconds_to_ns(seconds: float) -> int:
    return round(seconds * NS_PER_S)


def _is_integer(value: object) -> bool:
    return isinstance(value, numbers.Integral) and not isinstance(value, bool)


class Fit(Protocol):
    """What :class:`JointStream` uses of its estimators (:class:`CausalSavitzkyGolay`)."""

    @property
    def count(self) -> int: ...

    def reset(self) -> None: ...

    def _update_checked(self, t: float, values: FloatArray) -> tuple[FloatArray, FloatArray] | None: ...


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

    def problems(self) -> list[str]:
        """Every invalid field, named; empty when the configuration is usable."""
        found = []
        if not (_is_integer(self.order) and self.order >= 1):
            found.append(f"order must be an integer >= 1, got {self.order!r}")
        elif not (_is_integer(self.window) and self.window >= int(self.order) + 2):
            found.append(f"window must be an integer >= order + 2 = {self.order + 2}, "
                         f"got {self.window!r}")
        for name in ("max_age", "reset_gap", "max_abs_position", "max_abs_velocity",
                     "max_abs_effort"):
            value = getattr(self, name)
            number = not isinstance(value, bool) and isinstance(value, (int, float))
            if not (number and math.isfinite(value) and value > 0):
                found.append(f"{name} must be a finite number > 0, got {value!r}")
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
        """Seconds from the newest accepted message's receive time to ``now`` (ns); ``None`` if
        none."""
        if self.last_receive_time is None:
            return None
        return (int(now) - self.last_receive_time) / NS_PER_S


Columns = list[int] | slice | npt.NDArray[np.intp]
"""Where a message's configured joints go in the robot's joint order."""
BoolArray = npt.NDArray[np.bool_]
Validated = tuple[int, Columns, FloatArray, FloatArray | None, BoolArray | None]
"""A valid message: the time used, the columns of its configured joints, their positions, their
velocities (``None``: none measured) and which of those are measured (``None``: all)."""


def _float_array(values: object) -> FloatArray | None:
    """``values`` as a float64 array without copying when it already is one (rclpy's
    ``array('d')``, a float64 ndarray; an empty list or tuple); ``None`` for anything else."""
    if type(values) is array.array and values.typecode == "d":
        return np.frombuffer(values, dtype=np.float64)
    if type(values) is np.ndarray and values.dtype == np.float64 and values.ndim == 1:
        return values
    if type(values) in (list, tuple) and not values:
        return _NO_VALUES
    return None


_NO_VALUES: FloatArray = np.zeros(0)


def _with_effort(sample: Sample, effort: FloatArray | None) -> Sample:
    """``sample`` carrying ``effort`` (:attr:`Sample.effort`)."""
    if effort is None:
        return sample
    return dataclasses.replace(sample, effort=effort)


def _measured(velocity: FloatArray | None) -> tuple[FloatArray | None, BoolArray | None]:
    """``(velocity, measured)`` of a message's configured joints (see :data:`Validated`): NaN
    marks a joint without a measured velocity; NaN throughout is the same as no array."""
    if velocity is None:
        return None, None
    absent = np.isnan(velocity)
    if not absent.any():
        return velocity, None
    if absent.all():
        return None, None
    return velocity, ~absent


@dataclass(frozen=True)
class _Layout:
    """The joint names of a valid message and where their values go: ``rows`` picks the
    configured joints' values out of the message (``None``: all, in order) and ``columns`` places
    them in the robot's order (``slice(None)``: the message is in the robot's order)."""

    names: list[str]
    rows: npt.NDArray[np.intp] | None
    columns: Columns

    @staticmethod
    def of(names: list[str], rows: list[int], columns: list[int],
           joint_names: Sequence[str]) -> _Layout:
        if list(joint_names) == names:
            return _Layout(list(names), None, slice(None))
        picked = None if rows == list(range(len(names))) else np.array(rows, dtype=np.intp)
        return _Layout(list(names), picked, np.array(columns, dtype=np.intp))


@dataclass
class _Merged:
    """The newest value of every configured joint (time :data:`NEVER`: never received)."""

    size: int
    q: FloatArray = field(init=False)
    qd: FloatArray = field(init=False)
    measured: npt.NDArray[np.bool_] = field(init=False)
    time: npt.NDArray[np.int64] = field(init=False)

    def __post_init__(self) -> None:
        self.clear()

    def clear(self) -> None:
        self.q = np.zeros(self.size)
        self.qd = np.zeros(self.size)
        self.measured = np.zeros(self.size, dtype=bool)
        self.time = np.full(self.size, NEVER, dtype=np.int64)


class JointStream:
    """Merge, validate and differentiate a JointState stream (see the module docstring)."""

    def __init__(self, joint_names: Sequence[str], config: StreamConfig = StreamConfig(),
                 fit: Callable[[int, int, int], Fit] = CausalSavitzkyGolay) -> None:
        """``fit``: the estimator class, ``fit(dof, window, order)`` (the compiled path passes
        :class:`~manip_kinematics.kernel.CompiledCausalSavitzkyGolay`, the same fits in C)."""
        names = list(joint_names)
        if not names or not all(isinstance(n, str) and n for n in names):
            raise ValueError(f"joint_names must be non-empty strings, got {names!r}")
        if len(set(names)) != len(names):
            raise ValueError(f"joint_names must be unique, got {names!r}")
        problems = config.problems()
        if problems:
            raise ValueError("invalid StreamConfig: " + "; ".join(problems))
        self.joint_names = tuple(names)
        self.config = config
        self._index = {name: i for i, name in enumerate(names)}
        n = len(names)
        self._positions = fit(n, int(config.window), int(config.order) + 1)
        self._velocities = fit(n, int(config.window), int(config.order))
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
        self._waiting = "no message yet"
        self._reset_note = ""
        self._last_time: int | None = None
        self._last_receive: int | None = None
        self._receive_times: deque[int] = deque(maxlen=RATE_HISTORY)
        self._mask: bytes | None = None  # measured-velocity flags of the fits in use, as bytes
        self._layout: _Layout | None = None  # where the last valid message's joints went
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
        """Take one JointState message, its header ``stamp`` and ``receive_time`` in integer
        nanoseconds; return the new :class:`Sample`, or ``None`` while not ready (reason in
        ``stats().waiting``). Raises ``JointStateError(reason, detail)`` when the message is
        rejected, ``reason`` one of :data:`REJECTION_REASONS`."""
        self._received += 1
        try:
            time, columns, pos, vel, measured = self._validate(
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
        return _with_effort(sample, self._chain_efforts(effort))

    @property
    def zero_stamps(self) -> int:
        """Accepted messages whose zero stamp was replaced by the receive time."""
        return self._zero_stamps

    def refuse(self, error: JointStateError) -> None:
        """Count a message that the caller found invalid before it could be pushed (rule 0:
        ``undecodable``), as :meth:`push` counts its own rejections."""
        if error.reason not in self._rejected:
            raise ValueError(f"unknown rejection reason {error.reason!r}")
        self._received += 1
        self._rejected[error.reason] += 1

    def reset(self) -> None:
        """Forget merged values, estimator state and timeline (counters are kept)."""
        self._merged.clear()
        self._reset_estimators("requested")
        self._last_time = None
        self._waiting = "no message since reset"

    def stats(self) -> StreamStats:
        """A snapshot of counters and state."""
        count = self._warm_count()
        if count >= self.config.window:
            state = "warm"
        elif self._reset_note and count <= 1:
            state = f"reset: {self._reset_note}"
        else:
            state = f"warming {count}/{self.config.window}"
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

    def _validate(
        self,
        stamp: int,
        receive_time: int,
        names: Sequence[str],
        position: Values,
        velocity: Values,
        effort: Values,
    ) -> Validated:
        """Apply the rejection rules; return the message as :data:`Validated`."""
        fast = self._validate_fast(stamp, receive_time, names, (position, velocity, effort))
        if fast is not None:
            return fast
        if _is_integer(stamp) and stamp < 0:
            seconds, nanoseconds = divmod(int(stamp), NS_PER_S)
            raise JointStateError("negative_stamp", f"stamp {seconds} s {nanoseconds} ns is "
                                                    "before 1970; rclcpp cannot represent it")
        try:
            name_list = list(names)
            lengths = {"position": len(position), "velocity": len(velocity), "effort": len(effort)}
        except Exception as error:  # noqa: BLE001 - any malformed field is a rejection
            raise JointStateError("length_mismatch",
                                  f"a field is not a sequence: {error}") from None
        if not name_list:
            raise JointStateError("empty", f"no joint names ({lengths['position']} positions)")
        count = len(name_list)
        if lengths["position"] != count:
            raise JointStateError("length_mismatch",
                                  f"{lengths['position']} positions for {count} names")
        for key in ("velocity", "effort"):
            if lengths[key] not in (0, count):
                raise JointStateError("length_mismatch",
                                      f"{lengths[key]} {key} values for {count} names")
        text_names = [n for n in name_list if isinstance(n, str)]
        if len(set(text_names)) != len(text_names):
            repeated = sorted({n for n in text_names if text_names.count(n) > 1})
            raise JointStateError("duplicate_name",
                                  f"names given more than once: {', '.join(repeated)}")
        time = self._time(stamp, receive_time)
        rows = [k for k, n in enumerate(name_list) if isinstance(n, str) and n in self._index]
        if not rows:
            shown = ", ".join(map(str, name_list[:5])) + (", ..." if count > 5 else "")
            raise JointStateError("missing_joints",
                                  f"none of the configured joints in the message ({shown})")
        columns = [self._index[name_list[k]] for k in rows]
        pos = self._numbers(position, rows, name_list, "position", nan_is_absent=False)
        vel = eff = None
        if lengths["velocity"]:
            vel = self._numbers(velocity, rows, name_list, "velocity", nan_is_absent=True)
        if lengths["effort"]:
            eff = self._numbers(effort, rows, name_list, "effort", nan_is_absent=True)
        # Only once every value is a number (NaN: absent) is any judged absurd (non_finite takes
        # precedence); abs(NaN) > limit is False, so absent values pass.
        config = self.config
        for key, values, limit in (("position", pos, config.max_abs_position),
                                   ("velocity", vel, config.max_abs_velocity),
                                   ("effort", eff, config.max_abs_effort)):
            for k, value in zip(rows, values or ()):
                if abs(value) > limit:
                    raise JointStateError("absurd_magnitude", f"|{key}| of joint '{name_list[k]}' "
                                                              f"= {abs(value):g} > {limit:g}")
        self._layout = _Layout.of(name_list, rows, columns, self.joint_names)
        velocities, measured = _measured(None if vel is None else np.array(vel))
        return time, columns, np.array(pos), velocities, measured

    def _validate_fast(
        self, stamp: int, receive_time: int, names: Sequence[str],
        fields: tuple[Values, ...],
    ) -> Validated | None:
        """:meth:`_validate` of the ``(position, velocity, effort)`` ``fields`` for the common
        message: the same names as the last valid one and float64 arrays (rclpy's ``array('d')``,
        numpy, views of the raw bytes), every configured position finite, every configured
        velocity and effort finite or NaN (absent), each within its limit, checked in a few
        vectorised calls. ``None`` whenever anything differs or fails: the full rules then run
        (and name the problem). Same result as the full rules otherwise."""
        layout = self._layout
        if layout is None or names != layout.names:
            return None
        if not (type(stamp) is int and type(receive_time) is int and stamp >= 0):
            return None
        position, velocity, effort = (_float_array(fields[0]), _float_array(fields[1]),
                                      _float_array(fields[2]))
        count = len(layout.names)
        if (position is None or velocity is None or effort is None or position.size != count
                or velocity.size not in (0, count) or effort.size not in (0, count)):
            return None
        rows, config = layout.rows, self.config
        if rows is not None:
            position = position[rows]
        if not np.abs(position).max() <= config.max_abs_position:  # False for NaN; inf > any limit
            return None
        measured = None
        if velocity.size:
            if rows is not None:
                velocity = velocity[rows]
            if not np.abs(velocity).max() <= config.max_abs_velocity:
                absent = np.isnan(velocity)
                if absent.all():
                    velocity = _NO_VALUES
                elif np.abs(velocity[~absent]).max() <= config.max_abs_velocity:
                    measured = ~absent
                else:
                    return None
        if effort.size:
            if rows is not None:
                effort = effort[rows]
            if not np.abs(effort).max() <= config.max_abs_effort:
                absent = np.isnan(effort)
                if not (absent.all() or np.abs(effort[~absent]).max() <= config.max_abs_effort):
                    return None
        time = receive_time if stamp == ZERO_STAMP else stamp
        return time, layout.columns, position, velocity if velocity.size else None, measured

    @staticmethod
    def _time(stamp: int, receive_time: int) -> int:
        """The time used (ns): the stamp, or the receive time for a zero stamp."""
        if not (_is_integer(stamp) and _is_integer(receive_time)):
            raise JointStateError("non_finite", f"stamp {stamp!r} or receive time "
                                                f"{receive_time!r} is not integer nanoseconds")
        return int(receive_time) if stamp == ZERO_STAMP else int(stamp)

    @staticmethod
    def _numbers(values: Values, rows: list[int], names: list[str], key: str,
                 nan_is_absent: bool) -> list[float]:
        """The configured joints' ``key`` values, checked finite (or NaN, when ``nan_is_absent``:
        the broadcaster's mark of an absent interface)."""
        picked = []
        for k in rows:
            try:
                value = float(values[k])
            except Exception:  # noqa: BLE001 - any malformed value is a rejection
                raise JointStateError("non_finite", f"{key} of joint '{names[k]}' is not a "
                                                    f"number: {values[k]!r}") from None
            if not math.isfinite(value) and not (nan_is_absent and math.isnan(value)):
                note = " (only NaN marks an absent interface)" if nan_is_absent else ""
                raise JointStateError("non_finite",
                                      f"{key} of joint '{names[k]}' is {value}{note}")
            picked.append(value)
        return picked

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
        """Whether a message older than the newest time is a *late* one from another source: no
        older than ``max_age`` and, for each of its joints, newer than that joint's last value."""
        last = self._last_time
        if last is None or time >= last - SAME_STAMP_TOLERANCE or time < last - self._max_age:
            return False
        previous = self._merged.time[columns]  # NEVER (never received) is older than any time
        return not bool((previous > time + SAME_STAMP_TOLERANCE).any())

    def _advance_time(self, time: int) -> int:
        """Apply the time rules before merging a message taken at ``time``; return the time to
        use (the previous one when within :data:`SAME_STAMP_TOLERANCE` of it)."""
        last = self._last_time
        if last is not None:
            if time < last - SAME_STAMP_TOLERANCE:
                self._merged.clear()  # a new timeline: values from the old one are not fresh
                self._reset_estimators("stamp_backwards")
            elif time - last > self._reset_gap:
                self._reset_estimators("gap")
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
            self._waiting = "missing joints: " + ", ".join(missing)
            return False
        stale = np.flatnonzero(ages > self._max_age)
        self._waiting = "stale joints: " + ", ".join(
            f"{self.joint_names[i]} ({ages[i] / NS_PER_S:.3g} s)" for i in stale)
        if self._positions.count or self._velocities.count:
            self._reset_estimators("stale_joints")
        return False

    def _estimate(self, time: int) -> Sample | None:
        merged = self._merged
        measured = merged.measured
        mask = measured.tobytes()
        if mask != self._mask:
            if self._mask is not None:
                self._reset_estimators("velocity_source_changed")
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
            from_velocities = self._velocities._update_checked(seconds, merged.qd)
        if any_estimated:
            from_positions = self._positions._update_checked(seconds, merged.q)
        if ((any_measured and from_velocities is None)
                or (any_estimated and from_positions is None)):
            self._waiting = f"estimator warming {self._warm_count()}/{self.config.window}"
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
            self._reset_estimators("non_finite_estimate")
            self._waiting = "estimate not finite (estimator reset)"
            return None
        self._waiting = ""
        self._processed += 1
        return Sample(stamp=time, q=merged.q.copy(), qd=qd, qdd=qdd,
                      velocity_estimated=any_estimated, estimated_joints=self._estimated_joints)

    def _chain_efforts(self, effort: Values) -> FloatArray | None:
        """The efforts of the message just validated (its layout is ``self._layout``) in the
        robot's joint order when it names every configured joint and each has a finite effort;
        ``None`` otherwise (a partial message, a NaN effort: an absent interface)."""
        layout, count = self._layout, len(self.joint_names)
        if layout is None or len(effort) != len(layout.names):
            return None
        rows = layout.rows
        if (len(layout.names) if rows is None else len(rows)) != count:
            return None
        values = _float_array(effort)
        try:
            if values is None:
                order: Sequence[int] = range(count) if rows is None else rows.tolist()
                picked = np.array([float(effort[k]) for k in order])
            else:
                picked = values if rows is None else values[rows]
        except (TypeError, ValueError):
            return None
        out = np.empty(count)
        out[layout.columns] = picked
        return out if bool(np.isfinite(out).all()) else None

    def _reset_estimators(self, reason: str) -> None:
        if reason in self._resets:
            self._resets[reason] += 1
        self._reset_note = reason
        self._positions.reset()
        self._velocities.reset()
        self._mask = None

    def _warm_count(self) -> int:
        """Samples held by the fits in use (the larger count when both are idle)."""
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
