"""
CDR: JointState reading and the message templates, against rosbags' and rclpy's serializers.

The templates: sentinels located, padding zeroed, and the buffer that fills them.
"""

from __future__ import annotations

import struct

import numpy as np
import pytest

pytest.importorskip('rosbags')
from manip_kinematics.wire import output_table as contract  # noqa: E402, I100 - after the skip
from manip_kinematics.wire.cdr import (  # noqa: E402
    FLOAT_SENTINEL,
    header_stamp,
    MAX_END_PADDING,
    MessageBuffer,
    NANOSEC_SENTINEL,
    parse_joint_state,
    SEC_SENTINEL,
    Template,
    TemplateError,
)
from rclpy.serialization import deserialize_message, serialize_message  # noqa: E402
from rosbags.typesys import get_typestore, Stores  # noqa: E402
from sensor_msgs.msg import JointState  # noqa: E402
from support.hostile_cdr import CANONICAL_NAMES, hand_joint_state, HOSTILE_NAMES  # noqa: E402

STORE = get_typestore(Stores.ROS2_JAZZY)
NS = 1_000_000_000


def random_joint_states(count: int, seed: int):
    """``(rosbags message, rclpy message)`` pairs of random JointStates, empty fields included."""
    types = STORE.types
    rng = np.random.default_rng(seed)
    for k in range(count):
        n = int(rng.integers(0, 7))
        names = ['j' * int(rng.integers(1, 6)) + str(i) for i in range(n)]
        sec, nanosec = int(rng.integers(0, 2**31 - 1)), int(rng.integers(0, NS))
        frame_id = 'f' * int(rng.integers(0, 9))
        position, velocity, effort = (
            rng.normal(size=n),
            rng.normal(size=n if k % 2 else 0),
            rng.normal(size=n if k % 3 else 0),
        )
        header = types['std_msgs/msg/Header'](
            stamp=types['builtin_interfaces/msg/Time'](sec=sec, nanosec=nanosec), frame_id=frame_id
        )
        theirs = types[contract.JOINT_STATE_TYPE](
            header=header, name=names, position=position, velocity=velocity, effort=effort
        )
        ours = JointState(
            name=names,
            position=position.tolist(),
            velocity=velocity.tolist(),
            effort=effort.tolist(),
        )
        ours.header.stamp.sec, ours.header.stamp.nanosec, ours.header.frame_id = (
            sec,
            nanosec,
            frame_id,
        )
        yield theirs, ours


def assert_decoded(decoded, message) -> None:
    assert (decoded.sec, decoded.nanosec, decoded.name) == (
        message.header.stamp.sec,
        message.header.stamp.nanosec,
        list(message.name),
    )
    np.testing.assert_array_equal(decoded.position, message.position)
    np.testing.assert_array_equal(decoded.velocity, message.velocity)
    np.testing.assert_array_equal(decoded.effort, message.effort)


def test_joint_state_decoder_agrees_with_rosbags_and_rclpy_bytes():
    for theirs, ours in random_joint_states(100, seed=2):
        for raw in (
            bytes(STORE.serialize_cdr(theirs, contract.JOINT_STATE_TYPE)),
            bytes(serialize_message(ours)),
        ):
            decoded = parse_joint_state(raw)
            assert_decoded(decoded, theirs)
            assert decoded.layout.matches(raw) and decoded.layout.size == len(raw)
            assert_decoded(decoded.layout.read(raw), theirs)
            with pytest.raises(ValueError, match='stray bytes'):
                parse_joint_state(raw + b'\x00' * (MAX_END_PADDING + 2))
            with pytest.raises(ValueError, match='truncated'):
                parse_joint_state(raw[:7])
        big_endian = bytes(
            STORE.serialize_cdr(theirs, contract.JOINT_STATE_TYPE, little_endian=False)
        )
        assert parse_joint_state(big_endian) is None  # left to a full deserializer


def test_a_layout_reads_later_messages_of_the_same_shape_and_refuses_others():
    messages = [ours for _, ours in random_joint_states(60, seed=5)]
    first = messages[0]
    layout = parse_joint_state(bytes(serialize_message(first))).layout
    for message in messages:
        raw = bytes(serialize_message(message))
        same_shape = (
            list(message.name),
            message.header.frame_id,
            len(message.velocity),
            len(message.effort),
        ) == (list(first.name), first.header.frame_id, len(first.velocity), len(first.effort))
        assert layout.matches(raw) == same_shape
        if same_shape:
            assert_decoded(layout.read(raw), message)


def test_a_layout_ignores_the_alignment_padding_a_serializer_leaves_unspecified():
    message = JointState(name=['a', 'bc', 'def', 'ghij'], position=[1.0, 2.0, 3.0, 4.0])
    message.header.frame_id = 'w'
    raw = bytes(serialize_message(message))
    layout = parse_joint_state(raw).layout
    key = set()
    for a, b in layout.key_slices:
        key.update(range(a, b))
    value_start = layout.position_offset
    padding = [i for i in range(12, value_start) if i not in key]
    # 'w' (2 bytes) pads 2, 'a' 2, 'bc' 1, 'ghij' 3, and the float64s' 8-alignment pads 4
    assert len(padding) == 2 + 2 + 1 + 3 + 4
    garbage = bytearray(raw)
    for i in padding:
        garbage[i] ^= 0xA5
    assert layout.matches(bytes(garbage))
    assert_decoded(layout.read(bytes(garbage)), message)
    for i in sorted(key - set(range(4, 12)))[4:]:  # any byte of the frame id, names or counts
        changed = bytearray(raw)
        changed[i] ^= 0x01
        assert not layout.matches(bytes(changed)), i


def test_header_stamp_reads_the_stamp_of_little_endian_bytes_only():
    for theirs, ours in random_joint_states(20, seed=7):
        stamp = (theirs.header.stamp.sec, theirs.header.stamp.nanosec)
        assert header_stamp(bytes(serialize_message(ours))) == stamp
        assert header_stamp(bytes(STORE.serialize_cdr(theirs, contract.JOINT_STATE_TYPE))) == stamp
        assert (
            header_stamp(
                bytes(STORE.serialize_cdr(theirs, contract.JOINT_STATE_TYPE, little_endian=False))
            )
            is None
        )


def test_damaged_bytes_raise_value_error_only():
    """
    The node's fallback to rclpy and its 'undecodable' rejection rely on this: a truncated.

    Bit-flipped or random buffer is read or refused with ValueError, never another exception.
    """
    message = JointState(name=['a', 'bb', 'ccc'], position=[1.0, 2.0, 3.0], velocity=[0.5] * 3)
    message.header.frame_id = 'base_link'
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
            damaged = bytearray(b'\x00\x01\x00\x00') + bytearray(
                rng.bytes(int(rng.integers(0, 80)))
            )
        try:
            parse_joint_state(bytes(damaged))
        except ValueError:
            refused += 1
    assert refused > 1000  # the damage was real


@pytest.mark.parametrize('case', CANONICAL_NAMES)
def test_serializer_strings_read_as_rclpy_reads_them(case):
    raw = hand_joint_state(CANONICAL_NAMES[case])
    assert parse_joint_state(raw).name == list(deserialize_message(raw, JointState).name)


@pytest.mark.parametrize('case', HOSTILE_NAMES)
def test_a_string_without_its_one_terminating_nul_is_left_to_the_full_deserializer(case):
    raw = hand_joint_state(HOSTILE_NAMES[case])
    rclpy_names = list(deserialize_message(raw, JointState).name)  # rclpy reads it, its own way
    with pytest.raises(ValueError, match='string in JointState'):
        parse_joint_state(raw)
    assert rclpy_names  # (it is a message rclpy takes: the reader's fallback returns this)


@pytest.mark.parametrize('frame_id', [b'base', b'ba\x00se\x00'])
def test_a_hostile_frame_id_is_left_to_the_full_deserializer(frame_id):
    with pytest.raises(ValueError, match='string in JointState'):
        parse_joint_state(hand_joint_state([b'a\x00'], frame_id))


# --- templates --------------------------------------------------------------------------------


def sentinel_joint_state(names: list[str], frame_id: str) -> dict:
    """Return a JointState with sentinel values, as nested fields in serialization order."""
    n = len(names)
    values = [FLOAT_SENTINEL + k for k in range(3 * n)]
    return {'header': {'stamp': {'sec': SEC_SENTINEL, 'nanosec': NANOSEC_SENTINEL},
                       'frame_id': frame_id},
            'name': names, 'position': values[:n], 'velocity': values[n:2 * n],
            'effort': values[2 * n:]}


def rosbags_joint_state(fields: dict) -> bytes:
    types = STORE.types
    header = types['std_msgs/msg/Header'](
        stamp=types['builtin_interfaces/msg/Time'](**fields['header']['stamp']),
        frame_id=fields['header']['frame_id'])
    message = types[contract.JOINT_STATE_TYPE](
        header=header, name=fields['name'],
        **{k: np.array(fields[k]) for k in ('position', 'velocity', 'effort')})
    return bytes(STORE.serialize_cdr(message, contract.JOINT_STATE_TYPE))


def padding_of(data: bytes) -> list[int]:
    """
    Return the bytes rosbags' reader does not depend on.

    Changing one leaves the message as rosbags reads and rewrites it unchanged (an independent
    definition of the padding).
    """
    found = []
    for i in range(4, len(data)):
        probe = bytearray(data)
        probe[i] ^= 0xA5
        try:
            again = bytes(STORE.serialize_cdr(
                STORE.deserialize_cdr(bytes(probe), contract.JOINT_STATE_TYPE),
                contract.JOINT_STATE_TYPE))
        except Exception:  # noqa: BLE001 - a byte the reader needs
            continue
        if again == data:
            found.append(i)
    return found


@pytest.mark.parametrize(('names', 'frame_id'), [
    (['a', 'bb', 'ccc'], ''), (['shoulder_pan_joint', 'elbow'], 'base_link'), (['j'], 'ü/x'),
])
def test_zero_padding_zeroes_what_the_serializer_left_in_the_padding(names, frame_id):
    fields = sentinel_joint_state(names, frame_id)
    clean = rosbags_joint_state(fields)
    padding = padding_of(clean)
    assert padding  # these layouts have alignment padding
    dirty = bytearray(clean)
    for i in padding:
        dirty[i] = 0x5A  # as Fast CDR leaves what its buffer held
    template = Template.locate(bytes(dirty), 3 * len(names), stamped=True)
    assert template.zero_padding(fields).data == clean
    assert Template.locate(clean, 3 * len(names), stamped=True).zero_padding(fields).data == clean


def test_zero_padding_refuses_bytes_the_fields_do_not_explain():
    fields = sentinel_joint_state(['a', 'bb'], 'base')
    data = bytearray(rosbags_joint_state(fields))
    data[data.find(b'bb\0')] = ord('x')  # a name that is not the one serialized
    template = Template.locate(bytes(data), 6, stamped=True)
    with pytest.raises(TemplateError, match="string 'bb' not at offset"):
        template.zero_padding(fields)


def test_locate_finds_every_sentinel_once_or_says_what_is_wrong():
    fields = sentinel_joint_state(['a', 'bb'], 'base')
    data = rosbags_joint_state(fields)
    template = Template.locate(data, 6, stamped=True)
    assert [struct.unpack_from('<d', data, o)[0] for o in template.doubles] == \
        [FLOAT_SENTINEL + k for k in range(6)]
    assert struct.unpack_from('<iI', data, template.stamp) == (SEC_SENTINEL, NANOSEC_SENTINEL)
    with pytest.raises(TemplateError, match='not found at a 8-aligned offset'):
        Template.locate(data, 7, stamped=True)  # one slot more than the message has
    twice = fields | {'effort': fields['position']}
    with pytest.raises(TemplateError, match='found more than once'):
        Template.locate(rosbags_joint_state(twice), 2, stamped=True)
    big_endian = b'\x00\x00' + data[2:]
    with pytest.raises(TemplateError, match='not little-endian CDR'):
        Template.locate(big_endian, 6, stamped=True)


def test_a_buffer_writes_one_sample_as_it_encodes_many():
    templates = [Template.locate(rosbags_joint_state(sentinel_joint_state(names, frame)),
                                 3 * len(names), stamped=True)
                 for names, frame in ((['a', 'bb'], 'base'), (['ccc'], 'x'))]
    buffer = MessageBuffer(templates)
    rng = np.random.default_rng(1)
    values = rng.normal(size=(3, buffer.items.size))
    stamps = np.array([1, 1_700_000_000_123_456_789, (2**31 - 1) * NS + 999_999_999])
    encoded = buffer.encode(values, stamps)
    for k in range(3):
        sec, nanosec = divmod(int(stamps[k]), NS)
        buffer.write(values[k], sec, nanosec)
        assert [rows[k].tobytes() for rows in encoded] == buffer.payloads()
        first = STORE.deserialize_cdr(buffer.payloads()[0], contract.JOINT_STATE_TYPE)
        assert (first.header.stamp.sec, first.header.stamp.nanosec) == (sec, nanosec)
        np.testing.assert_array_equal(first.velocity, values[k, 2:4])
        assert first.name == ['a', 'bb'] and first.header.frame_id == 'base'


# --- boolean (uint8) slots: std_msgs/Bool and messages with several flags ----------------------

BOOL_TYPE = 'std_msgs/msg/Bool'
MULTI_TYPE = 'test_msgs/msg/Flags'
"""A message with floats and flags interleaved, to locate several flags in one message."""
MULTI_DEFINITION = 'float64 a\nbool b\nbool c\nfloat64 d\nbool e\n'


def multi_store():
    from rosbags.typesys import get_types_from_msg

    store = get_typestore(Stores.ROS2_JAZZY)
    store.register(get_types_from_msg(MULTI_DEFINITION, MULTI_TYPE))
    return store


def multi_bytes(store, a: float, b: bool, c: bool, d: float, e: bool) -> bytes:
    message = store.types[MULTI_TYPE](a=a, b=b, c=c, d=d, e=e)
    return bytes(store.serialize_cdr(message, MULTI_TYPE))


def test_locate_finds_each_flag_by_the_one_byte_its_truth_changes():
    store = multi_store()
    sentinel = (FLOAT_SENTINEL, False, False, FLOAT_SENTINEL + 1, False)
    data = multi_bytes(store, *sentinel)
    flagged = [multi_bytes(store, FLOAT_SENTINEL, k == 0, k == 1, FLOAT_SENTINEL + 1, k == 2)
               for k in range(3)]
    template = Template.locate(data, 2, stamped=False, flagged=flagged)
    # CDR by hand: a at 4, b at 12, c at 13, d 8-aligned at 20, e at 28
    assert template.doubles == (4, 20)
    assert template.flags == (12, 13, 28)
    rng = np.random.default_rng(12)
    buffer = MessageBuffer([template])
    for _ in range(8):
        a, d = rng.normal(size=2)
        b, c, e = (bool(x) for x in rng.integers(0, 2, size=3))
        buffer.write(np.array([a, d]), 0, 0, [b, c, e])
        assert buffer.payloads()[0] == multi_bytes(store, a, b, c, d, e)


def test_a_flag_that_is_not_found_once_is_refused():
    store = multi_store()
    data = multi_bytes(store, FLOAT_SENTINEL, False, False, FLOAT_SENTINEL + 1, False)
    both = multi_bytes(store, FLOAT_SENTINEL, True, True, FLOAT_SENTINEL + 1, False)
    with pytest.raises(TemplateError, match='boolean slot 0: found at 2 offsets, not once'):
        Template.locate(data, 2, stamped=False, flagged=[both])
    with pytest.raises(TemplateError, match='boolean slot 0: found at 0 offsets'):
        Template.locate(data, 2, stamped=False, flagged=[data])
    with pytest.raises(TemplateError, match='boolean slot 0: 5 bytes with it true'):
        Template.locate(data, 2, stamped=False, flagged=[data[:5]])


def test_a_bool_template_is_rclpy_and_rosbags_bool_byte_for_byte():
    """
    The Bool rclpy serializes, its padding zeroed, reads back and carries rosbags' bytes.

    Fast CDR pads a Bool to 8 bytes (the padding whatever its buffer held); rosbags writes the
    5 bytes of the message: the template is rosbags' bytes followed by zeros.
    """
    from std_msgs.msg import Bool

    from manip_kinematics.ros.messages import rclpy_template

    template = rclpy_template(BOOL_TYPE, {'data': False}, 0, False, [{'data': True}])
    assert template.flags == (4,)
    buffer = MessageBuffer([template])
    for value in (True, False, True):
        buffer.write(np.zeros(0), 0, 0, [value])
        (payload,) = buffer.payloads()
        assert deserialize_message(payload, Bool) == Bool(data=value)
        theirs = bytes(STORE.serialize_cdr(STORE.types[BOOL_TYPE](data=value), BOOL_TYPE))
        assert payload[:len(theirs)] == theirs
        assert payload[len(theirs):] == bytes(len(payload) - len(theirs))
        assert bytes(serialize_message(Bool(data=value)))[:len(theirs)] == theirs


def test_zero_padding_walks_the_flags_in_field_order():
    store = multi_store()
    fields = {'a': FLOAT_SENTINEL, 'b': False, 'c': False, 'd': FLOAT_SENTINEL + 1, 'e': False}
    clean = multi_bytes(store, *fields.values())
    flagged = [multi_bytes(store, FLOAT_SENTINEL, k == 0, k == 1, FLOAT_SENTINEL + 1, k == 2)
               for k in range(3)]
    dirty = bytearray(clean)
    dirty[14:20] = b'\x5a' * 6  # the padding between c and d
    dirty_flagged = [bytes(f[:14]) + b'\x5a' * 6 + bytes(f[20:]) for f in flagged]
    template = Template.locate(bytes(dirty), 2, stamped=False, flagged=dirty_flagged)
    assert template.zero_padding(fields).data == clean
    swapped = Template(template.data, template.doubles, None, (13, 12, 28))
    with pytest.raises(TemplateError, match='boolean slots are not in field order'):
        swapped.zero_padding(fields)
