"""
A rosbag2 in MCAP storage, written from the MCAP and rosbag2 format specifications.

The file is the one rosbags' ``Writer(path, version=9, storage_plugin=StoragePlugin.MCAP)``
writes, byte for byte (test/tools/test_bag_writer.py holds it to rosbags), with the options
rosbags uses: profile ``ros2``, no compression, no CRCs (every CRC field 0), chunks that close
after the message that takes them past 1 MiB, the schema and channel records inside the chunk
that is open when a connection is added (and again in the summary), one message index per
channel and chunk, one chunk index per chunk, one ``rosbag2`` metadata record holding the bag's
metadata, statistics, and summary offsets. ``metadata.yaml`` is the rosbag2 version-9 bag
information, as rosbags writes it (keys sorted).

What makes it fast is :meth:`McapWriter.write_batch`: ``k`` samples of fixed-width messages on
``C`` channels become numpy structured arrays of rows (8 MiB of records at a time), each row the
``C`` message records of one sample; the chunk boundaries are found by one ``searchsorted`` per
chunk over the messages' end offsets, and each chunk's message indices are filled by numpy per
channel.

MCAP record layout (all integers little endian; ``string`` = uint32 length + UTF-8):

=============  ==========  ===================================================================
record         opcode      fields
=============  ==========  ===================================================================
header         0x01        profile string, library string
footer         0x02        summary start uint64, summary offset start uint64, summary CRC uint32
schema         0x03        id uint16, name, encoding, data (uint32 length + bytes)
channel        0x04        id uint16, schema id uint16, topic, message encoding, metadata map
message        0x05        channel id uint16, sequence uint32, log time, publish time, data
chunk          0x06        start time, end time, uncompressed size, CRC uint32, compression,
                           records (uint64 length + bytes)
message index  0x07        channel id uint16, entries (uint32 length + (time, offset) pairs)
chunk index    0x08        start, end, chunk offset, chunk length, message index offsets map,
                           message index length, compression, compressed and uncompressed size
statistics     0x0B        counts of messages, schemas, channels, attachments, metadata, chunks,
                           start and end time, channel message counts map
metadata       0x0C        name, map of strings
metadata idx   0x0D        offset, length, name
summary off.   0x0E        group opcode uint8, group start, group length
data end       0x0F        data section CRC uint32
=============  ==========  ===================================================================

Every record is ``opcode uint8, length uint64, fields``; the file starts and ends with the magic.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from importlib.metadata import version
from pathlib import Path
import re
import struct
from typing import Any, BinaryIO

from manip_kinematics.tools.bag.common import BAG_VERSION, BagError
import numpy as np
import numpy.typing as npt
import yaml

IntArray = npt.NDArray[np.int64]

MAGIC = b'\x89MCAP0\r\n'
PROFILE = 'ros2'
#: The library string of the header: rosbags', so that the file is the one rosbags writes.
LIBRARY = f'rosbags-{version("rosbags")}'
#: A chunk is closed after the message that takes its records past this many bytes (rosbags).
CHUNK_THRESHOLD = 2**20
#: Records built at a time by :meth:`McapWriter.write_batch` (bounds its memory, not its bytes).
BATCH_BYTES = 8 * CHUNK_THRESHOLD
#: rosbags writes no compression and leaves every CRC 0 ("not computed" in the specification).
COMPRESSION = ''
NO_CRC = 0
#: Start time of an empty chunk or bag (rosbags starts its minimum there).
NO_START = 2**63 - 1
METADATA_NAME = 'rosbag2'
STORAGE = 'mcap'
#: A rosbag2 connection's serialisation format, the channel's message encoding.
MESSAGE_ENCODING = 'cdr'
IDL_PREFIX = '=' * 80 + '\nIDL: '
#: The YAML emitters' line width and indentation (ruamel's and PyYAML's defaults).
YAML_WIDTH = 80
YAML_INDENT = 2
#: A width no scalar reaches: PyYAML then writes every scalar on one line.
YAML_UNLIMITED = 2**30
#: Words PyYAML's safe dumper writes plain without a look (no indicator first, no space, not
#: a number, date or bool, see :data:`YAML_WORDS`): topic and type names, hashes, QoS values.
#: Other strings go through the dumper, which costs about a millisecond each.
PLAIN_WORD = re.compile(r'[A-Za-z/][A-Za-z0-9_./-]*')
#: YAML 1.1 booleans and null among those words (any case): quoted by the dumper.
YAML_WORDS = frozenset({'yes', 'no', 'y', 'n', 'true', 'false', 'on', 'off', 'null'})
#: Line breaks YAML knows; the metadata's strings have none.
YAML_BREAKS = '\n\r\x85\u2028\u2029'

HEADER = 0x01
FOOTER = 0x02
SCHEMA = 0x03
CHANNEL = 0x04
MESSAGE = 0x05
CHUNK = 0x06
MESSAGE_INDEX = 0x07
CHUNK_INDEX = 0x08
STATISTICS = 0x0B
METADATA = 0x0C
METADATA_INDEX = 0x0D
SUMMARY_OFFSET = 0x0E
DATA_END = 0x0F

#: Record opcode and length.
RECORD_PREFIX = struct.Struct('<BQ')
#: A message record before its data: opcode, length, channel id, sequence, log and publish time.
MESSAGE_PREFIX = struct.Struct('<BQHIQQ')
#: The message record's fields after the record prefix, before the data.
MESSAGE_FIELDS = MESSAGE_PREFIX.size - RECORD_PREFIX.size
INDEX_ENTRY = struct.Struct('<QQ')
CHANNEL_OFFSET = struct.Struct('<HQ')


def message_dtype(width: int) -> np.dtype[Any]:
    """Return the packed numpy dtype of one message record with ``width`` bytes of data."""
    return np.dtype([
        ('opcode', 'u1'),
        ('length', '<u8'),
        ('channel_id', '<u2'),
        ('sequence', '<u4'),
        ('log_time', '<u8'),
        ('publish_time', '<u8'),
        ('data', 'u1', (width,)),
    ])


def string(text: str) -> bytes:
    """Return an MCAP string: uint32 length, UTF-8 bytes."""
    data = text.encode()
    return struct.pack('<I', len(data)) + data


def string_map(pairs: Sequence[tuple[str, str]]) -> bytes:
    """Return an MCAP ``Map<string, string>``: uint32 byte length, then key and value strings."""
    body = b''.join(string(key) + string(value) for key, value in pairs)
    return struct.pack('<I', len(body)) + body


def record(opcode: int, body: bytes) -> bytes:
    """Return one MCAP record: opcode, uint64 length, the body."""
    return RECORD_PREFIX.pack(opcode, len(body)) + body


def qos_dicts(profiles: Sequence[Any]) -> list[dict[str, Any]]:
    """
    Return rosbag2 version-9 ``offered_qos_profiles`` of rosbags ``Qos`` profiles.

    One mapping per profile, enum names in lower case, durations as ``sec``/``nsec``.
    """
    def duration(time: Any) -> dict[str, int]:
        return {'sec': int(time.sec), 'nsec': int(time.nsec)}

    return [
        {
            'history': qos.history.name.lower(),
            'depth': int(qos.depth),
            'reliability': qos.reliability.name.lower(),
            'durability': qos.durability.name.lower(),
            'deadline': duration(qos.deadline),
            'lifespan': duration(qos.lifespan),
            'liveliness': qos.liveliness.name.lower(),
            'liveliness_lease_duration': duration(qos.liveliness_lease_duration),
            'avoid_ros_namespace_conventions': bool(qos.avoid_ros_namespace_conventions),
        }
        for qos in profiles
    ]


def dump_yaml(data: Mapping[str, Any] | list[Any]) -> str:
    """
    Return ``data`` as the block YAML rosbag2 metadata is written in (rosbags: ruamel, safe).

    Keys sorted, two-space indentation, sequences of a mapping not indented, empty ones ``[]``
    and ``{}``; a scalar as PyYAML's safe dumper represents it (plain where it can be, else
    quoted). Like ruamel's emitter with its 80-column width, a plain one-word scalar that would
    end past that column goes on a line of its own, indented (a type hash under a deep key);
    a longer scalar with spaces, which the emitters would fold, is refused.

    >>> print(dump_yaml({'b': [{'y': 1, 'x': None}], 'a': {'n': ''}}), end='')
    a:
      n: ''
    b:
    - x: null
      y: 1
    """
    if isinstance(data, Mapping) and data:
        return '\n'.join(yaml_mapping(data, 0)) + '\n'
    if isinstance(data, list) and data:
        return '\n'.join(yaml_sequence(data, 0)) + '\n'
    return yaml_scalar(data) + '\n'


def yaml_mapping(mapping: Mapping[str, Any], indent: int, first: str | None = None) -> list[str]:
    """Return the lines of ``mapping``'s entries at ``indent``, the first after ``first``."""
    lines: list[str] = []
    for n, key in enumerate(sorted(mapping)):
        head = (first if n == 0 and first is not None else ' ' * indent) + f'{yaml_scalar(key)}:'
        value = mapping[key]
        if isinstance(value, Mapping) and value:
            lines.append(head)
            lines += yaml_mapping(value, indent + YAML_INDENT)
        elif isinstance(value, list) and value:
            lines.append(head)
            lines += yaml_sequence(value, indent)
        else:
            lines += yaml_value(head, value, indent + YAML_INDENT)
    return lines


def yaml_sequence(items: list[Any], indent: int) -> list[str]:
    """Return the lines of ``items``, each ``- `` at ``indent``."""
    lines: list[str] = []
    for item in items:
        if isinstance(item, Mapping) and item:
            lines += yaml_mapping(item, indent + YAML_INDENT, ' ' * indent + '- ')
        elif isinstance(item, list) and item:
            raise BagError('metadata: a sequence in a sequence')
        else:
            lines += yaml_value(' ' * indent + '-', item, indent + YAML_INDENT)
    return lines


def yaml_value(head: str, value: Any, indent: int) -> list[str]:
    """Return ``head`` and the scalar (or empty collection) ``value``, on one line or two."""
    text = yaml_scalar(value)
    column = len(head) + 1
    if column + len(text) <= YAML_WIDTH or column <= indent:  # a sequence item stays on its line
        return [f'{head} {text}']
    if ' ' in text or text.startswith(("'", '"')):
        raise BagError(f'{text[:40]}...: a value with spaces this long would be folded in the '
                       'rosbag2 metadata, which this writer does not do')
    return [f'{head} ', ' ' * indent + text]  # the emitter's space, then the word's own line


def yaml_scalar(value: Any) -> str:
    """Return one YAML scalar, or ``[]``/``{}``, as PyYAML's safe dumper writes it."""
    if value is None:
        return 'null'
    if isinstance(value, bool):
        return 'true' if value else 'false'
    if isinstance(value, int):
        return str(value)
    if isinstance(value, (list, Mapping)) and not value:
        return '[]' if isinstance(value, list) else '{}'
    if isinstance(value, str) and PLAIN_WORD.fullmatch(value) and value.lower() not in YAML_WORDS:
        return value
    if isinstance(value, str) and not any(c in value for c in YAML_BREAKS):
        dumped: str = yaml.safe_dump({'k': value}, width=YAML_UNLIMITED, allow_unicode=True)
        return dumped[len('k: '):-1]
    raise BagError(f'metadata value {value!r}: not a one-line string, number, bool or null')


@dataclass(frozen=True)
class Channel:
    """
    One connection of the bag: an MCAP channel and a rosbag2 topic.

    ``digest`` is the type's RIHS01 hash, ``qos`` the offered profiles (rosbags ``Qos``).
    """

    id: int  # noqa: A003 - the MCAP field's name
    topic: str
    msgtype: str
    schema_id: int
    qos: tuple[Any, ...]
    digest: str


class McapWriter:
    """
    A rosbag2 directory ``path`` holding ``<name>.mcap`` and ``metadata.yaml``.

    Open it with :meth:`open`, add channels with :meth:`add_channel` (at any time), write with
    :meth:`write` (one message) or :meth:`write_batch` (many samples), then :meth:`close`
    (summary, footer, metadata.yaml) or :meth:`abort` (the file as it is, no metadata.yaml).
    """

    def __init__(self, path: Path | str) -> None:
        self.path = Path(path)
        self.file_path = self.path / f'{self.path.name}.mcap'
        self.channels: list[Channel] = []
        self._file: BinaryIO | None = None
        self._position = 0
        self._schemas: list[bytes] = []
        self._schema_ids: dict[str, int] = {}
        self._channel_records: list[bytes] = []
        self._counts: dict[int, int] = {}
        self._start = NO_START
        self._end = 0
        self._chunk_indexes: list[bytes] = []
        self._chunk = bytearray()
        self._chunk_start = NO_START
        self._chunk_end = 0
        #: per channel, in the order of its first message in the chunk: (time, offset) entries
        self._chunk_entries: dict[int, list[bytes]] = {}

    # --- life cycle ------------------------------------------------------------------------------

    def open(self) -> None:  # noqa: A003 - as rosbags' Writer names it
        """Create the bag directory and its MCAP file (neither may exist), write the header."""
        try:
            dump_yaml(self.metadata())  # the bag's name must fit the metadata before any work
        except BagError as error:
            raise BagError(f'cannot create bag {str(self.path)!r}: {error}') from None
        if self.path.exists():
            raise BagError(f'cannot create bag {str(self.path)!r}: it exists already, not '
                           'overwriting')
        try:
            self.path.mkdir(mode=0o755, parents=True)
            self._file = self.file_path.open('xb')
        except OSError as error:
            raise BagError(f'cannot create bag {str(self.path)!r}: {error}') from None
        self._emit(MAGIC)
        self._emit(record(HEADER, string(PROFILE) + string(LIBRARY)))

    def close(self) -> None:
        """Close the open chunk, write the metadata, the summary and the footer, metadata.yaml."""
        file = self._require_open()
        if self._chunk:
            self._close_chunk()
        metadata = self.metadata()
        serialized = dump_yaml(metadata['rosbag2_bagfile_information']).strip()
        metadata_start = self._position
        self._emit(record(METADATA, string(METADATA_NAME)
                          + string_map([('serialized_metadata', serialized)])))
        metadata_end = self._position
        self._emit(record(DATA_END, struct.pack('<I', NO_CRC)))
        schema_start = self._position
        for schema in self._schemas:
            self._emit(schema)
        channel_start = self._position
        for channel in self._channel_records:
            self._emit(channel)
        chunk_index_start = self._position
        for index in self._chunk_indexes:
            self._emit(record(CHUNK_INDEX, index))
        metadata_index_start = self._position
        self._emit(record(METADATA_INDEX, struct.pack('<QQ', metadata_start,
                                                      metadata_end - metadata_start)
                          + string(METADATA_NAME)))
        statistics_start = self._position
        counts = sorted(self._counts.items())
        self._emit(record(STATISTICS, struct.pack(
            '<QHIIIIQQI', sum(self._counts.values()), len(self._schemas), len(self.channels),
            0, 1, len(self._chunk_indexes), self._start, self._end, len(counts) * 10)
            + b''.join(CHANNEL_OFFSET.pack(cid, count) for cid, count in counts)))
        summary_offset_start = self._position
        groups = [(SCHEMA, schema_start, channel_start),
                  (CHANNEL, channel_start, chunk_index_start),
                  (CHUNK_INDEX, chunk_index_start, metadata_index_start)]
        for opcode, start, end in groups:
            if start != end:
                self._emit(record(SUMMARY_OFFSET, struct.pack('<BQQ', opcode, start, end - start)))
        metadata_index_length = statistics_start - metadata_index_start
        self._emit(record(SUMMARY_OFFSET, struct.pack(
            '<BQQ', METADATA_INDEX, metadata_index_start, metadata_index_length)))
        self._emit(record(SUMMARY_OFFSET, struct.pack(
            '<BQQ', STATISTICS, statistics_start, summary_offset_start - statistics_start)))
        self._emit(record(FOOTER, struct.pack('<QQI', schema_start, summary_offset_start,
                                              NO_CRC)))
        self._emit(MAGIC)
        file.close()
        self._file = None
        staged = self.path / 'metadata.yaml.tmp'
        staged.write_text(dump_yaml(metadata), 'utf8')
        staged.replace(self.path / 'metadata.yaml')

    def abort(self) -> None:
        """Close the file as it is (no summary, no metadata.yaml)."""
        if self._file is not None:
            self._file.close()
            self._file = None

    # --- channels --------------------------------------------------------------------------------

    def add_channel(self, topic: str, msgtype: str, store: Any,
                    qos: Sequence[Any] = ()) -> Channel:
        """
        Add ``topic`` of ``msgtype``, its definition and hash from the typestore ``store``.

        The schema (once per type) and the channel record go into the open chunk, as rosbags
        writes them.
        """
        self._require_open()
        profiles = tuple(qos)
        for channel in self.channels:
            if (channel.topic, channel.msgtype, channel.qos) == (topic, msgtype, profiles):
                raise BagError(f'{topic}: a connection of {msgtype} with these QoS exists already')
        if msgtype not in self._schema_ids:
            definition, _ = store.generate_msgdef(msgtype, ros_version=2)
            encoding = 'ros2idl' if definition.startswith(IDL_PREFIX) else 'ros2msg'
            schema_id = len(self._schemas) + 1
            self._schema_ids[msgtype] = schema_id
            schema = record(SCHEMA, struct.pack('<H', schema_id) + string(msgtype)
                            + string(encoding) + string(definition))
            self._schemas.append(schema)
            self._chunk += schema
        channel = Channel(len(self.channels) + 1, topic, msgtype, self._schema_ids[msgtype],
                          profiles, str(store.hash_rihs01(msgtype)))
        offered = dump_yaml(qos_dicts(profiles)).strip()
        channel_record = record(CHANNEL, struct.pack('<HH', channel.id, channel.schema_id)
                                + string(topic) + string(MESSAGE_ENCODING)
                                + string_map([('offered_qos_profiles', offered)]))
        self.channels.append(channel)
        self._channel_records.append(channel_record)
        self._counts[channel.id] = 0
        self._chunk += channel_record
        return channel

    # --- messages --------------------------------------------------------------------------------

    def write(self, channel: Channel, timestamp_ns: int, data: bytes | memoryview) -> None:
        """Write one message on ``channel`` at ``timestamp_ns`` (log and publish time)."""
        self._require_open()
        self._check_channels([channel])
        timestamp = int(timestamp_ns)
        if timestamp < 0:
            raise BagError(f'{channel.topic}: timestamp {timestamp} ns is negative')
        data = bytes(data)
        self._count(channel.id, 1, timestamp, timestamp)
        self._chunk_start = min(self._chunk_start, timestamp)
        self._chunk_end = max(self._chunk_end, timestamp)
        self._index(channel.id, INDEX_ENTRY.pack(timestamp, len(self._chunk)))
        self._chunk += MESSAGE_PREFIX.pack(MESSAGE, MESSAGE_FIELDS + len(data), channel.id, 0,
                                           timestamp, timestamp)
        self._chunk += data
        if len(self._chunk) > CHUNK_THRESHOLD:
            self._close_chunk()

    def write_batch(self, channels: Sequence[Channel], rows: Sequence[npt.ArrayLike],
                    timestamps: npt.ArrayLike) -> None:
        """
        Write ``k`` samples: sample ``i`` is ``rows[c][i]`` on ``channels[c]``, every ``c``.

        All at ``timestamps[i]``, in the order ``(sample, channel)``: the file :meth:`write`
        would make called in that order. ``rows[c]`` is ``(k, width_c)`` bytes (uint8).
        """
        self._require_open()
        self._check_channels(channels)
        stamps = np.asarray(timestamps)
        if stamps.ndim != 1 or not np.issubdtype(stamps.dtype, np.integer):
            raise BagError(f'timestamps: expected a 1-D integer array, got {stamps.dtype} '
                           f'of shape {stamps.shape}')
        if len(rows) != len(channels):
            raise BagError(f'{len(rows)} row arrays for {len(channels)} connections')
        k = int(stamps.shape[0])
        data = [np.asarray(r) for r in rows]
        for channel, block in zip(channels, data):
            if block.dtype != np.uint8 or block.ndim != 2 or block.shape[0] != k:
                raise BagError(f'{channel.topic}: expected ({k}, width) uint8 rows, got '
                               f'{block.dtype} of shape {block.shape}')
        if k == 0 or not channels:
            return
        if int(stamps.min()) < 0:
            raise BagError(f'timestamps: {int(stamps.min())} ns is negative')
        stamps = stamps.astype(np.uint64)
        widths = [int(block.shape[1]) for block in data]
        for channel in channels:
            self._count(channel.id, k, int(stamps.min()), int(stamps.max()))
        sample_size = sum(MESSAGE_PREFIX.size + w for w in widths)
        step = max(1, BATCH_BYTES // sample_size)  # samples whose records are built at a time
        for a in range(0, k, step):
            self._place(channels, self._records([b[a:a + step] for b in data], channels,
                                                stamps[a:a + step]), widths, stamps[a:a + step])

    # --- metadata --------------------------------------------------------------------------------

    def metadata(self) -> dict[str, Any]:
        """Return the rosbag2 version-9 bag information of what has been written so far."""
        duration = max(0, self._end - self._start)
        count = sum(self._counts.values())
        return {
            'rosbag2_bagfile_information': {
                'version': BAG_VERSION,
                'storage_identifier': STORAGE,
                'relative_file_paths': [self.file_path.name],
                'duration': {'nanoseconds': duration},
                'starting_time': {'nanoseconds_since_epoch': self._start},
                'message_count': count,
                'topics_with_message_count': [
                    {
                        'topic_metadata': {
                            'name': channel.topic,
                            'type': channel.msgtype,
                            'serialization_format': MESSAGE_ENCODING,
                            'offered_qos_profiles': qos_dicts(channel.qos),
                            'type_description_hash': channel.digest,
                        },
                        'message_count': self._counts[channel.id],
                    }
                    for channel in self.channels
                ],
                'compression_format': '',
                'compression_mode': '',
                'files': [
                    {
                        'path': self.file_path.name,
                        'starting_time': {'nanoseconds_since_epoch': self._start},
                        'duration': {'nanoseconds': duration},
                        'message_count': count,
                    },
                ],
                'custom_data': None,
                'ros_distro': 'rosbags',
            },
        }

    # --- internals -------------------------------------------------------------------------------

    def _require_open(self) -> BinaryIO:
        if self._file is None:
            raise BagError(f'bag {str(self.path)!r} is not open')
        return self._file

    def _check_channels(self, channels: Sequence[Channel]) -> None:
        for channel in channels:
            if channel.id > len(self.channels) or self.channels[channel.id - 1] is not channel:
                raise BagError(f'{channel.topic}: not a connection of bag {str(self.path)!r}')
        if len({channel.id for channel in channels}) != len(channels):
            raise BagError('a batch names a connection more than once')

    def _emit(self, data: bytes | bytearray | memoryview) -> None:
        assert self._file is not None
        self._file.write(data)
        self._position += len(data)

    def _new_chunk(self) -> None:
        self._chunk = bytearray()
        self._chunk_start = NO_START
        self._chunk_end = 0
        self._chunk_entries = {}

    def _count(self, channel_id: int, count: int, first: int, last: int) -> None:
        self._counts[channel_id] += count
        self._start = min(self._start, first)
        self._end = max(self._end, last)

    def _index(self, channel_id: int, entries: bytes) -> None:
        self._chunk_entries.setdefault(channel_id, []).append(entries)

    @staticmethod
    def _records(data: Sequence[npt.NDArray[np.uint8]], channels: Sequence[Channel],
                 stamps: npt.NDArray[np.uint64]) -> npt.NDArray[np.uint8]:
        """Return the message records of samples ``stamps`` as bytes, sample by sample."""
        sample = np.dtype([(f'm{c}', message_dtype(int(block.shape[1])))
                           for c, block in enumerate(data)])
        records = np.empty(stamps.shape[0], sample)
        for c, (channel, block) in enumerate(zip(channels, data)):
            message = records[f'm{c}']
            message['opcode'] = MESSAGE
            message['length'] = MESSAGE_FIELDS + block.shape[1]
            message['channel_id'] = channel.id
            message['sequence'] = 0
            message['log_time'] = stamps
            message['publish_time'] = stamps
            message['data'] = block
        return records.view(np.uint8)

    def _place(self, channels: Sequence[Channel], flat: npt.NDArray[np.uint8],
               widths: Sequence[int], stamps: npt.NDArray[np.uint64]) -> None:
        """
        Append the message records ``flat`` (sample-major) to chunks, closing each one full.

        Message ``m = i C + c`` ends at ``ends[m]`` in ``flat``; the open chunk closes after the
        first message that takes it past :data:`CHUNK_THRESHOLD`.
        """
        count = len(channels)
        sizes = np.array([MESSAGE_PREFIX.size + w for w in widths], dtype=np.int64)
        sample_size = int(sizes.sum())
        # where each message starts in its sample
        starts = np.concatenate((np.zeros(1, dtype=np.int64), np.cumsum(sizes)[:-1]))
        k = int(stamps.shape[0])
        ends = (np.arange(k, dtype=np.int64)[:, None] * sample_size + starts + sizes).ravel()
        first, base = 0, 0  # the segment's first message and its offset in flat
        total = k * count
        while first < total:
            room = CHUNK_THRESHOLD - len(self._chunk)
            last = max(int(np.searchsorted(ends, base + room, side='right')), first)
            full = last < total
            last = min(last, total - 1)
            end = int(ends[last])
            offset = len(self._chunk) - base  # chunk offset of flat's byte 0
            first_sample, last_sample = first // count, last // count
            self._chunk_start = min(self._chunk_start,
                                    int(stamps[first_sample:last_sample + 1].min()))
            self._chunk_end = max(self._chunk_end, int(stamps[first_sample:last_sample + 1].max()))
            for step in range(min(count, last - first + 1)):  # channels in order of first message
                c = (first + step) % count
                lo = first_sample + (1 if c < first % count else 0)
                hi = last_sample - (1 if c > last % count else 0)
                entries = np.empty((hi + 1 - lo, 2), dtype='<u8')
                entries[:, 0] = stamps[lo:hi + 1]
                entries[:, 1] = (np.arange(lo, hi + 1, dtype=np.int64) * sample_size
                                 + (int(starts[c]) + offset))
                self._index(channels[c].id, entries.tobytes())
            if full:  # the segment's records go to the file from flat, not through the chunk
                self._close_chunk(flat[base:end].data)
            else:
                self._chunk += flat[base:end].data
            first, base = last + 1, end

    def _close_chunk(self, tail: memoryview | None = None) -> None:
        """
        Write the open chunk, its message indices; keep its chunk index for the summary.

        ``tail``: the chunk's last records, not yet in it.
        """
        size = len(self._chunk) + (len(tail) if tail is not None else 0)
        head = struct.pack('<QQQI', self._chunk_start, self._chunk_end, size, NO_CRC)
        head += string(COMPRESSION) + struct.pack('<Q', size)
        chunk_start = self._position
        self._emit(RECORD_PREFIX.pack(CHUNK, len(head) + size) + head)
        self._emit(self._chunk)
        if tail is not None:
            self._emit(tail)
        chunk_end = self._position
        offsets = []
        for channel_id, pieces in self._chunk_entries.items():
            offsets.append(CHANNEL_OFFSET.pack(channel_id, self._position))
            entries = b''.join(pieces)
            self._emit(record(MESSAGE_INDEX, struct.pack('<HI', channel_id, len(entries))
                              + entries))
        self._chunk_indexes.append(
            struct.pack('<QQQQI', self._chunk_start, self._chunk_end, chunk_start,
                        chunk_end - chunk_start, len(offsets) * CHANNEL_OFFSET.size)
            + b''.join(offsets) + struct.pack('<Q', self._position - chunk_end)
            + string(COMPRESSION) + struct.pack('<QQ', size, size))
        self._new_chunk()
