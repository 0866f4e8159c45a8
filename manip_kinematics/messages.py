"""Core outputs to rclpy messages, on the 1 kHz path: one message object per topic, built once and
refilled in place for every sample (rclpy serialises on ``publish``, so reuse is safe), or, with
:class:`SerializedOutputMessages`, the messages' serialized (CDR) bytes, refilled in place and
published as serialized messages, which skips rclpy's per-field conversion on every publish.

Topic names, types and frame ids come from :func:`manip_kinematics.outputs.output_topics`, the
contract shared with the offline tools.
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt
from builtin_interfaces.msg import Time
from diagnostic_msgs.msg import DiagnosticStatus, KeyValue
from geometry_msgs.msg import Accel, AccelStamped, Twist, TwistStamped, Vector3, WrenchStamped
from rclpy.serialization import deserialize_message, serialize_message
from sensor_msgs.msg import JointState

from manip_kinematics import outputs as contract
from manip_kinematics.cdr import CDR_LITTLE_ENDIAN, CdrWriter
from manip_kinematics.names import topic_tokens
from manip_kinematics.outputs import Outputs, Topic, WrenchFrame, wrench_arrays

FloatArray = npt.NDArray[np.float64]

MESSAGE_TYPES: dict[str, type] = {
    contract.TWIST_TYPE: Twist,
    contract.ACCEL_TYPE: Accel,
    contract.TWIST_STAMPED_TYPE: TwistStamped,
    contract.ACCEL_STAMPED_TYPE: AccelStamped,
    contract.WRENCH_STAMPED_TYPE: WrenchStamped,
    contract.JOINT_STATE_TYPE: JointState,
}

# (linear source, angular source) of each gripper topic, as GripperMotion attribute names.
_GRIPPER_FIELDS = contract.GRIPPER_FIELDS


def set_vector(target: Vector3, values: FloatArray) -> None:
    """Copy a ``(3,)`` array into a Vector3."""
    x, y, z = values.tolist()
    target.x, target.y, target.z = x, y, z


def stamp_message(total_nanoseconds: int) -> Time:
    """A builtin_interfaces/Time from integer nanoseconds."""
    sec, nanosec = divmod(int(total_nanoseconds), 1_000_000_000)
    return Time(sec=sec, nanosec=nanosec)


@dataclass(frozen=True)
class _Slot:
    """A topic's reusable message and where its vectors live in it."""

    topic: Topic
    message: object
    linear: Vector3 | None = None
    angular: Vector3 | None = None
    header: object | None = None
    joint: int = -1  # reactions: index of the joint


#: Order of the gripper vectors in the flat row of :meth:`OutputMessages.gather`.
_GRIPPER_ORDER = ("velocity", "omega", "acceleration", "epsilon",
                  "velocity_local", "omega_local", "acceleration_local", "epsilon_local")


def outputs_finite(outputs: Outputs, wrench_frame: WrenchFrame) -> bool:
    """True when every published number of ``outputs`` is finite (one ``isfinite`` over all)."""
    g = outputs.gripper
    force, moment = wrench_arrays(outputs, wrench_frame)
    arrays = (g.velocity, g.acceleration, g.omega, g.epsilon, g.velocity_local, g.acceleration_local,
              g.omega_local, g.epsilon_local, force, moment, outputs.reactions.effort)
    return bool(np.isfinite(np.concatenate([a.ravel() for a in arrays])).all())


class OutputMessages:
    """The messages of ``topics`` (a subset of ``output_topics``), refilled by :meth:`fill`.

    ``joint_efforts`` carries the joint names, the ``position`` and ``velocity`` the outputs were
    computed from (merged, in the robot's joint order) and the computed ``effort``.

    Filling is one gather: every output of a sample goes into one flat row (:meth:`gather`: the
    8 gripper vectors, then the ``n`` forces, the ``n`` moments and the ``n`` efforts), one fancy
    index picks the published vector components in message order, and one ``tolist`` hands them
    to the Vector3 setters: three attribute sets per vector and no per-topic Python calls.
    """

    def __init__(self, joint_names: Sequence[str], topics: Iterable[Topic], wrench_frame: WrenchFrame) -> None:
        self.wrench_frame = wrench_frame
        self.joint_names = tuple(joint_names)
        self._slots: list[_Slot] = []
        dof = len(joint_names)
        tokens = topic_tokens(joint_names)
        reaction_index = {contract.REACTIONS_PREFIX + token: i for i, token in enumerate(tokens)}
        gripper_offset = {name: 3 * k for k, name in enumerate(_GRIPPER_ORDER)}
        force_offset = 3 * len(_GRIPPER_ORDER)
        moment_offset = force_offset + 3 * dof
        self._effort_offset = moment_offset + 3 * dof
        self.row_size = self._effort_offset + dof  # length of a :meth:`gather` row
        self._vectors: list[Vector3] = []
        offsets: list[int] = []  # start of each vector of self._vectors in the gathered row
        self._headers: list[object] = []
        self._joint_state: JointState | None = None
        for topic in topics:
            message = MESSAGE_TYPES[topic.type]()
            header = getattr(message, "header", None)
            if header is not None:
                header.frame_id = topic.frame_id or ""
                self._headers.append(header)
            if topic.name in _GRIPPER_FIELDS:
                body = getattr(message, "twist", None) or getattr(message, "accel", None) or message
                self._slots.append(_Slot(topic, message, body.linear, body.angular, header))
                linear, angular = _GRIPPER_FIELDS[topic.name]
                self._vectors += [body.linear, body.angular]
                offsets += [gripper_offset[linear], gripper_offset[angular]]
            elif topic.name in reaction_index:
                wrench, joint = message.wrench, reaction_index[topic.name]
                self._slots.append(_Slot(topic, message, wrench.force, wrench.torque, header, joint))
                self._vectors += [wrench.force, wrench.torque]
                offsets += [force_offset + 3 * joint, moment_offset + 3 * joint]
            elif topic.type == contract.JOINT_STATE_TYPE:
                message.name = list(joint_names)
                self._slots.append(_Slot(topic, message, header=header))
                self._joint_state = message
            else:
                raise ValueError(f"no message mapping for topic {topic.name!r} ({topic.type})")
        self._pick = (np.asarray(offsets, dtype=np.intp)[:, None] + np.arange(3)).ravel()

    @property
    def topics(self) -> list[Topic]:
        return [s.topic for s in self._slots]

    def messages(self) -> list[tuple[str, object]]:
        """``(topic name, message)`` in publication order."""
        return [(s.topic.name, s.message) for s in self._slots]

    def payloads(self) -> list[object]:
        """What to hand to each topic's ``publish`` after a fill, in publication order: the
        message objects themselves."""
        return [s.message for s in self._slots]

    def set_stamp(self, stamp: Time) -> None:
        """Write ``stamp`` into every header (the rest of the messages unchanged)."""
        for header in self._headers:
            header.stamp = stamp  # type: ignore[attr-defined]

    def gather(self, outputs: Outputs, sample: int = 0) -> FloatArray:
        """Every output of sample ``sample`` in one flat row: the gripper's velocity, omega,
        acceleration, epsilon and their gripper-axes forms (3 each), then the reaction forces and
        moments in ``wrench_frame`` axes (``3 n`` each), then the efforts (``n``)."""
        g = outputs.gripper
        force, moment = wrench_arrays(outputs, self.wrench_frame)
        return np.concatenate((
            g.velocity[sample], g.omega[sample], g.acceleration[sample], g.epsilon[sample],
            g.velocity_local[sample], g.omega_local[sample], g.acceleration_local[sample],
            g.epsilon_local[sample], force[sample].ravel(), moment[sample].ravel(),
            outputs.reactions.effort[sample],
        ))

    def fill(self, outputs: Outputs, stamp: Time, q: FloatArray, qd: FloatArray, sample: int = 0) -> None:
        """Write sample ``sample`` of ``outputs`` and the header ``stamp`` into every message."""
        self.fill_row(self.gather(outputs, sample), stamp, q, qd)

    def fill_finite(self, outputs: Outputs, stamp: Time, q: FloatArray, qd: FloatArray, sample: int = 0) -> bool:
        """:meth:`fill` when every output of the sample (published or not) is finite, as
        :func:`outputs_finite` checks; otherwise write nothing and return False."""
        row = self.gather(outputs, sample)
        if not np.isfinite(row).all():
            return False
        self.fill_row(row, stamp, q, qd)
        return True

    def fill_row(self, row: FloatArray, stamp: Time, q: FloatArray, qd: FloatArray) -> None:
        """Write a :meth:`gather` row, the header ``stamp`` and ``q``, ``qd`` into the messages."""
        values = row[self._pick].tolist()
        for vector, x, y, z in zip(self._vectors, values[0::3], values[1::3], values[2::3]):
            vector.x = x
            vector.y = y
            vector.z = z
        self.set_stamp(stamp)
        joint_state = self._joint_state
        if joint_state is not None:
            joint_state.position = q.tolist()
            joint_state.velocity = qd.tolist()
            joint_state.effort = row[self._effort_offset:].tolist()


@dataclass(frozen=True)
class SerializedSlots:
    """The float64 and stamp positions of :class:`SerializedOutputMessages`'s buffer: what a
    fill writes where. Indices count float64 items of the buffer, offsets bytes."""

    buffer: npt.NDArray[np.uint8]  # the bytes :meth:`SerializedOutputMessages.payloads` cuts
    doubles: npt.NDArray[np.intp]  # each vector component's item, taking row[pick[k]]
    pick: npt.NDArray[np.intp]  # the :meth:`OutputMessages.gather` row index of each
    stamps: npt.NDArray[np.intp]  # byte offset of each header's stamp.sec (nanosec follows)
    position: npt.NDArray[np.intp]  # joint_efforts items: q (empty without that topic)
    velocity: npt.NDArray[np.intp]  # qd
    effort: npt.NDArray[np.intp]  # the row's efforts, from row[effort_row]
    effort_row: int


class SerializedOutputMessages(OutputMessages):
    """:class:`OutputMessages` as serialized messages: every topic's CDR bytes live in one buffer,
    laid out once (:class:`~manip_kinematics.cdr.CdrWriter`), so a fill is one scatter of the
    gathered row into the buffer's float64 slots and two of the stamp; :meth:`payloads` cuts each
    topic's bytes out. The bytes are little-endian CDR on any host.
    rclpy publishes ``bytes`` as a serialized message, skipping the conversion of the Python
    message (about 10 of the 15 µs a WrenchStamped costs to publish here).

    :meth:`matches_rclpy` checks the layout against rclpy's own serializer for the middleware in
    use; the node falls back to :class:`OutputMessages` when it does not match.
    """

    def __init__(self, joint_names: Sequence[str], topics: Iterable[Topic], wrench_frame: WrenchFrame) -> None:
        super().__init__(joint_names, topics, wrench_frame)
        names = list(self.joint_names)
        data = bytearray()
        doubles: list[int] = []  # buffer offset of each message's 6 doubles (linear, angular)
        stamps: list[int] = []  # buffer offset of each header's stamp.sec
        arrays: list[int] = []  # joint_efforts: buffer offsets of position, velocity, effort
        self._spans: list[tuple[int, int]] = []
        for slot in self._slots:
            data += bytes(-(len(data) + 4) % 8)  # every message's data 8-aligned in the buffer
            start = len(data)
            base = start + len(CDR_LITTLE_ENDIAN)
            writer = CdrWriter()
            if slot.header is not None:
                stamps.append(base + writer.header(slot.topic.frame_id or ""))
            if slot.topic.type == contract.JOINT_STATE_TYPE:
                writer.uint32(len(names))
                for name in names:
                    writer.string(name)
                for _ in range(3):
                    writer.uint32(len(names))
                    arrays.append(base + writer.float64s(len(names)))
            else:
                doubles.append(base + writer.float64s(6))
            data += CDR_LITTLE_ENDIAN + writer.data
            self._spans.append((start, len(data)))
        data += bytes(-len(data) % 8)
        self._buffer = np.frombuffer(bytes(data), dtype=np.uint8).copy()
        self._float64 = self._buffer.view("<f8")  # little endian, as the encapsulation header says
        self._uint32 = self._buffer.view("<u4")
        self._double_slots = (np.asarray(doubles, dtype=np.intp)[:, None] // 8 + np.arange(6)).ravel()
        self._sec_slots = np.asarray(stamps, dtype=np.intp) // 4
        self._array_slots = [offset // 8 + np.arange(len(names)) for offset in arrays]
        view = self._buffer.data  # a memoryview of the bytes
        self._views = [view[start:end] for start, end in self._spans]

    def slots(self) -> SerializedSlots:
        """Where a fill writes in the buffer (for the compiled path, kernel.StreamFastPath)."""
        arrays = self._array_slots or [np.zeros(0, dtype=np.intp)] * 3
        return SerializedSlots(self._buffer, self._double_slots, self._pick, 4 * self._sec_slots,
                               arrays[0], arrays[1], arrays[2], self._effort_offset)

    def fill_row(self, row: FloatArray, stamp: Time, q: FloatArray, qd: FloatArray) -> None:
        """Write a :meth:`gather` row, the header ``stamp`` and ``q``, ``qd`` into the bytes."""
        self._float64[self._double_slots] = row[self._pick]
        self.set_stamp(stamp)
        if self._array_slots:
            position, velocity, effort = self._array_slots
            self._float64[position] = q
            self._float64[velocity] = qd
            self._float64[effort] = row[self._effort_offset:]

    def set_stamp(self, stamp: Time) -> None:
        """Write ``stamp`` into every header's bytes."""
        self._uint32[self._sec_slots] = stamp.sec & 0xFFFFFFFF  # int32 in two's complement
        self._uint32[self._sec_slots + 1] = stamp.nanosec

    def payloads(self) -> list[object]:
        """Every topic's serialized message (``bytes``) as last filled, in publication order."""
        return [bytes(view) for view in self._views]

    def matches_rclpy(self, seed: int = 0) -> str:
        """Fill both forms with random numbers; for each topic, deserialize the bytes with rclpy
        and compare every field with the message object, and compare the length with rclpy's
        serialization of it (the padding bytes themselves are unspecified): ``""`` when every
        topic matches, else what differs."""
        rng = np.random.default_rng(seed)
        row = rng.normal(size=self.row_size)
        q, qd = rng.normal(size=(2, len(self.joint_names)))
        stamp = Time(sec=int(rng.integers(1, 2**31 - 1)), nanosec=int(rng.integers(0, 10**9)))
        objects = OutputMessages(self.joint_names, self.topics, self.wrench_frame)
        objects.fill_row(row, stamp, q, qd)
        self.fill_row(row, stamp, q, qd)
        for (name, message), payload in zip(objects.messages(), self.payloads()):
            assert isinstance(payload, bytes)
            if deserialize_message(payload, type(message)) != message:
                return f"{name}: the serialized layout does not deserialize to the message"
            if len(serialize_message(message)) != len(payload):  # padding bytes may differ
                return f"{name}: the serialized length differs from rclpy's"
        return ""


def diagnostic_status(
    name: str, hardware_id: str, level: bytes, message: str, values: Sequence[tuple[str, object]]
) -> DiagnosticStatus:
    """A DiagnosticStatus with ``values`` as string key-value pairs."""
    return DiagnosticStatus(
        level=level, name=name, hardware_id=hardware_id, message=message,
        values=[KeyValue(key=k, value=str(v)) for k, v in values],
    )


class ExternalOutputMessages:
    """``gripper/external_wrench`` and ``joint_efforts_residual`` (``external_topics``, any
    subset), refilled per sample as serialized (CDR) bytes laid out once, like
    :class:`SerializedOutputMessages`; ``serialized=False``, or a layout that
    :meth:`matches_rclpy` refuses, gives message objects instead.

    ``joint_efforts_residual`` carries the joint names, the ``position`` and ``velocity`` the
    model used and, as ``effort``, the measured minus the model's efforts.
    """

    def __init__(
        self, joint_names: Sequence[str], topics: Iterable[Topic], serialized: bool = True
    ) -> None:
        self.joint_names = tuple(joint_names)
        self.topics = list(topics)
        self.serialized = serialized
        self._objects: list[object] = []
        data = bytearray()
        self._spans: list[tuple[int, int]] = []
        stamps: list[int] = []
        wrench: list[int] = []
        arrays: list[int] = []
        for topic in self.topics:
            message = MESSAGE_TYPES[topic.type]()
            message.header.frame_id = topic.frame_id or ""
            data += bytes(-(len(data) + 4) % 8)
            start = len(data)
            base = start + len(CDR_LITTLE_ENDIAN)
            writer = CdrWriter()
            stamps.append(base + writer.header(topic.frame_id or ""))
            if topic.type == contract.WRENCH_STAMPED_TYPE:
                wrench.append(base + writer.float64s(6))
            elif topic.type == contract.JOINT_STATE_TYPE:
                message.name = list(self.joint_names)
                writer.uint32(len(self.joint_names))
                for name in self.joint_names:
                    writer.string(name)
                for _ in range(3):
                    writer.uint32(len(self.joint_names))
                    arrays.append(base + writer.float64s(len(self.joint_names)))
            else:
                raise ValueError(
                    f"no external message mapping for topic {topic.name!r} ({topic.type})")
            self._objects.append(message)
            data += CDR_LITTLE_ENDIAN + writer.data
            self._spans.append((start, len(data)))
        data += bytes(-len(data) % 8)
        self._buffer = np.frombuffer(bytes(data), dtype=np.uint8).copy()
        self._float64 = self._buffer.view("<f8")
        self._uint32 = self._buffer.view("<u4")
        self._sec_slots = np.asarray(stamps, dtype=np.intp) // 4
        self._wrench_slots = [offset // 8 + np.arange(6) for offset in wrench]
        n = len(self.joint_names)
        self._array_slots = [offset // 8 + np.arange(n) for offset in arrays]
        view = self._buffer.data  # a memoryview of the bytes
        self._views = [view[a:b] for a, b in self._spans]

    def fill(self, stamp: Time, wrench: FloatArray, q: FloatArray, qd: FloatArray,
             residual: FloatArray) -> None:
        """Write one sample: ``wrench`` ``[F; M]`` (6, gripper axes, at M), the joint state the
        model used and the effort residual (``(n,)`` each), and the header ``stamp``."""
        if self.serialized:
            self._uint32[self._sec_slots] = stamp.sec & 0xFFFFFFFF
            self._uint32[self._sec_slots + 1] = stamp.nanosec
            for slots in self._wrench_slots:
                self._float64[slots] = wrench
            if self._array_slots:
                position, velocity, effort = self._array_slots
                self._float64[position] = q
                self._float64[velocity] = qd
                self._float64[effort] = residual
            return
        for message in self._objects:
            message.header.stamp = stamp  # type: ignore[attr-defined]
            if isinstance(message, WrenchStamped):
                f = wrench.tolist()
                w = message.wrench
                w.force.x, w.force.y, w.force.z = f[:3]
                w.torque.x, w.torque.y, w.torque.z = f[3:]
            else:
                message.position = q.tolist()  # type: ignore[attr-defined]
                message.velocity = qd.tolist()  # type: ignore[attr-defined]
                message.effort = residual.tolist()  # type: ignore[attr-defined]

    def payloads(self) -> list[object]:
        """What to hand to each topic's ``publish`` after a fill: bytes or message objects."""
        if self.serialized:
            return [bytes(view) for view in self._views]
        return list(self._objects)

    def matches_rclpy(self, seed: int = 0) -> str:
        """Fill both forms with random numbers and compare every topic's bytes, deserialized by
        rclpy, with the message object (and the lengths with rclpy's): ``""`` when all match."""
        rng = np.random.default_rng(seed)
        n = len(self.joint_names)
        wrench, q, qd, residual = rng.normal(size=6), *rng.normal(size=(3, n))
        stamp = Time(sec=int(rng.integers(1, 2**31 - 1)), nanosec=int(rng.integers(0, 10**9)))
        objects = ExternalOutputMessages(self.joint_names, self.topics, serialized=False)
        objects.fill(stamp, wrench, q, qd, residual)
        self.fill(stamp, wrench, q, qd, residual)
        for topic, message, payload in zip(self.topics, objects.payloads(), self.payloads()):
            assert isinstance(payload, bytes)
            if deserialize_message(payload, type(message)) != message:
                return f"{topic.name}: the serialized layout does not deserialize to the message"
            if len(serialize_message(message)) != len(payload):
                return f"{topic.name}: the serialized length differs from rclpy's"
        return ""
