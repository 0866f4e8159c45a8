"""
CDR bytes of JointStates with strings as given, written by hand: what no serializer writes.

``struct`` only (no package code), for the decoders' tests against rclpy's deserializer.
"""

from __future__ import annotations

import struct


def hand_joint_state(names: list[bytes], frame_id: bytes = b'\x00') -> bytes:
    """
    Little-endian CDR of a JointState written by hand: each string's bytes exactly as given.

    ``struct`` only, so that hostile strings (no NUL, an embedded one) can be sent; the lengths
    count the bytes given.
    """
    body = bytearray(struct.pack('<iI', 7, 9))
    body += struct.pack('<I', len(frame_id)) + frame_id

    def align(to: int) -> None:
        body.extend(b'\x00' * (-len(body) % to))

    align(4)
    body += struct.pack('<I', len(names))
    for name in names:
        align(4)
        body += struct.pack('<I', len(name)) + name
    for _ in range(3):  # position, velocity, effort: empty
        align(4)
        body += struct.pack('<I', 0)
    return b'\x00\x01\x00\x00' + bytes(body)


#: Strings a serializer writes (its NUL last and alone) and strings it never writes.
CANONICAL_NAMES = {'plain': [b'j10\x00'], 'empty name': [b'\x00'],
                   'two': [b'a\x00', b'bc\x00'], 'utf-8': ['gelenk_\u00fc'.encode() + b'\x00']}
HOSTILE_NAMES = {
    'no terminator': [b'j10'],
    'embedded NUL': [b'j\x001\x00'],
    'two NULs at the end': [b'ab\x00\x00'],
    'length 0': [b''],
    'not UTF-8': [b'\xff\xfe\x00'],
    'second name without terminator': [b'a\x00', b'bc'],
}


def hand_wrench_stamped(frame_id: bytes, values: list[float], stamp: tuple[int, int]) -> bytes:
    """Little-endian CDR of a WrenchStamped with ``frame_id``'s bytes exactly as given."""
    body = bytearray(struct.pack('<iI', *stamp))
    body += struct.pack('<I', len(frame_id)) + frame_id
    body.extend(b'\x00' * (-len(body) % 8))
    body += struct.pack('<6d', *values)
    return b'\x00\x01\x00\x00' + bytes(body)
