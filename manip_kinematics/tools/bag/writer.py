"""
Writing rosbag2 files: the output bag and raw bags of serialised messages, in MCAP storage.

:class:`OutputBagWriter` writes the node's outputs (topics, types and frame ids from
:func:`manip_kinematics.method.outputs.output_topics`) into a version-9 rosbag2 in MCAP storage,
message definitions and type hashes from rosbags' ``ROS2_JAZZY`` typestore. Messages are CDR,
little endian, byte for byte as ``rosbags.serialize_cdr`` produces them (rclpy's differ only in
the alignment padding, which CDR leaves unspecified): every output type has a fixed layout for a
given frame id and joint count, so each topic gets a *template* serialised once by rosbags with
marker values, and the samples of a chunk are written into copies of it by numpy (tests compare
the bytes with rosbags' and rclpy's serialisers). :class:`RawBagWriter` writes
already-serialised messages (the recorder, and the output bag underneath) through
:class:`~manip_kinematics.tools.bag.mcap.McapWriter`, which writes the file rosbags' ``Writer``
writes, its records built from the MCAP specification.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from manip_kinematics.arrays import FloatArray
from manip_kinematics.method.outputs import Outputs, WrenchFrame
from manip_kinematics.model.description import Robot
from manip_kinematics.timestamps import NS_PER_S
from manip_kinematics.tools.bag.common import (
    absolute_topic,
    BagError,
    INFINITE_NS,
    PUBLISHER_DEPTH,
    typestore,
)
from manip_kinematics.tools.bag.mcap import Channel, McapWriter
from manip_kinematics.tools.common import require
from manip_kinematics.wire.cdr import (
    FLOAT_SENTINEL,
    MessageBuffer,
    NANOSEC_SENTINEL,
    SEC_SENTINEL,
    Template,
    TemplateError,
)
from manip_kinematics.wire.fill_plan import FillPlan
from manip_kinematics.wire.output_table import MESSAGES, output_topics, TABLE, Topic
import numpy as np
import numpy.typing as npt

IntArray = npt.NDArray[np.int64]

# --- serialisation templates ---------------------------------------------------------------------


def rosbags_message(store: Any, type_name: str, fields: Mapping[str, Any]) -> Any:
    """
    Return a rosbags message of ``type_name`` with the nested ``fields`` set.

    Every other field its default (0, ``""``, empty), built from the typestore's field definitions.
    """
    nodetype = require('rosbags.interfaces').Nodetype
    _, definitions = store.fielddefs[type_name]
    values: dict[str, Any] = {}
    for name, (kind, detail) in definitions:
        given = fields.get(name)
        if kind == nodetype.NAME:
            values[name] = rosbags_message(store, detail, given or {})
        elif kind == nodetype.BASE:
            values[name] = given if given is not None else ('' if detail[0] == 'string' else 0)
        elif kind == nodetype.SEQUENCE and detail[0][0] == nodetype.BASE:
            if detail[0][1][0] == 'string':
                values[name] = list(given or [])
            else:
                values[name] = np.array(given or [], dtype=np.float64)
        else:
            raise BagError(f'{type_name}.{name}: no template for this field kind')
    return store.types[type_name](**values)


def bag_buffer(store: Any, plan: FillPlan, joint_names: Sequence[str]) -> MessageBuffer:
    """
    Return the templates of ``plan``'s topics.

    Each serialised once by rosbags with its sentinel message.

    (:meth:`~manip_kinematics.wire.output_table.FillPlan.sentinel_message`), in one
    :class:`~manip_kinematics.wire.cdr.MessageBuffer`.
    """
    templates = []
    for index, topic in enumerate(plan.topics):
        stamp = (SEC_SENTINEL, NANOSEC_SENTINEL)
        fields = plan.sentinel_message(index, joint_names, FLOAT_SENTINEL, stamp)
        message = rosbags_message(store, topic.type, fields)
        serialized = bytes(store.serialize_cdr(message, topic.type))
        flagged = [  # each boolean slot true in turn: where its byte is
            bytes(store.serialize_cdr(rosbags_message(store, topic.type, plan.sentinel_message(
                index, joint_names, FLOAT_SENTINEL, stamp, k)), topic.type))
            for k in range(plan.flag_counts[index])]
        try:
            templates.append(Template.locate(serialized, plan.slot_counts[index],
                                             MESSAGES[topic.type].header, flagged))
        except TemplateError as error:
            raise BagError(f'{topic.name}: {error}') from None
    return MessageBuffer(templates)


# --- writing -------------------------------------------------------------------------------------


def qos_profile(
    reliable: bool = True,
    transient_local: bool = False,
    depth: int = PUBLISHER_DEPTH,
    deadline_ns: int = INFINITE_NS,
    lifespan_ns: int = INFINITE_NS,
    lease_ns: int = INFINITE_NS,
    liveliness_manual: bool = False,
    history: str = 'keep_last',
) -> Any:
    """
    Return a rosbags ``Qos`` as rosbag2 records a publisher's offered profile.

    ``history`` is a QosHistory name (lower case); discovery reports ``unknown`` history and depth
    0.
    """
    interfaces = require('rosbags.interfaces')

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
    """
    A version-9 MCAP rosbag2 of serialised messages.

    The file rosbags' ``Writer`` would write (:class:`~manip_kinematics.tools.bag.mcap.McapWriter`
    builds it from the format's specification, a batch of samples at numpy speed). Use it as a
    context manager; on an exception the bag is aborted. Connections may be added at any time
    while open.
    """

    def __init__(self, path: Path | str) -> None:
        self.path = Path(path)
        self.store = typestore()
        self._file = McapWriter(self.path)
        self._connections: dict[str, Channel] = {}
        self._open = False

    def __enter__(self) -> RawBagWriter:
        self.open()
        return self

    def __exit__(self, exc_type: object, exc: object, tb: object) -> None:
        if exc_type is None:
            self.close()
        else:
            self.abort()

    def open(self) -> None:  # noqa: A003 - as rosbags' Writer names it
        self._file.open()
        self._open = True

    def add_topic(self, name: str, msgtype: str, qos: Sequence[Any] = ()) -> Channel:
        """
        Register ``name`` (absolute) with ``msgtype`` from the Jazzy typestore.

        Returns the connection (registering the same name twice returns the first).
        """
        if name not in self._connections:
            self._connections[name] = self._file.add_channel(name, msgtype, self.store, qos)
        return self._connections[name]

    def write(self, connection: Channel, timestamp_ns: int, data: bytes | memoryview) -> None:
        """Write one serialised message on ``connection`` at ``timestamp_ns``."""
        self._file.write(connection, timestamp_ns, data)

    def write_batch(
        self,
        connections: Sequence[Channel],
        rows: Sequence[npt.NDArray[np.uint8]],
        timestamps: IntArray,
    ) -> None:
        """
        Write ``k`` samples of fixed-size messages.

        Sample ``i`` is ``rows[c][i]`` on ``connections[c]`` for every ``c`` in order, all at
        ``timestamps[i]``: the bytes of one :meth:`write` per message in that order, built by
        numpy a chunk at a time (:meth:`~manip_kinematics.tools.bag.mcap.McapWriter.write_batch`).
        """
        self._file.write_batch(connections, rows, timestamps)

    def close(self) -> None:
        if self._open:
            self._open = False
            self._file.close()

    def abort(self) -> None:
        if self._open:
            self._open = False
            self._file.abort()


class OutputBagWriter:
    """
    The node's output topics in an MCAP rosbag2.

    The topics are ``output_topics(robot, wrench_frame, frame_prefix)``, or ``topics`` of the
    output table, under ``namespace``. Frame ids are ``frame_prefix + name``, as the node's
    ``frame_prefix`` parameter makes them.
    """

    def __init__(
        self,
        path: Path | str,
        robot: Robot,
        wrench_frame: WrenchFrame = WrenchFrame.LINK,
        namespace: str = '/',
        frame_prefix: str = '',
        topics: Sequence[Topic] | None = None,
    ) -> None:
        self.robot = robot
        self.wrench_frame = wrench_frame
        self.bag = RawBagWriter(path)
        if topics is None:
            topics = output_topics(robot, wrench_frame, frame_prefix)
        self.topics = list(topics)
        self.joint_names = robot.joint_names
        self.namespace = namespace
        rows = [row for row in TABLE if not row.estimate]
        self.plan = FillPlan(rows, self.topics, robot.dof, wrench_frame)
        self._buffer = bag_buffer(self.bag.store, self.plan, self.joint_names)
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

    def encode(
        self, outputs: Outputs, q: FloatArray, qd: FloatArray, time_ns: IntArray
    ) -> list[npt.NDArray[np.uint8]]:
        """Every topic's messages of ``N`` samples, ``(N, size)`` bytes each, in topic order."""
        plan = self.plan
        extended = plan.extended(plan.gather_many(outputs), {'q': q, 'qd': qd})
        return self._buffer.encode(extended[:, plan.pick], time_ns)

    def write(
        self, outputs: Outputs, q: FloatArray, qd: FloatArray, time_ns: IntArray, bag_ns: IntArray
    ) -> None:
        """
        Write ``N`` samples: for each sample every topic in publication order.

        Header stamps ``time_ns`` and bag timestamps ``bag_ns``.
        """
        encoded = self.encode(outputs, q, qd, time_ns)
        self.bag.write_batch(self._connections, encoded, np.asarray(bag_ns, dtype=np.int64))
