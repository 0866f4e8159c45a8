"""
In-process cost of one input: the node's joint_states callback against the null relay's.

In the same run, with where the node's extra time goes.

    .venv/bin/python bench/bench_callback.py [--quick] [--json F]

Both targets live in one process and one rclpy context, with nobody subscribed to their outputs
(rclpy still converts and hands every message to the middleware). Their callbacks are called
directly with real serialized ``sensor_msgs/JointState`` messages (ur5e, positions and
velocities, serialized by rclpy as their raw subscriptions receive them, 1 kHz stamps with 20 %
jitter), so the figure is the callback's own CPU time
without the executor, the DDS receive path or scheduling: the part of the live cost that this
package controls. ``bench_live.py`` measures the whole path across processes.

Rows: µs per input, median over blocks with the two targets interleaved block by block, and the
node / relay ratio; then the node's callback split by cProfile into the stream (validation,
merge, estimation), ``compute_outputs``, the message fill and the publishing, or, on the
compiled fast path (``kernel.StreamFastPath``: checks, fits, kernel and output bytes in one C
call), that call and the publishing (profiler overhead inflates all of them; read the shares).
``--no-fast-path`` turns the fast path off: the phase-1 path, for a before/after in one build.
"""

from __future__ import annotations

import argparse
import array
import cProfile
import json
import os
from pathlib import Path
import pstats
import statistics
import sys
import time
from typing import Any

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / 'bench'))

ROBOT = 'ur5e'
RATE_HZ = 1000.0
JITTER = 0.2  # fraction of the period, uniform +-
SEED = 11
#: The node's callback split: (row, function name as cProfile reports it, file suffix).
STAGES = (
    ('compiled fast path: StreamFastPath.push', "<method 'push' of "
     "'manip_kinematics.compiled._kernel.StreamFastPath' objects>", '~'),
    ('stream: JointStream.push', 'push', 'joint_stream.py'),
    ('compute_outputs', 'compute_outputs', 'outputs.py'),
    ('compiled kernel (LiveOutputs)', '__call__', 'kernel.py'),
    ('message fill', 'fill_finite', 'messages.py'),
    ('publish (all topics)', 'publish', 'publisher.py'),
)


def joint_states(names: list[str], count: int, start_ns: int) -> list[Any]:
    """
    Return ``count`` serialized JointState messages of a smooth motion.

    Serialized as the raw subscriptions receive them; stamps at RATE_HZ with jitter.
    """
    return stamped_joint_states(names, count, start_ns)[0]


def stamped_joint_states(
    names: list[str], count: int, start_ns: int, effort: tuple[float, ...] = ()
) -> tuple[list[bytes], list[int]]:
    """Return :func:`joint_states`' messages and their stamps (ns); ``effort`` in every one."""
    from rclpy.serialization import serialize_message
    from sensor_msgs.msg import JointState

    rng = np.random.default_rng(SEED)
    period_ns = 1e9 / RATE_HZ
    stamps = start_ns + np.round(
        np.cumsum(period_ns * (1.0 + rng.uniform(-JITTER, JITTER, count)))
    ).astype(np.int64)
    t = (stamps - start_ns) * 1e-9
    frequency = 0.5 + np.arange(len(names)) * 0.1
    q = np.sin(t[:, None] * frequency)
    qd = frequency * np.cos(t[:, None] * frequency)
    messages = []
    for k in range(count):
        message = JointState(name=list(names))
        message.header.stamp.sec, message.header.stamp.nanosec = divmod(
            int(stamps[k]), 1_000_000_000
        )
        message.position = array.array('d', q[k].tolist())
        message.velocity = array.array('d', qd[k].tolist())
        message.effort = array.array('d', effort)
        messages.append(bytes(serialize_message(message)))
    return messages, stamps.tolist()


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--quick', action='store_true')
    parser.add_argument('--json', type=Path)
    parser.add_argument('--compute-path', default='auto', choices=('auto', 'numpy', 'compiled'),
                        help="the node's compute_path parameter")
    parser.add_argument('--no-fast-path', action='store_true',
                        help='turn the compiled per-input fast path off (every input through '
                             'JointStream.push, the kernel and fill_finite: phase 1)')
    args = parser.parse_args(argv)
    import rclpy
    from rclpy.parameter import Parameter

    from manip_kinematics.ros.node import KinematicsNode
    from null_relay import NullRelay

    blocks, calls = (5, 400) if args.quick else (9, 1500)
    context = rclpy.Context()
    rclpy.init(context=context)
    nodes: list[Any] = []
    try:
        overrides = [
            Parameter('description', value=ROBOT), Parameter('diagnostics_period', value=0.0)
        ]
        node = KinematicsNode(context=context, parameter_overrides=overrides + [
            Parameter('compute_path', value=args.compute_path)])
        nodes.append(node)
        if args.no_fast_path:
            node._live.fast_path = None
        relay = NullRelay(context=context, parameter_overrides=overrides[:1])
        nodes.append(relay)
        warm_up = 200
        messages = joint_states(
            list(node.robot.joint_names), warm_up + (blocks + 1) * calls, time.time_ns()
        )
        for message in messages[:warm_up]:
            node._on_joint_state(message)
        stream = iter(messages[warm_up:])
        times: dict[str, list[float]] = {'relay callback': [], 'node callback': []}
        for _ in range(blocks):
            start = time.perf_counter()
            for k in range(calls):
                relay._on_joint_state(messages[k])
            times['relay callback'].append((time.perf_counter() - start) / calls * 1e6)
            batch = [next(stream) for _ in range(calls)]
            start = time.perf_counter()
            for message in batch:
                node._on_joint_state(message)
            times['node callback'].append((time.perf_counter() - start) / calls * 1e6)
        published = node.diagnostic_values()
        profile = cProfile.Profile()
        batch = [next(stream) for _ in range(calls)]
        profile.enable()
        for message in batch:
            node._on_joint_state(message)
        profile.disable()
    finally:
        for target in nodes:
            target.destroy_node()
        rclpy.try_shutdown(context=context)

    median = {name: statistics.median(values) for name, values in times.items()}
    relay_us, node_us = median['relay callback'], median['node callback']
    print(f'# one input, in process: node callback vs null relay, {ROBOT}, '
          f'{len(node.published_topics)} topics  '
          f"{time.strftime('%Y-%m-%d %H:%M %Z')}")
    print('load average: %.2f %.2f %.2f' % os.getloadavg())
    counts = dict(published)
    fast = 'off' if node._live.fast_path is None else f'took {node._live.fast_path.taken}'
    print(f"(node: {counts['messages processed']} inputs processed, "
          f"{counts['outputs published']} output sets published; fast path {fast})")
    print('\n| target | µs per input | ratio to the relay |\n|---|---|---|')
    print(f'| null relay | {relay_us:.1f} | 1.00 |')
    print(f'| node | {node_us:.1f} | {node_us / relay_us:.2f} |')

    stats = pstats.Stats(profile)
    total = sum(entry[3] for key, entry in stats.stats.items()  # type: ignore[attr-defined]
                if key[2] == '_on_joint_state')
    print(f'\nnode callback under cProfile: {total / calls * 1e6:.1f} µs per input\n')
    print('| stage | µs per input (cProfile) | share |\n|---|---|---|')
    stages = {}
    for row, function, suffix in STAGES:
        spent = sum(entry[3] for key, entry in stats.stats.items()  # type: ignore[attr-defined]
                    if key[2] == function and key[0].endswith(suffix))
        stages[row] = spent / calls * 1e6
        print(f'| {row} | {stages[row]:.1f} | {spent / total:.0%} |')
    other = total / calls * 1e6 - sum(stages.values())
    print(f'| rest of the callback | {other:.1f} | {other / (total / calls * 1e6):.0%} |')
    if args.json:
        args.json.write_text(json.dumps({'relay_us': relay_us, 'node_us': node_us,
                                         'ratio': node_us / relay_us,
                                         'stages_cprofile_us': stages}, indent=2))
    return 0


if __name__ == '__main__':
    sys.exit(main())
