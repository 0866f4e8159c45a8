"""
In-process cost of the node's own TF frames per input, against the node's joint_states callback.

    .venv/bin/python bench/bench_tf.py [--inputs 2000]

tf2_msgs is built first into a temporary folder (test/support/tf2_msgs_build.py). One node on
urdf/ur5e.urdf with a tip offset and ``wrench_frame: base``: 7 moving frames (the gripper's and
six joints' base-axes frames) and the static gripper frame. Real serialized JointStates (1 kHz
stamps) are given, in blocks interleaved with each other, to:

- the node's joint_states callback (the baseline: stream, kernel, output messages, publishing);
- the TF subscription's callback (:class:`~manip_kinematics.ros.tf.FramePublisher`, a raw
  subscription: the bytes read in place as the live path reads them),
  once with its 20 Hz rule (robot_state_publisher's: most inputs only merge positions) and once
  publishing for every input (the rule off), the worst case.

Rows: µs per input (median over blocks) and the ratio to the baseline. Nobody subscribes.
"""

from __future__ import annotations

import argparse
import contextlib
import io
from pathlib import Path
import statistics
import sys
import tempfile
import time
from typing import Any, Callable

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / 'test'))

BLOCKS = 10


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[1])
    parser.add_argument('--inputs', type=int, default=2000)
    args = parser.parse_args()
    from support.tf2_msgs_build import build_tf2_msgs

    with tempfile.TemporaryDirectory() as folder:
        with contextlib.redirect_stdout(io.StringIO()), contextlib.redirect_stderr(io.StringIO()):
            sys.path.insert(0, str(build_tf2_msgs(Path(folder))))
        return run(args.inputs)


def run(count: int) -> int:
    import numpy as np
    import rclpy
    from rclpy.context import Context
    from rclpy.parameter import Parameter
    from rclpy.serialization import serialize_message
    from sensor_msgs.msg import JointState

    from manip_kinematics.ros import tf
    from manip_kinematics.ros.node import KinematicsNode

    context = Context()
    rclpy.init(context=context)
    try:
        node = KinematicsNode(context=context, parameter_overrides=[
            Parameter('urdf_path', value=str(ROOT / 'urdf' / 'ur5e.urdf')),
            Parameter('base_link', value='base'), Parameter('tip_link', value='tool0'),
            Parameter('tip_offset', value=[0.0, 0.0, 0.1, 0.0, 0.0, 0.0]),
            Parameter('wrench_frame', value='base')])
        frames = node.frame_publisher
        assert frames is not None
        names = list(node.robot.joint_names)
        start = time.time_ns()
        raw = []
        for k in range(count):
            message = JointState(name=names, position=list(0.1 * np.sin(0.001 * k + np.arange(6))),
                                 velocity=[0.1] * 6)
            stamp = start + k * 1_000_000
            message.header.stamp.sec, message.header.stamp.nanosec = divmod(stamp, 10**9)
            raw.append(serialize_message(message))

        def node_callback(block: list[bytes]) -> None:
            for message in block:
                node._on_joint_state(message)

        def tf_callback(block: list[bytes]) -> None:
            for message in block:
                frames._on_joint_state(message)

        def tf_every_input(block: list[bytes]) -> None:
            for message in block:
                frames._last_stamp_ns = None  # the 20 Hz rule off
                frames._on_joint_state(message)

        targets: dict[str, Callable[[list[bytes]], Any]] = {
            'node joint_states callback (baseline)': node_callback,
            'TF: FramePublisher (raw input), 20 Hz rule': tf_callback,
            'TF: FramePublisher (raw input), every input': tf_every_input,
        }
        size = max(1, count // BLOCKS)
        times: dict[str, list[float]] = {name: [] for name in targets}
        for b in range(BLOCKS):
            block = raw[b * size:(b + 1) * size]
            for name, target in targets.items():
                began = time.perf_counter()
                target(block)
                times[name].append((time.perf_counter() - began) / len(block) * 1e6)
        baseline = statistics.median(times['node joint_states callback (baseline)'])
        print(f'{count} inputs, ur5e with a tip offset and wrench_frame base '
              f'({len(frames._frames)} moving frames), {node.compute_path} path')
        for name, values in times.items():
            median = statistics.median(values)
            print(f'{name:48s} {median:8.1f} us/input   x{median / baseline:.2f}')
        print(f'TFMessages published: {frames.published}; '
              f'PUBLISH_PERIOD_NS {tf.PUBLISH_PERIOD_NS}')
        node.destroy_node()
    finally:
        rclpy.try_shutdown(context=context)
    return 0


if __name__ == '__main__':
    sys.exit(main())
