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

``joint_states`` is read raw, in place (the live path's
:class:`~manip_kinematics.ros.joint_state_input.JointStateReader`); messages are merged by joint
name (a driver may publish the joints in several messages); a transform is published once every
joint has a finite position. A zero stamp takes
the node clock's time, as the outputs do.

tf2_msgs is imported only here and only when there is a frame to publish
(:func:`tf_message_type`): without it (no wheel; apt: ros-jazzy-tf2-msgs) the node says so and
publishes its outputs without these frames.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
import math
import struct
from typing import Any

from geometry_msgs.msg import Quaternion, Transform, TransformStamped, Vector3
from manip_kinematics.arrays import FloatArray
from manip_kinematics.method.reference import joint_motion
from manip_kinematics.model.description import Robot
from manip_kinematics.model.transforms import rpy_matrix
from manip_kinematics.ros.joint_state_input import JointStateReader
from manip_kinematics.ros.qos_events import publisher_events, subscription_events, WARN_THROTTLE_S
from manip_kinematics.timestamps import NS_PER_S
from manip_kinematics.wire.output_table import Frame, IntroducedFrame
import numpy as np
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import JointState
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
    (and y, z alike) is taken first, so no square root of a small number is divided by.

    >>> quaternion_xyzw(np.diag([1.0, -1.0, -1.0]))  # half a turn about x
    (1.0, 0.0, 0.0, 0.0)
    """
    r = rotation
    trace = r[0, 0] + r[1, 1] + r[2, 2]
    squares = [1.0 + trace, 1.0 + 2.0 * r[0, 0] - trace, 1.0 + 2.0 * r[1, 1] - trace,
               1.0 + 2.0 * r[2, 2] - trace]  # 4 w^2, 4 x^2, 4 y^2, 4 z^2
    k = int(np.argmax(squares))
    s = 2.0 * math.sqrt(squares[k])  # 4 times the largest component
    if k == 0:
        q = (r[2, 1] - r[1, 2], r[0, 2] - r[2, 0], r[1, 0] - r[0, 1], squares[0])
    elif k == 1:
        q = (squares[1], r[0, 1] + r[1, 0], r[0, 2] + r[2, 0], r[2, 1] - r[1, 2])
    elif k == 2:
        q = (r[0, 1] + r[1, 0], squares[2], r[1, 2] + r[2, 1], r[0, 2] - r[2, 0])
    else:
        q = (r[0, 2] + r[2, 0], r[1, 2] + r[2, 1], squares[3], r[1, 0] - r[0, 1])
    sign = -1.0 if q[3] < 0.0 else 1.0
    x, y, z, w = (sign * float(c) / s + 0.0 for c in q)
    return x, y, z, w


def link_rotations(robot: Robot, q: FloatArray) -> tuple[list[FloatArray], FloatArray]:
    """
    Return each link's rotation ``R_i`` in the base frame, and the gripper's ``R_M``.

    The matrix method's forward pass on positions alone: ``T_i = T_{i-1} O_i J_i(q_i)``,
    ``T_M = T_n G`` (:func:`~manip_kinematics.method.reference.joint_motion`).
    """
    T = np.eye(4)
    rotations = []
    for joint, q_i in zip(robot.joints, q):
        T = T @ joint.origin @ joint_motion(joint, float(q_i))[0]  # T_i = T_{i-1} O_i J_i
        rotations.append(T[:3, :3])
    return rotations, (T @ robot.gripper.origin)[:3, :3]


def _raw_stamp_ns(message: bytes | JointState) -> int | None:
    """Return the header stamp of little-endian CDR JointState bytes (``None``: other input)."""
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

    ``input_qos``: the ``joint_states`` subscription's QoS (the node's own); ``receive_time_ns``
    the node clock (for zero stamps). :meth:`close` destroys the publishers and the subscription.
    """

    def __init__(self, node: Node, robot: Robot, frames: Sequence[IntroducedFrame],
                 static: Sequence[StaticFrame], frame_prefix: str, tf_message: Any,
                 input_topic: str, input_qos: QoSProfile,
                 receive_time_ns: Any) -> None:
        self._node, self._robot, self._frames = node, robot, list(frames)
        self._message_type, self._receive_time_ns = tf_message, receive_time_ns
        self._positions: dict[str, float] = {}
        self._reader = JointStateReader()  # raw bytes, read in place as the live path reads them
        self._last_stamp_ns: int | None = None  # of the last transforms on /tf
        self._whole = False  # whether the last input read had every joint of the chain
        self._index = {name: i for i, name in enumerate(robot.joint_names)}
        self.published = 0  # TFMessages on /tf
        self._publishers: list[Any] = []
        self._subscriptions: list[Any] = []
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
            self._subscriptions.append(node.create_subscription(
                JointState, input_topic, self._on_joint_state, input_qos, raw=True,
                event_callbacks=subscription_events(node, input_topic)))
        names = [f.name for f in self._frames] + [frame_prefix + f.child for f in static]
        if names:
            node.get_logger().info(f"TF: publishing the frames {', '.join(names)}")

    def close(self) -> None:
        """Stop publishing: destroy the publishers and the subscription."""
        for subscription in self._subscriptions:
            self._node.destroy_subscription(subscription)
        for publisher in self._publishers:
            self._node.destroy_publisher(publisher)
        self._publishers, self._subscriptions = [], []

    def _on_joint_state(self, message: bytes | JointState) -> None:
        """
        Publish the moving frames at ``message``'s positions (merged by joint name).

        An input within :data:`PUBLISH_PERIOD_NS` of the last published stamp is not read
        further than its stamp, unless the inputs so far came in parts (some joints in each):
        then each is merged, so that the positions published are every joint's latest.
        """
        try:
            stamp_ns = _raw_stamp_ns(message) if self._whole else None
            if stamp_ns is not None and self._skips(stamp_ns):
                return
            fields = self._reader.read(message)
            seen = 0
            for name, value in zip(fields.name, fields.position):
                if name in self._index and math.isfinite(value):
                    self._positions[name] = float(value)
                    seen += 1
            self._whole = seen == len(self._index)
            if len(self._positions) < len(self._index):
                return
            stamp_ns = fields.sec * NS_PER_S + fields.nanosec
            if self._skips(stamp_ns):
                return
            self._last_stamp_ns = stamp_ns or self._receive_time_ns()
            q = np.array([self._positions[name] for name in self._robot.joint_names])
            self.transforms(q, self._last_stamp_ns)  # into self._message's transforms
            self._tf.publish(self._message)
            self.published += 1
        except Exception as error:  # noqa: BLE001 - never let a message kill the node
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
