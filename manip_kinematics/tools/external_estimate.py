"""
The external wrench estimate offline (issue 14), and the momentum observer's topics (issue 22).

Measured efforts read in step with ``process_bag``'s samples, matched by stamp, and
``gripper/external_wrench``, ``joint_efforts_residual`` and ``joint_efforts_drive`` written into
the outputs bag, against the drive efforts of the model without the tool wrench, as the node
publishes them (used by :mod:`manip_kinematics.tools.external_io`). The efforts become joint
torques as the drives say (``--effort-meaning``, else the description's); samples whose efforts
do not fit the model (:func:`~manip_kinematics.stream.external_loads.effort_misfit`: all zero,
out of scale at rest) are not written, and counted. With ``process_bag --contact``,
:class:`ContactWriter` writes ``joint_external_torques``, ``gripper/contact`` and
``contact/<joint>`` as the node publishes them with ``external_estimator momentum_observer``.
"""

from __future__ import annotations

import argparse
from collections import deque
from collections.abc import Iterator
from dataclasses import dataclass
import math
from pathlib import Path
from typing import Any

from manip_kinematics.arrays import FloatArray
from manip_kinematics.compiled.kernel import Kernel
from manip_kinematics.method.drive import DriveModel
from manip_kinematics.method.external import (
    chain_frames,
    ChainFrames,
    estimate_external_wrench,
    gripper_jacobian,
)
from manip_kinematics.method.outputs import compute_outputs, Outputs
from manip_kinematics.model.description import EffortMeaning, Robot
from manip_kinematics.stream.external_loads import effort_misfit
from manip_kinematics.tools.bag.common import absolute_topic
from manip_kinematics.tools.bag.reader import find_connections, JointStateBag, open_reader
from manip_kinematics.tools.bag.writer import bag_buffer, qos_profile, RawBagWriter
from manip_kinematics.tools.common import ToolError
from manip_kinematics.wire import output_table as contract
from manip_kinematics.wire.cdr import parse_joint_state
from manip_kinematics.wire.fill_plan import FillPlan
from manip_kinematics.wire.output_table import contact_topics, external_topics, TABLE
import numpy as np
import numpy.typing as npt

IntArray = npt.NDArray[np.int64]

#: ``--effort-meaning`` choices: ``description`` keeps each joint's meaning from the description.
EFFORT_MEANING_CHOICES = ('description', *(m.value for m in EffortMeaning))


def add_effort_meaning_argument(parser: argparse.ArgumentParser) -> None:
    """Add ``--effort-meaning`` (what the bag's efforts are; docs/drives.md) to ``parser``."""
    parser.add_argument(
        '--effort-meaning', choices=EFFORT_MEANING_CHOICES, default='description',
        help="what the JointStates' efforts are: description (as its drive: blocks say; "
             'default torque), torque (N m or N), current (A, times the torque constant and '
             'gear ratio of the description), gravity_compensated (the driver subtracted the '
             'gravity torque) or none (ignored)')


def effort_meaning_option(value: str) -> EffortMeaning | None:
    """Return ``--effort-meaning``'s value as an override (``None``: the description's)."""
    return None if value == 'description' else EffortMeaning(value)


def drive_model(robot: Robot, meaning: EffortMeaning | None) -> DriveModel:
    """
    Return ``robot``'s drives with the effort ``meaning`` (``None``: the description's).

    A current without a torque constant is refused (:class:`ToolError` naming the joints).
    """
    drives = DriveModel.from_robot(robot).with_meaning(meaning)
    unknown = drives.unknown_scales()
    if unknown:
        raise ToolError('--effort-meaning current: the description gives no torque_constant '
                        f"for {', '.join(unknown)} (add drive: torque_constant and gear_ratio, "
                        'or run identify_dynamics, which estimates them)')
    return drives


def joint_torques(robot: Robot, drives: DriveModel, effort: FloatArray,
                  q: FloatArray) -> FloatArray:
    """
    Return the joint torques ``(N, n)`` the reported ``effort`` at ``q`` stands for.

    :meth:`DriveModel.joint_torque_from_effort
    <manip_kinematics.method.drive.DriveModel.joint_torque_from_effort>`: a current times
    ``sign k_t G``, a gravity-compensated effort plus the model's gravity torque ``g(q)``, NaN
    for the joints whose efforts mean nothing (``none``).
    """
    gravity = None
    if drives.needs_gravity:
        zeros = np.zeros_like(q)
        gravity = compute_outputs(robot, q, zeros, zeros).reactions.effort
    return drives.joint_torque_from_effort(effort, gravity)


def observer_torques(robot: Robot, drives: DriveModel, effort: FloatArray, q: FloatArray,
                     qd: FloatArray) -> FloatArray:
    """
    Return the momentum observer's ``tau_joint`` ``(N, n)``: the joint torques less friction.

    As the node feeds it (``stream/external_loads.py``): :func:`joint_torques` less the drive
    model's friction ``f(qd)`` and offset ``tau_0`` (the observer's dynamics hold the rigid
    body; the armature term needs ``qdd``, which the observer does without). NaN rows stay
    NaN (those samples stop the observer's joints).
    """
    zeros = np.zeros_like(qd)
    less: FloatArray = (joint_torques(robot, drives, effort, q)
                        - drives.drive_effort(qd, zeros, zeros))
    return less


#: Samples per read of the effort track.
EFFORT_CHUNK = 20_000
#: JointStates looked at for an effort array before a bag is taken to have none (the probe
#: stops at the first one with efforts).
EFFORT_PROBE = 1000


def efforts_in_bag(path: Path, topic: str, probe: int = EFFORT_PROBE) -> bool:
    """
    Whether a JointState of ``topic`` carries an effort array, among its first ``probe``.

    Messages that do not decode are passed over (``process_bag`` counts them on its own pass):
    a corrupt or effort-less first message does not decide for the whole bag. Stops at the first
    with efforts.
    """
    reader = open_reader(path)
    try:
        connections = find_connections(reader, topic, contract.JOINT_STATE_TYPE, path)
        for seen, (connection, _, raw) in enumerate(reader.messages(connections=connections)):
            if seen >= probe:
                return False
            try:
                message = parse_joint_state(bytes(raw))  # also takes a middleware's end padding
                if message is None:
                    message = reader.deserialize(bytes(raw), connection.msgtype)
                if len(message.effort) > 0:
                    return True
            except Exception:  # noqa: BLE001 - whatever the decoders raise, this one is corrupt
                continue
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


@dataclass(frozen=True)
class ChunkEstimates:
    """
    The estimates of one chunk: the samples ``rows`` ``(k,)`` that have one, and their values.

    ``wrench`` ``(k, 6)`` (force, moment; gripper axes), ``residual`` and ``drive`` ``(k, n)``
    (``joint_efforts_residual`` and ``joint_efforts_drive``).
    """

    rows: IntArray
    wrench: FloatArray
    residual: FloatArray
    drive: FloatArray


class EstimateWriter:
    """
    ``gripper/external_wrench`` and ``joint_efforts_residual`` into an open outputs bag.

    The topics are added at the first estimate, under ``namespace``; counts for the summary.
    ``drives``: the drive model and effort meaning (default: the description's). With ``bag``
    ``None`` nothing is written: :attr:`last` holds each chunk's estimates (the Parquet file's
    columns). ``kernel``: the compiled kernel of ``robot``, whose batch wrench fit
    (:meth:`~manip_kinematics.compiled.kernel.Kernel.external_wrenches`, ``wrench.c``) then
    replaces numpy's (:func:`~manip_kinematics.method.external.estimate_external_wrench`); the
    two are held equal by the tests, and :attr:`fit_path` says which ran.
    """

    def __init__(
        self, bag: RawBagWriter | None, robot: Robot, namespace: str = '/', frame_prefix: str = '',
        drives: DriveModel | None = None, kernel: Kernel | None = None,
    ) -> None:
        self.bag, self.robot = bag, robot
        self.kernel = kernel
        #: Which wrench fit runs: ``compiled`` (wrench.c) or ``numpy``.
        self.fit_path = 'compiled' if kernel is not None else 'numpy'
        self.drives = DriveModel.from_robot(robot) if drives is None else drives
        self.withheld = {'zero': 0, 'scale': 0}
        self.ignored = 0
        self.topics = external_topics(robot, frame_prefix)
        self.plan = FillPlan([r for r in TABLE if r.estimate and not r.contact], self.topics,
                             robot.dof)
        self._buffer = (bag_buffer(bag.store, self.plan, robot.joint_names)
                        if bag is not None else None)
        #: The last chunk's estimates, or ``None``.
        self.last: ChunkEstimates | None = None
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
        qdd: FloatArray | None = None,
        frames: ChainFrames | None = None,
    ) -> None:
        """
        Write the estimate of every sample with ``found`` efforts, against ``model``.

        ``model``: the outputs without a tool wrench; ``qdd``: the accelerations it used (for
        the armature; zeros when not given); ``frames``: the link frames of the samples as the
        compiled kernel computed them with ``model``
        (:meth:`~manip_kinematics.compiled.kernel.Kernel.outputs_and_frames`), else they are
        computed here (:func:`~manip_kinematics.method.external.chain_frames`).
        """
        self.last = None
        self.without_efforts += int((~found).sum())
        rows = np.flatnonzero(found)
        if rows.size == 0:
            return
        if not self.drives.reads_efforts:
            self.ignored += int(rows.size)
            return
        accelerations = np.zeros_like(qd) if qdd is None else qdd
        drive = self.drives.drive_effort(qd[rows], accelerations[rows],
                                         model.reactions.effort[rows])
        torque = joint_torques(self.robot, self.drives, efforts[rows], q[rows])
        misfit = effort_misfit(self.drives, efforts[rows], torque, drive, qd[rows])
        self.withheld['zero'] += int(misfit.zero.sum())
        self.withheld['scale'] += int(misfit.scale.sum())
        if self.kernel is not None:  # the frames and the Jacobian of each q in C, then the fit
            estimate = self.kernel.external_wrenches(q[rows], torque - drive)
        else:
            at = (chain_frames(self.robot, q[rows]) if frames is None
                  else ChainFrames(frames.link[rows], frames.gripper[rows]))
            jacobian = gripper_jacobian(self.robot, at, in_gripper_axes=True)
            estimate = estimate_external_wrench(jacobian, torque - drive)
        finite = np.isfinite(estimate.wrench).all(axis=1) & np.isfinite(
            estimate.effort_residual
        ).all(axis=1) & np.isfinite(drive).all(axis=1) & ~misfit.any
        rows, wrench, residual, drive = (
            rows[finite],
            estimate.wrench[finite],
            estimate.effort_residual[finite],
            drive[finite],
        )
        if rows.size == 0:
            return
        self.last = ChunkEstimates(rows, wrench, residual, drive)
        if self.bag is not None:
            self.write_rows(self.last, q, qd, time_ns, bag_ns)
        self.estimates += int(rows.size)
        self.damped += int((estimate.damping[finite] > 0).sum())
        self.max_condition = max(self.max_condition, float(np.max(estimate.condition[finite])))
        self.peak_force = max(self.peak_force, float(np.linalg.norm(wrench[:, :3], axis=1).max()))
        self.peak_moment = max(
            self.peak_moment, float(np.linalg.norm(wrench[:, 3:], axis=1).max())
        )

    def write_rows(self, estimates: ChunkEstimates, q: FloatArray, qd: FloatArray,
                   time_ns: IntArray, bag_ns: IntArray) -> None:
        """
        Write the messages of ``estimates`` (of the chunk's samples ``q``, ``qd``, ``time_ns``).

        Into the bag, at the bag times ``bag_ns``; the topics are added at the first call.
        """
        assert self.bag is not None and self._buffer is not None
        rows, wrench = estimates.rows, estimates.wrench
        residual, drive = estimates.residual, estimates.drive
        if not self._connections:
            qos = [qos_profile()]
            self._connections = [
                self.bag.add_topic(absolute_topic(t.name, self.namespace), t.type, qos)
                for t in self.topics
            ]
        extended = self.plan.extended(np.zeros((rows.size, 0)), {
            'external_force': wrench[:, :3], 'external_moment': wrench[:, 3:],
            'q': q[rows], 'qd': qd[rows], 'effort_residual': residual, 'drive_effort': drive})
        encoded = self._buffer.encode(extended[:, self.plan.pick], time_ns[rows])
        self.bag.write_batch(self._connections, encoded, np.asarray(bag_ns, dtype=np.int64)[rows])

    def notes(self) -> dict[str, Any]:
        return {
            'external wrench estimates': self.estimates,
            'samples without efforts for every joint': self.without_efforts,
            'samples with efforts ignored (effort_meaning none)': self.ignored,
            'estimates withheld: efforts all zero (mock hardware?)': self.withheld['zero'],
            'estimates withheld: efforts out of scale at rest (effort_meaning?)':
                self.withheld['scale'],
            'estimates damped (near a singularity)': self.damped,
            'wrench fit': ('compiled (wrench.c, batch)' if self.kernel is not None
                           else 'numpy (estimate_external_wrench)'),
            'fit condition (max)': (
                self.max_condition if math.isfinite(self.max_condition) else 'inf'
            ),
            'peak |F_ext| [N]': self.peak_force,
            'peak |M_ext| [N m]': self.peak_moment,
        }


class ContactWriter:
    """
    ``joint_external_torques``, ``gripper/contact`` and ``contact/<joint>`` into an outputs bag.

    As the node publishes them (docs/contact.md): a Bool per sample on ``gripper/contact`` and
    each ``contact/<joint>``, its bag time the sample's stamp (the recording then shows the delay
    in samples); ``joint_external_torques`` (header stamp the sample's, bag time the input's, as
    the other estimate topics) for the samples whose ``tau_ext`` ran on every joint. The topics
    are added at the first write, under ``namespace``.
    """

    def __init__(
        self, bag: RawBagWriter, robot: Robot, namespace: str = '/', frame_prefix: str = ''
    ) -> None:
        self.bag, self.robot = bag, robot
        self.topics = contact_topics(robot, frame_prefix)
        self.plan = FillPlan([r for r in TABLE if r.contact], self.topics, robot.dof)
        self._buffer = bag_buffer(bag.store, self.plan, robot.joint_names)
        self._torques = [t.row is not None and 'external_torque' in t.row.value
                         for t in self.topics]
        self._connections: list[Any] = []
        self.namespace = namespace
        self.samples = 0  # samples written (their flags)
        self.torques = 0  # of them, with joint_external_torques

    def write(
        self,
        time_ns: IntArray,
        bag_ns: IntArray,
        q: FloatArray,
        qd: FloatArray,
        external_torque: FloatArray,
        running: npt.NDArray[np.bool_],
        contact: npt.NDArray[np.bool_],
        exceeding: npt.NDArray[np.bool_],
    ) -> None:
        """
        Write ``N`` samples.

        ``external_torque`` ``(N, n)`` the observer's ``tau_ext``; ``running`` ``(N,)`` whether
        it holds for every joint (efforts measured, every joint's integral running, finite:
        else no ``joint_external_torques`` for the sample); ``contact`` ``(N,)`` and
        ``exceeding`` ``(N, n)`` the detector's (false while it calibrates).
        """
        count = len(time_ns)
        if count == 0:
            return
        if not self._connections:
            qos = [qos_profile()]
            self._connections = [
                self.bag.add_topic(absolute_topic(t.name, self.namespace), t.type, qos)
                for t in self.topics
            ]
        running = running & np.isfinite(external_torque).all(axis=1)
        torque = np.where(running[:, None], external_torque, 0.0)  # never NaN in a message
        extended = self.plan.extended(np.zeros((count, 0)), {
            'q': q, 'qd': qd, 'external_torque': torque, 'contact': contact.astype(np.float64),
            'contact_joints': exceeding.astype(np.float64)})
        encoded = self._buffer.encode(extended[:, self.plan.pick], time_ns,
                                      extended[:, self.plan.flag_pick] != 0.0)
        rows = np.flatnonzero(running)
        with_torque = [(c, e[rows]) for c, e, t in zip(self._connections, encoded, self._torques)
                       if t]
        if rows.size and with_torque:
            connections, encoded_rows = zip(*with_torque)
            self.bag.write_batch(list(connections), list(encoded_rows),
                                 np.asarray(bag_ns, dtype=np.int64)[rows])
        flags = [(c, e) for c, e, t in zip(self._connections, encoded, self._torques) if not t]
        if flags:
            connections, encoded_rows = zip(*flags)
            self.bag.write_batch(list(connections), list(encoded_rows),
                                 np.asarray(time_ns, dtype=np.int64))
        self.samples += count
        self.torques += int(rows.size)
