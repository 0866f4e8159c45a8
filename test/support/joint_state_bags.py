"""
JointState bags as ``ros2 bag record`` writes them, for the offline tools' tests.

Bags of known motions written with rosbags' Writer (sqlite3 or mcap), their stamps, a cubic motion
that the order-3 estimator reproduces exactly, reading a bag back through rosbags, and
process_bag's ``main`` run quietly.
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

from manip_kinematics.tools.process_bag import main
from manip_kinematics.wire import output_table as contract
import numpy as np
import pytest

pytest.importorskip('rosbags', reason='the offline extra (rosbags) is not installed')

from rosbags.highlevel import AnyReader  # noqa: E402, I100 - after the skip
from rosbags.rosbag2 import StoragePlugin, Writer  # noqa: E402
from rosbags.typesys import get_typestore, Stores  # noqa: E402

STORE = get_typestore(Stores.ROS2_JAZZY)
NS = 1_000_000_000
START_NS = 1_700_000_000 * NS  # an epoch stamp, as a real driver writes
BAG_DELAY_NS = 250_000  # bag (receive) time after the header stamp
RATE_HZ = 1000.0
#: Pinocchio against our outputs for the same q, qd, qdd (the core agrees to ~1e-14).
PINOCCHIO_TOLERANCE = 1e-8


def rclpy_bytes(message) -> bytes:
    """
    Return a rosbags JointState serialized by rclpy and the middleware in use.

    As ``ros2 bag record`` stores it (Fast DDS pads the end to 8 bytes).
    """
    from rclpy.serialization import serialize_message
    from sensor_msgs.msg import JointState

    ours = JointState(
        name=list(message.name),
        position=message.position.tolist(),
        velocity=message.velocity.tolist(),
        effort=message.effort.tolist(),
    )
    ours.header.stamp.sec, ours.header.stamp.nanosec = (
        message.header.stamp.sec,
        message.header.stamp.nanosec,
    )
    ours.header.frame_id = message.header.frame_id
    return bytes(serialize_message(ours))


def write_joint_state_bag(
    path: Path,
    storage: str,
    names: list[str],
    stamps_ns: np.ndarray,
    positions: np.ndarray,
    velocities: np.ndarray | None = None,
    topic: str = '/joint_states',
    serializer: str = 'rosbags',
    efforts: np.ndarray | None = None,
    bag_ns: np.ndarray | None = None,
    edit: Callable[[int, bytes], bytes] | None = None,
) -> Path:
    """
    Return a rosbag2 as ``ros2 bag record`` writes it: JointState with header stamps.

    Bag times later.

    The bytes from rosbags, or (``serializer="rclpy"``) from rclpy's middleware; ``edit(k, raw)``
    returns the bytes to write for message ``k`` (a test's padding or swapped fields).
    """
    types = STORE.types
    writer = Writer(path, version=9, storage_plugin=StoragePlugin[storage.upper()])
    writer.open()
    connection = writer.add_connection(topic, contract.JOINT_STATE_TYPE, typestore=STORE)
    empty = np.array([], dtype=np.float64)
    for k, stamp in enumerate(stamps_ns.tolist()):
        header = types['std_msgs/msg/Header'](
            stamp=types['builtin_interfaces/msg/Time'](sec=stamp // NS, nanosec=stamp % NS),
            frame_id='',
        )
        message = types[contract.JOINT_STATE_TYPE](
            header=header, name=list(names), position=np.asarray(positions[k], dtype=np.float64),
            velocity=empty if velocities is None else np.asarray(velocities[k], dtype=np.float64),
            effort=empty if efforts is None else np.asarray(efforts[k], dtype=np.float64))
        raw = (
            rclpy_bytes(message)
            if serializer == 'rclpy'
            else bytes(STORE.serialize_cdr(message, contract.JOINT_STATE_TYPE))
        )
        if edit is not None:
            raw = edit(k, raw)
        writer.write(connection, stamp + BAG_DELAY_NS if bag_ns is None else int(bag_ns[k]), raw)
    writer.close()
    return path


def sample_stamps(count: int, rate_hz: float = RATE_HZ) -> np.ndarray:
    return START_NS + np.round(np.arange(count) * NS / rate_hz).astype(np.int64)


def seconds(stamps_ns: np.ndarray) -> np.ndarray:
    return (stamps_ns - stamps_ns[0]).astype(np.float64) / NS


def read_bag(path: Path) -> dict[str, list[tuple[int, bytes, str]]]:
    """``{topic: [(bag timestamp, raw bytes, msgtype)]}`` through rosbags."""
    out: dict[str, list[tuple[int, bytes, str]]] = {}
    with AnyReader([path], default_typestore=STORE) as reader:
        for connection, timestamp, raw in reader.messages():
            out.setdefault(connection.topic, []).append(
                (timestamp, bytes(raw), connection.msgtype)
            )
    return out


def cubic_motion(count: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Stamps and q, qd, qdd of cubic joint trajectories (savgol of order 3 is exact on them)."""
    stamps = sample_stamps(count)
    t = seconds(stamps)[:, None]
    c0, c1, c2, c3 = (
        np.array([0.1, 0.4, -0.3]),
        np.array([0.5, -0.2, 0.3]),
        np.array([-0.4, 0.6, 0.2]),
        np.array([0.3, -0.5, 0.4]),
    )
    q = c0 + c1 * t + c2 * t**2 + c3 * t**3
    qd = c1 + 2 * c2 * t + 3 * c3 * t**2
    qdd = 2 * c2 + 6 * c3 * t
    return stamps, q, qd, qdd


def run_main(capsys, args: list[str]) -> tuple[int, str]:
    code = main([str(a) for a in args] + ['--quiet', '--csv'])
    return code, capsys.readouterr().err
