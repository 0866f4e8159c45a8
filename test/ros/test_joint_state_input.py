"""
The node's joint_states reader: what it reads from bytes is what rclpy's deserializer reads.

Whatever the bytes: the strings a serializer writes (read by the package's own reader, and by the
layout of an earlier message) and those it never writes (no terminating NUL, an embedded one,
not UTF-8: handed to rclpy). The reference is rclpy's own ``deserialize_message``. Bytes that do
not fit are refused without rclpy, whose C type support prints a stderr line for each.
"""

from __future__ import annotations

import struct

from manip_kinematics.errors import JointStateError
from manip_kinematics.ros.joint_state_input import JointStateReader
import numpy as np
import pytest
from rclpy.serialization import deserialize_message, serialize_message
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


#: What rclpy's C type support prints to stderr for each message whose count passes the end.
RCLPY_LINE = 'sequence size exceeds remaining buffer'


def test_bytes_that_do_not_fit_are_refused_without_rclpys_stderr_line(capfd):
    raw = hand_joint_state([b'a\x00'])
    raw = raw[:-4] + struct.pack('<I', 1000)  # the effort count: far past the end
    with pytest.raises(Exception):
        deserialize_message(raw, JointState)
    assert capfd.readouterr().err.count(RCLPY_LINE) == 1  # the positive control: rclpy prints
    reader = JointStateReader()
    for _ in range(100):
        with pytest.raises(JointStateError, match='undecodable'):
            reader.read(raw)
    assert RCLPY_LINE not in capfd.readouterr().err


def test_damaged_messages_print_nothing_to_stderr(capfd):
    message = JointState(name=['a', 'bb', 'ccc'], position=[1.0, 2.0, 3.0], velocity=[0.5] * 3)
    message.header.frame_id = 'base_link'
    whole = bytes(serialize_message(message))
    rng = np.random.default_rng(5)
    reader, refused = JointStateReader(), 0
    for k in range(3000):
        damaged = bytearray(whole)
        if k % 2 == 0:
            damaged = damaged[:int(rng.integers(0, len(damaged)))]
        else:
            for _ in range(int(rng.integers(1, 5))):
                damaged[int(rng.integers(len(damaged)))] = int(rng.integers(256))
        try:
            reader.read(bytes(damaged))
        except JointStateError:
            refused += 1
    assert refused > 1000  # the damage was real
    assert capfd.readouterr().err == ''
