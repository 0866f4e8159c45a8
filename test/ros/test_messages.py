"""
Output messages: the serialized (CDR) form and the object form.

Against rclpy's and rosbags' serializers.
"""

from __future__ import annotations

from manip_kinematics.method.outputs import compute_outputs, WrenchFrame
from manip_kinematics.model.description import bundled_descriptions, load_description
from manip_kinematics.ros import messages
from manip_kinematics.ros.messages import (
    ExternalOutputMessages,
    OutputMessages,
    SerializedOutputMessages,
    stamp_message,
)
from manip_kinematics.ros.node import selected_topics
from manip_kinematics.wire.cdr import TemplateError
from manip_kinematics.wire.output_table import external_topics, output_topics
import numpy as np
import pytest
from rclpy.serialization import deserialize_message
from support.rosbags_serializer import rosbags_bytes

ALL_ON = dict.fromkeys(
    (
        'publish_unstamped',
        'publish_local',
        'publish_stamped',
        'publish_reactions',
        'publish_efforts',
    ),
    True,
)
MINIMAL = {
    **ALL_ON,
    'publish_unstamped': False,
    'publish_local': False,
    'publish_reactions': False,
}


@pytest.mark.parametrize('prefix', ['', 'left/'])
@pytest.mark.parametrize('flags', [ALL_ON, MINIMAL], ids=['all_topics', 'minimal'])
@pytest.mark.parametrize('wrench_frame', list(WrenchFrame))
@pytest.mark.parametrize('name', sorted(bundled_descriptions()))
def test_serialized_bytes_are_the_messages_with_zero_padding_for_every_bundled_robot(
        name, wrench_frame, flags, prefix) -> None:
    """
    The bytes read back as the filled message objects and equal rosbags' serialization.

    Read back by rclpy; equal byte for byte to rosbags': Fast CDR's padding, which holds
    whatever its buffer held, is zero.
    """
    robot = load_description(name)
    topics = selected_topics(output_topics(robot, wrench_frame, prefix), flags)
    serialized = SerializedOutputMessages(robot.joint_names, topics, wrench_frame)
    objects = OutputMessages(robot.joint_names, topics, wrench_frame)
    rng = np.random.default_rng(3)
    row = rng.normal(size=serialized.row_size)
    q, qd = rng.normal(size=(2, robot.dof))
    stamp = stamp_message(1_797_000_000_123_456_789)
    serialized.fill_row(row, stamp, q, qd)
    objects.fill_row(row, stamp, q, qd)
    for topic, (_, message), payload in zip(topics, objects.messages(), serialized.payloads(),
                                            strict=True):
        assert deserialize_message(payload, type(message)) == message, topic.name
        assert payload == rosbags_bytes(message, topic.type), topic.name


@pytest.mark.parametrize('name', ['angular_3dof', 'ur5e'])
def test_estimate_bytes_are_the_messages_with_zero_padding(name) -> None:
    robot = load_description(name)
    topics = external_topics(robot, 'arm/')
    rng = np.random.default_rng(4)
    wrench, (q, qd, residual) = rng.normal(size=6), rng.normal(size=(3, robot.dof))
    stamp = stamp_message(1_797_000_000_000_000_001)
    for subset in (topics, topics[:1], topics[1:]):
        serialized = ExternalOutputMessages(robot.joint_names, subset)
        objects = ExternalOutputMessages(robot.joint_names, subset, serialized=False)
        for form in (serialized, objects):
            form.fill(stamp, wrench, q, qd, residual)
        for topic, message, payload in zip(subset, objects.payloads(), serialized.payloads(),
                                           strict=True):
            assert deserialize_message(payload, type(message)) == message, topic.name
            assert payload == rosbags_bytes(message, topic.type), topic.name
    residual_message = objects.payloads()[-1]
    np.testing.assert_array_equal(residual_message.effort, residual)
    np.testing.assert_array_equal(residual_message.position, q)


@pytest.mark.parametrize('wrench_frame', list(WrenchFrame))
def test_serialized_payloads_read_back_as_the_filled_message_objects(wrench_frame) -> None:
    robot = load_description('ur5e')
    rng = np.random.default_rng(5)
    q, qd, qdd = (rng.normal(size=(4, robot.dof)) for _ in range(3))
    outputs = compute_outputs(robot, q, qd, qdd)
    topics = output_topics(robot, wrench_frame)
    objects = OutputMessages(robot.joint_names, topics, wrench_frame)
    serialized = SerializedOutputMessages(robot.joint_names, topics, wrench_frame)
    for k in range(4):
        stamp = stamp_message(1_797_000_000_123_456_789 + k * 1_000_000)
        assert objects.fill_finite(outputs, stamp, q[k], qd[k], sample=k)
        assert serialized.fill_finite(outputs, stamp, q[k], qd[k], sample=k)
        for (topic, message), payload in zip(
            objects.messages(), serialized.payloads(), strict=True
        ):
            assert isinstance(payload, bytes)
            assert deserialize_message(payload, type(message)) == message, topic


def test_the_object_fill_puts_each_output_where_the_topic_says() -> None:
    """Independent of the table: the values read from the messages by field name."""
    robot = load_description('angular_3dof')
    rng = np.random.default_rng(6)
    q, qd, qdd = rng.normal(size=(3, robot.dof))
    outputs = compute_outputs(robot, q, qd, qdd)
    objects = OutputMessages(robot.joint_names, output_topics(robot), WrenchFrame.LINK)
    objects.fill(outputs, stamp_message(7), q, qd)
    got = dict(objects.messages())
    g, r = outputs.gripper, outputs.reactions

    def vector(v):
        return [v.x, v.y, v.z]

    np.testing.assert_array_equal(vector(got['gripper/accel_local'].angular), g.epsilon_local[0])
    np.testing.assert_array_equal(vector(got['gripper/twist_stamped'].twist.linear), g.velocity[0])
    np.testing.assert_array_equal(
        vector(got['reactions/theta1'].wrench.torque), r.moment_local[0, 1]
    )
    np.testing.assert_array_equal(got['joint_efforts'].effort, r.effort[0])
    np.testing.assert_array_equal(got['joint_efforts'].velocity, qd)
    assert got['reactions/theta1'].header.frame_id == robot.joints[1].link.name


def test_payloads_are_copies_that_a_later_fill_does_not_change() -> None:
    robot = load_description('angular_3dof')
    topics = output_topics(robot)
    serialized = SerializedOutputMessages(robot.joint_names, topics, WrenchFrame.LINK)
    first = compute_outputs(robot, [0.1, 0.2, 0.3], [1.0, 0.0, 0.0], [0.0, 0.0, 0.0])
    serialized.fill(first, stamp_message(5), np.zeros(3), np.zeros(3))
    kept = serialized.payloads()
    second = compute_outputs(robot, [0.4, 0.5, 0.6], [0.0, 2.0, 0.0], [0.0, 0.0, 1.0])
    serialized.fill(second, stamp_message(6), np.ones(3), np.ones(3))
    assert all(a != b for a, b in zip(kept, serialized.payloads()))


def test_a_serialization_that_is_not_little_endian_cdr_is_refused_naming_the_topic(
    monkeypatch,
) -> None:
    robot = load_description('ur5e')
    topics = output_topics(robot)
    real = messages.serialize_message
    monkeypatch.setattr(messages, 'serialize_message',
                        lambda message: b'\x00\x00\x00\x00' + bytes(real(message))[4:])
    with pytest.raises(TemplateError, match='^' + topics[0].name + ': not little-endian CDR'):
        SerializedOutputMessages(robot.joint_names, topics, WrenchFrame.LINK)
