"""
The frames the node introduces, on TF, as robot_state_publisher publishes a URDF's.

Every stamped output's ``frame_id`` is a frame whose origin is the point its numbers refer to
and whose axes are the axes they are in (docs/frames.md). robot_state_publisher publishes the
URDF's links; the node publishes the others (:func:`~manip_kinematics.wire.output_table.
introduced_frames`), with the same ``frame_prefix``:

- on ``/tf_static`` (transient local, depth 1, tf2_ros's ``StaticBroadcasterQoS``): the gripper
  frame when a tip offset makes it a frame of its own (no link of the URDF), in the tip link,
  at the offset (:class:`StaticFrame`);
- on ``/tf`` (depth 100, tf2_ros's ``DynamicBroadcasterQoS``), for a ``joint_states`` message
  whose stamp is at least :data:`PUBLISH_PERIOD_NS` after the last one published, stamped with
  its stamp, as robot_state_publisher (3.3, ``callbackJointState``) publishes a moving joint's
  transform at its default ``publish_frequency`` of 20 Hz:
  the frames at M and at each O_i with the base frame's axes (``<gripper>_base_axes``,
  ``<link>_base_axes``), each a child of the frame whose origin it shares, rotated by ``R^T``
  (``R``: that frame's rotation in the base frame at the message's ``q``), so its axes are the
  base's.

The moving frames have no ``joint_states`` subscription of their own: the node's one reader (the
live path, :class:`~manip_kinematics.ros.live_path.LivePath`) hands :class:`FramePublisher` each
input the stream accepted, the fields it read (:meth:`FramePublisher.take`) or, for an input the
compiled fast path took, the stream's merged positions (:meth:`FramePublisher.take_fast`). An
input the node declines (undecodable, or rejected by a rule of
:mod:`~manip_kinematics.stream.joint_stream`) gives no frame. Positions are merged by joint name
(a driver may publish the joints in several messages); a transform is published once every joint
has a finite position. A zero stamp takes the node clock's time, as the outputs do.

tf2_msgs is imported only here and only when there is a frame to publish
(:func:`tf_message_type`): without it (no wheel; apt: ros-jazzy-tf2-msgs) the node says so and
publishes its outputs without these frames.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
import math
import struct
from typing import Any

from geometry_msgs.msg import Quaternion, Transform, TransformStamped, Vector3
from manip_kinematics.arrays import FloatArray
from manip_kinematics.method.external import chain_frames
from manip_kinematics.model.description import Robot
from manip_kinematics.model.transforms import rpy_matrix
from manip_kinematics.ros.qos_events import publisher_events, WARN_THROTTLE_S
from manip_kinematics.stream.joint_stream import JointStream
from manip_kinematics.stream.rules import Values
from manip_kinematics.timestamps import NS_PER_S
from manip_kinematics.wire.output_table import Frame, IntroducedFrame
import numpy as np
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from std_msgs.msg import Header

#: robot_state_publisher's default publish_frequency (20 Hz), as a period between stamps. TF
#: listeners interpolate between them (tf2's BufferCore), as between robot_state_publisher's.
PUBLISH_PERIOD_NS = NS_PER_S // 20
TF_TOPIC = '/tf'
TF_STATIC_TOPIC = '/tf_static'
#: tf2_ros (jazzy) qos.hpp: DynamicBroadcasterQoS(depth 100), StaticBroadcasterQoS(depth 1,
#: transient local); both reliable (rclcpp's default).
TF_QOS = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE)
TF_STATIC_QOS = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                           durability=DurabilityPolicy.TRANSIENT_LOCAL)


def tf_message_type() -> Any:
    """Return ``tf2_msgs.msg.TFMessage``, or ``None`` when tf2_msgs is not installed."""
    try:
        from tf2_msgs.msg import TFMessage
    except ImportError:
        return None
    return TFMessage


@dataclass(frozen=True)
class StaticFrame:
    """
    A fixed frame the node introduces: ``child`` in ``parent`` (unprefixed names).

    ``offset``: ``[x, y, z, roll, pitch, yaw]`` as a URDF ``<origin>`` (m, rad; fixed-axis
    roll-pitch-yaw, ``R = Rz(yaw) Ry(pitch) Rx(roll)``).
    """

    parent: str
    child: str
    offset: tuple[float, ...]


def quaternion_xyzw(rotation: FloatArray) -> tuple[float, float, float, float]:
    """
    Return the unit quaternion ``(x, y, z, w)`` of a rotation matrix, ``w >= 0``.

    Shepperd's method: the largest of ``4 w^2 = 1 + tr R`` and ``4 x^2 = 1 + 2 R_00 - tr R``
    (and y, z alike) is taken first, so no square root of a small number is divided by. The
    entries are read once as Python floats (numpy's scalar indexing costs more than the sums).

    >>> quaternion_xyzw(np.diag([1.0, -1.0, -1.0]))  # half a turn about x
    (1.0, 0.0, 0.0, 0.0)
    """
    (r00, r01, r02), (r10, r11, r12), (r20, r21, r22) = np.asarray(rotation).tolist()
    trace = r00 + r11 + r22
    squares = (1.0 + trace, 1.0 + 2.0 * r00 - trace, 1.0 + 2.0 * r11 - trace,
               1.0 + 2.0 * r22 - trace)  # 4 w^2, 4 x^2, 4 y^2, 4 z^2
    k = max(range(4), key=squares.__getitem__)  # the first largest, as np.argmax
    s = 2.0 * math.sqrt(squares[k])  # 4 times the largest component
    if k == 0:
        q = (r21 - r12, r02 - r20, r10 - r01, squares[0])
    elif k == 1:
        q = (squares[1], r01 + r10, r02 + r20, r21 - r12)
    elif k == 2:
        q = (r01 + r10, squares[2], r12 + r21, r02 - r20)
    else:
        q = (r02 + r20, r12 + r21, squares[3], r10 - r01)
    sign = -1.0 if q[3] < 0.0 else 1.0
    x, y, z, w = (sign * c / s + 0.0 for c in q)
    return x, y, z, w


def link_rotations(robot: Robot, q: FloatArray) -> tuple[FloatArray, FloatArray]:
    """
    Return each link's rotation ``R_i`` in the base frame ``(n, 3, 3)``, and the gripper's ``R_M``.

    The matrix method's forward pass on positions alone, ``T_i = T_{i-1} O_i J_i(q_i)``,
    ``T_M = T_n G`` (:func:`~manip_kinematics.method.external.chain_frames`).
    """
    frames = chain_frames(robot, q)
    return frames.link[0, :, :3, :3], frames.gripper[0, :3, :3]


def _raw_stamp_ns(message: bytes) -> int | None:
    """Return the header stamp of little-endian CDR JointState bytes (``None``: other bytes)."""
    if type(message) is not bytes or len(message) < 12 or message[:2] != b'\x00\x01':
        return None
    sec, nanosec = struct.unpack_from('<iI', message, 4)
    return int(sec) * NS_PER_S + int(nanosec)


def _transform(parent: str, child: str, translation: Sequence[float], rotation: FloatArray
               ) -> TransformStamped:
    x, y, z, w = quaternion_xyzw(rotation)
    return TransformStamped(
        header=Header(frame_id=parent), child_frame_id=child,
        transform=Transform(translation=Vector3(x=float(translation[0]), y=float(translation[1]),
                                                z=float(translation[2])),
                            rotation=Quaternion(x=x, y=y, z=z, w=w)))


class FramePublisher:
    """
    The frames of ``frames`` (moving) and ``static`` (fixed) of ``node``'s robot, on TF.

    It reads no topic: the node's ``joint_states`` reader hands it each input the stream
    accepted (:meth:`take`, :meth:`take_fast`). ``receive_time_ns``: the node clock (for zero
    stamps). :meth:`close` destroys the publishers.

    Example (``node`` a KinematicsNode of the ur5e URDF with a tip offset)::

        >>> frames = node.frame_publisher
        >>> frames.take(1_797_000_000 * NS_PER_S, node.robot.joint_names, [0.0] * 6)
        >>> frames.published
        1
    """

    def __init__(self, node: Node, robot: Robot, frames: Sequence[IntroducedFrame],
                 static: Sequence[StaticFrame], frame_prefix: str, tf_message: Any,
                 receive_time_ns: Callable[[], int]) -> None:
        self._node, self._robot, self._frames = node, robot, list(frames)
        self._message_type, self._receive_time_ns = tf_message, receive_time_ns
        self._positions: dict[str, float] = {}
        self._last_stamp_ns: int | None = None  # of the last transforms on /tf
        self._whole = False  # whether the last input taken had every joint of the chain
        self._index = {name: i for i, name in enumerate(robot.joint_names)}
        self.published = 0  # TFMessages on /tf
        self._publishers: list[Any] = []
        self._tf: Any = None  # the /tf publisher; None: no moving frame, or closed
        if static:
            self._static = node.create_publisher(
                tf_message, TF_STATIC_TOPIC, TF_STATIC_QOS,
                event_callbacks=publisher_events(node, TF_STATIC_TOPIC))
            self._publishers.append(self._static)
            now = node.get_clock().now().to_msg()
            transforms = []
            for frame in static:
                transform = _transform(frame_prefix + frame.parent, frame_prefix + frame.child,
                                       frame.offset[:3], rpy_matrix(frame.offset[3:]))
                transform.header.stamp = now
                transforms.append(transform)
            self._static.publish(tf_message(transforms=transforms))
        if self._frames:
            self._message = tf_message(transforms=[
                _transform(f.parent, f.name, (0.0, 0.0, 0.0), np.eye(3)) for f in self._frames])
            self._tf = node.create_publisher(tf_message, TF_TOPIC, TF_QOS,
                                             event_callbacks=publisher_events(node, TF_TOPIC))
            self._publishers.append(self._tf)
        names = [f.name for f in self._frames] + [frame_prefix + f.child for f in static]
        if names:
            node.get_logger().info(f"TF: publishing the frames {', '.join(names)}")

    def close(self) -> None:
        """Stop publishing: destroy the publishers; inputs taken later change nothing."""
        self._tf = None
        for publisher in self._publishers:
            self._node.destroy_publisher(publisher)
        self._publishers = []

    def take(self, stamp_ns: int, names: Sequence[str], positions: Values) -> None:
        """
        Take one input the stream accepted: its header stamp (ns, 0: unset), names, positions.

        The positions are merged by joint name, and the moving frames published at the merged
        ``q`` when every joint has one and the stamp is due (:data:`PUBLISH_PERIOD_NS` after the
        last published). An input within the period is not merged when the inputs so far were
        whole (every joint in each), as robot_state_publisher skips it; when they came in parts
        each is merged, so that the positions published are every joint's latest.
        """
        if self._tf is None:
            return
        try:
            if self._whole and self._skips(stamp_ns):
                return
            index, merged = self._index, self._positions
            seen = 0
            for name, value in zip(names, positions):
                if name in index and math.isfinite(value):
                    merged[name] = float(value)
                    seen += 1
            self._whole = seen == len(index)
            if len(merged) < len(index) or self._skips(stamp_ns):
                return
            self._publish(np.array([merged[name] for name in self._robot.joint_names]), stamp_ns)
        except Exception as error:  # noqa: BLE001 - never let a message kill the node
            self._failed(error)

    def take_fast(self, message: bytes, stream: JointStream) -> None:
        """
        Take one input the compiled fast path took from ``stream``: ``message``, its bytes.

        Such an input names every joint and has a non-zero stamp; its positions are in the
        stream's merged ``q`` (:meth:`JointStream.steady_state
        <manip_kinematics.stream.joint_stream.JointStream.steady_state>`), where the fast path
        merged them. Published as :meth:`take` would; an input whose estimate was not finite
        (the stream reset its estimator and has no steady state) gives no frame.
        """
        if self._tf is None:
            return
        try:
            stamp_ns = _raw_stamp_ns(message)
            self._whole = True
            if stamp_ns is None or self._skips(stamp_ns):
                return
            steady = stream.steady_state()
            if steady is None:
                return
            q = steady.q.copy()
            self._positions = dict(zip(self._robot.joint_names, q.tolist()))
            self._publish(q, stamp_ns)
        except Exception as error:  # noqa: BLE001 - never let a message kill the node
            self._failed(error)

    def _publish(self, q: FloatArray, stamp_ns: int) -> None:
        """Publish the moving frames at ``q``, stamped ``stamp_ns`` (0: the node clock's now)."""
        self._last_stamp_ns = stamp_ns or self._receive_time_ns()
        self.transforms(q, self._last_stamp_ns)  # into self._message's transforms
        self._tf.publish(self._message)
        self.published += 1

    def _failed(self, error: Exception) -> None:
        self._node.get_logger().error(f'TF from joint_states failed: {error!r}',
                                      throttle_duration_sec=WARN_THROTTLE_S)

    def _skips(self, stamp_ns: int) -> bool:
        """Whether an input stamped ``stamp_ns`` (0: now) falls within the publish period."""
        last = self._last_stamp_ns
        if last is None:
            return False
        stamp_ns = stamp_ns or self._receive_time_ns()
        return last <= stamp_ns < last + PUBLISH_PERIOD_NS

    def transforms(self, q: FloatArray, stamp_ns: int) -> list[TransformStamped]:
        """
        Return the moving frames' transforms at ``q``, stamped ``stamp_ns``.

        The message's own transforms, made once and updated in place (a message built anew per
        input costs several times more than the numbers).
        """
        links, gripper = link_rotations(self._robot, q)
        sec, nanosec = divmod(stamp_ns, NS_PER_S)
        for frame, transform in zip(self._frames, self._message.transforms):
            rotation = gripper if frame.frame is Frame.GRIPPER_BASE_AXES else links[frame.joint]
            x, y, z, w = quaternion_xyzw(rotation.T)
            r = transform.transform.rotation
            r.x, r.y, r.z, r.w = x, y, z, w
            transform.header.stamp.sec, transform.header.stamp.nanosec = sec, nanosec
        transforms: list[TransformStamped] = self._message.transforms
        return transforms
