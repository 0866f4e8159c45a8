"""CDR bytes of the messages this package reads and writes (no ROS): a writer that lays out a
message once, and a fast reader of sensor_msgs/JointState.

ROS 2 middlewares carry messages as CDR (XCDR1): a 4-byte encapsulation header (``00 01 00 00``:
plain CDR, little endian), then the fields in order, each primitive aligned to its size counted
from the end of that header; a string is a uint32 length (NUL included), the bytes and a NUL; a
sequence a uint32 count, then its elements. Fast DDS may add padding after the last field
(:data:`MAX_END_PADDING`) and leaves every padding byte unspecified.

The live node reads ``joint_states`` as raw bytes with :func:`parse_joint_state` (and, for every
later message of the same :class:`JointStateLayout`, with :meth:`JointStateLayout.read`), which
skips rclpy's conversion into a Python message (about 30 µs per JointState here); ``process_bag``
decodes whole chunks of a bag the same way. The node's serialized outputs are laid out by
:class:`CdrWriter`.
"""

from __future__ import annotations

import struct
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

FloatArray = npt.NDArray[np.float64]

#: Encapsulation header of plain little-endian CDR.
CDR_LITTLE_ENDIAN = b"\x00\x01\x00\x00"
CDR_HEADER_SIZE = len(CDR_LITTLE_ENDIAN)
#: End of ``header.stamp`` (int32 sec, uint32 nanosec) in a message that starts with a Header.
STAMP_END = CDR_HEADER_SIZE + 8
#: Largest end padding accepted after the last field. Fast DDS sizes a JointState as if every
#: float64 sequence were 8-aligned after its count, empty or not, and then pads to 8: up to
#: 3 x 7 + 7 bytes beyond the last field, left unspecified.
MAX_END_PADDING = 28

_U32 = struct.Struct("<I")
_STAMP = struct.Struct("<iI")
_NO_VALUES: FloatArray = np.zeros(0)


def header_stamp(raw: bytes) -> tuple[int, int] | None:
    """``(sec, nanosec)`` of the Header that starts a little-endian CDR message, or ``None`` for
    another encoding."""
    if raw[:2] != CDR_LITTLE_ENDIAN[:2]:
        return None
    sec, nanosec = _STAMP.unpack_from(raw, CDR_HEADER_SIZE)
    return int(sec), int(nanosec)


class CdrWriter:
    """Lays out one message's data (after the encapsulation header); each method appends a field
    and returns its offset in :attr:`data`."""

    def __init__(self) -> None:
        self.data = bytearray()

    def _align(self, size: int) -> int:
        self.data += bytes(-len(self.data) % size)
        return len(self.data)

    def uint32(self, value: int = 0) -> int:
        offset = self._align(4)
        self.data += _U32.pack(value)
        return offset

    def string(self, text: str) -> int:
        encoded = text.encode("utf-8") + b"\0"
        offset = self.uint32(len(encoded))
        self.data += encoded
        return offset

    def float64s(self, count: int) -> int:
        """``count`` float64 slots (zero), 8-aligned; the offset of the first."""
        offset = self._align(8)
        self.data += bytes(8 * count)
        return offset

    def header(self, frame_id: str) -> int:
        """std_msgs/Header: ``stamp.sec`` (int32), ``stamp.nanosec`` (uint32), ``frame_id``; the
        offset of ``sec``."""
        offset = self.uint32()
        self.uint32()
        self.string(frame_id)
        return offset


@dataclass(frozen=True)
class RawJointState:
    """The fields of a sensor_msgs/JointState, and where they sit in the bytes."""

    sec: int
    nanosec: int
    name: list[str]
    position: FloatArray
    velocity: FloatArray
    effort: FloatArray
    layout: JointStateLayout | None  # None when decoded otherwise (not little-endian CDR)


@dataclass(frozen=True)
class JointStateLayout:
    """Byte positions in one serialized JointState (offsets into the whole message, header
    included). Every message with the same length and the same bytes at :attr:`key_slices`
    (encapsulation, frame id, names, sequence counts) has the same layout: only stamps and values
    differ."""

    size: int
    position_offset: int
    velocity_offset: int
    effort_offset: int
    position_count: int
    velocity_count: int
    effort_count: int
    key_slices: tuple[tuple[int, int], ...]
    key: bytes
    names: list[str]

    def matches(self, raw: bytes) -> bool:
        return len(raw) == self.size and b"".join(raw[a:b] for a, b in self.key_slices) == self.key

    def read(self, raw: bytes) -> RawJointState:
        """The fields of ``raw``, a message that :meth:`matches` this layout (values are read-only
        views of ``raw``; ``name`` is this layout's list)."""
        sec, nanosec = _STAMP.unpack_from(raw, CDR_HEADER_SIZE)
        return RawJointState(sec, nanosec, self.names, self._values(raw, self.position_offset, self.position_count),
                             self._values(raw, self.velocity_offset, self.velocity_count),
                             self._values(raw, self.effort_offset, self.effort_count), self)

    @staticmethod
    def _values(raw: bytes, offset: int, count: int) -> FloatArray:
        if not count:
            return _NO_VALUES
        return np.frombuffer(raw, dtype="<f8", count=count, offset=offset)


def parse_joint_state(raw: bytes | memoryview) -> RawJointState | None:
    """Decode a little-endian CDR sensor_msgs/JointState (what DDS on x86/ARM carries), or
    ``None`` when it is not little-endian CDR (the caller falls back to a full deserializer).

    Layout after the 4-byte encapsulation header, each field aligned to its size relative to the
    header's end: ``int32 sec, uint32 nanosec, string frame_id, sequence<string> name,
    sequence<float64> position, velocity, effort``, then up to :data:`MAX_END_PADDING` bytes of
    end padding. Raises ``ValueError`` when the bytes are truncated or inconsistent.
    """
    data = bytes(raw)
    if data[:2] != CDR_LITTLE_ENDIAN[:2]:
        return None
    body = memoryview(data)[CDR_HEADER_SIZE:]
    size = len(body)

    def u32(offset: int) -> tuple[int, int]:
        offset = (offset + 3) & ~3
        if offset + 4 > size:
            raise ValueError("truncated JointState")
        return int(_U32.unpack_from(body, offset)[0]), offset + 4

    def string(offset: int) -> tuple[str, int]:
        length, offset = u32(offset)
        if length < 1 or offset + length > size:
            raise ValueError("bad string in JointState")
        return bytes(body[offset:offset + length - 1]).decode("utf-8"), offset + length

    def doubles(offset: int) -> tuple[int, int, int, int]:
        """count, offset of the count, offset of the first value, end."""
        count, start = u32(offset)
        count_at = start - 4
        if count == 0:
            return 0, count_at, start, start
        start = (start + 7) & ~7
        end = start + 8 * count
        if end > size:
            raise ValueError("truncated float64 sequence in JointState")
        return count, count_at, start, end

    if size < 8:
        raise ValueError("truncated JointState")
    _, offset = string(8)
    count, offset = u32(offset)
    if count > size:
        raise ValueError("bad name count in JointState")
    names = []
    for _ in range(count):
        name, offset = string(offset)
        names.append(name)
    sequences = []
    for _ in range(3):  # position, velocity, effort
        values, count_at, first, offset = doubles(offset)
        sequences.append((values, count_at, first))
    if not 0 <= size - offset <= MAX_END_PADDING:
        raise ValueError(f"{size - offset} stray bytes after the JointState")
    h = CDR_HEADER_SIZE
    slices = ((0, h), (STAMP_END, h + sequences[0][1] + 4)) + tuple((h + at, h + at + 4) for _, at, _ in sequences[1:])
    layout = JointStateLayout(
        len(data), h + sequences[0][2], h + sequences[1][2], h + sequences[2][2],
        sequences[0][0], sequences[1][0], sequences[2][0], slices, b"".join(data[a:b] for a, b in slices), names,
    )
    return layout.read(data)
