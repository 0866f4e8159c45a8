"""
What the bag reader and writer share.

The error class, the Jazzy typestore, topic names, stamps, and the reader's samples and
statistics (``rosbags`` is imported lazily).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

from manip_kinematics.arrays import FloatArray
from manip_kinematics.timestamps import NS_PER_S
from manip_kinematics.tools.common import require, ToolError
import numpy as np
import numpy.typing as npt

IntArray = npt.NDArray[np.int64]

#: rosbag2 metadata version written (ROS 2 Jazzy's rosbag2 writes and reads version 9).
BAG_VERSION = 9
#: QoS durations rosbag2 records for "infinite" (RMW_DURATION_INFINITE, INT64_MAX ns).
INFINITE_NS = 2**63 - 1
#: History depth of the node's publishers (rclpy ``create_publisher(..., 10)``).
PUBLISHER_DEPTH = 10
#: Default robot description of the bag tools.
DEFAULT_DESCRIPTION = 'angular_3dof'
#: Samples per chunk the bag tools read and write at a time.
DEFAULT_CHUNK = 20_000
#: rosbag2 storage plugins the reader understands.
SUPPORTED_STORAGE = ('sqlite3', 'mcap')


class BagError(ToolError):
    """A bag cannot be read or written; the message names the bag, topic or message."""


def typestore() -> Any:
    """Return the ROS 2 Jazzy typestore of rosbags (message classes, definitions, hashes)."""
    typesys = require('rosbags.typesys')
    return typesys.get_typestore(typesys.Stores.ROS2_JAZZY)


def absolute_topic(name: str, namespace: str = '/') -> str:
    """``/namespace/name`` for a relative topic name; absolute names are kept."""
    if name.startswith('/'):
        return name
    prefix = '/' + namespace.strip('/')
    return (prefix.rstrip('/') + '/' + name) if prefix != '/' else '/' + name


def first_line(error: BaseException) -> str:
    """Return the first line of an error's message (its type's name when empty)."""
    text = str(error).strip() or type(error).__name__
    return text.splitlines()[0] if text else type(error).__name__


@dataclass(frozen=True)
class JointSamples:
    """
    A chunk of JointState samples in the description's joint order.

    ``time_ns``: the time used per sample (header stamp, or the bag time when the stamp is 0, as
    the live node does); ``bag_ns``: the bag (receive) timestamp; ``position``/``velocity``:
    ``(k, n)``; ``velocity`` NaN where a message has no measured velocity for that joint (NaN in
    it, as joint_state_broadcaster sends, or no velocity array), ``None`` when none of the
    chunk's samples has one; ``effort`` ``(k, n)``, NaN where not measured, only from a reader
    made with ``efforts=True`` (else ``None``).
    """

    time_ns: IntArray
    bag_ns: IntArray
    position: FloatArray
    velocity: FloatArray | None
    effort: FloatArray | None = None

    def __len__(self) -> int:
        return int(self.time_ns.shape[0])


#: Skipped samples described one by one in the summary (the rest are counted).
SKIPPED_LISTED = 10


@dataclass
class ReadStats:
    """
    What the reader skipped, by reason (reported in the summary), and where.

    The first :data:`SKIPPED_LISTED` skipped samples, each with its message number, stamp and
    reason.
    """

    messages: int = 0
    samples: int = 0
    skipped: dict[str, int] = field(
        default_factory=lambda: {
            'malformed': 0,
            'negative_stamp': 0,
            'non_finite': 0,
            'absurd_magnitude': 0,
            'stamp_not_increasing': 0,
        }
    )
    skipped_at: list[str] = field(default_factory=list)
    zero_stamps: int = 0
    velocity_source: str = ''  # "measured", "differentiated positions", or which joints had which
    measured_velocities: dict[str, int] = field(default_factory=dict)  # samples, per joint
    velocity_samples: int = 0  # accepted samples counted by count_velocities

    def count_velocities(
        self, joint_names: Sequence[str], measured: npt.NDArray[np.bool_]
    ) -> None:
        """
        Count the accepted samples ``(k, n)`` whose velocity of each joint was measured.

        Measured: not NaN. :attr:`velocity_source` then says where ``qd`` comes from.
        """
        self.velocity_samples += int(measured.shape[0])
        for name, count in zip(joint_names, measured.sum(axis=0).tolist()):
            self.measured_velocities[name] = self.measured_velocities.get(name, 0) + int(count)
        total = self.velocity_samples
        counts = [self.measured_velocities[name] for name in joint_names]
        if all(c == total for c in counts):
            self.velocity_source = 'measured'
        elif not any(counts):
            self.velocity_source = 'differentiated positions'
        else:
            self.velocity_source = '; '.join(
                f'{name}: '
                + ('measured' if c == total else 'differentiated positions')
                + (f' where NaN ({total - c} of {total} samples)' if 0 < c < total else '')
                for name, c in zip(joint_names, counts)
            )

    def note(self, message: int | None, time_ns: int, reason: str, detail: str) -> None:
        """Note where a sample was skipped (``message``: its number in the topic, 1 first)."""
        if len(self.skipped_at) < SKIPPED_LISTED:
            sec, nanosec = divmod(int(time_ns), NS_PER_S)
            where = f'message {message}, stamp' if message is not None else 'stamp'
            self.skipped_at.append(f'{where} {sec}.{nanosec:09d} s: {reason}: {detail}')
