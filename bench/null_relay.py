r"""
A null relay: the live node's I/O with none of its work, the baseline of ``bench_live.py``.

It subscribes to ``joint_states`` with the node's QoS and, for every message, publishes the same
number and types of messages as ``kinematics_node`` would (the topics of
:func:`manip_kinematics.method.outputs.output_topics`, filtered by the same ``publish_*`` flags),
with the input's stamp in every header. The messages are built once, by the node's own classes and
in the same form (``-p publish_serialized:=true``, the default: serialized bytes from
:class:`SerializedOutputMessages`; ``false``: message objects from :class:`OutputMessages`); per
input only the stamp is written. Like the node, it subscribes raw and reads the input's stamp from
its CDR bytes. Nothing is computed, estimated or validated. Like the node, its publishers and
subscription carry one incompatible-QoS warning instead of rclpy's default event handlers, and ``-p
executor:=single|events`` picks the executor (the same
:func:`manip_kinematics.ros.node.spin_until_shutdown` loop as the node's main()). What the node
costs beyond this relay is the math, the estimation and the message filling.

With ``-p external_estimator:=momentum_observer`` it publishes, like the node with efforts coming
in, the estimate's and the observer's topics too (``gripper/external_wrench``,
``joint_efforts_residual``, ``joint_efforts_drive``, ``joint_external_torques``,
``gripper/contact``, ``contact/<joint>``:
:func:`~manip_kinematics.wire.output_table.external_topics` and
:func:`~manip_kinematics.wire.output_table.contact_topics`), serialized once, the stamp written
per input; any other value: none of them.

    .venv/bin/python bench/null_relay.py --ros-args -p description:=ur5e \
        -p publish_reactions:=false
"""

from __future__ import annotations

from collections.abc import Sequence
import sys
from typing import Any

from builtin_interfaces.msg import Time
from manip_kinematics.method.outputs import WrenchFrame
from manip_kinematics.model.description import load_description
from manip_kinematics.ros.messages import (
    ContactOutputMessages,
    ExternalOutputMessages,
    GivenOutputMessages,
    MESSAGE_TYPES,
    OutputMessages,
    SerializedOutputMessages,
)
from manip_kinematics.ros.node import INPUT_DEPTH, OUTPUT_DEPTH, selected_topics
from manip_kinematics.ros.qos_events import publisher_events, subscription_events
from manip_kinematics.ros.runner import run_node
from manip_kinematics.wire import output_table as contract
from manip_kinematics.wire.cdr import header_stamp
from manip_kinematics.wire.output_table import contact_topics, external_topics, output_topics
import numpy as np
from rclpy.node import Node
from rclpy.qos import qos_profile_sensor_data, QoSProfile, ReliabilityPolicy
from rclpy.serialization import deserialize_message
from sensor_msgs.msg import JointState

RELAY_NAME = 'null_relay'
FLAGS = (
    'publish_unstamped', 'publish_local', 'publish_stamped', 'publish_reactions', 'publish_efforts'
)
#: ``external_estimator``'s value with which the relay publishes the estimate's and the
#: observer's topics as well.
OBSERVING = 'momentum_observer'


class NullRelay(Node):
    """Receives JointState, publishes the node's message set (same topics, types, frame ids)."""

    def __init__(self, node_name: str = RELAY_NAME, **kwargs: Any) -> None:
        super().__init__(node_name, **kwargs)
        description = str(self.declare_parameter('description', 'angular_3dof').value)
        wrench_frame = WrenchFrame(str(self.declare_parameter('wrench_frame', 'link').value))
        input_qos = str(self.declare_parameter('input_qos', 'reliable').value)
        self.executor_name = str(self.declare_parameter('executor', 'single').value)
        flags = {name: bool(self.declare_parameter(name, True).value) for name in FLAGS}
        serialized = bool(self.declare_parameter('publish_serialized', True).value)
        robot = load_description(description)
        self.topics = selected_topics(output_topics(robot, wrench_frame), flags)
        form = SerializedOutputMessages if serialized else OutputMessages
        self._messages = form(robot.joint_names, self.topics, wrench_frame)
        zeros = np.zeros(robot.dof)  # sizes joint_efforts like the node's
        self._messages.fill_row(np.zeros(self._messages.row_size), Time(), zeros, zeros)
        self._outgoing = [
            self.create_publisher(MESSAGE_TYPES[topic.type], topic.name, OUTPUT_DEPTH,
                                  event_callbacks=publisher_events(self, topic.name))
            for topic in self.topics
        ]
        estimator = str(self.declare_parameter('external_estimator', 'residual').value)
        observing = estimator == OBSERVING
        self._given: list[tuple[GivenOutputMessages, Any, Any, list[Any]]] = []
        estimate = ExternalOutputMessages(robot.joint_names, external_topics(robot))
        estimate.fill(Time(), np.zeros(6), zeros, zeros, zeros)
        contact = ContactOutputMessages(robot.joint_names, contact_topics(robot))
        contact.fill(Time(), zeros, zeros, zeros, False, np.zeros(robot.dof, dtype=bool))
        for given in [estimate, contact] if observing else []:
            slots = given.slots()
            publishers = [self.create_publisher(MESSAGE_TYPES[t.type], t.name, OUTPUT_DEPTH,
                                                event_callbacks=publisher_events(self, t.name))
                          for t in given.topics]
            self._given.append((given, slots.buffer.view(np.uint32), slots.stamps // 4,
                                publishers))
        qos = (qos_profile_sensor_data if input_qos == 'sensor_data'
               else QoSProfile(depth=INPUT_DEPTH, reliability=ReliabilityPolicy.RELIABLE))
        self.create_subscription(JointState, contract.INPUT_TOPIC, self._on_joint_state, qos,
                                 event_callbacks=subscription_events(self, contract.INPUT_TOPIC),
                                 raw=True)
        self.relayed = 0

    def _on_joint_state(self, message: bytes) -> None:
        sec_nanosec = header_stamp(message)  # the stamp is all it reads
        if sec_nanosec is not None:
            stamp = Time(sec=sec_nanosec[0], nanosec=sec_nanosec[1])
        else:
            stamp = deserialize_message(message, JointState).header.stamp
        self._messages.set_stamp(stamp)
        for publisher, payload in zip(self._outgoing, self._messages.payloads()):
            publisher.publish(payload)
        for given, uint32, sec_items, publishers in self._given:
            uint32[sec_items] = stamp.sec & 0xFFFFFFFF
            uint32[sec_items + 1] = stamp.nanosec
            for publisher, payload in zip(publishers, given.payloads()):
                publisher.publish(payload)
        self.relayed += 1


def main(args: Sequence[str] | None = None) -> int:
    return run_node(NullRelay, args, RELAY_NAME)


if __name__ == '__main__':
    sys.exit(main())
