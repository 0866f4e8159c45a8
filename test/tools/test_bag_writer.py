"""
The MCAP bag writer: the file rosbags' Writer writes, byte for byte, and what rosbags reads back.

Every scenario is played twice, through :class:`RawBagWriter` (batches built by numpy) and
through rosbags' public ``Writer`` one message at a time, into directories of the same name; the
``.mcap`` files and ``metadata.yaml`` must be equal. The record walk below reads the file by the
MCAP specification alone (opcode, uint64 length) to show that the scenarios cross chunks.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
import struct

import numpy as np
import pytest
import yaml

pytest.importorskip('rosbags', reason='the offline extra (rosbags) is not installed')

from manip_kinematics.tools.bag.common import BagError  # noqa: E402, I100 - after the skip
from manip_kinematics.tools.bag.mcap import (  # noqa: E402
    BATCH_BYTES,
    CHUNK_THRESHOLD,
    dump_yaml,
    yaml_scalar,
)
from manip_kinematics.tools.bag.writer import qos_profile, RawBagWriter  # noqa: E402
from rosbags.rosbag2 import Reader, StoragePlugin, Writer  # noqa: E402
from rosbags.typesys import get_typestore, Stores  # noqa: E402

STORE = get_typestore(Stores.ROS2_JAZZY)
MAGIC = b'\x89MCAP0\r\n'
CHUNK_OPCODE = 0x06
MESSAGE_INDEX_OPCODE = 0x07
#: Message types of the scenarios' topics, in turn (their schemas differ in length and format).
TYPES = ('std_msgs/msg/Float64', 'geometry_msgs/msg/WrenchStamped',
         'sensor_msgs/msg/JointState', 'diagnostic_msgs/msg/DiagnosticArray')
START_NS = 1_700_000_000_000_000_000


@dataclass
class Scenario:
    """A bag as a list of steps: ``('topic', name, type)``, ``('batch', ...)``, ``('one', ..)``."""

    steps: list[tuple[object, ...]] = field(default_factory=list)

    def topic(self, name: str, msgtype: str) -> Scenario:
        self.steps.append(('topic', name, msgtype))
        return self

    def batch(self, topics: list[int], widths: list[int], count: int, first: int = 0,
              seed: int = 0) -> Scenario:
        """``count`` samples of the topics numbered ``topics``, random bytes ``widths`` wide."""
        rng = np.random.default_rng(seed)
        rows = [rng.integers(0, 256, (count, w), dtype=np.uint8) for w in widths]
        stamps = START_NS + (first + np.arange(count, dtype=np.int64)) * 1_000_000
        self.steps.append(('batch', topics, rows, stamps))
        return self

    def one(self, topic: int, stamp: int, data: bytes) -> Scenario:
        self.steps.append(('one', topic, stamp, data))
        return self


def write_ours(path: Path, scenario: Scenario) -> None:
    with RawBagWriter(path) as bag:
        connections = []
        for step in scenario.steps:
            if step[0] == 'topic':
                connections.append(bag.add_topic(str(step[1]), str(step[2]), [qos_profile()]))
            elif step[0] == 'batch':
                _, topics, rows, stamps = step
                bag.write_batch([connections[t] for t in topics], rows, stamps)
            else:
                _, topic, stamp, data = step
                bag.write(connections[topic], stamp, data)


def write_rosbags(path: Path, scenario: Scenario) -> None:
    """Write the same bag through rosbags' Writer, one ``write`` per message."""
    writer = Writer(path, version=9, storage_plugin=StoragePlugin.MCAP)
    writer.open()
    connections = []
    for step in scenario.steps:
        if step[0] == 'topic':
            connections.append(writer.add_connection(str(step[1]), str(step[2]), typestore=STORE,
                                                     offered_qos_profiles=[qos_profile()]))
        elif step[0] == 'batch':
            _, topics, rows, stamps = step
            for i, stamp in enumerate(stamps.tolist()):
                for t, row in zip(topics, rows):
                    writer.write(connections[t], stamp, row[i].tobytes())
        else:
            _, topic, stamp, data = step
            writer.write(connections[topic], stamp, data)
    writer.close()


def mcap_records(data: bytes) -> list[tuple[int, bytes]]:
    """Walk the top-level records of an MCAP file: ``(opcode, body)`` between the magics."""
    assert data[:8] == MAGIC and data[-8:] == MAGIC
    records, offset = [], 8
    while offset < len(data) - 8:
        opcode, length = struct.unpack_from('<BQ', data, offset)
        records.append((opcode, data[offset + 9:offset + 9 + length]))
        offset += 9 + length
    assert offset == len(data) - 8
    return records


def assert_same_as_rosbags(tmp_path: Path, scenario: Scenario, name: str = 'bag') -> bytes:
    (tmp_path / 'ours').mkdir(parents=True)
    (tmp_path / 'rosbags').mkdir()
    ours, theirs = tmp_path / 'ours' / name, tmp_path / 'rosbags' / name
    write_ours(ours, scenario)
    write_rosbags(theirs, scenario)
    mcap = (ours / f'{name}.mcap').read_bytes()
    expected = (theirs / f'{name}.mcap').read_bytes()
    if mcap != expected:  # say where, not a diff of megabytes
        first = next((i for i, (a, b) in enumerate(zip(mcap, expected)) if a != b),
                     min(len(mcap), len(expected)))
        pytest.fail(f'the MCAP files differ from byte {first} (sizes {len(mcap)}, '
                    f'{len(expected)})')
    assert (ours / 'metadata.yaml').read_text() == (theirs / 'metadata.yaml').read_text()
    return mcap


def chunk_count(mcap: bytes) -> int:
    return sum(1 for opcode, _ in mcap_records(mcap) if opcode == CHUNK_OPCODE)


def topics(count: int) -> Scenario:
    scenario = Scenario()
    for k in range(count):
        scenario.topic(f'/arm/topic_{k}', TYPES[k % len(TYPES)])
    return scenario


# --- byte for byte ---------------------------------------------------------------------------


def test_batches_across_several_chunks_with_several_widths_are_rosbags_bytes(tmp_path):
    widths = [52, 180, 1000, 7]
    scenario = topics(4)
    sample = sum(31 + w for w in widths)
    samples = 5 * CHUNK_THRESHOLD // sample + 17  # five chunk boundaries, mid-sample
    for first in range(0, samples, 1500):  # batches ending mid-chunk
        count = min(1500, samples - first)
        scenario.batch([0, 1, 2, 3], widths, count, first, seed=first)
    mcap = assert_same_as_rosbags(tmp_path, scenario)
    assert chunk_count(mcap) == 6


def test_a_batch_larger_than_the_records_built_at_a_time_is_rosbags_bytes(tmp_path):
    widths = [52, 180, 1000, 7]
    samples = 3 * BATCH_BYTES // sum(31 + w for w in widths) + 5  # four slices, the last short
    mcap = assert_same_as_rosbags(tmp_path, topics(4).batch([0, 1, 2, 3], widths, samples))
    assert chunk_count(mcap) >= 3 * BATCH_BYTES // CHUNK_THRESHOLD  # a chunk per MiB, or more


def test_a_single_message_is_rosbags_bytes(tmp_path):
    assert_same_as_rosbags(tmp_path, topics(1).batch([0], [8], 1))


def test_one_sample_wider_than_a_chunk_is_rosbags_bytes(tmp_path):
    mcap = assert_same_as_rosbags(tmp_path, topics(2).batch([0, 1], [3, CHUNK_THRESHOLD + 5], 3))
    assert chunk_count(mcap) == 3  # each closed by its wide message


def test_a_chunk_that_ends_exactly_at_the_threshold_is_rosbags_bytes(tmp_path):
    """A chunk of exactly 1 MiB stays open: the next message closes it."""
    with RawBagWriter(tmp_path / 'probe') as probe:  # the first chunk's schema and channel
        probe.add_topic('/arm/topic_0', TYPES[0], [qos_profile()])
    chunk = mcap_records((tmp_path / 'probe' / 'probe.mcap').read_bytes())[1][1]
    definitions = len(chunk) - 40  # after start, end, size, CRC, compression, records length
    filling = CHUNK_THRESHOLD - definitions - 31  # one message takes the first chunk to the byte
    scenario = topics(1).batch([0], [filling], 1).batch([0], [CHUNK_THRESHOLD - 31], 4, 1)
    mcap = assert_same_as_rosbags(tmp_path, scenario)
    assert chunk_count(mcap) == 3  # (definitions, m1, m2), (m3, m4), (m5)


def test_many_connections_and_topics_without_messages_are_rosbags_bytes(tmp_path):
    scenario = topics(60)  # 60 channel records in the first chunk, 20 topics never written
    scenario.batch(list(range(40)), [24 + 3 * k for k in range(40)], 900)
    scenario.batch(list(range(0, 40, 3)), [16] * 14, 500, 900, seed=1)
    mcap = assert_same_as_rosbags(tmp_path, scenario)
    assert chunk_count(mcap) >= 2


def test_a_bag_with_topics_and_no_messages_and_one_with_nothing_are_rosbags_bytes(tmp_path):
    assert_same_as_rosbags(tmp_path / 'topics', topics(3))
    assert_same_as_rosbags(tmp_path / 'nothing', Scenario())


def test_single_writes_batches_and_late_topics_mixed_are_rosbags_bytes(tmp_path):
    """The recorder's use: single messages, a topic added after messages, then batches."""
    scenario = topics(2).one(1, START_NS, b'\x01\x02\x03').batch([0, 1], [300, 40], 2000)
    scenario.topic('/late', TYPES[2]).one(2, START_NS + 5, bytes(range(200)))
    scenario.batch([2, 0], [64, 300], 3000, 2000, seed=2).one(0, START_NS - 7, b'\x00' * 300)
    mcap = assert_same_as_rosbags(tmp_path, scenario)
    assert chunk_count(mcap) == 2


def test_unsorted_timestamps_give_rosbags_chunk_times(tmp_path):
    scenario = topics(2)
    scenario.steps.append(('batch', [0, 1], [np.zeros((4, 9), np.uint8)] * 2,
                           np.array([50, 10, 40, 30], dtype=np.int64)))
    assert_same_as_rosbags(tmp_path, scenario)


@pytest.mark.parametrize('name', ['run 1: test', '2026-03-02', 'x' * 90, 'true', "it's"])
def test_metadata_of_unusual_bag_names_is_rosbags_yaml(tmp_path, name):
    """Quoted, plain, a name past column 80 (its own line under ``path``), YAML's true."""
    assert_same_as_rosbags(tmp_path, topics(1).batch([0], [4], 3), name)


def test_output_bag_messages_read_back_through_rosbags_reader(tmp_path):
    scenario = topics(3).batch([0, 1, 2], [20, 33, 400], 4000)
    write_ours(tmp_path / 'bag', scenario)
    _, _, rows, stamps = scenario.steps[-1]
    with Reader(tmp_path / 'bag') as reader:
        assert [c.topic for c in reader.connections] == [f'/arm/topic_{c}' for c in range(3)]
        assert [c.msgcount for c in reader.connections] == [4000] * 3
        read = list(reader.messages())
    assert len(read) == 3 * 4000
    for m, (connection, timestamp, data) in enumerate(read):
        i, c = divmod(m, 3)
        assert connection.topic == f'/arm/topic_{c}'
        assert timestamp == stamps[i]
        assert bytes(data) == rows[c][i].tobytes()


def test_dump_yaml_writes_a_long_word_on_its_own_line_under_a_deep_key():
    text = dump_yaml({'a': {'b': [{'type_description_hash': 'RIHS01_' + '0' * 64}]}})
    assert text == 'a:\n  b:\n  - type_description_hash: \n      RIHS01_' + '0' * 64 + '\n'


@pytest.mark.parametrize('word', [
    '/arm/joint_states', 'sensor_msgs/msg/JointState', 'RIHS01_0a1b', 'keep_last', 'reliable',
    'bag.mcap', 'a-b', 'inf', 'nan', 'e5', 'x1_000', 'Yes', 'NO', 'on', 'Off', 'null', 'y'])
def test_yaml_scalar_writes_a_word_as_pyyaml_safe_dump_does(word):
    """The words yaml_scalar writes plain without the dumper, and YAML's bool and null words."""
    assert yaml_scalar(word) == yaml.safe_dump({'k': word})[len('k: '):-1]


# --- refused input ---------------------------------------------------------------------------


def test_rows_of_the_wrong_shape_are_refused_with_the_topic(tmp_path):
    with RawBagWriter(tmp_path / 'bag') as bag:
        connection = bag.add_topic('/a', TYPES[0])
        stamps = np.arange(3, dtype=np.int64)
        with pytest.raises(BagError, match=r'/a: expected \(3, width\) uint8 rows'):
            bag.write_batch([connection], [np.zeros((2, 8), np.uint8)], stamps)
        with pytest.raises(BagError, match=r'/a: expected \(3, width\) uint8 rows, got float64'):
            bag.write_batch([connection], [np.zeros((3, 8))], stamps)
        with pytest.raises(BagError, match='2 row arrays for 1 connections'):
            bag.write_batch([connection], [np.zeros((3, 8), np.uint8)] * 2, stamps)
        with pytest.raises(BagError, match='timestamps: expected a 1-D integer array'):
            bag.write_batch([connection], [np.zeros((3, 8), np.uint8)], stamps * 1.0)


def test_negative_timestamps_are_refused(tmp_path):
    with RawBagWriter(tmp_path / 'bag') as bag:
        connection = bag.add_topic('/a', TYPES[0])
        with pytest.raises(BagError, match='timestamps: -5 ns is negative'):
            bag.write_batch([connection], [np.zeros((2, 8), np.uint8)],
                            np.array([3, -5], dtype=np.int64))
        with pytest.raises(BagError, match='/a: timestamp -1 ns is negative'):
            bag.write(connection, -1, b'1234')


def test_a_connection_of_another_bag_or_named_twice_is_refused(tmp_path):
    with RawBagWriter(tmp_path / 'one') as one, RawBagWriter(tmp_path / 'two') as two:
        mine = one.add_topic('/a', TYPES[0])
        other = two.add_topic('/b', TYPES[0])
        with pytest.raises(BagError, match='/b: not a connection of bag'):
            one.write(other, 1, b'1234')
        with pytest.raises(BagError, match='names a connection more than once'):
            one.write_batch([mine, mine], [np.zeros((1, 8), np.uint8)] * 2,
                            np.array([1], dtype=np.int64))


def test_an_existing_bag_is_not_overwritten(tmp_path):
    (tmp_path / 'bag').mkdir()
    with pytest.raises(BagError, match="cannot create bag '.*bag': it exists already"):
        RawBagWriter(tmp_path / 'bag').open()


def test_a_long_bag_name_with_spaces_is_refused_before_anything_is_written(tmp_path):
    with pytest.raises(BagError, match='cannot create bag .*would be folded in the rosbag2 meta'):
        RawBagWriter(tmp_path / ('a long recording name ' * 4)).open()
    assert list(tmp_path.iterdir()) == []


def test_writing_to_a_closed_bag_is_refused(tmp_path):
    bag = RawBagWriter(tmp_path / 'bag')
    with bag:
        connection = bag.add_topic('/a', TYPES[0])
    with pytest.raises(BagError, match='is not open'):
        bag.write(connection, 1, b'1234')


def test_an_exception_inside_the_writer_aborts_without_metadata(tmp_path):
    with pytest.raises(RuntimeError, match='stop'):
        with RawBagWriter(tmp_path / 'bag') as bag:
            bag.write(bag.add_topic('/a', TYPES[0]), 1, b'1234')
            raise RuntimeError('stop')
    assert (tmp_path / 'bag' / 'bag.mcap').exists()
    assert not (tmp_path / 'bag' / 'metadata.yaml').exists()
