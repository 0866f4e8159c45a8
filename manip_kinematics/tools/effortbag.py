"""JointState samples *with efforts* from a rosbag2, for ``identify_payload``.

``process_bag``'s reader (:class:`manip_kinematics.tools.bagio.JointStateBag`) keeps positions
and velocities only; this one applies the same rules and also keeps the efforts, skipping (and
counting) a sample without a finite effort for every joint of the chain.
"""

from __future__ import annotations

from collections import deque
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt

from manip_kinematics import outputs as contract
from manip_kinematics.cdr import RawJointState, parse_joint_state
from manip_kinematics.description import Robot
from manip_kinematics.tools.bagio import (
    BagError,
    JointSamples,
    absolute_topic,
    find_connections,
    open_reader,
    stamp_ns,
)

FloatArray = npt.NDArray[np.float64]


@dataclass
class EffortStats:
    """What the reader used and skipped, by reason."""

    messages: int = 0
    samples: int = 0
    skipped: dict[str, int] = field(
        default_factory=lambda: {
            "malformed": 0,
            "no_effort": 0,
            "non_finite": 0,
            "stamp_not_increasing": 0,
        }
    )
    zero_stamps: int = 0
    velocity_source: str = ""


class EffortBag:
    """JointState samples with efforts of one topic of a rosbag2, in chunks, in the description's
    joint order. The rules of ``process_bag``'s reader (every message names every joint; a zero
    stamp takes the bag time; non-finite values and times not after the previous sample are
    skipped and counted), plus: a sample without a finite effort for every joint is skipped."""

    def __init__(self, path: Path, topic: str, robot: Robot, description: str) -> None:
        self.path, self.topic, self.description = path, absolute_topic(topic), description
        self.joint_names = robot.joint_names
        self.stats = EffortStats()
        self._reader = open_reader(path)
        try:
            self._connections = find_connections(
                self._reader, self.topic, contract.JOINT_STATE_TYPE, path
            )
        except BaseException:
            self._reader.close()
            raise
        self.message_count = int(sum(c.msgcount for c in self._connections))
        self._use_velocity: bool | None = None
        self._last_ns: int | None = None

    def __enter__(self) -> EffortBag:
        return self

    def __exit__(self, *exc: object) -> None:
        self._reader.close()

    def chunks(self, size: int, efforts: deque[FloatArray]) -> Iterator[JointSamples]:
        """Chunks of at most ``size`` samples; each chunk's efforts ``(k, n)`` are appended to
        ``efforts`` as it is yielded."""
        rows: list[tuple[int, int, FloatArray, FloatArray | None, FloatArray]] = []
        messages = self._reader.messages(connections=self._connections)
        while True:
            try:
                item = next(messages, None)
            except Exception as error:
                raise BagError(
                    f"cannot read bag {str(self.path)!r} (corrupt file?): {_first_line(error)}"
                ) from None
            if item is None:
                break
            self.stats.messages += 1
            row = self._row(item)
            if row is not None:
                rows.append(row)
            if len(rows) >= size:
                yield self._chunk(rows, efforts)
                rows = []
        if rows:
            yield self._chunk(rows, efforts)

    def _chunk(
        self,
        rows: list[tuple[int, int, FloatArray, FloatArray | None, FloatArray]],
        efforts: deque[FloatArray],
    ) -> JointSamples:
        self.stats.samples += len(rows)
        efforts.append(np.array([r[4] for r in rows]))
        velocity = np.array([r[3] for r in rows]) if self._use_velocity else None
        return JointSamples(
            np.array([r[0] for r in rows], dtype=np.int64),
            np.array([r[1] for r in rows], dtype=np.int64),
            np.array([r[2] for r in rows]),
            velocity,
        )

    def _row(
        self, item: tuple[Any, int, Any]
    ) -> tuple[int, int, FloatArray, FloatArray | None, FloatArray] | None:
        connection, timestamp, raw = item
        try:
            message = parse_joint_state(bytes(raw))
            if message is None:  # not little-endian CDR: rosbags decodes it
                full = self._reader.deserialize(bytes(raw), connection.msgtype)
                message = RawJointState(
                    full.header.stamp.sec,
                    full.header.stamp.nanosec,
                    list(full.name),
                    np.asarray(full.position, dtype=np.float64),
                    np.asarray(full.velocity, dtype=np.float64),
                    np.asarray(full.effort, dtype=np.float64),
                    None,
                )
        except Exception as error:
            raise BagError(
                f"message {self.stats.messages} on {self.topic} in bag {str(self.path)!r} "
                f"cannot be deserialised (corrupt file?): {_first_line(error)}"
            ) from None
        names = message.name
        missing = [j for j in self.joint_names if j not in names]
        if missing:
            raise BagError(
                f"joints do not match the description {self.description!r}: "
                f"message {self.stats.messages} "
                f"on {self.topic} names {names}, missing {missing}"
            )
        count = len(names)
        if (
            message.position.shape != (count,)
            or message.velocity.shape not in ((0,), (count,))
            or len(set(names)) != count
        ):
            self.stats.skipped["malformed"] += 1
            return None
        columns = [names.index(j) for j in self.joint_names]
        if message.effort.shape != (count,) or not np.all(np.isfinite(message.effort[columns])):
            self.stats.skipped["no_effort"] += 1
            return None
        velocity = message.velocity[columns] if message.velocity.shape == (count,) else None
        if self._use_velocity is None:
            self._use_velocity = velocity is not None and bool(np.all(np.isfinite(velocity)))
            self.stats.velocity_source = (
                "measured" if self._use_velocity else "differentiated positions"
            )
        if self._use_velocity and velocity is None:
            raise BagError(
                f"message {self.stats.messages} on {self.topic} has no velocities, "
                "unlike the first "
                f"message; a bag must be consistent (velocities in every message or in none)"
            )
        position = message.position[columns]
        if not np.all(np.isfinite(position)) or (
            velocity is not None and self._use_velocity and not np.all(np.isfinite(velocity))
        ):
            self.stats.skipped["non_finite"] += 1
            return None
        time_ns = stamp_ns(message.sec, message.nanosec)
        if time_ns == 0:
            self.stats.zero_stamps += 1
            time_ns = int(timestamp)
        if self._last_ns is not None and time_ns <= self._last_ns:
            self.stats.skipped["stamp_not_increasing"] += 1
            return None
        self._last_ns = time_ns
        return (
            time_ns,
            int(timestamp),
            position,
            velocity if self._use_velocity else None,
            message.effort[columns],
        )


def _first_line(error: BaseException) -> str:
    text = str(error).strip()
    return text.splitlines()[0] if text else type(error).__name__
