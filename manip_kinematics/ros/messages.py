"""
Output messages for the live node, laid out from the output table (:mod:`.output_table`).

One sample's values go in one flat row (:class:`~manip_kinematics.wire.output_table.FillPlan`: the
gather row of the outputs, then ``q``, ``qd``); one fancy index hands every message field its
numbers. Two forms, filled from the same plan:

- :class:`OutputMessages`: one rclpy message object per topic, built once and refilled in
  place (rclpy serialises on ``publish``, so reuse is safe);
- :class:`SerializedOutputMessages`: every topic's CDR bytes in one buffer, refilled in place
  and published as serialized messages, which skips rclpy's per-field conversion on every
  publish. Each topic's template is rclpy's own serialization of its sentinel message
  (:func:`rclpy_template`), so the layout is the middleware's by construction.

:class:`ExternalOutputMessages` does the same for the estimate rows (``gripper/external_wrench``,
``joint_efforts_residual``), :class:`ContactOutputMessages` for the momentum observer's
(``joint_external_torques``, ``gripper/contact``, ``contact/<joint>``).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
import importlib
from typing import Any

from builtin_interfaces.msg import Time
from diagnostic_msgs.msg import DiagnosticStatus, KeyValue
from geometry_msgs.msg import Vector3
from manip_kinematics.arrays import FloatArray
from manip_kinematics.method.outputs import Outputs, WrenchFrame
from manip_kinematics.wire.cdr import (
    FLOAT_SENTINEL,
    MessageBuffer,
    NANOSEC_SENTINEL,
    SEC_SENTINEL,
    Template,
    TemplateError,
)
from manip_kinematics.wire.fill_plan import FillPlan
from manip_kinematics.wire.output_table import MESSAGES, Output, TABLE, Topic
import numpy as np
import numpy.typing as npt
from rclpy.serialization import deserialize_message, serialize_message

IndexArray = npt.NDArray[np.intp]


def message_class(type_name: str) -> type:
    """Return the rclpy message class of ``pkg/msg/Name``."""
    package, _, name = type_name.split('/')
    return getattr(importlib.import_module(f'{package}.msg'), name)  # type: ignore[no-any-return]


class _MessageClasses(dict[str, type]):
    """Type name -> rclpy message class, imported on first use."""

    def __missing__(self, type_name: str) -> type:
        cls = self[type_name] = message_class(type_name)
        return cls


MESSAGE_TYPES: dict[str, type] = _MessageClasses()
"""The rclpy message class of every type name (those of the output table, or any other)."""


def set_vector(target: Vector3, values: FloatArray) -> None:
    """Copy a ``(3,)`` array into a Vector3."""
    x, y, z = values.tolist()
    target.x, target.y, target.z = x, y, z


def stamp_message(total_nanoseconds: int) -> Time:
    """Return a builtin_interfaces/Time from integer nanoseconds."""
    sec, nanosec = divmod(int(total_nanoseconds), 1_000_000_000)
    return Time(sec=sec, nanosec=nanosec)


def build_message(type_name: str, fields: Mapping[str, Any]) -> Any:
    """Return an rclpy message of ``type_name`` with the nested ``fields`` set (others default)."""
    message = MESSAGE_TYPES[type_name]()
    _assign(message, fields)
    return message


def _assign(target: Any, fields: Mapping[str, Any]) -> None:
    for name, value in fields.items():
        if isinstance(value, Mapping):
            _assign(getattr(target, name), value)
        else:
            setattr(target, name, value)


def _resolve(message: Any, path: str) -> tuple[Any, str]:
    """Return the object holding the field ``path`` of ``message``, and the field's name."""
    *parents, last = path.split('.')
    for part in parents:
        message = getattr(message, part)
    return message, last


def rclpy_template(type_name: str, fields: Mapping[str, Any], slots: int,
                   stamped: bool, flagged: Sequence[Mapping[str, Any]] = ()) -> Template:
    """
    Return the template of a sentinel message (``fields``) as rclpy serializes it.

    ``flagged``: the sentinel message with each boolean slot in turn true
    (:meth:`~manip_kinematics.wire.fill_plan.FillPlan.sentinel_message`), serialized too to
    locate the flags.

    Fast CDR leaves alignment padding as its buffer held it: the padding is set to zero
    (:meth:`~manip_kinematics.wire.cdr.Template.zero_padding`) when the zeroed bytes read back as
    the message, so that the bytes do not depend on the heap. Raises
    :class:`~manip_kinematics.wire.cdr.TemplateError` when the bytes are not a template
    (:meth:`~manip_kinematics.wire.cdr.Template.locate`).
    """
    message = build_message(type_name, fields)
    others = [bytes(serialize_message(build_message(type_name, f))) for f in flagged]
    template = Template.locate(bytes(serialize_message(message)), slots, stamped, others)
    try:
        zeroed = template.zero_padding(fields)
        if deserialize_message(zeroed.data, type(message)) == message:
            return zeroed
    except Exception:  # noqa: BLE001 - whatever rclpy raises, the zeroed bytes are not it
        pass
    return template  # the middleware's bytes as they are: a template all the same


class _Objects:
    """The message objects of a plan's topics, refilled from an extended row."""

    def __init__(self, plan: FillPlan, joint_names: Sequence[str]) -> None:
        self.messages: list[Any] = []
        self.headers: list[Any] = []
        self.vectors: list[Any] = []
        # (holder, field, indices, 0 | 1 | 2: the indices are the extended row's, q, qd)
        self.arrays: list[tuple[Any, str, IndexArray | slice, int]] = []
        self.flags: list[tuple[Any, str, int]] = []  # (holder, field, extended-row index)
        picks: list[IndexArray] = []
        n = len(joint_names)
        given = {plan.offsets.get('q', -1): 1, plan.offsets.get('qd', -1): 2}
        for index, topic in enumerate(plan.topics):
            shape = MESSAGES[topic.type]
            fields = plan.sentinel_message(index, joint_names, 0.0, (0, 0))
            message = build_message(topic.type, fields)
            self.messages.append(message)
            if shape.header:
                self.headers.append(message.header)
            for path, indices in zip(shape.fields, plan.fields[index]):
                holder, name = _resolve(message, path)
                if shape.boolean:
                    self.flags.append((holder, name, int(indices[0])))
                elif shape.per_joint:
                    run = _as_slice(indices)
                    whole = isinstance(run, slice) and run.stop - run.start == n
                    source = given.get(run.start, 0) if whole else 0  # type: ignore[union-attr]
                    self.arrays.append((holder, name, run, source))
                else:
                    self.vectors.append(getattr(holder, name))
                    picks.append(indices)
        self.pick = np.concatenate(picks or [np.zeros(0, dtype=np.intp)])
        #: whether a fill reads the given part of the extended row other than as whole q, qd
        self.reads_given = bool((self.pick >= plan.row_size).any()) or any(
            source == 0 and np.arange(plan.size)[indices].max(initial=-1) >= plan.row_size
            for _, _, indices, source in self.arrays)

    def write(self, extended: FloatArray, stamp: Time, q: FloatArray | None = None,
              qd: FloatArray | None = None) -> None:
        """Fill the messages from ``extended``; ``q``, ``qd`` (if given) instead of its part."""
        values = extended[self.pick].tolist()
        for vector, x, y, z in zip(self.vectors, values[0::3], values[1::3], values[2::3]):
            vector.x = x
            vector.y = y
            vector.z = z
        for header in self.headers:
            header.stamp = stamp
        for holder, name, indices, source in self.arrays:
            if source == 1 and q is not None:
                setattr(holder, name, q.tolist())
            elif source == 2 and qd is not None:
                setattr(holder, name, qd.tolist())
            else:
                setattr(holder, name, extended[indices].tolist())
        for holder, name, index in self.flags:
            setattr(holder, name, bool(extended[index] != 0.0))


def _as_slice(indices: IndexArray) -> IndexArray | slice:
    """Return ``indices`` as a slice when they are a run (a view is cheaper than a copy)."""
    if indices.size and np.array_equal(indices, np.arange(indices[0], indices[0] + indices.size)):
        return slice(int(indices[0]), int(indices[0]) + indices.size)
    return indices


def _buffer(plan: FillPlan, joint_names: Sequence[str]) -> MessageBuffer:
    """Return the serialized templates of a plan's topics, by rclpy, in one buffer."""
    templates = []
    for index, topic in enumerate(plan.topics):
        stamp = (SEC_SENTINEL, NANOSEC_SENTINEL)
        fields = plan.sentinel_message(index, joint_names, FLOAT_SENTINEL, stamp)
        flagged = [plan.sentinel_message(index, joint_names, FLOAT_SENTINEL, stamp, k)
                   for k in range(plan.flag_counts[index])]
        try:
            templates.append(rclpy_template(topic.type, fields, plan.slot_counts[index],
                                            MESSAGES[topic.type].header, flagged))
        except TemplateError as error:
            raise TemplateError(f'{topic.name}: {error}') from None
    return MessageBuffer(templates)


def _per_sample_rows() -> list[Output]:
    return [row for row in TABLE if not row.estimate]


class OutputMessages:
    """
    The message objects of ``topics`` (a subset of ``output_topics``), refilled by :meth:`fill`.

    ``joint_efforts`` carries the joint names, the ``position`` and ``velocity`` the outputs were
    computed from (merged, in the robot's joint order) and the computed ``effort``.

    Filling is one gather: every output of a sample goes into one flat row (:meth:`gather`, laid
    out by the table's per-sample ``rows``: the 8 gripper vectors, then the ``n`` forces, the
    ``n`` moments and the ``n`` efforts), ``q`` and ``qd`` after it, one fancy index picks the
    published numbers in message order, and one ``tolist`` hands them to the Vector3 setters.
    """

    def __init__(self, joint_names: Sequence[str], topics: Sequence[Topic],
                 wrench_frame: WrenchFrame, rows: Sequence[Output] | None = None) -> None:
        self.wrench_frame = wrench_frame
        self.joint_names = tuple(joint_names)
        self.topics = list(topics)
        self.plan = FillPlan(_per_sample_rows() if rows is None else rows, self.topics,
                             len(self.joint_names), wrench_frame)
        if self.plan.given != ('q', 'qd'):
            raise ValueError(f'per-sample rows take q and qd only, not {self.plan.given}')
        self.row_size = size = self.plan.row_size  # length of a :meth:`gather` row
        # the extended row [gather row | q | qd] of the sample being filled
        self._extended = np.zeros(self.plan.size)
        self._row = self._extended[:size]
        self._q = self._extended[size:size + len(self.joint_names)]
        self._qd = self._extended[size + len(self.joint_names):]
        self._gather = self.plan.gather
        self._build()

    def _build(self) -> None:
        self._objects = _Objects(self.plan, self.joint_names)

    def messages(self) -> list[tuple[str, object]]:
        """Return ``(topic name, message)`` for every topic, in publication order."""
        return [(t.name, m) for t, m in zip(self.topics, self._objects.messages)]

    def payloads(self) -> list[object]:
        """Return what to hand each topic's ``publish`` after a fill: the message objects."""
        return list(self._objects.messages)

    def set_stamp(self, stamp: Time) -> None:
        """Write ``stamp`` into every header (the rest of the messages unchanged)."""
        for header in self._objects.headers:
            header.stamp = stamp

    def gather(self, outputs: Outputs, sample: int = 0) -> FloatArray:
        """
        Return every output of sample ``sample`` in one flat row.

        The gripper's velocity, omega, acceleration, epsilon and their gripper-axes forms (3
        each), then the reaction forces and moments in ``wrench_frame`` axes (``3 n`` each),
        then the efforts (``n``), as the table's rows use them first.
        """
        return self._gather(outputs, sample)

    def fill(self, outputs: Outputs, stamp: Time, q: FloatArray, qd: FloatArray,
             sample: int = 0) -> None:
        """Write sample ``sample`` of ``outputs`` and the header ``stamp`` into every message."""
        self._gather(outputs, sample, self._row)
        self._write(stamp, q, qd)

    def fill_finite(self, outputs: Outputs, stamp: Time, q: FloatArray, qd: FloatArray,
                    sample: int = 0) -> bool:
        """
        Run :meth:`fill` when every output of the sample (published or not) is finite.

        Otherwise write nothing and return False.
        """
        row = self._gather(outputs, sample, self._row)
        if not np.isfinite(row).all():
            return False
        self._write(stamp, q, qd)
        return True

    def fill_row(self, row: FloatArray, stamp: Time, q: FloatArray, qd: FloatArray) -> None:
        """Write a :meth:`gather` row, the header ``stamp`` and ``q``, ``qd`` into the messages."""
        self._row[:] = row
        self._write(stamp, q, qd)

    def _write(self, stamp: Time, q: FloatArray, qd: FloatArray) -> None:
        """Write the extended row (its gather row filled), ``q``, ``qd`` and ``stamp``."""
        objects = self._objects
        if objects.reads_given:
            self._q[:] = q
            self._qd[:] = qd
        objects.write(self._extended, stamp, q, qd)


@dataclass(frozen=True)
class SerializedSlots:
    """
    The float64 and stamp positions of :class:`SerializedOutputMessages`'s buffer.

    What a fill writes where. Indices count float64 items of the buffer, offsets bytes.
    General form: ``items`` (every slot) takes ``[gather row | q | qd][sources]``. The form
    ``kernel.StreamFastPath`` reads: ``doubles`` take ``row[pick]``, ``position`` and
    ``velocity`` take ``q`` and ``qd`` in joint order, ``effort`` takes
    ``row[effort_row:]`` (empty: the efforts are among ``doubles``).
    """

    buffer: npt.NDArray[np.uint8]  # the bytes :meth:`SerializedOutputMessages.payloads` cuts
    doubles: IndexArray  # each vector component's item, taking row[pick[k]]
    pick: IndexArray  # the :meth:`OutputMessages.gather` row index of each
    stamps: IndexArray  # byte offset of each header's stamp.sec (nanosec follows)
    position: IndexArray  # joint_efforts items: q (empty without that topic)
    velocity: IndexArray  # qd
    effort: IndexArray  # items taking row[effort_row + k] (empty)
    effort_row: int
    items: IndexArray  # every slot's item
    sources: IndexArray  # each slot's index in [gather row | q | qd]


class SerializedOutputMessages(OutputMessages):
    """
    :class:`OutputMessages` as serialized messages, every topic's CDR bytes in one buffer.

    The buffer holds each topic's template (:func:`rclpy_template`, rclpy's serialization of
    its sentinel message), so a fill is one scatter of the gathered row into the buffer's
    float64 slots and two of the stamp; :meth:`payloads` cuts each topic's bytes out. The bytes
    are little-endian CDR on any host. rclpy publishes ``bytes`` as a serialized message,
    skipping the conversion of the Python message (about 10 of the 15 µs a WrenchStamped costs
    to publish here). Raises :class:`~manip_kinematics.wire.cdr.TemplateError` (naming the topic)
    when the middleware's serialization is not a template (e.g. not little-endian CDR); the node
    then publishes :class:`OutputMessages`.
    """

    def _build(self) -> None:
        self._bytes = _buffer(self.plan, self.joint_names)
        self._float64 = self._bytes.float64
        self._uint32 = self._bytes.uint32
        self._items = self._bytes.items
        self._sec_items = self._bytes.sec_items
        self._pick = self.plan.pick

    def messages(self) -> list[tuple[str, object]]:
        """Return ``(topic name, message)`` of every topic: its bytes as rclpy reads them."""
        return [(t.name, deserialize_message(p, MESSAGE_TYPES[t.type]))
                for t, p in zip(self.topics, self._bytes.payloads())]

    def slots(self) -> SerializedSlots:
        """Return where a fill writes in the buffer (for the compiled path)."""
        pick, items, size, n = self._pick, self._items, self.row_size, len(self.joint_names)
        in_row, in_q = pick < size, (pick >= size) & (pick < size + n)
        in_qd = pick >= size + n
        legacy = all(not part.any() or np.array_equal(pick[part] - start, np.arange(n))
                     for part, start in ((in_q, size), (in_qd, size + n)))
        if not legacy:
            raise ValueError('q or qd fill more than one field: use SerializedSlots.sources')
        none = np.zeros(0, dtype=np.intp)
        return SerializedSlots(self._bytes.buffer, items[in_row], pick[in_row],
                               4 * self._sec_items, items[in_q], items[in_qd], none, size,
                               items, pick)

    def _write(self, stamp: Time, q: FloatArray, qd: FloatArray) -> None:
        """Write the extended row (its gather row filled), ``q``, ``qd`` and ``stamp``."""
        self._q[:] = q
        self._qd[:] = qd
        self._float64[self._items] = self._extended[self._pick]
        self._uint32[self._sec_items] = stamp.sec & 0xFFFFFFFF  # int32 in two's complement
        self._uint32[self._sec_items + 1] = stamp.nanosec

    def set_stamp(self, stamp: Time) -> None:
        """Write ``stamp`` into every header's bytes."""
        self._uint32[self._sec_items] = stamp.sec & 0xFFFFFFFF
        self._uint32[self._sec_items + 1] = stamp.nanosec

    def payloads(self) -> list[object]:
        """Return every topic's serialized message (``bytes``) as last filled, in order."""
        return list(self._bytes.payloads())


def diagnostic_status(
    name: str, hardware_id: str, level: bytes, message: str, values: Sequence[tuple[str, object]]
) -> DiagnosticStatus:
    """Return a DiagnosticStatus with ``values`` as string key-value pairs."""
    return DiagnosticStatus(
        level=level, name=name, hardware_id=hardware_id, message=message,
        values=[KeyValue(key=k, value=str(v)) for k, v in values],
    )


@dataclass(frozen=True)
class GivenSlots:
    """
    Where :class:`GivenOutputMessages`'s serialized fill writes (for the compiled fast path).

    ``items`` (float64 items of ``buffer``) take the extended row's ``pick`` entries, the bytes
    ``flags`` its ``flag_pick`` entries as 0 or 1; ``stamps`` the byte offset of each header's
    ``stamp.sec``. ``offsets``: where each given value (``external_force``, ``q`` ...) starts in
    the extended row.
    """

    buffer: npt.NDArray[np.uint8]
    items: IndexArray
    pick: IndexArray
    flags: IndexArray
    flag_pick: IndexArray
    stamps: IndexArray
    offsets: Mapping[str, int]


class GivenOutputMessages:
    """
    Topics of rows whose values the caller hands in (estimate rows), refilled per sample.

    As serialized (CDR) bytes laid out by rclpy, like :class:`SerializedOutputMessages`
    (raises :class:`~manip_kinematics.wire.cdr.TemplateError` when they cannot be), or, with
    ``serialized=False``, message objects. ``rows``: the table rows the layout is for (``topics``
    any subset of their topics).
    """

    def __init__(self, joint_names: Sequence[str], topics: Sequence[Topic],
                 rows: Sequence[Output], serialized: bool = True) -> None:
        self.joint_names = tuple(joint_names)
        self.topics = list(topics)
        self.serialized = serialized
        self.plan = FillPlan(rows, self.topics, len(self.joint_names))
        if self.plan.computed:
            raise ValueError(f'estimate rows carry no computed outputs: {self.plan.computed}')
        if serialized:
            self._bytes = _buffer(self.plan, self.joint_names)
        else:
            self._objects = _Objects(self.plan, self.joint_names)

    def fill_values(self, stamp: Time, values: Mapping[str, npt.ArrayLike]) -> None:
        """Write one sample: ``values`` (every name of ``plan.given``) and the header ``stamp``."""
        extended = self.plan.extended(np.zeros(0), values)
        if self.serialized:
            self._bytes.write(extended[self.plan.pick], stamp.sec, stamp.nanosec,
                              extended[self.plan.flag_pick] != 0.0)
        else:
            self._objects.write(extended, stamp)

    def slots(self) -> GivenSlots:
        """Return where a serialized fill writes (``ValueError`` for message objects)."""
        if not self.serialized:
            raise ValueError('message objects have no slots: serialized=False')
        plan, data = self.plan, self._bytes
        return GivenSlots(data.buffer, data.items, plan.pick, data.flag_items, plan.flag_pick,
                          4 * data.sec_items, dict(plan.offsets))

    def payloads(self) -> list[object]:
        """Return what to hand each topic's ``publish`` after a fill: bytes or message objects."""
        if self.serialized:
            return list(self._bytes.payloads())
        return list(self._objects.messages)


class ExternalOutputMessages(GivenOutputMessages):
    """
    The estimate rows' topics (``external_topics``, any subset), refilled per sample.

    As serialized (CDR) bytes laid out by rclpy, like :class:`SerializedOutputMessages`
    (raises :class:`~manip_kinematics.wire.cdr.TemplateError` when they cannot be), or, with
    ``serialized=False``, message objects.

    ``joint_efforts_residual`` carries the joint names, the ``position`` and ``velocity`` the
    model used and, as ``effort``, the measured minus the model's efforts.
    """

    def __init__(self, joint_names: Sequence[str], topics: Sequence[Topic],
                 serialized: bool = True, rows: Sequence[Output] | None = None) -> None:
        estimate_rows = ([r for r in TABLE if r.estimate and not r.contact] if rows is None
                         else rows)
        super().__init__(joint_names, topics, estimate_rows, serialized)

    def fill(self, stamp: Time, wrench: FloatArray, q: FloatArray, qd: FloatArray,
             residual: FloatArray, drive_effort: FloatArray | None = None) -> None:
        """
        Write one sample and the header ``stamp``.

        ``wrench`` ``[F; M]`` (6, gripper axes, at M), the joint state the model used, the
        effort residual and the drive efforts (``(n,)`` each; ``None``: the residual's place).
        """
        self.fill_values(stamp, {
            'external_force': wrench[:3], 'external_moment': wrench[3:], 'q': q, 'qd': qd,
            'effort_residual': residual,
            'drive_effort': residual if drive_effort is None else drive_effort})


class ContactOutputMessages(GivenOutputMessages):
    """
    The momentum observer's topics (``contact_topics``, any subset), refilled per sample.

    ``joint_external_torques`` (JointState: the joint names, the ``position`` and ``velocity``
    the observer took, ``effort`` ``tau_ext``), ``gripper/contact`` (Bool: any joint in
    contact), ``contact/<joint>`` (Bool: that joint in contact). Serialized or objects, as
    :class:`GivenOutputMessages`.
    """

    def __init__(self, joint_names: Sequence[str], topics: Sequence[Topic],
                 serialized: bool = True, rows: Sequence[Output] | None = None) -> None:
        super().__init__(joint_names, topics,
                         [r for r in TABLE if r.contact] if rows is None else rows, serialized)

    def fill(self, stamp: Time, q: FloatArray, qd: FloatArray, external_torque: FloatArray,
             contact: bool, exceeding: npt.ArrayLike) -> None:
        """
        Write one sample and the header ``stamp``.

        The joint state the observer took and its ``tau_ext`` (``(n,)`` each, finite), whether
        the arm is in contact and which joints are (``(n,)`` booleans).
        """
        self.fill_values(stamp, {
            'q': q, 'qd': qd, 'external_torque': external_torque, 'contact': float(contact),
            'contact_joints': np.asarray(exceeding, dtype=np.float64)})
