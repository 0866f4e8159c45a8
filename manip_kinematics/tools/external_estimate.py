"""
The external wrench estimate offline (issue 14).

Measured efforts read in step with ``process_bag``'s samples, matched by stamp, and
``gripper/external_wrench`` and ``joint_efforts_residual`` written into the outputs bag, against
the model without the tool wrench, as the node publishes them (used by
:mod:`manip_kinematics.tools.external_io`).
"""

from __future__ import annotations

from collections import deque
from collections.abc import Iterator
import math
from pathlib import Path
from typing import Any

from manip_kinematics.arrays import FloatArray
from manip_kinematics.method.external import (
    chain_frames,
    estimate_external_wrench,
    gripper_jacobian,
)
from manip_kinematics.method.outputs import Outputs
from manip_kinematics.model.description import Robot
from manip_kinematics.tools.bag.common import absolute_topic
from manip_kinematics.tools.bag.reader import find_connections, JointStateBag, open_reader
from manip_kinematics.tools.bag.writer import bag_buffer, qos_profile, RawBagWriter
from manip_kinematics.wire import output_table as contract
from manip_kinematics.wire.cdr import parse_joint_state
from manip_kinematics.wire.fill_plan import FillPlan
from manip_kinematics.wire.output_table import external_topics, TABLE
import numpy as np
import numpy.typing as npt

IntArray = npt.NDArray[np.int64]

#: Samples per read of the effort track.
EFFORT_CHUNK = 20_000


def first_message_has_efforts(path: Path, topic: str) -> bool:
    """Whether the first JointState of ``topic`` carries an effort array (finite or not)."""
    reader = open_reader(path)
    try:
        connections = find_connections(reader, topic, contract.JOINT_STATE_TYPE, path)
        for connection, _, raw in reader.messages(connections=connections):
            try:
                message = parse_joint_state(bytes(raw))  # also takes a middleware's end padding
            except ValueError:
                message = None
            if message is None:
                return len(reader.deserialize(bytes(raw), connection.msgtype).effort) > 0
            return len(message.effort) > 0
        return False
    finally:
        reader.close()


class EffortTrack:
    """
    The measured efforts of the samples, by stamp.

    A second :class:`~manip_kinematics.tools.bag.JointStateBag` of the topic, read in step.
    """

    def __init__(self, path: Path, topic: str, robot: Robot, description: str) -> None:
        self._bag = JointStateBag(path, topic, robot.joint_names, description, efforts=True)
        self._efforts: deque[FloatArray] = deque()
        self._chunks: Iterator[Any] = self._bag.effort_chunks(EFFORT_CHUNK, self._efforts)
        self._time: IntArray = np.zeros(0, dtype=np.int64)
        self._values: FloatArray = np.zeros((0, robot.dof))
        self._done = False

    def __enter__(self) -> EffortTrack:
        return self

    def __exit__(self, *exc: object) -> None:
        self._bag.__exit__(*exc)

    def lookup(self, time_ns: IntArray) -> tuple[npt.NDArray[np.bool_], FloatArray]:
        """
        ``(found, efforts)`` for the samples at ``time_ns`` (increasing).

        The efforts of the message with that stamp where it had a finite one for every joint.
        """
        last = int(time_ns[-1])
        while not self._done and (self._time.size == 0 or int(self._time[-1]) < last):
            chunk = next(self._chunks, None)
            if chunk is None:
                self._done = True
                break
            self._time = np.concatenate([self._time, chunk.time_ns])
            self._values = np.concatenate([self._values, self._efforts.popleft()])
        index = np.searchsorted(self._time, time_ns)
        inside = index < self._time.size
        found = np.zeros(time_ns.shape, dtype=bool)
        found[inside] = self._time[index[inside]] == time_ns[inside]
        efforts = np.zeros((time_ns.shape[0], self._values.shape[1]))
        efforts[found] = self._values[index[found]]
        keep = self._time > last
        self._time, self._values = self._time[keep], self._values[keep]
        return found, efforts

    @property
    def skipped(self) -> dict[str, int]:
        return dict(self._bag.stats.skipped)


class EstimateWriter:
    """
    ``gripper/external_wrench`` and ``joint_efforts_residual`` into an open outputs bag.

    The topics are added at the first estimate, under ``namespace``; counts for the summary.
    With ``bag`` ``None`` nothing is written: :attr:`last` holds each chunk's estimates (the
    Parquet file's columns).
    """

    def __init__(
        self, bag: RawBagWriter | None, robot: Robot, namespace: str = '/', frame_prefix: str = ''
    ) -> None:
        self.bag, self.robot = bag, robot
        self.topics = external_topics(robot, frame_prefix)
        self.plan = FillPlan([r for r in TABLE if r.estimate], self.topics, robot.dof)
        self._buffer = (bag_buffer(bag.store, self.plan, robot.joint_names)
                        if bag is not None else None)
        #: The last chunk's estimates ``(rows, wrench (k, 6), residual (k, n))``, or ``None``.
        self.last: tuple[IntArray, FloatArray, FloatArray] | None = None
        self._connections: list[Any] = []
        self.namespace = namespace
        self.estimates = 0
        self.without_efforts = 0
        self.damped = 0
        self.max_condition = 0.0
        self.peak_force = 0.0
        self.peak_moment = 0.0

    def write(
        self,
        model: Outputs,
        q: FloatArray,
        qd: FloatArray,
        found: npt.NDArray[np.bool_],
        efforts: FloatArray,
        time_ns: IntArray,
        bag_ns: IntArray,
    ) -> None:
        """
        Write the estimate of every sample with ``found`` efforts, against ``model``.

        ``model``: the outputs without a tool wrench.
        """
        self.last = None
        self.without_efforts += int((~found).sum())
        rows = np.flatnonzero(found)
        if rows.size == 0:
            return
        frames = chain_frames(self.robot, q[rows])
        jacobian = gripper_jacobian(self.robot, frames, in_gripper_axes=True)
        estimate = estimate_external_wrench(jacobian, efforts[rows] - model.reactions.effort[rows])
        finite = np.isfinite(estimate.wrench).all(axis=1) & np.isfinite(
            estimate.effort_residual
        ).all(axis=1)
        rows, wrench, residual = (
            rows[finite],
            estimate.wrench[finite],
            estimate.effort_residual[finite],
        )
        if rows.size == 0:
            return
        self.last = (rows, wrench, residual)
        if self.bag is not None and self._buffer is not None:
            self._write(rows, wrench, residual, q, qd, time_ns, bag_ns)
        self.estimates += int(rows.size)
        self.damped += int((estimate.damping[finite] > 0).sum())
        self.max_condition = max(self.max_condition, float(np.max(estimate.condition[finite])))
        self.peak_force = max(self.peak_force, float(np.linalg.norm(wrench[:, :3], axis=1).max()))
        self.peak_moment = max(
            self.peak_moment, float(np.linalg.norm(wrench[:, 3:], axis=1).max())
        )

    def _write(self, rows: IntArray, wrench: FloatArray, residual: FloatArray, q: FloatArray,
               qd: FloatArray, time_ns: IntArray, bag_ns: IntArray) -> None:
        assert self.bag is not None and self._buffer is not None
        if not self._connections:
            qos = [qos_profile()]
            self._connections = [
                self.bag.add_topic(absolute_topic(t.name, self.namespace), t.type, qos)
                for t in self.topics
            ]
        extended = self.plan.extended(np.zeros((rows.size, 0)), {
            'external_force': wrench[:, :3], 'external_moment': wrench[:, 3:],
            'q': q[rows], 'qd': qd[rows], 'effort_residual': residual})
        encoded = self._buffer.encode(extended[:, self.plan.pick], time_ns[rows])
        self.bag.write_batch(self._connections, encoded, np.asarray(bag_ns, dtype=np.int64)[rows])

    def notes(self) -> dict[str, Any]:
        return {
            'external wrench estimates': self.estimates,
            'samples without efforts for every joint': self.without_efforts,
            'estimates damped (near a singularity)': self.damped,
            'fit condition (max)': (
                self.max_condition if math.isfinite(self.max_condition) else 'inf'
            ),
            'peak |F_ext| [N]': self.peak_force,
            'peak |M_ext| [N m]': self.peak_moment,
        }
