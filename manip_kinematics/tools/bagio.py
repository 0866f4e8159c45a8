"""rosbag2 input and output through ``rosbags`` (optional extra, imported lazily).

Reading: :class:`JointStateBag` opens a rosbag2 directory as ``ros2 bag record`` writes it (sqlite3
or mcap storage, embedded message definitions or the ROS 2 Jazzy typestore) and yields the
JointState samples of one topic in chunks, as arrays in the description's joint order.

Writing: :class:`OutputBagWriter` writes the node's outputs (topics, types and frame ids from
:func:`manip_kinematics.outputs.output_topics`) into a version-9 rosbag2 in MCAP storage with
rosbags' ``Writer``, message definitions and type hashes from its ``ROS2_JAZZY`` typestore.
Messages are CDR, little endian, byte for byte as ``rosbags.serialize_cdr`` produces them (rclpy's
differ only in the alignment padding, which CDR leaves unspecified):
every output type has a fixed layout for a given frame id and joint count, so each topic gets a
*template* serialised once by rosbags with marker values, and the samples of a chunk are written
into copies of it by numpy (tests compare the bytes with rosbags' and rclpy's serialisers).
:class:`RawBagWriter` writes already-serialised messages (the recorder).
"""

from __future__ import annotations

from collections.abc import Iterator, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt

from manip_kinematics import outputs as contract
from manip_kinematics.cdr import CDR_HEADER_SIZE, STAMP_END, JointStateLayout, RawJointState, parse_joint_state
from manip_kinematics.description import Robot
from manip_kinematics.inputs import (
    METADATA_BYTES,
    METADATA_NODES,
    InputError,
    load_yaml,
    read_bounded,
)
from manip_kinematics.names import topic_tokens
from manip_kinematics.outputs import Outputs, Topic, WrenchFrame, wrench_arrays
from manip_kinematics.errors import JointStateError
from manip_kinematics.stream import JointStream, StreamConfig
from manip_kinematics.tools import ToolError, require

FloatArray = npt.NDArray[np.float64]
IntArray = npt.NDArray[np.int64]

#: rosbag2 metadata version written (ROS 2 Jazzy's rosbag2 writes and reads version 9).
BAG_VERSION = 9
#: QoS durations rosbag2 records for "infinite" (RMW_DURATION_INFINITE, INT64_MAX ns).
INFINITE_NS = 2**63 - 1
#: History depth of the node's publishers (rclpy ``create_publisher(..., 10)``).
PUBLISHER_DEPTH = 10
NS_PER_S = 1_000_000_000
#: rosbag2 storage plugins the reader understands.
SUPPORTED_STORAGE = ("sqlite3", "mcap")

# (linear, angular) GripperMotion attributes of each gripper topic: the node's mapping
# (manip_kinematics.messages); tests check the bytes against that module's messages.
GRIPPER_FIELDS = contract.GRIPPER_FIELDS


class BagError(ToolError):
    """A bag cannot be read or written; the message names the bag, topic or message."""


def typestore() -> Any:
    """rosbags' ROS 2 Jazzy typestore (message classes, definitions, RIHS01 hashes)."""
    typesys = require("rosbags.typesys")
    return typesys.get_typestore(typesys.Stores.ROS2_JAZZY)


def absolute_topic(name: str, namespace: str = "/") -> str:
    """``/namespace/name`` for a relative topic name; absolute names are kept."""
    if name.startswith("/"):
        return name
    prefix = "/" + namespace.strip("/")
    return (prefix.rstrip("/") + "/" + name) if prefix != "/" else "/" + name


def stamp_ns(sec: int, nanosec: int) -> int:
    """Integer nanoseconds of a ROS time ``sec + 1e-9 nanosec``."""
    return int(sec) * NS_PER_S + int(nanosec)


# --- reading -------------------------------------------------------------------------------------


@dataclass(frozen=True)
class JointSamples:
    """A chunk of JointState samples in the description's joint order.

    ``time_ns``: the time used per sample (header stamp, or the bag time when the stamp is 0, as
    the live node does); ``bag_ns``: the bag (receive) timestamp; ``position``/``velocity``:
    ``(k, n)``; ``velocity`` NaN where a message has no measured velocity for that joint (NaN in
    it, as joint_state_broadcaster sends, or no velocity array), ``None`` when none of the
    chunk's samples has one.
    """

    time_ns: IntArray
    bag_ns: IntArray
    position: FloatArray
    velocity: FloatArray | None

    def __len__(self) -> int:
        return int(self.time_ns.shape[0])


#: Skipped samples described one by one in the summary (the rest are counted).
SKIPPED_LISTED = 10


@dataclass
class ReadStats:
    """What the reader skipped, by reason (reported in the summary), and where: the first
    :data:`SKIPPED_LISTED` skipped samples, each with its message number, stamp and reason."""

    messages: int = 0
    samples: int = 0
    skipped: dict[str, int] = field(
        default_factory=lambda: {
            "malformed": 0,
            "negative_stamp": 0,
            "non_finite": 0,
            "absurd_magnitude": 0,
            "stamp_not_increasing": 0,
        }
    )
    skipped_at: list[str] = field(default_factory=list)
    zero_stamps: int = 0
    velocity_source: str = ""  # "measured", "differentiated positions", or which joints had which
    measured_velocities: dict[str, int] = field(default_factory=dict)  # samples, per joint
    velocity_samples: int = 0  # accepted samples counted by count_velocities

    def count_velocities(self, joint_names: Sequence[str],
                         measured: npt.NDArray[np.bool_]) -> None:
        """Count the accepted samples ``(k, n)`` whose velocity of each joint was measured (not
        NaN) and say in :attr:`velocity_source` where ``qd`` comes from."""
        self.velocity_samples += int(measured.shape[0])
        for name, count in zip(joint_names, measured.sum(axis=0).tolist()):
            self.measured_velocities[name] = self.measured_velocities.get(name, 0) + int(count)
        total = self.velocity_samples
        counts = [self.measured_velocities[name] for name in joint_names]
        if all(c == total for c in counts):
            self.velocity_source = "measured"
        elif not any(counts):
            self.velocity_source = "differentiated positions"
        else:
            self.velocity_source = "; ".join(
                f"{name}: " + ("measured" if c == total else "differentiated positions")
                + (f" where NaN ({total - c} of {total} samples)" if 0 < c < total else "")
                for name, c in zip(joint_names, counts))

    def note(self, message: int | None, time_ns: int, reason: str, detail: str) -> None:
        """Note where a sample was skipped (``message``: its number in the topic, 1 first)."""
        if len(self.skipped_at) < SKIPPED_LISTED:
            sec, nanosec = divmod(int(time_ns), NS_PER_S)
            where = f"message {message}, stamp" if message is not None else "stamp"
            self.skipped_at.append(f"{where} {sec}.{nanosec:09d} s: {reason}: {detail}")


def open_reader(path: Path) -> Any:
    """An open rosbags ``AnyReader`` on the rosbag2 directory ``path``, or :class:`BagError`."""
    highlevel = require("rosbags.highlevel")
    if not path.exists():
        raise BagError(f"bag {str(path)!r} does not exist")
    if not (path / "metadata.yaml").is_file():
        raise BagError(f"bag {str(path)!r} is not a rosbag2 directory (no metadata.yaml)")
    storage = _storage_identifier(path)
    if storage not in SUPPORTED_STORAGE:
        raise BagError(
            f"bag {str(path)!r}: unknown storage format {storage!r} (metadata.yaml storage_identifier; "
            f"supported: {', '.join(SUPPORTED_STORAGE)})"
        )
    try:
        reader = highlevel.AnyReader([path], default_typestore=typestore())
        reader.open()
    except Exception as error:  # rosbags raises several types for bad files
        raise BagError(f"cannot open bag {str(path)!r} ({storage}; corrupt file?): {_describe(error)}") from None
    return reader


def _storage_identifier(path: Path) -> str:
    """``storage_identifier`` of the bag's metadata.yaml, or :class:`BagError`."""
    try:
        data = load_yaml(
            read_bounded(path / "metadata.yaml", METADATA_BYTES, "metadata.yaml"),
            "",
            METADATA_NODES,
        )
        return str(data["rosbag2_bagfile_information"].get("storage_identifier", ""))
    except (InputError, KeyError, TypeError, AttributeError) as error:
        raise BagError(f"bag {str(path)!r}: unreadable metadata.yaml ({_describe(error)})") from None


def _describe(error: BaseException) -> str:
    text = str(error).strip() or type(error).__name__
    return text.splitlines()[0] if text else type(error).__name__


def find_connections(reader: Any, topic: str, msgtype: str, bag: Path) -> list[Any]:
    """The connections of ``topic`` (leading ``/`` optional), checked to carry ``msgtype``."""
    wanted = absolute_topic(topic)
    connections = [c for c in reader.connections if absolute_topic(c.topic) == wanted]
    if not connections:
        present = ", ".join(sorted({c.topic for c in reader.connections})) or "none"
        raise BagError(f"bag {str(bag)!r} has no topic {wanted!r} (topics: {present})")
    wrong = sorted({c.msgtype for c in connections if c.msgtype != msgtype})
    if wrong:
        raise BagError(f"topic {wanted!r} in bag {str(bag)!r} carries {', '.join(wrong)}, not {msgtype}")
    return connections


class JointStateBag:
    """JointState samples of one topic of a rosbag2, in chunks (use as a context manager).

    Rules: every message must name every joint of the description (extra names are ignored),
    else :class:`BagError`. Malformed messages (field lengths), times not after the previous
    sample, and samples the live node rejects (:class:`~manip_kinematics.stream.JointStream`'s
    rules on the description's joints: ``negative_stamp``, ``non_finite`` for a NaN or inf
    position or an inf velocity or effort, and ``absurd_magnitude`` past ``limits``, the node's
    ``limits.max_abs_*``) are skipped and counted in :attr:`stats`, the first ones with where they
    were and the stream's own words. As in the live node (joint_state_broadcaster's convention), a
    NaN velocity is no measured velocity for that joint in that message (``qd`` then comes from
    positions, joint by joint), the same as no velocity array; a NaN effort is ignored.
    """

    def __init__(
        self,
        path: Path | str,
        topic: str,
        joint_names: Sequence[str],
        description: str = "",
        limits: StreamConfig = StreamConfig(),
    ) -> None:
        self.path = Path(path)
        self.limits = limits
        self.topic = absolute_topic(topic)
        self.joint_names = tuple(joint_names)
        self.description = description
        self.stats = ReadStats()
        self._reader = open_reader(self.path)
        try:
            self._connections = find_connections(self._reader, self.topic, contract.JOINT_STATE_TYPE, self.path)
        except BaseException:
            self._reader.close()
            raise
        self.message_count = int(sum(c.msgcount for c in self._connections))

    def __enter__(self) -> JointStateBag:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def close(self) -> None:
        self._reader.close()

    def chunks(self, size: int) -> Iterator[JointSamples]:
        """Yield chunks of at most ``size`` samples, in bag order.

        Consecutive messages with one :class:`JointStateLayout` (the usual case: one driver) are
        decoded together by numpy; any other message is decoded alone (rosbags for non-CDR-LE)."""
        pending = _Columns()
        batch: list[bytes] = []
        batch_ts: list[int] = []
        first = 0  # number of the first message of the batch
        layout: _CheckedLayout | None = None
        messages = self._reader.messages(connections=self._connections)
        while True:
            try:
                item = next(messages, None)
            except Exception as error:
                raise BagError(f"cannot read bag {str(self.path)!r} (corrupt file?): {_describe(error)}") from None
            if item is None:
                break
            _, timestamp, raw = item
            raw = bytes(raw)
            self.stats.messages += 1
            if layout is not None and layout.layout.matches(raw):
                if not batch:
                    first = self.stats.messages
                batch.append(raw)
                batch_ts.append(timestamp)
                if len(batch) >= size:
                    self._decode(layout, batch, batch_ts, pending, first)
                    batch, batch_ts = [], []
                    yield from pending.take(size, self, final=False)
                continue
            if batch:
                assert layout is not None
                self._decode(layout, batch, batch_ts, pending, first)
                batch, batch_ts = [], []
            layout = self._single(item, raw, pending)
            yield from pending.take(size, self, final=False)
        if batch and layout is not None:
            self._decode(layout, batch, batch_ts, pending, first)
        yield from pending.take(size, self, final=True)

    def _single(self, item: tuple[Any, int, Any], raw: bytes, pending: _Columns) -> _CheckedLayout | None:
        """Decode one message on its own; returns its layout if it can start a batch."""
        connection, timestamp, _ = item
        try:
            message = parse_joint_state(raw)
            if message is None:  # not little-endian CDR: rosbags decodes it
                full = self._reader.deserialize(raw, connection.msgtype)
                message = RawJointState(full.header.stamp.sec, full.header.stamp.nanosec, list(full.name),
                                        np.asarray(full.position, dtype=np.float64),
                                        np.asarray(full.velocity, dtype=np.float64),
                                        np.asarray(full.effort, dtype=np.float64), None)
        except Exception as error:
            raise BagError(
                f"message {self.stats.messages} on {self.topic} in bag {str(self.path)!r} "
                f"cannot be deserialised (corrupt file?): {_describe(error)}"
            ) from None
        names = message.name
        missing = [j for j in self.joint_names if j not in names]
        if missing:
            raise BagError(
                f"joints do not match the description {self.description!r}: message "
                f"{self.stats.messages} on {self.topic} names {names}, missing {missing} "
                f"(the description has {list(self.joint_names)})"
            )
        count = len(names)
        optional = ((0,), (count,))
        if (message.position.shape != (count,) or message.velocity.shape not in optional
                or message.effort.shape not in optional or len(set(names)) != count):
            self.stats.skipped["malformed"] += 1
            self.stats.note(
                self.stats.messages,
                stamp_ns(message.sec, message.nanosec),
                "malformed",
                f"{message.position.shape[0]} positions, {message.velocity.shape[0]} velocities, "
                f"{message.effort.shape[0]} efforts for {count} names"
                + (", a name twice" if len(set(names)) != count else ""),
            )
            return None
        has_velocity = message.velocity.shape == (count,)
        has_effort = message.effort.shape == (count,)
        columns = np.array([names.index(j) for j in self.joint_names], dtype=np.intp)
        checked = (_CheckedLayout(message.layout, columns, has_velocity, has_effort)
                   if message.layout is not None else None)
        pending.add(
            self,
            np.array([stamp_ns(message.sec, message.nanosec)], dtype=np.int64),
            np.array([timestamp], dtype=np.int64),
            message.position[columns][None, :],
            message.velocity[columns][None, :] if has_velocity else None,
            message.effort[columns][None, :] if has_effort else None,
            self.stats.messages,
        )
        return checked

    def _decode(
        self,
        checked: _CheckedLayout,
        batch: list[bytes],
        batch_ts: list[int],
        pending: _Columns,
        first: int,
    ) -> None:
        """Decode messages of one layout at once: stamps and value columns by offset."""
        layout = checked.layout
        rows = np.frombuffer(b"".join(batch), dtype=np.uint8).reshape(len(batch), layout.size)
        sec = rows[:, CDR_HEADER_SIZE:CDR_HEADER_SIZE + 4].copy().view("<i4")[:, 0].astype(np.int64)
        nanosec = rows[:, CDR_HEADER_SIZE + 4:STAMP_END].copy().view("<u4")[:, 0].astype(np.int64)

        def values(offset: int) -> FloatArray:
            block = rows[:, offset:offset + 8 * layout.position_count].copy().view("<f8").astype(np.float64)
            return block[:, checked.columns]

        position = values(layout.position_offset)
        velocity = values(layout.velocity_offset) if checked.has_velocity else None
        effort = values(layout.effort_offset) if checked.has_effort else None
        pending.add(
            self,
            sec * NS_PER_S + nanosec,
            np.asarray(batch_ts, dtype=np.int64),
            position,
            velocity,
            effort,
            first,
        )


@dataclass(frozen=True)
class _CheckedLayout:
    """A layout whose names were checked against the description: ``columns`` picks the
    description's joints, ``has_velocity``/``has_effort`` whether those sequences are filled."""

    layout: JointStateLayout
    columns: npt.NDArray[np.intp]
    has_velocity: bool
    has_effort: bool


def _why(source: JointStateBag, stamp: int, bag: int, values: list[FloatArray | None],
         row: int) -> tuple[str, str]:
    """The rule a skipped sample breaks, in the live node's words: the sample is given to a fresh
    :class:`~manip_kinematics.stream.JointStream` with the reader's limits, whose rejection names
    the rule, the joint and the value."""
    stream = JointStream(source.joint_names, source.limits)
    position, velocity, effort = (() if v is None else v[row].tolist() for v in values)
    try:
        stream.push(stamp, bag, source.joint_names, position, velocity, effort)
    except JointStateError as error:
        return error.reason, error.detail
    return "unknown", "accepted by the live node's rules"


def skip_reasons(stamp: IntArray, position: FloatArray, velocity: FloatArray | None,
                 effort: FloatArray | None, limits: StreamConfig) -> npt.NDArray[np.str_]:
    """Per sample, the live node's rejection (:mod:`manip_kinematics.stream`, rules 1) of the
    description's joints, or ``""`` for a usable one, vectorised: ``negative_stamp`` before
    1970; ``non_finite`` for a NaN or inf position, or an inf velocity or effort (NaN: absent,
    joint_state_broadcaster's mark); ``absurd_magnitude`` for a finite value past ``limits``."""
    fields = [(position, limits.max_abs_position, False)]
    if velocity is not None:
        fields.append((velocity, limits.max_abs_velocity, True))
    if effort is not None:
        fields.append((effort, limits.max_abs_effort, True))
    non_finite = np.zeros(stamp.shape[0], dtype=bool)
    absurd = non_finite.copy()
    for values, limit, nan_is_absent in fields:
        bad = np.isinf(values) if nan_is_absent else ~np.isfinite(values)
        non_finite |= bad.any(axis=1)
        absurd |= (np.abs(values) > limit).any(axis=1)  # NaN > limit is False
    reasons = np.full(stamp.shape[0], "", dtype="<U16")
    reasons[absurd] = "absurd_magnitude"
    reasons[non_finite] = "non_finite"  # the stream checks every value's finiteness first
    reasons[stamp < 0] = "negative_stamp"
    return reasons


class _Columns:
    """Accepted samples not yet yielded; applies the skip rules (non-finite values, times not
    after the previous sample) and the zero-stamp rule to every added block."""

    def __init__(self) -> None:
        self.time: list[IntArray] = []
        self.bag: list[IntArray] = []
        self.position: list[FloatArray] = []
        self.velocity: list[FloatArray] = []
        self.count = 0
        self.last_time: int | None = None

    def add(
        self,
        source: JointStateBag,
        time: IntArray,
        bag: IntArray,
        position: FloatArray,
        velocity: FloatArray | None,
        effort: FloatArray | None,
        first_message: int,
    ) -> None:
        """Add a block of consecutive messages, the first of them message ``first_message``
        (``velocity``/``effort`` ``None``: the messages have no such array)."""
        stats = source.stats
        number = first_message + np.arange(time.shape[0])
        reasons = skip_reasons(time, position, velocity, effort, source.limits)
        sane = reasons == ""
        if not sane.all():
            for reason in np.unique(reasons[~sane]).tolist():
                stats.skipped[reason] += int((reasons == reason).sum())
            for row in np.flatnonzero(~sane):
                if len(stats.skipped_at) >= SKIPPED_LISTED:
                    break
                reason, detail = _why(source, int(time[row]), int(bag[row]),
                                      [position, velocity, effort], int(row))
                stats.note(int(number[row]), int(time[row]), reason, detail)
            time, bag, position, number = time[sane], bag[sane], position[sane], number[sane]
            velocity = velocity[sane] if velocity is not None else None
        zero = time == 0
        stats.zero_stamps += int(zero.sum())
        time = np.where(zero, bag, time)
        # a sample is kept when its time is after every earlier one (skipped ones are never later)
        before = np.maximum.accumulate(np.concatenate([[self.last_time if self.last_time is not None else -2**62], time]))[:-1]
        increasing = time > before
        stats.skipped["stamp_not_increasing"] += int((~increasing).sum())
        if not increasing.all():
            for row in np.flatnonzero(~increasing)[:SKIPPED_LISTED]:
                stats.note(
                    int(number[row]),
                    int(time[row]),
                    "stamp_not_increasing",
                    "not after the previous sample",
                )
            time, bag, position = time[increasing], bag[increasing], position[increasing]
            velocity = velocity[increasing] if velocity is not None else None
        if time.shape[0] == 0:
            return
        if velocity is None:
            velocity = np.full(position.shape, np.nan)  # no array: no joint measured
        stats.count_velocities(source.joint_names, ~np.isnan(velocity))
        self.last_time = int(time[-1])
        self.time.append(time)
        self.bag.append(bag)
        self.position.append(position)
        self.velocity.append(velocity)
        self.count += int(time.shape[0])

    def take(self, size: int, source: JointStateBag, final: bool) -> Iterator[JointSamples]:
        """Yield full chunks of ``size`` (and the rest when ``final``)."""
        if self.count < size and not (final and self.count):
            return
        time, bag = np.concatenate(self.time), np.concatenate(self.bag)
        position, velocity = np.concatenate(self.position), np.concatenate(self.velocity)
        start = 0
        while self.count - start >= size or (final and start < self.count):
            stop = min(start + size, self.count)
            source.stats.samples += stop - start
            part = velocity[start:stop]
            yield JointSamples(time[start:stop], bag[start:stop], position[start:stop],
                               None if np.isnan(part).all() else part)
            start = stop
        self.time, self.bag, self.position = [time[start:]], [bag[start:]], [position[start:]]
        self.velocity = [velocity[start:]]
        self.count -= start


# --- serialisation templates ---------------------------------------------------------------------

_FLOAT_MARKER = 2.0**49 + 0.125  # marker k = _FLOAT_MARKER + k: exact, distinct 8-byte patterns
_SEC_MARKER = 0x5EC0_C0DE
_NANOSEC_MARKER = 0x0AC0_FFEE


class MessageTemplate:
    """A message type whose CDR bytes are fixed except for ``slots`` float64 values and an
    optional header stamp; ``encode`` writes ``k`` samples into ``k`` copies of the template."""

    def __init__(self, serialized: bytes, slots: int, stamped: bool) -> None:
        self.template = np.frombuffer(serialized, dtype=np.uint8).copy()
        self.slots = slots
        self.float_offsets = [self._find(np.float64(_FLOAT_MARKER + k).tobytes()) for k in range(slots)]
        self.stamp_offsets = (
            (self._find(np.int32(_SEC_MARKER).tobytes()), self._find(np.uint32(_NANOSEC_MARKER).tobytes()))
            if stamped else None
        )

    def _find(self, pattern: bytes) -> int:
        data = self.template.tobytes()
        offset = data.find(pattern)
        if offset < 0 or data.find(pattern, offset + 1) >= 0:
            raise AssertionError(f"marker {pattern.hex()} not found exactly once in the message template")
        return offset

    def encode(self, values: FloatArray, time_ns: IntArray | None) -> npt.NDArray[np.uint8]:
        """``(k, size)`` bytes: row ``i`` is the message with ``values[i]`` (``(k, slots)``) and
        header stamp ``time_ns[i]``."""
        count = values.shape[0]
        rows = np.tile(self.template, (count, 1))
        floats = np.ascontiguousarray(values, dtype="<f8").view(np.uint8).reshape(count, self.slots, 8)
        for k, offset in enumerate(self.float_offsets):
            rows[:, offset:offset + 8] = floats[:, k]
        if self.stamp_offsets is not None:
            assert time_ns is not None
            sec, nanosec = np.divmod(np.asarray(time_ns, dtype=np.int64), NS_PER_S)
            sec_off, nsec_off = self.stamp_offsets
            rows[:, sec_off:sec_off + 4] = sec.astype("<i4").view(np.uint8).reshape(count, 4)
            rows[:, nsec_off:nsec_off + 4] = nanosec.astype("<u4").view(np.uint8).reshape(count, 4)
        return rows


def _markers(start: int, count: int) -> list[float]:
    return [_FLOAT_MARKER + k for k in range(start, start + count)]


def build_template(store: Any, topic: Topic, joint_names: Sequence[str]) -> MessageTemplate:
    """The :class:`MessageTemplate` of one output topic (see :func:`topic_values` for slots)."""
    types = store.types
    vector = types["geometry_msgs/msg/Vector3"]
    header = None
    if topic.frame_id is not None:
        header = types["std_msgs/msg/Header"](
            stamp=types["builtin_interfaces/msg/Time"](sec=_SEC_MARKER, nanosec=_NANOSEC_MARKER),
            frame_id=topic.frame_id,
        )
    m = _markers(0, 6)
    linear, angular = vector(*m[:3]), vector(*m[3:])
    n = len(joint_names)
    if topic.type in (contract.TWIST_TYPE, contract.ACCEL_TYPE):
        message, slots = types[topic.type](linear=linear, angular=angular), 6
    elif topic.type == contract.TWIST_STAMPED_TYPE:
        message, slots = types[topic.type](header=header, twist=types[contract.TWIST_TYPE](linear=linear, angular=angular)), 6
    elif topic.type == contract.ACCEL_STAMPED_TYPE:
        message, slots = types[topic.type](header=header, accel=types[contract.ACCEL_TYPE](linear=linear, angular=angular)), 6
    elif topic.type == contract.WRENCH_STAMPED_TYPE:
        wrench = types["geometry_msgs/msg/Wrench"](force=linear, torque=angular)
        message, slots = types[topic.type](header=header, wrench=wrench), 6
    elif topic.type == contract.JOINT_STATE_TYPE:
        arrays = [np.array(_markers(k * n, n), dtype=np.float64) for k in range(3)]
        message = types[topic.type](header=header, name=list(joint_names), position=arrays[0], velocity=arrays[1], effort=arrays[2])
        slots = 3 * n
    else:
        raise ValueError(f"no template for topic {topic.name!r} ({topic.type})")
    serialized = bytes(store.serialize_cdr(message, topic.type))
    return MessageTemplate(serialized, slots, header is not None)


def topic_values(
    topic: Topic, outputs: Outputs, wrench_frame: WrenchFrame, joint_names: Sequence[str], q: FloatArray, qd: FloatArray,
) -> FloatArray:
    """The template slots of ``topic`` for every sample, ``(N, slots)``: ``(linear, angular)``
    for gripper topics (:data:`GRIPPER_FIELDS`), ``(force, torque)`` for ``reactions/<joint>``,
    ``(q, qd, effort)`` for ``joint_efforts`` -- the node's mapping."""
    g = outputs.gripper
    if topic.name in GRIPPER_FIELDS:
        linear, angular = GRIPPER_FIELDS[topic.name]
        return np.concatenate([getattr(g, linear), getattr(g, angular)], axis=1)
    if topic.name.startswith(contract.REACTIONS_PREFIX):
        tokens = topic_tokens(joint_names)
        joint = tokens.index(topic.name[len(contract.REACTIONS_PREFIX) :])
        force, moment = wrench_arrays(outputs, wrench_frame)
        return np.concatenate([force[:, joint], moment[:, joint]], axis=1)
    if topic.type == contract.JOINT_STATE_TYPE:
        return np.concatenate([q, qd, outputs.reactions.effort], axis=1)
    raise ValueError(f"no values for topic {topic.name!r} ({topic.type})")


# --- writing -------------------------------------------------------------------------------------


def qos_profile(
    reliable: bool = True, transient_local: bool = False, depth: int = PUBLISHER_DEPTH,
    deadline_ns: int = INFINITE_NS, lifespan_ns: int = INFINITE_NS, lease_ns: int = INFINITE_NS,
    liveliness_manual: bool = False, history: str = "keep_last",
) -> Any:
    """A rosbags ``Qos`` as rosbag2 records a publisher's offered profile. ``history`` is a
    QosHistory name (lower case); discovery reports ``unknown`` history and depth 0."""
    interfaces = require("rosbags.interfaces")

    def duration(ns: int) -> Any:
        sec, nsec = divmod(int(ns), NS_PER_S)
        return interfaces.QosTime(sec, nsec)

    return interfaces.Qos(
        interfaces.QosHistory[history.upper()],
        int(depth),
        interfaces.QosReliability.RELIABLE if reliable else interfaces.QosReliability.BEST_EFFORT,
        interfaces.QosDurability.TRANSIENT_LOCAL if transient_local else interfaces.QosDurability.VOLATILE,
        duration(deadline_ns),
        duration(lifespan_ns),
        interfaces.QosLiveliness.MANUAL_BY_TOPIC if liveliness_manual else interfaces.QosLiveliness.AUTOMATIC,
        duration(lease_ns),
        False,
    )


class RawBagWriter:
    """A version-9 MCAP rosbag2 of serialised messages (use as a context manager; on an exception
    the bag is aborted). Connections may be added at any time while open."""

    def __init__(self, path: Path | str) -> None:
        rosbag2 = require("rosbags.rosbag2")
        self.path = Path(path)
        self.store = typestore()
        self._writer = rosbag2.Writer(self.path, version=BAG_VERSION, storage_plugin=rosbag2.StoragePlugin.MCAP)
        self._connections: dict[str, Any] = {}
        self._open = False

    def __enter__(self) -> RawBagWriter:
        self.open()
        return self

    def __exit__(self, exc_type: object, exc: object, tb: object) -> None:
        if exc_type is None:
            self.close()
        else:
            self.abort()

    def open(self) -> None:
        try:
            self._writer.open()
        except Exception as error:
            raise BagError(f"cannot create bag {str(self.path)!r}: {_describe(error)}") from None
        self._open = True

    def add_topic(self, name: str, msgtype: str, qos: Sequence[Any] = ()) -> Any:
        """Register ``name`` (absolute) with ``msgtype`` from the Jazzy typestore; returns the
        connection (registering the same name twice returns the first)."""
        if name not in self._connections:
            self._connections[name] = self._writer.add_connection(
                name, msgtype, typestore=self.store, offered_qos_profiles=list(qos)
            )
        return self._connections[name]

    def write(self, connection: Any, timestamp_ns: int, data: bytes | memoryview) -> None:
        self._writer.write(connection, int(timestamp_ns), data)

    def write_batch(self, connections: Sequence[Any], rows: Sequence[npt.NDArray[np.uint8]],
                    timestamps: IntArray) -> None:
        """Write ``k`` samples of fixed-size messages: sample ``i`` is ``rows[c][i]`` on
        ``connections[c]`` for every ``c`` in order, all at ``timestamps[i]``, through rosbags'
        public ``Writer.write`` (each message a zero-copy view of its row)."""
        views = [memoryview(np.ascontiguousarray(r).tobytes()) for r in rows]
        widths = [int(r.shape[1]) for r in rows]
        pairs = list(zip(connections, views, widths))
        write = self._writer.write
        for i, timestamp in enumerate(timestamps.tolist()):
            for connection, view, width in pairs:
                write(connection, timestamp, view[i * width:(i + 1) * width])

    def close(self) -> None:
        if self._open:
            self._open = False
            self._writer.close()

    def abort(self) -> None:
        if self._open:
            self._open = False
            self._writer.abort()


class OutputBagWriter:
    """The node's output topics (``output_topics(robot, wrench_frame, frame_prefix)``, under
    ``namespace``), optionally with the input JointState topic, in an MCAP rosbag2. Frame ids are
    ``frame_prefix + name``, as the node's ``frame_prefix`` parameter makes them."""

    def __init__(
        self, path: Path | str, robot: Robot, wrench_frame: WrenchFrame = WrenchFrame.LINK,
        namespace: str = "/", frame_prefix: str = "",
    ) -> None:
        self.robot = robot
        self.wrench_frame = wrench_frame
        self.bag = RawBagWriter(path)
        self.topics = contract.output_topics(robot, wrench_frame, frame_prefix)
        self.joint_names = robot.joint_names
        self.namespace = namespace
        self._templates = [build_template(self.bag.store, t, self.joint_names) for t in self.topics]
        self._connections: list[Any] = []

    def __enter__(self) -> OutputBagWriter:
        self.bag.open()
        qos = [qos_profile()]
        self._connections = [
            self.bag.add_topic(absolute_topic(t.name, self.namespace), t.type, qos) for t in self.topics
        ]
        return self

    def __exit__(self, exc_type: object, exc: object, tb: object) -> None:
        self.bag.__exit__(exc_type, exc, tb)

    def write(self, outputs: Outputs, q: FloatArray, qd: FloatArray, time_ns: IntArray, bag_ns: IntArray) -> None:
        """Write ``N`` samples: for each sample every topic in publication order, header stamps
        ``time_ns`` and bag timestamps ``bag_ns``."""
        encoded = [
            template.encode(topic_values(topic, outputs, self.wrench_frame, self.joint_names, q, qd), time_ns)
            for topic, template in zip(self.topics, self._templates)
        ]
        self.bag.write_batch(self._connections, encoded, np.asarray(bag_ns, dtype=np.int64))
