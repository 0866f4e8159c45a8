"""
Micro-benchmark of the node's message filling against the per-topic fill it replaced.

In the same run, with the one-sample ``compute_outputs`` for scale.

    .venv/bin/python bench/bench_messages.py [--quick] [--json F]

Rows (ur5e, all 15 topics, ``wrench_frame`` link, one sample):
- ``fill, per topic (before)``: ``outputs_finite`` and then the per-topic fill that the node used
  before (:class:`PerTopicMessages` below, a copy of it: per topic a ``set_vector`` call, a
  ``tolist`` and three attribute sets per vector);
- ``fill_finite, gathered objects``: :meth:`OutputMessages.fill_finite`, one gather, one
  ``isfinite``, one fancy index and one ``tolist`` for all the topics
  (``publish_serialized:=false``);
- ``fill_finite + payloads, serialized (deployed)``: :class:`SerializedOutputMessages`, the same
  gather scattered into the messages' CDR bytes, then each topic's bytes cut out (what the node
  publishes by default; publishing these bytes also skips rclpy's message conversion, which this
  row does not show: ``bench_callback.py`` and ``bench_live.py`` do);
- ``compute_outputs`` for one sample, for scale (every output; the base-axes wrenches are the
  intermediate the link-axes ones are rotated from, so there is nothing to skip for
  ``wrench_frame=link``).

Each figure is the median over blocks of calls, with the compared variants interleaved block by
block; ratios are within the run. The script also checks that both fills write the same numbers.
"""

from __future__ import annotations

import argparse
from collections.abc import Callable
import json
import os
from pathlib import Path
import statistics
import sys
import time
from typing import Any

from manip_kinematics.method.outputs import wrench_arrays
import numpy as np

ROOT = Path(__file__).resolve().parents[1]
ROBOT = 'ur5e'
SEED = 7
STATES = 64


class PerTopicMessages:
    """
    The fill the node used before the gather (same messages, same layout): per topic.

    A ``set_vector`` (``tolist`` and three sets) for each of its two vectors, and the header stamp.
    """

    def __init__(self, joint_names: Any, topics: Any, wrench_frame: Any) -> None:
        from manip_kinematics.ros.messages import MESSAGE_TYPES
        from manip_kinematics.wire.output_table import GRIPPER_FIELDS
        from manip_kinematics.wire.output_table import JOINT_STATE_TYPE, REACTIONS_PREFIX

        self.wrench_frame = wrench_frame
        self.slots: list[tuple[Any, ...]] = (
            []
        )  # (topic name, message, linear, angular, header, joint)
        reaction_index = {REACTIONS_PREFIX + name: i for i, name in enumerate(joint_names)}
        for topic in topics:
            message = MESSAGE_TYPES[topic.type]()
            header = getattr(message, 'header', None)
            if header is not None:
                header.frame_id = topic.frame_id or ''
            if topic.name in GRIPPER_FIELDS:
                body = (
                    getattr(message, 'twist', None) or getattr(message, 'accel', None) or message
                )
                self.slots.append((topic.name, message, body.linear, body.angular, header, -1))
            elif topic.name in reaction_index:
                w = message.wrench
                self.slots.append(
                    (topic.name, message, w.force, w.torque, header, reaction_index[topic.name])
                )
            elif topic.type == JOINT_STATE_TYPE:
                message.name = list(joint_names)
                self.slots.append((topic.name, message, None, None, header, -1))

    def fill(self, outputs: Any, stamp: Any, q: Any, qd: Any, sample: int = 0) -> None:
        from manip_kinematics.ros.messages import set_vector
        from manip_kinematics.method.outputs import wrench_arrays
        from manip_kinematics.wire.output_table import GRIPPER_FIELDS

        g = outputs.gripper
        force, moment = wrench_arrays(outputs, self.wrench_frame)
        force, moment = force[sample], moment[sample]
        for name, message, linear, angular, header, joint in self.slots:
            if header is not None:
                header.stamp = stamp
            if joint >= 0:
                set_vector(linear, force[joint])
                set_vector(angular, moment[joint])
            elif linear is not None:
                lin, ang = GRIPPER_FIELDS[name]
                set_vector(linear, getattr(g, lin)[sample])
                set_vector(angular, getattr(g, ang)[sample])
            else:
                message.position = q.tolist()
                message.velocity = qd.tolist()
                message.effort = outputs.reactions.effort[sample].tolist()


def outputs_finite(outputs: Any, wrench_frame: Any) -> bool:
    """Check as the node did before the gather: one ``isfinite`` over every output."""
    g = outputs.gripper
    force, moment = wrench_arrays(outputs, wrench_frame)
    arrays = (
        g.velocity,
        g.acceleration,
        g.omega,
        g.epsilon,
        g.velocity_local,
        g.acceleration_local,
        g.omega_local,
        g.epsilon_local,
        force,
        moment,
        outputs.reactions.effort,
    )
    return bool(np.isfinite(np.concatenate([a.ravel() for a in arrays])).all())


def _flatten(message: Any) -> list[float]:
    """Every float field of a message, depth first (to compare two fills)."""
    out: list[float] = []
    for name in message.get_fields_and_field_types():
        value = getattr(message, name)
        if isinstance(value, float):
            out.append(value)
        elif hasattr(value, 'get_fields_and_field_types'):
            out += _flatten(value)
        elif not isinstance(value, (str, int)):
            out += [v for v in value if isinstance(v, float)]
    return out


def _block_median(
    variants: dict[str, Callable[[int], None]], blocks: int, calls: int
) -> dict[str, float]:
    """
    µs per call of each variant: median over ``blocks`` blocks of ``calls`` calls.

    Variants interleaved.
    """
    times: dict[str, list[float]] = {name: [] for name in variants}
    for _ in range(blocks):
        for name, run in variants.items():
            start = time.perf_counter()
            for k in range(calls):
                run(k)
            times[name].append((time.perf_counter() - start) / calls * 1e6)
    return {name: statistics.median(t) for name, t in times.items()}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--quick', action='store_true')
    parser.add_argument('--json', type=Path)
    args = parser.parse_args(argv)
    from builtin_interfaces.msg import Time

    from manip_kinematics.model.description import load_description
    from manip_kinematics.ros.messages import OutputMessages, SerializedOutputMessages
    from manip_kinematics.method.outputs import WrenchFrame, compute_outputs, make_workspace
    from manip_kinematics.wire.output_table import output_topics

    robot = load_description(ROBOT)
    frame = WrenchFrame.LINK
    topics = output_topics(robot, frame)
    rng = np.random.default_rng(SEED)
    states = [tuple(rng.uniform(-1.0, 1.0, robot.dof) for _ in range(3)) for _ in range(STATES)]
    outputs = [compute_outputs(robot, q, qd, qdd) for q, qd, qdd in states]
    stamp = Time(sec=1, nanosec=2)
    before = PerTopicMessages(robot.joint_names, topics, frame)
    now = OutputMessages(robot.joint_names, topics, frame)
    serialized = SerializedOutputMessages(robot.joint_names, topics, frame)
    assert [bytes(p) for p in serialized.payloads()]  # built from rclpy's serialization

    # same numbers in every message
    before.fill(outputs[3], stamp, states[3][0], states[3][1])
    assert now.fill_finite(outputs[3], stamp, states[3][0], states[3][1])
    for (_, old), (_, new) in zip([(s[0], s[1]) for s in before.slots], now.messages()):
        assert _flatten(old) == _flatten(new), 'fills differ'

    def fill_before(k: int) -> None:
        o = outputs[k % STATES]
        if outputs_finite(o, frame):
            before.fill(o, stamp, states[k % STATES][0], states[k % STATES][1])

    def fill_now(k: int) -> None:
        now.fill_finite(outputs[k % STATES], stamp, states[k % STATES][0], states[k % STATES][1])

    def fill_serialized(k: int) -> None:
        serialized.fill_finite(
            outputs[k % STATES], stamp, states[k % STATES][0], states[k % STATES][1]
        )
        serialized.payloads()

    blocks, calls = (5, 500) if args.quick else (9, 2000)
    print(f'# message fill and one-sample compute_outputs, {ROBOT}, {len(topics)} topics  '
          f"{time.strftime('%Y-%m-%d %H:%M %Z')}")
    print('load average before: %.2f %.2f %.2f' % os.getloadavg())
    fills = _block_median(
        {
            'fill, per topic (before)': fill_before,
            'fill_finite, gathered objects': fill_now,
            'fill_finite + payloads, serialized (deployed)': fill_serialized,
        },
        blocks,
        calls,
    )

    workspace = make_workspace(robot)  # as the node keeps one
    computes: dict[str, Callable[[int], None]] = {
        'compute_outputs, all outputs': lambda k: compute_outputs(workspace, *states[k % STATES]),
    }
    compute = _block_median(computes, blocks, calls // 2)

    print('\n| step | µs per input | ratio to the first row of its group |\n|---|---|---|')
    results = {}
    for group in (fills, compute):
        first = next(iter(group.values()))
        for name, value in group.items():
            print(f'| {name} | {value:.1f} | {value / first:.2f} |')
            results[name] = value
    print('\nload average after: %.2f %.2f %.2f' % os.getloadavg())
    if args.json:
        args.json.write_text(json.dumps(results, indent=2))
    return 0


if __name__ == '__main__':
    sys.exit(main())
