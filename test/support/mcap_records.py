"""
The records of an MCAP file in file order, read from the format's specification.

rosbags' reader yields messages in time order; a test that rebuilds a part of a bag in the order
it was written reads the file itself: ``magic, (opcode u8, length u64, content)*, magic``, with
the messages inside uncompressed ``Chunk`` records (what the rosbags writer and ours write
without compression). Only what the window tests need: channels and messages.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
import struct

MAGIC = b'\x89MCAP0\r\n'
CHANNEL, MESSAGE, CHUNK = 0x04, 0x05, 0x06


@dataclass(frozen=True)
class Message:
    """One Message record: its channel id, log time (the bag time) and data."""

    channel: int
    log_time: int
    data: bytes


def _string(content: bytes, at: int) -> tuple[str, int]:
    (length,) = struct.unpack_from('<I', content, at)
    return content[at + 4:at + 4 + length].decode(), at + 4 + length


def _records(data: bytes, at: int, end: int):
    while at < end:
        opcode, length = struct.unpack_from('<BQ', data, at)
        yield opcode, data[at + 9:at + 9 + length]
        at += 9 + length


def read_mcap(path: Path) -> tuple[dict[int, str], list[Message]]:
    """Return ``({channel id: topic}, messages in file order)`` of the MCAP file ``path``."""
    data = path.read_bytes()
    assert data[:8] == MAGIC and data[-8:] == MAGIC, f'{path} is not an MCAP file'
    channels: dict[int, str] = {}
    messages: list[Message] = []

    def take(opcode: int, content: bytes) -> None:
        if opcode == CHANNEL:
            (channel, _schema) = struct.unpack_from('<HH', content, 0)
            channels[channel] = _string(content, 4)[0]
        elif opcode == MESSAGE:
            channel, _sequence, log_time, _publish = struct.unpack_from('<HIQQ', content, 0)
            messages.append(Message(channel, log_time, bytes(content[22:])))

    for opcode, content in _records(data, 8, len(data) - 8):
        if opcode == CHUNK:
            compression, at = _string(content, 28)
            assert compression == '', f'{path}: compressed chunk ({compression})'
            (length,) = struct.unpack_from('<Q', content, at)
            inner = content[at + 8:at + 8 + length]
            for inner_opcode, inner_content in _records(inner, 0, len(inner)):
                take(inner_opcode, inner_content)
        else:
            take(opcode, content)
    return channels, messages
