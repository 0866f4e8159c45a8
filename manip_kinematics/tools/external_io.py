"""
Loads from outside the arm in the offline tools (issue 14).

A tool wrench for ``process_bag`` and ``trajectory_loads``, and the external wrench estimate
that ``process_bag`` writes when the bag has efforts. The rules are the node's
(:mod:`manip_kinematics.stream.external_loads`, docs/external_loads.md).

- **A constant tool wrench** (``--tool-wrench FX FY FZ TX TY TZ``, in ``--tool-wrench-frame``,
  default the gripper frame, with ``--tool-wrench-convention``) acts on every sample.
- **A WrenchStamped topic of the bag** (``process_bag --tool-wrench-topic /tool_wrench``): each
  JointState sample uses the newest wrench stamped at or before it, at most
  ``--tool-wrench-max-age`` older (the node's ``max_age`` rule), read in bag order alongside the
  samples: a sample chooses among the wrenches recorded before it (bag time), as the node
  receives them, through the node's :class:`ToolWrenchBuffer`, so both make the same choice for
  every sample. Unknown frames, non-finite or absurd components and wrenches stamped more than
  the max age after a sample are refused and counted, as the node counts them.
- **The estimate**: where a JointState carries a finite effort for every joint (read by
  :mod:`manip_kinematics.tools.external_estimate` in step with the samples, matched by
  stamp), ``gripper/external_wrench`` and ``joint_efforts_residual`` go into the outputs bag,
  against the model without the tool wrench, as the node publishes them. A bag without an
  effort array in its first ``EFFORT_PROBE`` JointStates is not read a second time.
"""

from __future__ import annotations

import argparse
from dataclasses import dataclass
import math
from pathlib import Path
from typing import Any

from manip_kinematics.arrays import FloatArray
from manip_kinematics.compiled.kernel import Kernel
from manip_kinematics.errors import Problem
from manip_kinematics.method.external import (
    chain_frames,
    ChainFrames,
    frame_names,
    with_external_wrench,
    wrench_at_gripper,
    WrenchConvention,
)
from manip_kinematics.method.outputs import Outputs
from manip_kinematics.model.description import EffortMeaning, Robot
from manip_kinematics.stream.external_loads import (
    LONGEST_DURATION_S,
    parse_wrench_stamped,
    REFUSAL_REASONS,
    ToolWrenchBuffer,
    UNUSED_REASONS,
)
from manip_kinematics.tools.bag.common import absolute_topic, BagError
from manip_kinematics.tools.bag.reader import find_connections, open_reader
from manip_kinematics.tools.bag.writer import RawBagWriter
from manip_kinematics.tools.common import option_problem, ToolError
from manip_kinematics.tools.external_estimate import (
    ChunkEstimates,
    drive_model,
    EFFORT_PROBE,
    efforts_in_bag,
    EffortTrack,
    EstimateWriter,
)
from manip_kinematics.wire import output_table as contract
import numpy as np
import numpy.typing as npt

IntArray = npt.NDArray[np.int64]

DEFAULT_MAX_AGE_S = 0.1  # the node's max_age default
#: Components above this are refused (N or N m), the node's default limits.max_abs_effort.
MAX_ABS_WRENCH = 1e7


# --- arguments ---------------------------------------------------------------------------------


def add_tool_wrench_arguments(parser: argparse.ArgumentParser, topic: bool) -> None:
    """Add the ``--tool-wrench*`` options (with ``--tool-wrench-topic`` when ``topic``)."""
    group = parser.add_argument_group('tool wrench (docs/external_loads.md)')
    group.add_argument(
        '--tool-wrench',
        type=float,
        nargs=6,
        metavar=('FX', 'FY', 'FZ', 'TX', 'TY', 'TZ'),
        help='a constant wrench on the gripper (N, N m) in --tool-wrench-frame axes, '
        "moment about that frame's origin",
    )
    group.add_argument(
        '--tool-wrench-frame',
        default=None,
        help='frame of --tool-wrench: the base, a link of the chain or the gripper '
        'frame (default the gripper frame)',
    )
    group.add_argument(
        '--tool-wrench-convention',
        choices=[c.value for c in WrenchConvention],
        default=WrenchConvention.ON_GRIPPER.value,
        help="on_gripper: the environment's wrench on the gripper (default); "
        "by_gripper: the gripper's wrench on the environment",
    )
    if topic:
        group.add_argument(
            '--tool-wrench-topic',
            default=None,
            help='a geometry_msgs/WrenchStamped topic of the bag instead of a constant',
        )
        group.add_argument(
            '--tool-wrench-max-age',
            type=float,
            default=DEFAULT_MAX_AGE_S,
            help='s; a sample uses the newest wrench at or before its stamp at most '
            f'this much older (default {DEFAULT_MAX_AGE_S})',
        )
        group.add_argument(
            '--tool-wrench-frame-prefix',
            default='',
            help="prefix of the wrench topic's frame ids (the node's frame_prefix)",
        )


@dataclass(frozen=True)
class ToolWrenchOptions:
    """A constant tool wrench (``values`` in ``frame``) or a bag ``topic``, and the rules."""

    values: tuple[float, ...] | None = None
    frame: str | None = None
    convention: WrenchConvention = WrenchConvention.ON_GRIPPER
    topic: str | None = None
    max_age_s: float = DEFAULT_MAX_AGE_S
    frame_prefix: str = ''

    @staticmethod
    def from_args(args: argparse.Namespace) -> ToolWrenchOptions | None:
        """Return the options the command line gave, ``None`` when it gave no tool wrench."""
        values = getattr(args, 'tool_wrench', None)
        topic = getattr(args, 'tool_wrench_topic', None)
        if values is not None and topic is not None:
            raise ToolError('give --tool-wrench or --tool-wrench-topic, not both')
        if values is None and args.tool_wrench_frame is not None:
            raise ToolError(
                '--tool-wrench-frame needs --tool-wrench'
                + (' (a --tool-wrench-topic message names its frame in its frame_id)'
                   if topic is not None else '')
            )
        if values is None and topic is None:
            return None
        return ToolWrenchOptions(
            None if values is None else tuple(float(v) for v in values),
            args.tool_wrench_frame,
            WrenchConvention(args.tool_wrench_convention),
            topic,
            float(getattr(args, 'tool_wrench_max_age', DEFAULT_MAX_AGE_S)),
            str(getattr(args, 'tool_wrench_frame_prefix', '')),
        )

    def describe(self, robot: Robot) -> str:
        """One line for a summary."""
        if self.values is None:
            return f'topic {self.topic} ({self.convention.value}, max age {self.max_age_s:g} s)'
        frame = self.frame if self.frame is not None else robot.gripper.name
        return f'{list(self.values)} in {frame} ({self.convention.value})'

    def problems(self, robot: Robot) -> list[Problem]:
        """Return what is wrong with these options for ``robot``, each under its option."""
        found = []
        if self.topic is not None and not self.topic.strip('/ '):
            found.append(Problem('tool_wrench_topic',
                                 f'{self.topic!r} names no topic (give one such as /tool_wrench)'))
        if self.values is not None:
            if not all(math.isfinite(v) for v in self.values):
                found.append(Problem('tool_wrench',
                                     f'must be 6 finite numbers, got {list(self.values)}'))
            elif max(abs(v) for v in self.values) > MAX_ABS_WRENCH:
                found.append(Problem('tool_wrench', f'has a component above {MAX_ABS_WRENCH:g}'))
            frame = self.frame if self.frame is not None else robot.gripper.name
            if frame not in frame_names(robot):
                found.append(Problem(
                    'tool_wrench_frame', f'names an unknown frame {frame!r}: one of '
                    + ', '.join(map(repr, frame_names(robot)))))
        if not 0 < self.max_age_s <= LONGEST_DURATION_S:  # also NaN
            found.append(Problem('tool_wrench_max_age',
                                 f'must be a number of seconds in (0, {LONGEST_DURATION_S:g}], '
                                 f'got {self.max_age_s}'))
        return found


def constant_tool_wrench(
    robot: Robot, outputs: Outputs, q: FloatArray, options: ToolWrenchOptions,
    frames: ChainFrames | None = None,
) -> Outputs:
    """
    Return ``outputs`` of the samples ``q`` with the constant tool wrench of ``options``.

    ``frames``: the samples' link frames when the compiled kernel computed them, else they are
    computed here (:func:`~manip_kinematics.method.external.chain_frames`).
    """
    assert options.values is not None
    frames = chain_frames(robot, q) if frames is None else frames
    frame = options.frame if options.frame is not None else robot.gripper.name
    external = wrench_at_gripper(
        robot, frames, np.array(options.values), frame, options.convention
    )
    return Outputs(
        outputs.gripper, with_external_wrench(robot, outputs.reactions, frames, external)
    )


# --- a wrench topic of the bag -----------------------------------------------------------------


class BagToolWrench:
    """
    The WrenchStamped of one topic, read in bag order in step with the samples.

    Each sample uses the wrench the node would (:class:`ToolWrenchBuffer`). Use as a context
    manager.
    """

    def __init__(self, path: Path, robot: Robot, options: ToolWrenchOptions) -> None:
        assert options.topic is not None
        self.robot, self.options = robot, options
        self.buffer = ToolWrenchBuffer(
            robot, round(options.max_age_s * 1e9), MAX_ABS_WRENCH, options.frame_prefix
        )
        self._reader = open_reader(path)
        try:
            connections = find_connections(
                self._reader, options.topic, contract.WRENCH_STAMPED_TYPE, path
            )
        except BaseException:
            self._reader.close()
            raise
        self.topic = absolute_topic(options.topic)
        self._messages = self._reader.messages(connections=connections)
        self._pending: tuple[int, int, str, FloatArray] | None = None
        self._done = False
        self.path = path

    def __enter__(self) -> BagToolWrench:
        return self

    def __exit__(self, *exc: object) -> None:
        self._reader.close()

    def _next(self) -> tuple[int, int, str, FloatArray] | None:
        """
        Return the next wrench of the topic in bag order: bag time, stamp, frame id, values.

        A zero stamp takes the bag time.
        """
        while not self._done:
            try:
                item = next(self._messages, None)
            except Exception as error:
                raise BagError(
                    f'cannot read {self.topic} in bag {str(self.path)!r}: {error}'
                ) from None
            if item is None:
                self._done = True
                return None
            connection, timestamp, raw = item
            try:
                fields = parse_wrench_stamped(bytes(raw))  # the node's reader; rosbags otherwise
                if fields is None:
                    message = self._reader.deserialize(bytes(raw), connection.msgtype)
                    w, stamp_of = message.wrench, message.header.stamp
                    fields = (
                        int(stamp_of.sec),
                        int(stamp_of.nanosec),
                        str(message.header.frame_id),
                        np.array(
                            [w.force.x, w.force.y, w.force.z, w.torque.x, w.torque.y, w.torque.z],
                            dtype=np.float64,
                        ),
                    )
            except Exception as error:  # noqa: BLE001 - counted like the node's undecodable
                self.buffer.refuse('undecodable', str(error).splitlines()[0] if str(error) else '')
                continue
            sec, nanosec, frame_id, values = fields
            stamp = sec * 1_000_000_000 + nanosec
            return int(timestamp), (stamp if stamp != 0 else int(timestamp)), frame_id, values
        return None

    def apply(
        self, outputs: Outputs, q: FloatArray, time_ns: IntArray, bag_ns: IntArray,
        frames: ChainFrames | None = None,
    ) -> Outputs:
        """
        Return ``outputs`` of samples ``q`` at ``time_ns`` with their wrenches.

        ``frames``: the samples' link frames when the compiled kernel computed them.

        The node's order: every wrench the bag holds before a sample (bag times ``bag_ns``,
        increasing; a wrench at the same bag time counts as before) is offered to the buffer
        before that sample chooses, whatever its stamp.
        """
        chosen: list[Any] = []
        for stamp, arrival in zip(time_ns.tolist(), bag_ns.tolist()):
            while True:
                if self._pending is None:
                    self._pending = self._next()
                if self._pending is None or self._pending[0] > arrival:
                    break
                self.buffer.offer(*self._pending[1:])
                self._pending = None
            chosen.append(self.buffer.select(stamp))
        used = [k for k, w in enumerate(chosen) if w is not None]
        if not used:
            return outputs
        frames = chain_frames(self.robot, q) if frames is None else frames
        external = np.zeros((len(chosen), 6))
        for frame in {chosen[k].frame for k in used}:
            rows = np.array([k for k in used if chosen[k].frame == frame], dtype=np.intp)
            part = ChainFrames(frames.link[rows], frames.gripper[rows])
            values = np.array([chosen[k].values for k in rows])
            external[rows] = wrench_at_gripper(
                self.robot, part, values, frame, self.options.convention
            )
        return Outputs(
            outputs.gripper, with_external_wrench(self.robot, outputs.reactions, frames, external)
        )

    def notes(self) -> dict[str, Any]:
        b = self.buffer
        return {
            'tool wrench topic': self.topic,
            'tool wrench messages': b.received,
            'tool wrench evicted (history full)': b.evicted,
            'samples with a tool wrench': b.used,
            'samples without a tool wrench': {r: b.unused[r] for r in UNUSED_REASONS},
            'tool wrench refused': {r: b.refused[r] for r in REFUSAL_REASONS},
            'tool wrench last refusal': b.last_refusal or 'none',
        }


class OfflineExternal:
    """
    Everything ``process_bag`` does for the loads from outside the arm, per chunk.

    :meth:`apply` returns the outputs with the tool wrench and writes the estimate (into
    ``bag``; ``None``: only into :attr:`last_estimate`). ``kernel``: the compiled kernel of
    ``robot``, for the estimate's batch wrench fit (:class:`EstimateWriter`); ``None``: numpy's.
    """

    def __init__(
        self,
        path: Path,
        topic: str,
        robot: Robot,
        description: str,
        options: ToolWrenchOptions | None,
        bag: RawBagWriter | None,
        frame_prefix: str = '',
        effort_meaning: EffortMeaning | None = None,
        efforts_in_samples: bool = False,
        kernel: Kernel | None = None,
    ) -> None:
        self.robot, self.options = robot, options
        problems = options.problems(robot) if options is not None else []
        if problems:
            raise ToolError('; '.join(map(option_problem, problems)))
        self.tool = BagToolWrench(path, robot, options) if options and options.topic else None
        has_efforts = efforts_in_bag(path, topic)
        # the samples' own efforts (one read pass), or a second reader matched by stamp
        self.efforts = (EffortTrack(path, topic, robot, description)
                        if has_efforts and not efforts_in_samples else None)
        self.writer = (EstimateWriter(bag, robot, frame_prefix=frame_prefix,
                                      drives=drive_model(robot, effort_meaning),
                                      kernel=kernel)
                       if has_efforts else None)

    def __enter__(self) -> OfflineExternal:
        return self

    def __exit__(self, *exc: object) -> None:
        for part in (self.tool, self.efforts):
            if part is not None:
                part.__exit__(None, None, None)

    @property
    def changes_outputs(self) -> bool:
        """Whether :meth:`apply` may change the outputs (a tool wrench is given)."""
        return self.options is not None

    def apply(
        self, model: Outputs, q: FloatArray, qd: FloatArray, time_ns: IntArray, bag_ns: IntArray,
        qdd: FloatArray | None = None,
        measured: FloatArray | None = None,
        frames: ChainFrames | None = None,
    ) -> Outputs:
        """
        Return the outputs to write for one chunk (``model``: without a tool wrench).

        Writes the chunk's estimates (``qdd``: the accelerations of ``model``, for the drives'
        armature), from ``measured`` (the samples' efforts, NaN where not
        measured: made with ``efforts_in_samples``) or from the second reader. ``frames``: the
        link frames the compiled kernel computed with ``model``
        (:meth:`~manip_kinematics.compiled.kernel.Kernel.outputs_and_frames`); without them the
        estimate and the tool wrench compute them in numpy.
        """
        if self.writer is not None and len(time_ns):
            if self.efforts is not None:
                found, efforts = self.efforts.lookup(time_ns)
            elif measured is not None:
                found = np.asarray(np.isfinite(measured).all(axis=1), dtype=np.bool_)
                efforts = np.where(found[:, None], measured, 0.0)
            else:
                found, efforts = np.zeros(len(time_ns), dtype=bool), np.zeros(q.shape)
            self.writer.write(model, q, qd, found, efforts, time_ns, bag_ns, qdd, frames)
        if self.options is None:
            return model
        if self.tool is not None:
            return self.tool.apply(model, q, time_ns, bag_ns, frames)
        return constant_tool_wrench(self.robot, model, q, self.options, frames)

    @property
    def last_estimate(self) -> ChunkEstimates | None:
        """Return the last chunk's estimates, or ``None``."""
        return self.writer.last if self.writer is not None else None

    @property
    def estimates(self) -> bool:
        """Whether the recording has efforts, so that estimates are made."""
        return self.writer is not None

    def notes(self) -> dict[str, Any]:
        notes: dict[str, Any] = {}
        o = self.options
        if o is not None and o.values is not None:
            notes['tool wrench (constant)'] = o.describe(self.robot)
        if self.tool is not None:
            notes.update(self.tool.notes())
        if self.writer is not None:
            notes.update(self.writer.notes())
        else:
            notes['external wrench estimates'] = (
                f'none (no effort array in the first {EFFORT_PROBE} JointStates)')
        return notes
