"""
``tools/bag/reader.py``: messages of one layout decoded together, every other message alone.

The bags are written by rosbags (``support.joint_state_bags``), some messages edited byte by
byte: other padding bytes (the same layout: Fast CDR leaves its buffer's bytes there) and the
names in another order at the same length (another layout: the values go to other joints).
"""

from __future__ import annotations

from manip_kinematics.tools.bag.reader import JointStateBag
from manip_kinematics.wire import output_table as contract
from manip_kinematics.wire.cdr import parse_joint_state, STAMP_END
import numpy as np
import pytest
from support.joint_state_bags import sample_stamps, STORE, write_joint_state_bag

NAMES = ['ja', 'jb']
SAMPLES = 40
SWAPPED = range(10, 20)  # the names in the other order
PADDED = range(20, 30)  # other alignment padding


def _padding(raw: bytes) -> list[int]:
    """Return the padding bytes between the key fields of ``raw`` (not in a key slice)."""
    layout = parse_joint_state(raw).layout
    keyed = {i for start, stop in layout.key_slices for i in range(start, stop)}
    return [i for i in range(STAMP_END, layout.position_offset) if i not in keyed]


def _edit(k: int, raw: bytes) -> bytes:
    if k in SWAPPED:  # same length, the other order: ja's value is now jb's
        return raw.replace(b'ja\x00', b'XX\x00').replace(b'jb\x00', b'ja\x00').replace(
            b'XX\x00', b'jb\x00')
    if k in PADDED:
        edited = bytearray(raw)
        for i in _padding(raw):
            edited[i] = 0xAB
        return bytes(edited)
    return raw


@pytest.mark.parametrize('chunk', [SAMPLES, 7])
def test_padding_and_name_order_of_each_message_are_read_as_it_says(tmp_path, chunk):
    stamps = sample_stamps(SAMPLES)
    values = np.arange(1.0, SAMPLES + 1.0)
    positions = np.column_stack([values, -values])  # ja = k, jb = -k as written
    bag = write_joint_state_bag(tmp_path / 'in', 'mcap', NAMES, stamps, positions, edit=_edit)
    with JointStateBag(bag, '/joint_states', NAMES) as source:
        chunks = list(source.chunks(chunk))
        stats = source.stats
    read = np.concatenate([c.position for c in chunks])
    expected = positions.copy()
    expected[list(SWAPPED)] = positions[list(SWAPPED)][:, ::-1]  # the message names jb first
    np.testing.assert_array_equal(read, expected)
    np.testing.assert_array_equal(np.concatenate([c.time_ns for c in chunks]), stamps)
    assert stats.messages == SAMPLES and not any(stats.skipped.values())


def test_the_edited_padding_is_padding_and_the_names_are_keyed() -> None:
    types = STORE.types  # the bytes rosbags writes for one message
    message = types[contract.JOINT_STATE_TYPE](
        header=types['std_msgs/msg/Header'](
            stamp=types['builtin_interfaces/msg/Time'](sec=1_700_000_000, nanosec=0),
            frame_id=''),
        name=NAMES, position=np.ones(2), velocity=np.zeros(0), effort=np.zeros(0))
    raw = bytes(STORE.serialize_cdr(message, contract.JOINT_STATE_TYPE))
    layout = parse_joint_state(raw).layout
    assert _padding(raw)  # there is padding to edit
    assert layout.matches(_edit(PADDED[0], raw))
    assert not layout.matches(_edit(SWAPPED[0], raw))
    assert len(_edit(SWAPPED[0], raw)) == len(raw)
