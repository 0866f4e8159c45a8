"""Output messages: the serialized (CDR) form against rclpy's own serializer and the object form."""

from __future__ import annotations

import numpy as np
import pytest
from rclpy.serialization import deserialize_message

from manip_kinematics.description import bundled_descriptions, load_description
from manip_kinematics.messages import OutputMessages, SerializedOutputMessages, stamp_message
from manip_kinematics.node import selected_topics
from manip_kinematics.outputs import WrenchFrame, compute_outputs, output_topics

ALL_ON = dict.fromkeys(("publish_unstamped", "publish_local", "publish_stamped", "publish_reactions",
                        "publish_efforts"), True)
MINIMAL = {**ALL_ON, "publish_unstamped": False, "publish_local": False, "publish_reactions": False}


@pytest.mark.parametrize("flags", [ALL_ON, MINIMAL], ids=["all_topics", "minimal"])
@pytest.mark.parametrize("wrench_frame", list(WrenchFrame))
@pytest.mark.parametrize("name", sorted(bundled_descriptions()))
def test_serialized_layout_matches_rclpy_for_every_bundled_robot(name, wrench_frame, flags) -> None:
    robot = load_description(name)
    topics = selected_topics(output_topics(robot, wrench_frame), flags)
    assert SerializedOutputMessages(robot.joint_names, topics, wrench_frame).matches_rclpy(seed=3) == ""


@pytest.mark.parametrize("wrench_frame", list(WrenchFrame))
def test_serialized_payloads_read_back_as_the_filled_message_objects(wrench_frame) -> None:
    robot = load_description("ur5e")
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
        for (topic, message), payload in zip(objects.messages(), serialized.payloads(), strict=True):
            assert isinstance(payload, bytes)
            assert deserialize_message(payload, type(message)) == message, topic


def test_payloads_are_copies_that_a_later_fill_does_not_change() -> None:
    robot = load_description("angular_3dof")
    topics = output_topics(robot)
    serialized = SerializedOutputMessages(robot.joint_names, topics, WrenchFrame.LINK)
    first = compute_outputs(robot, [0.1, 0.2, 0.3], [1.0, 0.0, 0.0], [0.0, 0.0, 0.0])
    serialized.fill(first, stamp_message(5), np.zeros(3), np.zeros(3))
    kept = serialized.payloads()
    second = compute_outputs(robot, [0.4, 0.5, 0.6], [0.0, 2.0, 0.0], [0.0, 0.0, 1.0])
    serialized.fill(second, stamp_message(6), np.ones(3), np.ones(3))
    assert all(a != b for a, b in zip(kept, serialized.payloads()))


def test_a_wrong_layout_is_caught_and_names_the_topic(monkeypatch) -> None:
    robot = load_description("ur5e")
    topics = output_topics(robot)
    serialized = SerializedOutputMessages(robot.joint_names, topics, WrenchFrame.LINK)
    serialized._double_slots = np.roll(serialized._double_slots, 1)  # every vector one component off
    assert serialized.matches_rclpy().startswith(topics[0].name + ":")
