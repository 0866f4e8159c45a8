"""Writing rosbag2 files through rosbags' public ``Writer`` (``add_connection``, ``write``).

:class:`OutputBagWriter` writes the node's outputs (topics, types and frame ids from
:func:`manip_kinematics.outputs.output_topics`) into a version-9 rosbag2 in MCAP storage,
message definitions and type hashes from rosbags' ``ROS2_JAZZY`` typestore. Messages are CDR,
little endian, byte for byte as ``rosbags.serialize_cdr`` produces them (rclpy's differ only in
the alignment padding, which CDR leaves unspecified): every output type has a fixed layout for a
given frame id and joint count, so each topic gets a *template* serialised once by rosbags with
marker values, and the samples of a chunk are written into copies of it by numpy (tests compare
the bytes with rosbags' and rclpy's serialisers). :class:`RawBagWriter` writes
already-serialised messages (the recorder).
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt

from manip_kinematics import outputs as contract
from manip_kinematics.description import Robot
from manip_kinematics.names import topic_tokens
from manip_kinematics.outputs import Outputs, Topic, WrenchFrame, wrench_arrays
from manip_kinematics.tools import require
from manip_kinematics.tools.bag_common import (
    BAG_VERSION,
    GRIPPER_FIELDS,
    INFINITE_NS,
    NS_PER_S,
    PUBLISHER_DEPTH,
    BagError,
    absolute_topic,
    first_line,
    typestore,
)

FloatArray = npt.NDArray[np.float64]
IntArray = npt.NDArray[np.int64]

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
        self.float_offsets = [
            self._find(np.float64(_FLOAT_MARKER + k).tobytes()) for k in range(slots)
        ]
        self.stamp_offsets = (
            (
                self._find(np.int32(_SEC_MARKER).tobytes()),
                self._find(np.uint32(_NANOSEC_MARKER).tobytes()),
            )
            if stamped
            else None
        )

    def _find(self, pattern: bytes) -> int:
        data = self.template.tobytes()
        offset = data.find(pattern)
        if offset < 0 or data.find(pattern, offset + 1) >= 0:
            raise AssertionError(
                f"marker {pattern.hex()} not found exactly once in the message template"
            )
        return offset

    def encode(self, values: FloatArray, time_ns: IntArray | None) -> npt.NDArray[np.uint8]:
        """``(k, size)`` bytes: row ``i`` is the message with ``values[i]`` (``(k, slots)``) and
        header stamp ``time_ns[i]``."""
        count = values.shape[0]
        rows = np.tile(self.template, (count, 1))
        floats = (
            np.ascontiguousarray(values, dtype="<f8").view(np.uint8).reshape(count, self.slots, 8)
        )
        for k, offset in enumerate(self.float_offsets):
            rows[:, offset:offset + 8] = floats[:, k]
        if self.stamp_offsets is not None:
            assert time_ns is not None
            sec, nanosec = np.divmod(np.asarray(time_ns, dtype=np.int64), NS_PER_S)
            sec_off, nsec_off = self.stamp_offsets
            rows[:, sec_off:sec_off + 4] = sec.astype("<i4").view(np.uint8).reshape(count, 4)
            rows[:, nsec_off:nsec_off + 4] = (
                nanosec.astype("<u4").view(np.uint8).reshape(count, 4)
            )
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
        message, slots = (
            types[topic.type](
                header=header, twist=types[contract.TWIST_TYPE](linear=linear, angular=angular)
            ),
            6,
        )
    elif topic.type == contract.ACCEL_STAMPED_TYPE:
        message, slots = (
            types[topic.type](
                header=header, accel=types[contract.ACCEL_TYPE](linear=linear, angular=angular)
            ),
            6,
        )
    elif topic.type == contract.WRENCH_STAMPED_TYPE:
        wrench = types["geometry_msgs/msg/Wrench"](force=linear, torque=angular)
        message, slots = types[topic.type](header=header, wrench=wrench), 6
    elif topic.type == contract.JOINT_STATE_TYPE:
        arrays = [np.array(_markers(k * n, n), dtype=np.float64) for k in range(3)]
        message = types[topic.type](
            header=header,
            name=list(joint_names),
            position=arrays[0],
            velocity=arrays[1],
            effort=arrays[2],
        )
        slots = 3 * n
    else:
        raise ValueError(f"no template for topic {topic.name!r} ({topic.type})")
    serialized = bytes(store.serialize_cdr(message, topic.type))
    return MessageTemplate(serialized, slots, header is not None)


def topic_values(
    topic: Topic,
    outputs: Outputs,
    wrench_frame: WrenchFrame,
    joint_names: Sequence[str],
    q: FloatArray,
    qd: FloatArray,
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
        joint = tokens.index(topic.name[len(contract.REACTIONS_PREFIX):])
        force, moment = wrench_arrays(outputs, wrench_frame)
        return np.concatenate([force[:, joint], moment[:, joint]], axis=1)
    if topic.type == contract.JOINT_STATE_TYPE:
        return np.concatenate([q, qd, outputs.reactions.effort], axis=1)
    raise ValueError(f"no values for topic {topic.name!r} ({topic.type})")


# --- writing -------------------------------------------------------------------------------------


def qos_profile(
    reliable: bool = True,
    transient_local: bool = False,
    depth: int = PUBLISHER_DEPTH,
    deadline_ns: int = INFINITE_NS,
    lifespan_ns: int = INFINITE_NS,
    lease_ns: int = INFINITE_NS,
    liveliness_manual: bool = False,
    history: str = "keep_last",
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
        (
            interfaces.QosDurability.TRANSIENT_LOCAL
            if transient_local
            else interfaces.QosDurability.VOLATILE
        ),
        duration(deadline_ns),
        duration(lifespan_ns),
        (
            interfaces.QosLiveliness.MANUAL_BY_TOPIC
            if liveliness_manual
            else interfaces.QosLiveliness.AUTOMATIC
        ),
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
        self._writer = rosbag2.Writer(
            self.path, version=BAG_VERSION, storage_plugin=rosbag2.StoragePlugin.MCAP
        )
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
            raise BagError(f"cannot create bag {str(self.path)!r}: {first_line(error)}") from None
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

    def write_batch(
        self,
        connections: Sequence[Any],
        rows: Sequence[npt.NDArray[np.uint8]],
        timestamps: IntArray,
    ) -> None:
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
        self,
        path: Path | str,
        robot: Robot,
        wrench_frame: WrenchFrame = WrenchFrame.LINK,
        namespace: str = "/",
        frame_prefix: str = "",
    ) -> None:
        self.robot = robot
        self.wrench_frame = wrench_frame
        self.bag = RawBagWriter(path)
        self.topics = contract.output_topics(robot, wrench_frame, frame_prefix)
        self.joint_names = robot.joint_names
        self.namespace = namespace
        self._templates = [
            build_template(self.bag.store, t, self.joint_names) for t in self.topics
        ]
        self._connections: list[Any] = []

    def __enter__(self) -> OutputBagWriter:
        self.bag.open()
        qos = [qos_profile()]
        self._connections = [
            self.bag.add_topic(absolute_topic(t.name, self.namespace), t.type, qos)
            for t in self.topics
        ]
        return self

    def __exit__(self, exc_type: object, exc: object, tb: object) -> None:
        self.bag.__exit__(exc_type, exc, tb)

    def write(
        self, outputs: Outputs, q: FloatArray, qd: FloatArray, time_ns: IntArray, bag_ns: IntArray
    ) -> None:
        """Write ``N`` samples: for each sample every topic in publication order, header stamps
        ``time_ns`` and bag timestamps ``bag_ns``."""
        encoded = [
            template.encode(
                topic_values(topic, outputs, self.wrench_frame, self.joint_names, q, qd), time_ns
            )
            for topic, template in zip(self.topics, self._templates)
        ]
        self.bag.write_batch(self._connections, encoded, np.asarray(bag_ns, dtype=np.int64))
