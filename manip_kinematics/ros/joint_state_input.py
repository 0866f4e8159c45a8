"""
The node's ``joint_states`` input: a message to its fields, and the backlog behind it.

The subscription is raw, so a message is its CDR bytes. :class:`JointStateReader` reads the
first message of a layout with :func:`~manip_kinematics.wire.cdr.parse_joint_state` and the later
ones of the same layout in place (:class:`~manip_kinematics.wire.cdr.JointStateLayout`); bytes that
it does not read (another encoding, bytes not as a serializer writes them) are deserialized by
rclpy; bytes that do not fit (a count or length past the end) are refused without rclpy, whose
C type support would print a line to stderr for each (:class:`~manip_kinematics.wire.cdr.
NotAsSerialized`).
:func:`take_waiting` takes the messages already queued behind the one being handled.
"""

from __future__ import annotations

from typing import Any

from manip_kinematics.errors import JointStateError
from manip_kinematics.wire.cdr import (
    JointStateLayout,
    NotAsSerialized,
    parse_joint_state,
    RawJointState,
)
from rclpy.serialization import deserialize_message
from sensor_msgs.msg import JointState


class JointStateReader:
    """The fields of joint_states messages; :attr:`layout` is that of the last bytes read."""

    def __init__(self) -> None:
        self.layout: JointStateLayout | None = None

    def read(self, message: bytes | JointState) -> RawJointState:
        """
        Return the fields of ``message``, serialized bytes or a message object.

        Raises ``JointStateError('undecodable')`` for bytes that are not a JointState.
        """
        if isinstance(message, bytes):
            layout = self.layout
            if layout is not None and layout.matches(message):
                return layout.read(message)
            try:
                fields = parse_joint_state(message)
            except NotAsSerialized:
                fields = None  # rclpy reads these its own way
            except ValueError as error:
                raise JointStateError('undecodable', f'{len(message)} bytes are not a '
                                                     f'sensor_msgs/JointState: {error}') from None
            if fields is not None:
                self.layout = fields.layout
                return fields
            try:
                message = deserialize_message(message, JointState)
            except Exception as error:  # noqa: BLE001 - whatever rclpy raises, the bytes are bad
                raise JointStateError('undecodable', f'{len(message)} bytes are not a '
                                                     f'sensor_msgs/JointState: {error}') from None
        stamp = message.header.stamp
        return RawJointState(stamp.sec, stamp.nanosec, message.name, message.position,
                             message.velocity, message.effort, None)


def take_waiting(subscription: Any, limit: int) -> list[bytes | JointState]:
    """
    Return the messages queued behind the current one on ``subscription``, oldest first.

    At most ``limit`` of them; empty when there is no backlog. It is the handle-level take the
    executors use, not a documented user API: the caller turns batching off if it raises.
    """
    waiting: list[bytes | JointState] = []
    with subscription.handle:
        while len(waiting) < limit:
            taken = subscription.handle.take_message(subscription.msg_type, subscription.raw)
            if taken is None:
                break
            waiting.append(taken[0])
    return waiting
