"""
In-process cost of the loads from outside the arm (issue 14) per input.

Against the same node with them switched off, in one run.

    .venv/bin/python bench/bench_external.py [--quick] [--json F]

Like ``bench_callback.py``: the node's joint_states callback is called directly with real
serialized ``sensor_msgs/JointState`` messages (ur5e, positions and velocities, 1 kHz stamps
with jitter), nobody subscribed to the outputs. Targets, interleaved block by block:

- ``off``: ``publish_external_wrench`` and ``publish_effort_residual`` false, no tool wrench
  (nothing external is done: the node as before issue 14);
- ``default, no efforts``: the default parameters on inputs without efforts (what every
  existing user runs: the estimate is on, but there is nothing to estimate from);
- ``efforts``: inputs with a finite effort for every joint: the estimate and its two topics;
- ``tool_wrench``: ``tool_wrench.enabled`` with a fresh wrench (gripper frame) before every
  input, no efforts; the row includes the tool_wrench callback;
- ``tool_wrench + efforts``: both.

Rows: µs per input (median over blocks) and the difference to ``off``; then the tool_wrench
callback alone, µs per message.
"""

from __future__ import annotations

import argparse
import json
import os
from pathlib import Path
import statistics
import sys
import time
from typing import Any

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / 'bench'))

from bench_callback import ROBOT, stamped_joint_states  # noqa: E402


def joint_states(
    names: list[str], count: int, start_ns: int, efforts: bool
) -> tuple[list[bytes], list[int]]:
    """Return serialized JointStates of a smooth motion and their stamps; efforts if asked."""
    effort = (10.0, -20.0, 5.0, 1.0, 0.5, 0.2) if efforts else ()
    return stamped_joint_states(names, count, start_ns, effort)


def wrench_bytes(stamp_ns: int, frame: str) -> bytes:
    from geometry_msgs.msg import WrenchStamped
    from rclpy.serialization import serialize_message

    message = WrenchStamped()
    message.header.stamp.sec, message.header.stamp.nanosec = divmod(
        stamp_ns - 200_000, 1_000_000_000
    )
    message.header.frame_id = frame
    message.wrench.force.z = -10.0
    message.wrench.torque.x = 0.5
    return bytes(serialize_message(message))


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--quick', action='store_true')
    parser.add_argument('--json', type=Path)
    args = parser.parse_args(argv)
    import rclpy
    from rclpy.parameter import Parameter

    from manip_kinematics.ros.node import KinematicsNode

    blocks, calls = (5, 300) if args.quick else (9, 1200)
    context = rclpy.Context()
    rclpy.init(context=context)
    base = [Parameter('description', value=ROBOT), Parameter('diagnostics_period', value=0.0)]
    off = [
        Parameter('publish_external_wrench', value=False),
        Parameter('publish_effort_residual', value=False),
    ]
    tool = [Parameter('tool_wrench.enabled', value=True)]
    targets: dict[str, tuple[list[Any], bool, bool]] = {
        'off': (off, False, False),
        'default, no efforts': ([], False, False),
        'efforts': ([], True, False),
        'tool_wrench': (tool, False, True),
        'tool_wrench + efforts': (tool, True, True),
    }
    nodes: dict[str, Any] = {}
    times: dict[str, list[float]] = {name: [] for name in targets}
    wrench_times: list[float] = []
    warm_up = 200
    total = warm_up + blocks * calls
    try:
        start_ns = time.time_ns()
        inputs = {}
        for name, (extra, efforts, with_tool) in targets.items():
            node = KinematicsNode(context=context, parameter_overrides=base + extra)
            nodes[name] = node
            messages, stamps = joint_states(list(node.robot.joint_names), total, start_ns, efforts)
            wrenches = (
                [wrench_bytes(s, node.robot.gripper.name) for s in stamps] if with_tool else None
            )
            inputs[name] = (messages, wrenches)
            for k in range(warm_up):
                if wrenches is not None:
                    node.external._on_tool_wrench(wrenches[k])
                node._on_joint_state(messages[k])
        for block in range(blocks):
            window = slice(warm_up + block * calls, warm_up + (block + 1) * calls)
            for name, node in nodes.items():
                messages, wrenches = inputs[name]
                batch = messages[window]
                if wrenches is None:
                    started = time.perf_counter()
                    for message in batch:
                        node._on_joint_state(message)
                else:
                    tool_batch = wrenches[window]
                    on_wrench = node.external._on_tool_wrench
                    started = time.perf_counter()
                    for wrench, message in zip(tool_batch, batch):
                        on_wrench(wrench)
                        node._on_joint_state(message)
                times[name].append((time.perf_counter() - started) / calls * 1e6)
            on_wrench = nodes['tool_wrench'].external._on_tool_wrench
            sample = inputs['tool_wrench'][1][window]
            started = time.perf_counter()
            for wrench in sample:
                on_wrench(wrench)
            wrench_times.append((time.perf_counter() - started) / calls * 1e6)
        checks = {
            name: (
                node.external.loads.fit.estimates if node.external else 0,
                node.external.tool.used if node.external and node.external.tool else 0,
                node.stream_stats().processed,
            )
            for name, node in nodes.items()
        }
    finally:
        for node in nodes.values():
            node.destroy_node()
        rclpy.try_shutdown(context=context)

    median = {name: statistics.median(v) for name, v in times.items()}
    when = time.strftime('%Y-%m-%d %H:%M %Z')
    print(f'# loads from outside the arm, per input, in process, {ROBOT}  {when}')
    print('load average: %.2f %.2f %.2f' % os.getloadavg())
    print('\n| target | µs per input | minus `off` | estimates | samples with a tool wrench |')
    print('|---|---|---|---|---|')
    for name, value in median.items():
        estimates, used, _ = checks[name]
        print(f"| {name} | {value:.1f} | {value - median['off']:+.1f} | {estimates} | {used} |")
    print(f'\ntool_wrench callback alone: {statistics.median(wrench_times):.1f} µs per message')
    if args.json:
        args.json.write_text(
            json.dumps(
                {
                    'us_per_input': median,
                    'tool_wrench_callback_us': statistics.median(wrench_times),
                },
                indent=2,
            )
        )
    return 0


if __name__ == '__main__':
    sys.exit(main())
