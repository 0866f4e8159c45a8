"""
The compiled fast path: one steady JointState from its bytes to the output bytes in one call.

:class:`StreamFastPath` stands in for :meth:`JointStream.push
<manip_kinematics.stream.joint_stream.JointStream.push>`, the compiled kernel and the serialized
output fill (``SerializedOutputMessages.fill_finite`` of the ROS layer) for the common input, in
``fast_path.c``, and declines everything else, changing nothing.

Who owns what: the stream owns its state. The fast path asks it through its public interface
only: :meth:`~manip_kinematics.stream.joint_stream.JointStream.steady_state` (the arrays and
numbers the C side arms on), :attr:`~manip_kinematics.stream.joint_stream.JointStream.estimators`
(the fits it updates in place) and, for each message it takes,
:meth:`~manip_kinematics.stream.joint_stream.JointStream.commit_sample`. The C side holds each
buffer it writes (the stream's merged arrays, the output bytes) as a ``Py_buffer`` while it may
write it, and the stream clears those arrays in place, so no pointer outlives its array.
"""

from __future__ import annotations

from collections.abc import Callable
from enum import IntEnum
from typing import Any, Protocol

from manip_kinematics.arrays import FloatArray
from manip_kinematics.compiled import kernel as compiled
from manip_kinematics.compiled.kernel import CompiledCausalSavitzkyGolay, Kernel, KernelUnavailable
from manip_kinematics.method.outputs import Outputs
from manip_kinematics.stream.joint_stream import JointStream
from manip_kinematics.stream.rules import MessageLayout
from manip_kinematics.wire.cdr import JointStateLayout
from manip_kinematics.wire.fill_plan import IndexArray
import numpy as np
import numpy.typing as npt


class OutputSlots(Protocol):
    """
    Where a fill writes in the serialized output buffer (what ``slots()`` returns).

    Indices count float64 items of ``buffer``, ``stamps`` bytes: ``doubles`` take the gather
    row's ``pick`` entries, ``position`` and ``velocity`` take ``q`` and ``qd`` in joint order,
    ``effort`` takes ``row[effort_row:]``.
    """

    @property
    def buffer(self) -> npt.NDArray[np.uint8]: ...

    @property
    def doubles(self) -> IndexArray: ...

    @property
    def pick(self) -> IndexArray: ...

    @property
    def stamps(self) -> IndexArray: ...

    @property
    def position(self) -> IndexArray: ...

    @property
    def velocity(self) -> IndexArray: ...

    @property
    def effort(self) -> IndexArray: ...

    @property
    def effort_row(self) -> int: ...


class SerializedOutputs(Protocol):
    """The serialized output messages the fast path writes (the ROS layer's, by this shape)."""

    def gather(self, outputs: Outputs, sample: int = 0) -> FloatArray: ...

    def slots(self) -> OutputSlots: ...


class FastPathStatus(IntEnum):
    """What :meth:`StreamFastPath.push` returns (the C side returns these very members)."""

    DECLINED = 0  # not the common case: nothing changed, the stream takes the message
    PUBLISH = 1  # accepted, a sample: every output and the stamp are in the bytes
    ESTIMATE_NON_FINITE = 2  # accepted, the estimate is not finite: the estimator was reset
    OUTPUT_NON_FINITE = 3  # accepted, a sample, but an output is not finite: nothing written


class StreamFastPath:
    """
    The common input in one C call.

    The JointState checks, the merge, the Savitzky-Golay update, the outputs and their serialized
    bytes (``fast_path.c``).

    ``stream`` stays the owner of every piece of state: it must be built with
    ``fit=CompiledCausalSavitzkyGolay``; the C side updates the stream's own fits and merged
    arrays in place and reports each message it took by calling ``stream.commit_sample`` (so
    :meth:`push` is the C call itself, no Python frame in between). :meth:`rearm`
    after each message the stream took itself hands the C side the stream's steady state: the
    last accepted message's byte layout (every configured joint in it), the estimator warm, the
    measured-velocity pattern of the fits in use. :meth:`push` then takes a message of that
    layout and returns a :class:`FastPathStatus`:

    - ``DECLINED``: anything but the common case (another layout, a zero, late, same, backwards
      stamp or a gap, a rejection, another NaN-velocity pattern, a singular fit): nothing
      changed; the caller pushes the message into ``stream``, which decides and names.
    - ``PUBLISH``: accepted, a sample; every output and the stamp are in the bytes of
      ``messages`` (what ``fill_finite`` writes for it).
    - ``ESTIMATE_NON_FINITE``: accepted, the estimate is not finite: the stream reset its
      estimator, as :meth:`JointStream.push` does; nothing to publish.
    - ``OUTPUT_NON_FINITE``: accepted, a sample, but an output is not finite: nothing written
      (``fill_finite`` returns False).

    test/compiled/test_fast_path.py fuzzes it against the numpy stream and core for identical
    decisions, reasons, state and (to rounding) outputs.
    """

    def __init__(self, stream: JointStream, kernel: Kernel, messages: SerializedOutputs) -> None:
        extension = compiled.extension()
        if extension is None:
            raise KernelUnavailable(compiled.BUILD_PROBLEM)
        positions, velocities = stream.estimators
        if not (isinstance(positions, CompiledCausalSavitzkyGolay)
                and isinstance(velocities, CompiledCausalSavitzkyGolay)):
            raise ValueError("the stream's fits must be CompiledCausalSavitzkyGolay")
        if tuple(stream.joint_names) != tuple(kernel.robot.joint_names):
            raise ValueError('the stream and the kernel name different joints')
        layout, n = kernel.layout, kernel.robot.dof
        # the kernel-buffer index of every gather-row entry: gather a buffer holding 0, 1, 2 ...
        index = np.arange(layout.size, dtype=np.float64)[None, :]
        row = messages.gather(layout.views(index)).astype(np.int64)
        slots = messages.slots()
        doubles = np.concatenate((slots.doubles, slots.position, slots.velocity, slots.effort))
        sources = np.concatenate((
            row[slots.pick], layout.size + np.arange(slots.position.size),
            layout.size + n + np.arange(slots.velocity.size),
            row[slots.effort_row + np.arange(slots.effort.size)]))
        config = stream.config
        self._stream = stream
        self._native = extension.StreamFastPath(
            kernel.native, positions.native, velocities.native, slots.buffer, _int64s(doubles),
            _int64s(sources), _int64s(row), _int64s(slots.stamps),
            float(config.max_abs_position), float(config.max_abs_velocity),
            float(config.max_abs_effort), stream.reset_gap_ns, tuple(FastPathStatus),
            stream.commit_sample)
        self.push: Callable[[bytes, int], FastPathStatus] = self._native.push
        """
        Take one serialized JointState received at ``receive_time`` (ns); a FastPathStatus.

        Example (``fast`` armed on a warm stream of ur5e messages, ``raw`` the next one)::

            >>> fast.push(raw, receive_time)
            <FastPathStatus.PUBLISH: 1>
        """
        self._armed_for: tuple[JointStateLayout, MessageLayout] | None = None
        self._arm_prefix: tuple[Any, ...] = ()

    @property
    def armed(self) -> bool:
        """Whether :meth:`push` can take a message now."""
        return bool(self._native.armed)

    @property
    def taken(self) -> int:
        """Return the messages the fast path took (any status but ``DECLINED``)."""
        return int(self._native.taken)

    def disarm(self) -> None:
        """Decline every message until the next :meth:`rearm`."""
        self._native.disarm()

    @property
    def layout(self) -> JointStateLayout | None:
        """Return the byte layout the path was last armed for (``None``: not armed yet)."""
        armed_for = self._armed_for
        return None if armed_for is None else armed_for[0]

    def has_finite_efforts(self, raw: bytes) -> bool:
        """
        Return whether ``raw``, of the armed byte layout, carries a finite effort.

        False when it is too short for that layout (:meth:`push` declines it anyway).
        """
        layout = self.layout
        if layout is None or not layout.effort_count:
            return False
        if len(raw) < layout.effort_offset + 8 * layout.effort_count:
            return False
        efforts = np.frombuffer(raw, dtype='<f8', count=layout.effort_count,
                                offset=layout.effort_offset)
        return bool(np.isfinite(efforts).any())

    def rearm(self, layout: JointStateLayout | None, sampled: bool) -> None:
        """
        Arm on the stream's steady state when there is one, else disarm.

        Called after ``stream`` took a message itself (of byte ``layout``; ``sampled``: it
        returned a sample).
        """
        native = self._native
        steady = self._stream.steady_state() if sampled and layout is not None else None
        if steady is None or layout is None:
            native.disarm()
            return
        accepted = steady.layout
        if self._armed_for is None or self._armed_for[0] is not layout \
                or self._armed_for[1] is not accepted:
            prefix = self._layout_arguments(layout, accepted)
            if prefix is None:
                native.disarm()
                return
            self._armed_for, self._arm_prefix = (layout, accepted), prefix
        native.arm(*self._arm_prefix, steady.mask, steady.q, steady.qd, steady.measured,
                   steady.time, steady.origin, steady.last_time)

    def _layout_arguments(
        self, layout: JointStateLayout, accepted: MessageLayout
    ) -> tuple[Any, ...] | None:
        """
        Return the byte-layout arguments of ``arm``.

        None unless the message names every configured joint (a partial message is a merge of
        sources: the Python path's).
        """
        if list(accepted.names) != list(layout.names):
            return None
        n = len(self._stream.joint_names)
        if accepted.rows is None and isinstance(accepted.columns, slice):
            rows = np.arange(n)
        else:
            picked = (np.arange(len(accepted.names)) if accepted.rows is None
                      else np.asarray(accepted.rows))
            columns = np.asarray(accepted.columns)
            if columns.size != n:
                return None
            rows = np.empty(n, dtype=np.int64)
            rows[columns] = picked
        return (layout.size, layout.key, _int64s(np.array(layout.key_slices).ravel()),
                layout.position_offset, layout.velocity_offset, layout.effort_offset,
                layout.velocity_count, layout.effort_count, _int64s(rows))


def _int64s(values: npt.ArrayLike) -> bytes:
    return np.ascontiguousarray(values, dtype=np.int64).tobytes()
