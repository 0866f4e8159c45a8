"""
The rejection rules of one JointState message, and where its joints go (no ROS).

:class:`JointStateRules` applies rule 1 of :mod:`manip_kinematics.stream.joint_stream` (the
rejections) to the fields of one message and returns it as :data:`Validated`: the time used, the
columns of its configured joints in the robot's order, their positions and velocities. A message it
refuses raises :class:`~manip_kinematics.errors.JointStateError` with one of
:data:`REJECTION_REASONS`. The full rules name what is wrong; :meth:`JointStateRules.validate_fast`
checks the common message (the same names as the last valid one, float64 arrays) in a few
vectorised calls and gives the same result.
"""

from __future__ import annotations

import array
from collections.abc import Sequence
from dataclasses import dataclass
import math
import numbers
from typing import Protocol

from manip_kinematics.arrays import FloatArray
from manip_kinematics.errors import JointStateError
from manip_kinematics.timestamps import NS_PER_S
import numpy as np
import numpy.typing as npt

#: One JointState field: a list, an ``array('d')`` (rclpy's) or a numpy array of floats.
Values = Sequence[float] | FloatArray

#: Keys of ``StreamStats.rejected``, one per rejection rule, in the order they are checked.
REJECTION_REASONS = (
    'undecodable',
    'negative_stamp',
    'empty',
    'length_mismatch',
    'duplicate_name',
    'non_finite',
    'absurd_magnitude',
    'missing_joints',
)
#: The rule-0 reasons: found by the caller on the wire bytes, counted by ``JointStream.refuse``.
WIRE_REJECTION_REASONS = ('undecodable',)
#: Keys of ``StreamStats.resets``, one per cause of an estimator reset.
RESET_REASONS = (
    'stamp_backwards', 'gap', 'stale_joints', 'velocity_source_changed', 'non_finite_estimate',
)
#: Times at most this far apart (ns) are one sample.
SAME_STAMP_TOLERANCE = 1
#: The stamp that means "unset": the receive time is used instead.
ZERO_STAMP = 0


def is_integer(value: object) -> bool:
    """Whether ``value`` is an integer (a bool is not)."""
    return isinstance(value, numbers.Integral) and not isinstance(value, bool)


class Limits(Protocol):
    """The magnitude limits a message must keep (``stream.StreamConfig``)."""

    @property
    def max_abs_position(self) -> float: ...

    @property
    def max_abs_velocity(self) -> float: ...

    @property
    def max_abs_effort(self) -> float: ...


Columns = list[int] | slice | npt.NDArray[np.intp]
"""Where a message's configured joints go in the robot's joint order."""
BoolArray = npt.NDArray[np.bool_]
Validated = tuple[int, Columns, FloatArray, FloatArray | None, BoolArray | None]
"""A valid message: the time used, the columns of its configured joints, their positions, their
velocities (``None``: none measured) and which of those are measured (``None``: all)."""


def float_array(values: object) -> FloatArray | None:
    """
    Return ``values`` as a float64 array, without a copy when it already is one.

    It already is one as rclpy's ``array('d')``, a float64 ndarray, or an empty list or tuple;
    ``None`` for anything else.
    """
    if type(values) is array.array and values.typecode == 'd':
        return np.frombuffer(values, dtype=np.float64)
    if type(values) is np.ndarray and values.dtype == np.float64 and values.ndim == 1:
        return values
    if type(values) in (list, tuple) and not values:
        return NO_VALUES
    return None


NO_VALUES: FloatArray = np.zeros(0)


def measured_velocities(velocity: FloatArray | None) -> tuple[FloatArray | None, BoolArray | None]:
    """
    ``(velocity, measured)`` of a message's configured joints (see :data:`Validated`).

    NaN marks a joint without a measured velocity; NaN throughout is the same as no array.
    """
    if velocity is None:
        return None, None
    absent = np.isnan(velocity)
    if not absent.any():
        return velocity, None
    if absent.all():
        return None, None
    return velocity, ~absent


@dataclass(frozen=True)
class MessageLayout:
    """
    The joint names of a valid message and where their values go.

    ``rows`` picks the configured joints' values out of the message (``None``: all, in order) and
    ``columns`` places them in the robot's order (``slice(None)``: the message is in the robot's
    order).
    """

    names: list[str]
    rows: npt.NDArray[np.intp] | None
    columns: Columns

    @staticmethod
    def of(names: list[str], rows: list[int], columns: list[int],
           joint_names: Sequence[str]) -> MessageLayout:
        if list(joint_names) == names:
            return MessageLayout(list(names), None, slice(None))
        picked = None if rows == list(range(len(names))) else np.array(rows, dtype=np.intp)
        return MessageLayout(list(names), picked, np.array(columns, dtype=np.intp))


class JointStateRules:
    """
    The rejection rules for the configured ``joint_names`` and ``limits``.

    :attr:`layout` is the layout of the last valid message (``None`` before one): where its
    configured joints' values go, for the fast check of the next one and for the efforts.
    """

    def __init__(self, joint_names: Sequence[str], limits: Limits) -> None:
        self.joint_names = tuple(joint_names)
        self.limits = limits
        self._index = {name: i for i, name in enumerate(self.joint_names)}
        self.layout: MessageLayout | None = None

    def validate(
        self,
        stamp: int,
        receive_time: int,
        names: Sequence[str],
        position: Values,
        velocity: Values,
        effort: Values,
    ) -> Validated:
        """Apply the rejection rules; return the message as :data:`Validated`."""
        fast = self.validate_fast(stamp, receive_time, names, (position, velocity, effort))
        if fast is not None:
            return fast
        if is_integer(stamp) and stamp < 0:
            seconds, nanoseconds = divmod(int(stamp), NS_PER_S)
            raise JointStateError('negative_stamp', f'stamp {seconds} s {nanoseconds} ns is '
                                                    'before 1970; rclcpp cannot represent it')
        try:
            name_list = list(names)
            lengths = {'position': len(position), 'velocity': len(velocity), 'effort': len(effort)}
        except Exception as error:  # noqa: BLE001 - any malformed field is a rejection
            raise JointStateError('length_mismatch',
                                  f'a field is not a sequence: {error}') from None
        if not name_list:
            raise JointStateError('empty', f"no joint names ({lengths['position']} positions)")
        count = len(name_list)
        if lengths['position'] != count:
            raise JointStateError('length_mismatch',
                                  f"{lengths['position']} positions for {count} names")
        for key in ('velocity', 'effort'):
            if lengths[key] not in (0, count):
                raise JointStateError('length_mismatch',
                                      f'{lengths[key]} {key} values for {count} names')
        text_names = [n for n in name_list if isinstance(n, str)]
        if len(set(text_names)) != len(text_names):
            repeated = sorted({n for n in text_names if text_names.count(n) > 1})
            raise JointStateError('duplicate_name',
                                  f"names given more than once: {', '.join(repeated)}")
        time = self._time(stamp, receive_time)
        rows = [k for k, n in enumerate(name_list) if isinstance(n, str) and n in self._index]
        if not rows:
            shown = ', '.join(map(str, name_list[:5])) + (', ...' if count > 5 else '')
            raise JointStateError('missing_joints',
                                  f'none of the configured joints in the message ({shown})')
        columns = [self._index[name_list[k]] for k in rows]
        pos = self._numbers(position, rows, name_list, 'position', nan_is_absent=False)
        vel = eff = None
        if lengths['velocity']:
            vel = self._numbers(velocity, rows, name_list, 'velocity', nan_is_absent=True)
        if lengths['effort']:
            eff = self._numbers(effort, rows, name_list, 'effort', nan_is_absent=True)
        # Only once every value is a number (NaN: absent) is any judged absurd (non_finite takes
        # precedence); abs(NaN) > limit is False, so absent values pass.
        config = self.limits
        for key, values, limit in (('position', pos, config.max_abs_position),
                                   ('velocity', vel, config.max_abs_velocity),
                                   ('effort', eff, config.max_abs_effort)):
            for k, value in zip(rows, values or ()):
                if abs(value) > limit:
                    raise JointStateError('absurd_magnitude', f"|{key}| of joint '{name_list[k]}' "
                                                              f'= {abs(value):g} > {limit:g}')
        self.layout = MessageLayout.of(name_list, rows, columns, self.joint_names)
        velocities, measured = measured_velocities(None if vel is None else np.array(vel))
        return time, columns, np.array(pos), velocities, measured

    def validate_fast(
        self, stamp: int, receive_time: int, names: Sequence[str],
        fields: tuple[Values, ...],
    ) -> Validated | None:
        """
        :meth:`validate` of the ``(position, velocity, effort)`` ``fields`` for the common message.

        The same names as the last valid one and float64 arrays (rclpy's ``array('d')``, numpy,
        views of the raw bytes), every configured position finite, every configured velocity and
        effort finite or NaN (absent), each within its limit, checked in a few vectorised calls.
        ``None`` whenever anything differs or fails: the full rules then run (and name the
        problem). Same result as the full rules otherwise.
        """
        layout = self.layout
        if layout is None or names != layout.names:
            return None
        if not (type(stamp) is int and type(receive_time) is int and stamp >= 0):
            return None
        position, velocity, effort = (float_array(fields[0]), float_array(fields[1]),
                                      float_array(fields[2]))
        count = len(layout.names)
        if (position is None or velocity is None or effort is None or position.size != count
                or velocity.size not in (0, count) or effort.size not in (0, count)):
            return None
        rows, config = layout.rows, self.limits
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
                    velocity = NO_VALUES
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
        """Return the time used (ns): the stamp, or the receive time for a zero stamp."""
        if not (is_integer(stamp) and is_integer(receive_time)):
            raise JointStateError('non_finite', f'stamp {stamp!r} or receive time '
                                                f'{receive_time!r} is not integer nanoseconds')
        return int(receive_time) if stamp == ZERO_STAMP else int(stamp)

    @staticmethod
    def _numbers(values: Values, rows: list[int], names: list[str], key: str,
                 nan_is_absent: bool) -> list[float]:
        """
        Return the configured joints' ``key`` values, checked finite.

        NaN passes too when ``nan_is_absent`` (the broadcaster's mark of an absent interface).
        """
        picked = []
        for k in rows:
            try:
                value = float(values[k])
            except Exception:  # noqa: BLE001 - any malformed value is a rejection
                raise JointStateError('non_finite', f"{key} of joint '{names[k]}' is not a "
                                                    f'number: {values[k]!r}') from None
            if not math.isfinite(value) and not (nan_is_absent and math.isnan(value)):
                note = ' (only NaN marks an absent interface)' if nan_is_absent else ''
                raise JointStateError('non_finite',
                                      f"{key} of joint '{names[k]}' is {value}{note}")
            picked.append(value)
        return picked

    def chain_efforts(self, effort: Values) -> FloatArray | None:
        """
        Return the efforts of the message just validated, in the robot's joint order.

        That is when it names every configured joint (its layout is ``self.layout``) and each
        has a finite effort; ``None`` otherwise (a partial message, a NaN effort: an absent
        interface).
        """
        layout, count = self.layout, len(self.joint_names)
        if layout is None or len(effort) != len(layout.names):
            return None
        rows = layout.rows
        if (len(layout.names) if rows is None else len(rows)) != count:
            return None
        values = float_array(effort)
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
