"""
The node's joint_states reader: what it reads from bytes is what rclpy's deserializer reads.

Whatever the bytes: the strings a serializer writes (read by the package's own reader, and by the
layout of an earlier message) and those it never writes (no terminating NUL, an embedded one,
not UTF-8: handed to rclpy). The reference is rclpy's own ``deserialize_message``.
"""

from __future__ import annotations

from manip_kinematics.ros.joint_state_input import JointStateReader
import pytest
from rclpy.serialization import deserialize_message
from sensor_msgs.msg import JointState
from support.hostile_cdr import CANONICAL_NAMES, hand_joint_state, HOSTILE_NAMES

CASES = {**CANONICAL_NAMES, **HOSTILE_NAMES}


@pytest.mark.parametrize('case', CASES)
@pytest.mark.parametrize('after_a_layout', [False, True])
def test_the_reader_gives_the_names_rclpy_gives(case, after_a_layout):
    reader = JointStateReader()
    if after_a_layout:  # an earlier message of the same shape with a plain name
        reader.read(hand_joint_state([b'j' * (len(CASES[case][0]) - 1) + b'\x00']))
        assert reader.layout is not None
    raw = hand_joint_state(CASES[case])
    assert list(reader.read(raw).name) == list(deserialize_message(raw, JointState).name)


@pytest.mark.parametrize('frame_id', [b'base\x00', b'base', b'ba\x00se\x00'])
def test_the_reader_reads_the_stamp_whatever_the_frame_id(frame_id):
    raw = hand_joint_state([b'a\x00'], frame_id)
    fields = JointStateReader().read(raw)
    expected = deserialize_message(raw, JointState)
    assert (fields.sec, fields.nanosec, list(fields.name)) == (
        expected.header.stamp.sec, expected.header.stamp.nanosec, list(expected.name))
