"""
The compiled fast path: one steady JointState from its bytes to the output bytes in one call.

:class:`StreamFastPath` stands in for :meth:`JointStream.push
<manip_kinematics.stream.joint_stream.JointStream.push>`, the compiled kernel and
:meth:`SerializedOutputMessages.fill_finite
<manip_kinematics.ros.messages.SerializedOutputMessages.fill_finite>` for the common input, in
``_kernel.c`` (``StreamFastPath``), and declines everything else, changing nothing.
"""

from __future__ import annotations

from typing import Any, TYPE_CHECKING

from manip_kinematics.compiled import kernel as compiled
from manip_kinematics.compiled.kernel import CompiledCausalSavitzkyGolay, Kernel, KernelUnavailable
from manip_kinematics.stream.joint_stream import JointStream
import numpy as np
import numpy.typing as npt

if TYPE_CHECKING:  # messages.py needs rclpy; this module does not
    from manip_kinematics.ros.messages import SerializedOutputMessages
    from manip_kinematics.wire.cdr import JointStateLayout


class StreamFastPath:
    """
    The common input in one C call.

    The JointState checks, the merge, the Savitzky-Golay update, the outputs and their serialized
    bytes (``_kernel.c``, ``StreamFastPath``).

    ``stream`` stays the owner of every piece of state: it must be built with
    ``fit=CompiledCausalSavitzkyGolay``, and the C side updates the stream's own fits and merged
    arrays in place, and the counters here. :meth:`rearm` after each message the stream took
    itself hands the C side the stream's steady state: the last accepted message's byte layout
    (every configured joint in it), the estimator warm, the measured-velocity pattern of the fits
    in use. :meth:`push` then takes a message of that layout and returns:

    - :data:`DECLINED` (0): anything but the common case (another layout, a zero, late, same,
      backwards stamp or a gap, a rejection, another NaN-velocity pattern, a singular fit):
      nothing changed; the caller pushes the message into ``stream``, which decides and names.
    - :data:`PUBLISH` (1): accepted, a sample; every output and the stamp are in the bytes of
      ``messages`` (what :meth:`SerializedOutputMessages.fill_finite` writes for it).
    - :data:`ESTIMATE_NON_FINITE` (2): accepted, the estimate is not finite: the stream reset its
      estimator, as :meth:`JointStream.push` does; nothing to publish.
    - :data:`OUTPUT_NON_FINITE` (3): accepted, a sample, but an output is not finite: nothing
      written (``fill_finite`` returns False).

    test/test_kernel_stream.py fuzzes it against the stream alone for identical decisions,
    reasons, state and bytes.
    """

    DECLINED, PUBLISH, ESTIMATE_NON_FINITE, OUTPUT_NON_FINITE = 0, 1, 2, 3

    def __init__(self, stream: JointStream, kernel: Kernel,
                 messages: SerializedOutputMessages) -> None:
        extension = compiled.extension()
        if extension is None:
            raise KernelUnavailable(compiled.BUILD_PROBLEM)
        positions, velocities = stream._positions, stream._velocities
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
            kernel._native, positions._fit, velocities._fit, slots.buffer, _int64s(doubles),
            _int64s(sources), _int64s(row), _int64s(slots.stamps),
            float(config.max_abs_position), float(config.max_abs_velocity),
            float(config.max_abs_effort), int(stream._reset_gap))
        self._native_push = self._native.push
        self.taken = 0  # messages the fast path took (any status but DECLINED)
        self._armed_for: tuple[object, object] | None = None
        self._arm_prefix: tuple[Any, ...] = ()

    @property
    def armed(self) -> bool:
        """Whether :meth:`push` can take a message now."""
        return bool(self._native.armed)

    def push(self, raw: bytes, receive_time: int) -> int:
        """One serialized JointState received at ``receive_time`` (ns); a status above."""
        status: int = self._native_push(raw, receive_time)
        if status:
            self.taken += 1
            stream = self._stream
            stream._received += 1
            stream._last_receive = receive_time
            stream._receive_times.append(receive_time)
            stream._last_time = self._native.last_time
            if status == self.ESTIMATE_NON_FINITE:
                stream._reset_estimators('non_finite_estimate')
                stream._waiting = 'estimate not finite (estimator reset)'
                self._native.disarm()
            else:
                stream._processed += 1
                stream._waiting = ''
        return status

    def disarm(self) -> None:
        """Decline every message until the next :meth:`rearm`."""
        self._native.disarm()

    @property
    def layout(self) -> JointStateLayout | None:
        """Return the byte layout the path was last armed for (``None``: not armed yet)."""
        armed_for = self._armed_for
        return None if armed_for is None else armed_for[0]  # type: ignore[return-value]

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
        Arm on the stream's state when that is steady, else disarm.

        Called after ``stream`` took a message itself (of byte ``layout``; ``sampled``: it
        returned a sample).
        """
        stream, native = self._stream, self._native
        accepted = stream._rules.layout
        if (not sampled or layout is None or accepted is None or stream._mask is None
                or stream._origin is None or stream._last_time is None):
            native.disarm()
            return
        if self._armed_for is None or self._armed_for[0] is not layout \
                or self._armed_for[1] is not accepted:
            prefix = self._layout_arguments(layout, accepted)
            if prefix is None:
                native.disarm()
                return
            self._armed_for, self._arm_prefix = (layout, accepted), prefix
        merged = stream._merged
        native.arm(*self._arm_prefix, stream._mask, merged.q, merged.qd, merged.measured,
                   merged.time, int(stream._origin), int(stream._last_time))

    def _layout_arguments(self, layout: JointStateLayout, accepted: Any) -> tuple[Any, ...] | None:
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
