"""
rosbags' serializer as an independent side for the bytes the package writes.

rosbags writes its alignment padding as zeros and shares no code with rclpy or the package.
"""

from __future__ import annotations

from typing import Any

import pytest


def rosbags_bytes(message: Any, type_name: str) -> bytes:
    """
    Return ``message`` (an rclpy message of ROS type ``type_name``) serialized by rosbags.

    Read from rclpy's serialization into rosbags' Jazzy typestore, then written by rosbags (the
    test skips when rosbags is not installed).
    """
    typesys = pytest.importorskip('rosbags.typesys')
    from rclpy.serialization import serialize_message

    store = typesys.get_typestore(typesys.Stores.ROS2_JAZZY)
    theirs = store.deserialize_cdr(bytes(serialize_message(message)), type_name)
    return bytes(store.serialize_cdr(theirs, type_name))
