"""
CPU per input of the node with its own TF frames on, against the same node with them off.

    .venv/bin/python bench/bench_tf.py [--inputs 2000]

tf2_msgs is built first into a temporary folder (test/support/tf2_msgs_build.py). Two nodes on
urdf/ur5e.urdf with a tip offset and ``wrench_frame: base`` (7 moving frames: the gripper's and
six joints' base-axes frames, and the static gripper frame), each in its own namespace: *TF on*,
and *TF off* (its :class:`~manip_kinematics.ros.tf.FramePublisher` closed at start). Real
serialized JointStates (1 kHz stamps, a timeline per node) go, in blocks interleaved between the
two nodes:

- *through the executor*: a driver node publishes a block on the node's ``joint_states`` and
  one SingleThreadedExecutor spins until every ``joint_states`` subscription of that node has
  taken all of it. The figure is the process CPU time (``time.process_time``: every thread, DDS
  included, the driver's publishing too) per input. It counts what the node pays per reader of
  ``joint_states``: DDS delivery, the executor's take and the callback;
- *in process*: the node's joint_states callback called with the bytes (the stream, the kernel,
  the output messages, publishing, and, with TF on, the frames fed by the same input), and once
  with TF's 20 Hz rule off (a TFMessage for every input, the worst case).

Rows: median over blocks, and the ratio to the TF-off row of the same kind in the same run.
Nobody subscribes to the outputs or to TF.
"""

from __future__ import annotations

import argparse
import contextlib
import io
import os
from pathlib import Path
import statistics
import sys
import tempfile
import time
from typing import Any, Callable

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / 'test'))

BLOCKS = 10
#: Blocks per node through the executor (the process CPU time of 50 inputs is noisier).
EXECUTOR_BLOCKS = 30
#: Inputs per block through the executor: within the input QoS depth (100), so none is dropped.
EXECUTOR_BLOCK = 50
#: Upper bound of the wait for a block to be taken (s).
BLOCK_TIMEOUT_S = 30.0
NS_PER_MS = 1_000_000


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[1])
    parser.add_argument('--inputs', type=int, default=2000)
    args = parser.parse_args()
    os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    from support.tf2_msgs_build import build_tf2_msgs

    with tempfile.TemporaryDirectory() as folder:
        with contextlib.redirect_stdout(io.StringIO()), contextlib.redirect_stderr(io.StringIO()):
            sys.path.insert(0, str(build_tf2_msgs(Path(folder))))
        return run(args.inputs)


class Counted:
    """A subscription callback, counting its calls."""

    def __init__(self, callback: Callable[[Any], None]) -> None:
        self.callback, self.calls = callback, 0

    def __call__(self, message: Any) -> None:
        self.calls += 1
        self.callback(message)


def run(count: int) -> int:
    import numpy as np
    import rclpy
    from rclpy.context import Context
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.node import Node
    from rclpy.parameter import Parameter
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from rclpy.serialization import serialize_message
    from sensor_msgs.msg import JointState

    from manip_kinematics.ros import tf
    from manip_kinematics.ros.node import KinematicsNode

    context = Context()
    rclpy.init(context=context)
    nodes: list[Any] = []
    try:
        overrides = [
            Parameter('urdf_path', value=str(ROOT / 'urdf' / 'ur5e.urdf')),
            Parameter('base_link', value='base'), Parameter('tip_link', value='tool0'),
            Parameter('tip_offset', value=[0.0, 0.0, 0.1, 0.0, 0.0, 0.0]),
            Parameter('wrench_frame', value='base')]
        on, off = (KinematicsNode(context=context, namespace=f'/bench_tf_{name}',
                                  parameter_overrides=overrides) for name in ('on', 'off'))
        driver = Node('bench_tf_driver', context=context)
        nodes += [on, off, driver]
        frames = on.frame_publisher
        assert frames is not None and off.frame_publisher is not None
        off.frame_publisher.close()  # TF off
        executor = SingleThreadedExecutor(context=context)
        for node in nodes:
            executor.add_node(node)
        names = list(on.robot.joint_names)
        start = time.time_ns()

        def inputs(first: int, size: int) -> list[bytes]:
            raw = []
            for k in range(first, first + size):
                message = JointState(name=names, velocity=[0.1] * 6,
                                     position=list(0.1 * np.sin(0.001 * k + np.arange(6))))
                message.header.stamp.sec, message.header.stamp.nanosec = divmod(
                    start + k * NS_PER_MS, 10**9)
                raw.append(serialize_message(message))
            return raw

        # -- through the executor -----------------------------------------------------------
        qos = QoSProfile(depth=EXECUTOR_BLOCK, reliability=ReliabilityPolicy.RELIABLE)
        readers: dict[str, list[Counted]] = {}
        publishers = {}
        for name, node in (('on', on), ('off', off)):
            topic = node.resolve_topic_name('joint_states')
            readers[name] = []
            for subscription in node.subscriptions:
                if subscription.topic_name == topic and not isinstance(
                        getattr(subscription.callback, '__self__', None), type(node._live)):
                    subscription.callback = Counted(subscription.callback)  # not the live path
                    readers[name].append(subscription.callback)
            publishers[name] = driver.create_publisher(JointState, topic, qos)
        deadline = time.monotonic() + BLOCK_TIMEOUT_S
        while not all(publishers[n].get_subscription_count() >= 1 + len(readers[n])
                      for n in publishers) and time.monotonic() < deadline:
            executor.spin_once(timeout_sec=0.01)
        subscribers = {name: p.get_subscription_count() for name, p in publishers.items()}
        sent = {'on': 0, 'off': 0}
        executor_rows: dict[str, list[float]] = {'on': [], 'off': []}
        for b in range(EXECUTOR_BLOCKS):
            for name, node in (('on', on), ('off', off)):
                block = inputs(sent[name], EXECUTOR_BLOCK)
                received = node.stream_stats().received
                began = time.process_time()
                for message in block:
                    publishers[name].publish(message)
                deadline = time.monotonic() + BLOCK_TIMEOUT_S
                while (node.stream_stats().received < received + len(block)
                       or any(r.calls < sent[name] + len(block) for r in readers[name])):
                    assert time.monotonic() < deadline, f'block {b} of TF {name} not taken'
                    executor.spin_once(timeout_sec=0.01)
                executor_rows[name].append((time.process_time() - began) / len(block) * 1e6)
                sent[name] += len(block)

        # -- in process -----------------------------------------------------------------------
        raw = {name: inputs(sent[name], count) for name in ('on', 'off')}

        def on_callback(block: list[bytes]) -> None:
            for message in block:
                on._on_joint_state(message)

        def off_callback(block: list[bytes]) -> None:
            for message in block:
                off._on_joint_state(message)

        def every_input(block: list[bytes]) -> None:
            for message in block:
                frames._last_stamp_ns = None  # the 20 Hz rule off
                on._on_joint_state(message)

        targets: dict[str, tuple[str, Callable[[list[bytes]], Any]]] = {
            'in process, TF off (baseline)': ('off', off_callback),
            'in process, TF on (20 Hz rule)': ('on', on_callback),
            'in process, TF on, every input': ('on', every_input),
        }
        size = max(1, count // BLOCKS // 2)
        times: dict[str, list[float]] = {name: [] for name in targets}
        for b in range(BLOCKS):
            for row, (name, target) in targets.items():
                offset = b * size * 2 + (size if row.endswith('every input') else 0)
                block = raw[name][offset:offset + size]
                began = time.perf_counter()
                target(block)
                times[row].append((time.perf_counter() - began) / len(block) * 1e6)

        print(f'ur5e with a tip offset and wrench_frame base ({len(frames._frames)}'
              f' moving frames), {on.compute_path} path; joint_states readers: TF on '
              f"{subscribers['on']}, TF off {subscribers['off']}")
        print(f'through the executor: {EXECUTOR_BLOCKS} blocks of {EXECUTOR_BLOCK} inputs per '
              'node, process CPU per input')
        baseline = statistics.median(executor_rows['off'])
        for name in ('off', 'on'):
            median = statistics.median(executor_rows[name])
            row = f'executor, TF {name}'
            print(f'{row:40s} {median:8.1f} us/input   x{median / baseline:.3f}')
        print(f'in process: {BLOCKS} blocks of {size} inputs, wall time per input')
        baseline = statistics.median(times['in process, TF off (baseline)'])
        for row, values in times.items():
            median = statistics.median(values)
            print(f'{row:40s} {median:8.1f} us/input   x{median / baseline:.3f}')
        print(f'TFMessages published: {frames.published}; '
              f'PUBLISH_PERIOD_NS {tf.PUBLISH_PERIOD_NS}')
    finally:
        for node in nodes:
            node.destroy_node()
        rclpy.try_shutdown(context=context)
    return 0


if __name__ == '__main__':
    sys.exit(main())
