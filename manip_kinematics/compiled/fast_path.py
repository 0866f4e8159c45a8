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

With the momentum observer on (:meth:`StreamFastPath.attach_observer`) the same call also steps
the compiled observer (:class:`~manip_kinematics.compiled.observer.CompiledMomentumObserver`,
whose C state the Python path feeds as well), applies the misfit rules and the friction hint of
:class:`~manip_kinematics.stream.external_loads.ExternalLoads`, fits the wrench (``wrench.c``)
and writes the bytes of the estimate's and the observer's topics; the loads count each such
sample by :meth:`ExternalLoads.commit_compiled
<manip_kinematics.stream.external_loads.ExternalLoads.commit_compiled>`.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from enum import IntEnum
from typing import Any, Protocol

from manip_kinematics.arrays import FloatArray
from manip_kinematics.compiled import kernel as compiled
from manip_kinematics.compiled.kernel import (
    CompiledCausalSavitzkyGolay,
    Kernel,
    KernelUnavailable,
    wrench_estimate,
    wrench_out_size,
)
from manip_kinematics.compiled.observer import CompiledMomentumObserver
from manip_kinematics.method.external import MAX_DAMPING, SINGULAR_THRESHOLD, WrenchEstimate
from manip_kinematics.method.outputs import Outputs
from manip_kinematics.model.description import EffortMeaning
from manip_kinematics.stream import external_loads as rules
from manip_kinematics.stream.external_loads import ExternalLoads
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


class GivenSlots(Protocol):
    """Where an estimate's serialized messages are filled (the ROS layer's ``GivenSlots``)."""

    @property
    def buffer(self) -> npt.NDArray[np.uint8]: ...

    @property
    def items(self) -> IndexArray: ...

    @property
    def pick(self) -> IndexArray: ...

    @property
    def flags(self) -> IndexArray: ...

    @property
    def flag_pick(self) -> IndexArray: ...

    @property
    def stamps(self) -> IndexArray: ...

    @property
    def offsets(self) -> Mapping[str, int]: ...


class SerializedGiven(Protocol):
    """An estimate's serialized messages (``GivenOutputMessages`` of the ROS layer)."""

    def slots(self) -> GivenSlots: ...


def observed_row(dof: int) -> dict[str, tuple[int, int]]:
    """
    Return where each value the observer's part writes stands in its row: ``(start, size)``.

    ``fast_path.c``'s ``OBSERVED_ROW``: the wrench, the joint state, ``-tau_ext`` (the residual
    fitted), the drive efforts and ``tau_ext``.
    """
    return {'external_force': (0, 3), 'external_moment': (3, 3), 'q': (6, dof),
            'qd': (6 + dof, dof), 'effort_residual': (6 + 2 * dof, dof),
            'drive_effort': (6 + 3 * dof, dof), 'external_torque': (6 + 4 * dof, dof)}


def observed_flags(dof: int) -> dict[str, tuple[int, int]]:
    """Return where each flag stands in the observer's flag row (``OBSERVED_FLAGS``)."""
    return {'contact': (0, 1), 'contact_joints': (1, dof)}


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
    def observing(self) -> bool:
        """Whether :meth:`push` also takes the observer's part (:meth:`attach_observer`)."""
        return bool(self._native.observing)

    def attach_observer(self, loads: ExternalLoads, outputs: Sequence[SerializedGiven]) -> bool:
        """
        Take the momentum observer's part of every input in :meth:`push` from now on.

        ``loads``: the node's external loads, whose observer must be the compiled one carrying
        the contact detector (:attr:`ExternalLoads.shared_detector
        <manip_kinematics.stream.external_loads.ExternalLoads.shared_detector>`) and whose
        drives read every joint's effort and have the observer's armature; ``outputs``: the
        serialized messages of the estimate's and the observer's topics (their fields among
        :func:`observed_row` and :func:`observed_flags`). Returns whether it is attached (False:
        the loads are not of that kind, and every input with the observer on stays the Python
        path's).

        :meth:`push` then takes an input only when its efforts are all finite, the thresholds
        are known (not calibrating), every joint's integral runs and no restart is due, the
        efforts fit the model (:func:`~manip_kinematics.stream.external_loads.effort_misfit`)
        and the observer's answer and the fit are finite; anything else is ``DECLINED`` with
        nothing changed (the stream's fits and merged arrays and the observer as they were).
        For a ``PUBLISH`` every topic of ``outputs`` is filled: the fit fits, every joint runs.
        """
        observer, drives, shared = loads.observer, loads.drives, loads.shared_detector
        if not isinstance(observer, CompiledMomentumObserver) or not isinstance(
                shared, CompiledMomentumObserver) or shared is not observer:
            return False
        if (loads.tool is not None or not loads.estimate
                or any(m is EffortMeaning.NONE for m in drives.meaning)
                or not bool(np.isfinite(drives.scale).all())
                or not np.array_equal(drives.armature, observer.armature)):
            return False
        dof = observer.robot.dof
        values, flags = observed_row(dof), observed_flags(dof)
        plans = [self._observed_sources(given.slots(), values, flags) for given in outputs]
        if any(plan is None for plan in plans):
            return False
        observer.set_drive(drives)
        size = wrench_out_size(dof)
        last_fit = np.zeros(size + dof)
        constants = np.array([rules.ZERO_MODEL_EFFORT, rules.REST_SPEED, rules.SCALE_MIN_TORQUE,
                              rules.SCALE_BAND, rules.STATIC_RESIDUAL_FLOOR,
                              rules.FRICTION_HINT_SPEED, SINGULAR_THRESHOLD, MAX_DAMPING])
        native = self._native
        # the observer's armature (its momentum's) is the drive effort's I_a too: one source
        native.attach_observer(observer.native, loads.commit_compiled, last_fit,
                               loads.fit.period_friction_sum, loads.fit.period_friction_count,
                               constants.tobytes())
        for plan in plans:
            assert plan is not None
            native.add_observer_output(*plan)

        def newest_fit() -> WrenchEstimate:
            return wrench_estimate(last_fit[:size], last_fit[size:])

        loads.compiled_fit = newest_fit
        return True

    def detach_observer(self) -> None:
        """Leave every input with the observer on to the Python path again."""
        self._native.detach_observer()

    @staticmethod
    def _observed_sources(
        slots: GivenSlots, values: dict[str, tuple[int, int]], flags: dict[str, tuple[int, int]]
    ) -> tuple[Any, ...] | None:
        """Return ``add_observer_output``'s arguments for ``slots``; None: a field it lacks."""
        extent = 1 + max([o + values.get(n, flags.get(n, (0, 0)))[1]
                          for n, o in slots.offsets.items()] + [0])
        to_value = np.full(extent, -1, dtype=np.int64)
        to_flag = np.full(extent, -1, dtype=np.int64)
        for name, offset in slots.offsets.items():
            if name in values:
                start, count = values[name]
                to_value[offset:offset + count] = start + np.arange(count)
            elif name in flags:
                start, count = flags[name]
                to_flag[offset:offset + count] = start + np.arange(count)
            else:
                return None
        sources, flag_sources = to_value[slots.pick], to_flag[slots.flag_pick]
        if (sources < 0).any() or (flag_sources < 0).any():
            return None
        return (slots.buffer, _int64s(slots.items), _int64s(sources), _int64s(slots.flags),
                _int64s(flag_sources), _int64s(slots.stamps))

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
