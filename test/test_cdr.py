"""CDR JointState reading against rosbags' and rclpy's serializers; CdrWriter is checked through
the node's serialized outputs (test_messages.py)."""

from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("rosbags")
from rclpy.serialization import serialize_message  # noqa: E402
from rosbags.typesys import Stores, get_typestore  # noqa: E402
from sensor_msgs.msg import JointState  # noqa: E402

from manip_kinematics import outputs as contract  # noqa: E402
from manip_kinematics.cdr import MAX_END_PADDING, header_stamp, parse_joint_state  # noqa: E402

STORE = get_typestore(Stores.ROS2_JAZZY)
NS = 1_000_000_000


def random_joint_states(count: int, seed: int):
    """``(rosbags message, rclpy message)`` pairs of random JointStates, empty fields included."""
    types = STORE.types
    rng = np.random.default_rng(seed)
    for k in range(count):
        n = int(rng.integers(0, 7))
        names = ["j" * int(rng.integers(1, 6)) + str(i) for i in range(n)]
        sec, nanosec = int(rng.integers(0, 2**31 - 1)), int(rng.integers(0, NS))
        frame_id = "f" * int(rng.integers(0, 9))
        position, velocity, effort = rng.normal(size=n), rng.normal(size=n if k % 2 else 0), rng.normal(size=n if k % 3 else 0)
        header = types["std_msgs/msg/Header"](stamp=types["builtin_interfaces/msg/Time"](sec=sec, nanosec=nanosec),
                                              frame_id=frame_id)
        theirs = types[contract.JOINT_STATE_TYPE](header=header, name=names, position=position, velocity=velocity,
                                                  effort=effort)
        ours = JointState(name=names, position=position.tolist(), velocity=velocity.tolist(), effort=effort.tolist())
        ours.header.stamp.sec, ours.header.stamp.nanosec, ours.header.frame_id = sec, nanosec, frame_id
        yield theirs, ours


def assert_decoded(decoded, message) -> None:
    assert (decoded.sec, decoded.nanosec, decoded.name) == (message.header.stamp.sec, message.header.stamp.nanosec,
                                                            list(message.name))
    np.testing.assert_array_equal(decoded.position, message.position)
    np.testing.assert_array_equal(decoded.velocity, message.velocity)
    np.testing.assert_array_equal(decoded.effort, message.effort)


def test_joint_state_decoder_agrees_with_rosbags_and_rclpy_bytes():
    for theirs, ours in random_joint_states(100, seed=2):
        for raw in (bytes(STORE.serialize_cdr(theirs, contract.JOINT_STATE_TYPE)), bytes(serialize_message(ours))):
            decoded = parse_joint_state(raw)
            assert_decoded(decoded, theirs)
            assert decoded.layout.matches(raw) and decoded.layout.size == len(raw)
            assert_decoded(decoded.layout.read(raw), theirs)
            with pytest.raises(ValueError, match="stray bytes"):
                parse_joint_state(raw + b"\x00" * (MAX_END_PADDING + 2))
            with pytest.raises(ValueError, match="truncated"):
                parse_joint_state(raw[:7])
        big_endian = bytes(STORE.serialize_cdr(theirs, contract.JOINT_STATE_TYPE, little_endian=False))
        assert parse_joint_state(big_endian) is None  # left to a full deserializer


def test_a_layout_reads_later_messages_of_the_same_shape_and_refuses_others():
    messages = [ours for _, ours in random_joint_states(60, seed=5)]
    first = messages[0]
    layout = parse_joint_state(bytes(serialize_message(first))).layout
    for message in messages:
        raw = bytes(serialize_message(message))
        same_shape = (list(message.name), message.header.frame_id, len(message.velocity), len(message.effort)) == (
            list(first.name), first.header.frame_id, len(first.velocity), len(first.effort))
        assert layout.matches(raw) == same_shape
        if same_shape:
            assert_decoded(layout.read(raw), message)


def test_header_stamp_reads_the_stamp_of_little_endian_bytes_only():
    for theirs, ours in random_joint_states(20, seed=7):
        stamp = (theirs.header.stamp.sec, theirs.header.stamp.nanosec)
        assert header_stamp(bytes(serialize_message(ours))) == stamp
        assert header_stamp(bytes(STORE.serialize_cdr(theirs, contract.JOINT_STATE_TYPE))) == stamp
        assert header_stamp(bytes(STORE.serialize_cdr(theirs, contract.JOINT_STATE_TYPE, little_endian=False))) is None


def test_damaged_bytes_raise_value_error_only():
    """The node's fallback to rclpy and its 'undecodable' rejection rely on this: a truncated,
    bit-flipped or random buffer is read or refused with ValueError, never another exception."""
    message = JointState(name=["a", "bb", "ccc"], position=[1.0, 2.0, 3.0], velocity=[0.5] * 3)
    message.header.frame_id = "base_link"
    whole = bytes(serialize_message(message))
    rng = np.random.default_rng(5)
    refused = 0
    for k in range(4000):
        damaged = bytearray(whole)
        if k % 3 == 0:
            damaged = damaged[:int(rng.integers(0, len(damaged)))]
        elif k % 3 == 1:
            for _ in range(int(rng.integers(1, 5))):
                damaged[int(rng.integers(len(damaged)))] = int(rng.integers(256))
        else:
            damaged = bytearray(b"\x00\x01\x00\x00") + bytearray(rng.bytes(int(rng.integers(0, 80))))
        try:
            parse_joint_state(bytes(damaged))
        except ValueError:
            refused += 1
    assert refused > 1000  # the damage was real
