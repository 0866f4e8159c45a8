"""
CDR bytes of the messages this package reads and writes (no ROS).

Message templates laid out by a library serializer, and a fast reader of sensor_msgs/JointState.

ROS 2 middlewares carry messages as CDR (XCDR1): a 4-byte encapsulation header (``00 01 00 00``:
plain CDR, little endian), then the fields in order, each primitive aligned to its size counted
from the end of that header; a string is a uint32 length (NUL included), the bytes and a NUL; a
sequence a uint32 count, then its elements. Fast DDS may add padding after the last field
(:data:`MAX_END_PADDING`) and leaves every padding byte unspecified.

The outputs: every output type has a fixed layout for a given frame id and joint count, so a
library serializer (rclpy's live, rosbags' offline) serializes each topic once with sentinel
values (:data:`FLOAT_SENTINEL`, :data:`SEC_SENTINEL`), :meth:`Template.locate` finds where they
went, and a :class:`MessageBuffer` of the templates takes a sample in one scatter (or ``k`` in
one, for a bag). Nothing here knows a message's layout: the serializer does.

The live node reads ``joint_states`` as raw bytes with :func:`parse_joint_state` (and, for every
later message of the same :class:`JointStateLayout`, with :meth:`JointStateLayout.read`), which
skips rclpy's conversion into a Python message (about 30 µs per JointState here); ``process_bag``
decodes whole chunks of a bag the same way.
"""

from __future__ import annotations

from collections.abc import Iterator, Mapping, Sequence
from dataclasses import dataclass
import struct
from typing import Any

from manip_kinematics.arrays import FloatArray
from manip_kinematics.errors import ManipKinematicsError
import numpy as np
import numpy.typing as npt

#: Encapsulation header of plain little-endian CDR.
CDR_LITTLE_ENDIAN = b'\x00\x01\x00\x00'
CDR_HEADER_SIZE = len(CDR_LITTLE_ENDIAN)
#: End of ``header.stamp`` (int32 sec, uint32 nanosec) in a message that starts with a Header.
STAMP_END = CDR_HEADER_SIZE + 8
#: Largest end padding accepted after the last field. Fast DDS sizes a JointState as if every
#: float64 sequence were 8-aligned after its count, empty or not, and then pads to 8: up to
#: 3 x 7 + 7 bytes beyond the last field, left unspecified.
MAX_END_PADDING = 28

_U32 = struct.Struct('<I')
_STAMP = struct.Struct('<iI')
_NO_VALUES: FloatArray = np.zeros(0)


class NotAsSerialized(ManipKinematicsError, ValueError):
    """
    Bytes that fit in their buffer but are not as a ROS 2 serializer writes them.

    A string without its one terminating NUL, not UTF-8, or stray bytes after the last field. A
    full deserializer reads them its own way (rclpy: a string up to its first NUL), so the node
    hands them to rclpy. Every other ``ValueError`` of the readers here means bytes that do not
    fit (a count or length past the end), which rclpy refuses as well, printing a line to stderr
    for each (its C type support's ``sequence size exceeds remaining buffer``): those the node
    refuses itself, throttled.
    """


def terminated_string(body: memoryview, start: int, length: int, what: str) -> str:
    """
    Return the CDR string of ``length`` bytes (NUL included) at ``body[start:]``.

    Only the bytes a ROS 2 serializer writes are read: at least the NUL, which is the last byte
    and the only NUL, and UTF-8 before it; anything else raises :class:`NotAsSerialized` naming
    ``what``. A string past the end raises ``ValueError``.
    """
    if start + length > len(body):
        raise ValueError(f'bad string in {what}')
    text = bytes(body[start:start + length])
    if length < 1 or text[-1] != 0 or 0 in text[:-1]:
        raise NotAsSerialized(f'string in {what} without its one terminating NUL')
    try:
        return text[:-1].decode('utf-8')
    except UnicodeDecodeError:
        raise NotAsSerialized(f'string in {what} is not UTF-8') from None


def header_stamp(raw: bytes) -> tuple[int, int] | None:
    """
    Return ``(sec, nanosec)`` of the Header that starts a little-endian CDR message.

    ``None`` for another encoding.
    """
    if raw[:2] != CDR_LITTLE_ENDIAN[:2]:
        return None
    sec, nanosec = _STAMP.unpack_from(raw, CDR_HEADER_SIZE)
    return int(sec), int(nanosec)


FLOAT_SENTINEL = 2.0**49 + 0.125
"""Slot ``k`` of a sentinel message holds ``FLOAT_SENTINEL + k``: exact, distinct patterns."""
SEC_SENTINEL = 0x5EC0_C0DE
NANOSEC_SENTINEL = 0x0AC0_FFEE


class TemplateError(ManipKinematicsError, ValueError):
    """
    A serialized sentinel message is not a template.

    It is not little-endian CDR, a sentinel is not found exactly once, or a slot is not aligned.
    """


@dataclass(frozen=True)
class Template:
    """
    One message's CDR bytes laid out by a library serializer, and where its values go.

    ``data`` includes the encapsulation header; ``doubles`` is the byte offset of each float64
    slot, ``stamp`` that of ``header.stamp.sec`` (``None`` without a header; ``nanosec`` follows
    it), ``flags`` that of each boolean slot (a uint8, 0 or 1), all false in ``data``.
    """

    data: bytes
    doubles: tuple[int, ...]
    stamp: int | None
    flags: tuple[int, ...] = ()

    @classmethod
    def locate(cls, data: bytes, slots: int, stamped: bool,
               flagged: Sequence[bytes] = ()) -> Template:
        """
        Return the template of ``data``, a message serialized with sentinel values.

        Slot ``k`` (``k < slots``) holds ``FLOAT_SENTINEL + k`` and, when ``stamped``, the stamp
        is ``(SEC_SENTINEL, NANOSEC_SENTINEL)``; every boolean slot is false. ``flagged[k]`` is
        the same message serialized with boolean slot ``k`` alone true (a bool takes only 0 and
        1, so it holds no sentinel): the one byte that is 0 in ``data`` and 1 there is slot
        ``k``'s. Raises :class:`TemplateError` when a sentinel is not found exactly once,
        aligned, in little-endian CDR, or a flag's byte not exactly once.
        """
        if data[:2] != CDR_LITTLE_ENDIAN[:2]:
            raise TemplateError(f'not little-endian CDR (encapsulation {data[:4].hex()})')
        doubles = tuple(_find(data, struct.pack('<d', FLOAT_SENTINEL + k), 8)
                        for k in range(slots))
        stamp = _find(data, _STAMP.pack(SEC_SENTINEL, NANOSEC_SENTINEL), 4) if stamped else None
        flags = tuple(_find_flag(data, other, k) for k, other in enumerate(flagged))
        return cls(bytes(data), doubles, stamp, flags)

    def zero_padding(self, fields: Mapping[str, Any]) -> Template:
        """
        Return this template with every byte that holds no field of the message set to zero.

        A serializer may leave alignment padding as its buffer held it (Fast CDR does).

        ``fields``: the message as nested fields, in serialization order, as the serializer was
        given it (its slots in order, ``header.stamp``, strings, sequences of strings or
        numbers). The fields are walked in order from the encapsulation header: a string or a
        sequence count is a uint32 at the next 4-aligned offset, a number at its located slot;
        the walk checks each against the bytes. Raises :class:`TemplateError` when one does not
        match (the caller keeps the serializer's bytes); the caller also checks that the result
        reads back as its message.
        """
        data = self.data
        keep = bytearray(b'\x01' * CDR_HEADER_SIZE + bytes(len(data) - CDR_HEADER_SIZE))
        slots = iter(self.doubles)
        flag_slots = iter(self.flags)
        cursor = CDR_HEADER_SIZE

        def mark(offset: int, size: int) -> int:
            keep[offset:offset + size] = b'\x01' * size
            return offset + size

        def word(value: int) -> int:
            offset = cursor + (-(cursor - CDR_HEADER_SIZE) % 4)
            if data[offset:offset + 4] != _U32.pack(value):
                raise TemplateError(f'no uint32 {value} at offset {offset}')
            return mark(offset, 4)

        def doubles(count: int) -> int:
            end = cursor
            for _ in range(count):
                offset = next(slots, None)
                if offset is None or offset < end:
                    raise TemplateError('the slots are not in field order')
                end = mark(offset, 8)
            return end

        def flags(count: int) -> int:
            end = cursor
            for _ in range(count):
                offset = next(flag_slots, None)
                if offset is None or offset < end:
                    raise TemplateError('the boolean slots are not in field order')
                end = mark(offset, 1)
            return end

        for kind, value in _items(fields):
            if kind == 'stamp':
                if self.stamp is None:
                    raise TemplateError('a stamp in the fields of a template without one')
                cursor = mark(self.stamp, 8)
            elif kind == 'string':
                encoded = value.encode('utf-8') + b'\0'
                cursor = word(len(encoded))
                if data[cursor:cursor + len(encoded)] != encoded:
                    raise TemplateError(f'string {value!r} not at offset {cursor}')
                cursor = mark(cursor, len(encoded))
            elif kind == 'count':
                cursor = word(value)
            elif kind == 'flags':
                cursor = flags(value)
            else:
                cursor = doubles(value)
        zeroed = bytes(b if k else 0 for b, k in zip(data, keep))
        return Template(zeroed, self.doubles, self.stamp, self.flags)

    def value_bytes(self) -> set[int]:
        """Return the byte offsets the slots and the stamp occupy."""
        taken = {o + i for o in self.doubles for i in range(8)} | set(self.flags)
        if self.stamp is not None:
            taken.update(range(self.stamp, self.stamp + 8))
        return taken


def _items(fields: Mapping[str, Any]) -> Iterator[tuple[str, Any]]:
    """
    Return the message ``fields`` as the walk of :meth:`Template.zero_padding` takes them.

    ``stamp``.

    ``string`` (text), ``count`` (a sequence's length), ``doubles`` and ``flags`` (how many).
    """
    for name, value in fields.items():
        if name == 'stamp' and isinstance(value, Mapping):
            yield 'stamp', None
        elif isinstance(value, Mapping):
            if value and all(isinstance(v, float) for v in value.values()):
                yield 'doubles', len(value)
            else:
                yield from _items(value)
        elif isinstance(value, str):
            yield 'string', value
        elif isinstance(value, (list, tuple)):
            yield 'count', len(value)
            if all(isinstance(v, str) for v in value):
                for text in value:
                    yield 'string', text
            elif value:
                yield 'doubles', len(value)
        elif isinstance(value, bool):
            yield 'flags', 1
        elif isinstance(value, float):
            yield 'doubles', 1
        else:
            raise TemplateError(f'field {name}: {type(value).__name__} is not walked')


def _find_flag(data: bytes, flagged: bytes, k: int) -> int:
    """
    Return the offset of boolean slot ``k``: the one byte that is 0 in ``data``, 1 in ``flagged``.

    Bytes that differ otherwise (padding a serializer leaves as its buffer held it) are not
    flags; :class:`TemplateError` when the lengths differ or no byte, or more than one, is.
    """
    if len(flagged) != len(data):
        raise TemplateError(f'boolean slot {k}: {len(flagged)} bytes with it true, '
                            f'{len(data)} with it false')
    found = [i for i, (a, b) in enumerate(zip(data, flagged))
             if i >= CDR_HEADER_SIZE and a == 0 and b == 1]
    if len(found) != 1:
        raise TemplateError(f'boolean slot {k}: found at {len(found)} offsets, not once')
    return found[0]


def _find(data: bytes, pattern: bytes, alignment: int, start: int = 0, unique: bool = True) -> int:
    """
    Return the offset of ``pattern`` in ``data``, or raise :class:`TemplateError`.

    The search starts at ``start``; the offset is ``alignment``-aligned after the encapsulation
    header and, when ``unique``, the only one in ``data``.
    """
    offset = data.find(pattern, start)
    while offset >= 0 and (offset - CDR_HEADER_SIZE) % alignment:
        offset = data.find(pattern, offset + 1)
    if offset < 0:
        raise TemplateError(f'{pattern.hex()} not found at a {alignment}-aligned offset')
    if unique and data.find(pattern, offset + 1) >= 0:
        raise TemplateError(f'sentinel {pattern.hex()} found more than once')
    return offset


class MessageBuffer:
    """
    Several messages' templates in one buffer, each message's data 8-aligned in it.

    So that one sample is one scatter into the buffer's float64 slots and two into its stamps
    (:meth:`write`; :meth:`payloads` cuts each message's bytes out), and ``k`` samples are one
    scatter into ``k`` copies of it (:meth:`encode`). The bytes are little-endian CDR on any host.

    :attr:`items` is the float64 item of every slot, message by message; :attr:`sec_items` the
    uint32 item of each header's ``stamp.sec``; :attr:`flag_items` the byte of every boolean
    slot; :attr:`spans` each message's bytes.
    """

    def __init__(self, templates: Sequence[Template]) -> None:
        data = bytearray()
        items: list[int] = []
        secs: list[int] = []
        flags: list[int] = []
        self.spans: list[tuple[int, int]] = []
        for template in templates:
            data += bytes(
                -(len(data) + CDR_HEADER_SIZE) % 8
            )  # the data after the header 8-aligned
            start = len(data)
            items += [(start + offset) // 8 for offset in template.doubles]
            if template.stamp is not None:
                secs.append((start + template.stamp) // 4)
            flags += [start + offset for offset in template.flags]
            data += template.data
            self.spans.append((start, len(data)))
        data += bytes(-len(data) % 8)
        self.buffer: npt.NDArray[np.uint8] = np.frombuffer(bytes(data), dtype=np.uint8).copy()
        self.float64 = self.buffer.view('<f8')  # little endian, as the encapsulation header says
        self.uint32 = self.buffer.view('<u4')
        self.items: npt.NDArray[np.intp] = np.asarray(items, dtype=np.intp)
        self.sec_items: npt.NDArray[np.intp] = np.asarray(secs, dtype=np.intp)
        self.flag_items: npt.NDArray[np.intp] = np.asarray(flags, dtype=np.intp)
        view = self.buffer.data  # a memoryview of the bytes
        self._views = [view[start:end] for start, end in self.spans]

    def write(self, values: FloatArray, sec: int, nanosec: int,
              flags: npt.ArrayLike | None = None) -> None:
        """
        One sample: ``values`` into the slots (in :attr:`items` order).

        The stamp into every header (``sec`` an int32, written in two's complement); ``flags``
        (booleans, in :attr:`flag_items` order) into the boolean slots as 0 or 1.
        """
        self.float64[self.items] = values
        if flags is not None:
            self.buffer[self.flag_items] = np.asarray(flags, dtype=bool)
        self.uint32[self.sec_items] = sec & 0xFFFFFFFF
        self.uint32[self.sec_items + 1] = nanosec

    def payloads(self) -> list[bytes]:
        """Every message's bytes as last written, in order (copies)."""
        return [bytes(view) for view in self._views]

    def encode(self, values: FloatArray, time_ns: npt.ArrayLike,
               flags: npt.ArrayLike | None = None) -> list[npt.NDArray[np.uint8]]:
        """
        ``k`` samples (``values`` ``(k, slots)``, stamps ``time_ns`` int64 ns): for each message.

        Its ``(k, size)`` bytes, row ``i`` sample ``i``; ``flags`` ``(k, flag slots)`` booleans.
        """
        count = values.shape[0]
        rows = np.tile(self.buffer, (count, 1))
        rows.view('<f8')[:, self.items] = values
        if flags is not None:
            rows[:, self.flag_items] = np.asarray(flags, dtype=bool).reshape(count, -1)
        if self.sec_items.size:
            sec, nanosec = np.divmod(np.asarray(time_ns, dtype=np.int64), 1_000_000_000)
            words = rows.view('<u4')
            words[:, self.sec_items] = (sec & 0xFFFFFFFF).astype(np.uint32)[:, None]
            words[:, self.sec_items + 1] = nanosec.astype(np.uint32)[:, None]
        return [rows[:, start:end] for start, end in self.spans]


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
    """
    Byte positions in one serialized JointState (offsets into the whole message, header included).

    Every message with the same length and the same bytes at :attr:`key_slices` (encapsulation,
    frame id, names, sequence counts) has the same layout: only stamps and values differ. The
    alignment padding between those fields is left out of the key: a serializer may leave it
    unspecified (Fast CDR leaves whatever its buffer held), and it must not make two messages
    of one layout differ.
    """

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
        return len(raw) == self.size and b''.join(raw[a:b] for a, b in self.key_slices) == self.key

    def read(self, raw: bytes) -> RawJointState:
        """
        Return the fields of ``raw``, a message that :meth:`matches` this layout.

        The values are read-only views of ``raw``; ``name`` is this layout's list.
        """
        sec, nanosec = _STAMP.unpack_from(raw, CDR_HEADER_SIZE)
        return RawJointState(
            sec,
            nanosec,
            self.names,
            self._values(raw, self.position_offset, self.position_count),
            self._values(raw, self.velocity_offset, self.velocity_count),
            self._values(raw, self.effort_offset, self.effort_count),
            self,
        )

    @staticmethod
    def _values(raw: bytes, offset: int, count: int) -> FloatArray:
        if not count:
            return _NO_VALUES
        return np.frombuffer(raw, dtype='<f8', count=count, offset=offset)


def _joined(ranges: tuple[tuple[int, int], ...]) -> tuple[tuple[int, int], ...]:
    """Return ascending ``(start, end)`` ranges with touching neighbours merged into one."""
    merged: list[tuple[int, int]] = []
    for start, end in ranges:
        if merged and merged[-1][1] == start:
            merged[-1] = (merged[-1][0], end)
        else:
            merged.append((start, end))
    return tuple(merged)


def parse_joint_state(raw: bytes | memoryview) -> RawJointState | None:
    """
    Decode a little-endian CDR sensor_msgs/JointState (what DDS on x86/ARM carries).

    ``None`` when it is not little-endian CDR (the caller falls back to a full deserializer).

    Layout after the 4-byte encapsulation header, each field aligned to its size relative to the
    header's end: ``int32 sec, uint32 nanosec, string frame_id, sequence<string> name,
    sequence<float64> position, velocity, effort``, then up to :data:`MAX_END_PADDING` bytes of
    end padding. Raises ``ValueError`` when the bytes are truncated or inconsistent, and its
    subclass :class:`NotAsSerialized` for bytes that fit but are not as a serializer writes them
    (:func:`terminated_string`, stray bytes at the end): the live reader hands those to rclpy,
    so that the node reads what rclpy reads.
    """
    data = bytes(raw)
    if data[:2] != CDR_LITTLE_ENDIAN[:2]:
        return None
    body = memoryview(data)[CDR_HEADER_SIZE:]
    size = len(body)

    def u32(offset: int) -> tuple[int, int]:
        offset = (offset + 3) & ~3
        if offset + 4 > size:
            raise ValueError('truncated JointState')
        return int(_U32.unpack_from(body, offset)[0]), offset + 4

    fixed: list[tuple[int, int]] = []  # (start, end) in body of every byte but padding

    odd: list[str] = []  # why the bytes are not as serialized (read on: do they fit?)

    def string(offset: int) -> tuple[str, int]:
        length, offset = u32(offset)
        try:
            text = terminated_string(body, offset, length, 'JointState')
        except NotAsSerialized as error:
            odd.append(str(error))
            text = ''
        fixed.append((offset - 4, offset + length))
        return text, offset + length

    def doubles(offset: int) -> tuple[int, int, int, int]:
        """count, offset of the count, offset of the first value, end."""
        count, start = u32(offset)
        count_at = start - 4
        if count == 0:
            return 0, count_at, start, start
        start = (start + 7) & ~7
        end = start + 8 * count
        if end > size:
            raise ValueError('truncated float64 sequence in JointState')
        return count, count_at, start, end

    if size < 8:
        raise ValueError('truncated JointState')
    _, offset = string(8)
    count, offset = u32(offset)
    fixed.append((offset - 4, offset))
    if count > size:
        raise ValueError('bad name count in JointState')
    names = []
    for _ in range(count):
        name, offset = string(offset)
        names.append(name)
    sequences = []
    for _ in range(3):  # position, velocity, effort
        values, count_at, first, offset = doubles(offset)
        sequences.append((values, count_at, first))
    if not 0 <= size - offset <= MAX_END_PADDING:
        odd.append(f'{size - offset} stray bytes after the JointState')
    if odd:
        raise NotAsSerialized(odd[0])
    h = CDR_HEADER_SIZE
    fixed += [(at, at + 4) for _, at, _ in sequences]
    slices = ((0, h),) + _joined(tuple((h + a, h + b) for a, b in fixed))
    layout = JointStateLayout(
        len(data),
        h + sequences[0][2],
        h + sequences[1][2],
        h + sequences[2][2],
        sequences[0][0],
        sequences[1][0],
        sequences[2][0],
        slices,
        b''.join(data[a:b] for a, b in slices),
        names,
    )
    return layout.read(data)
