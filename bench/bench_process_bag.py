"""
Throughput of process_bag on a long synthetic JointState bag (mcap, 1 kHz, velocities present).

Baseline, same run: reading the bag and deserialising every message with rosbags alone. Prints
samples per second, the ratio to the baseline and the extrapolation to a 1-hour 1 kHz bag.

    python bench/bench_process_bag.py [SAMPLES]      (default 300000)
"""

from __future__ import annotations

from pathlib import Path
import sys
import tempfile
import time

from manip_kinematics.tools.process_bag import Differentiator, process_bag
import numpy as np
from rosbags.highlevel import AnyReader
from rosbags.rosbag2 import StoragePlugin, Writer
from rosbags.typesys import get_typestore, Stores

HOUR_AT_1KHZ = 3_600_000
NS = 1_000_000_000


def make_bag(path: Path, samples: int) -> None:
    store = get_typestore(Stores.ROS2_JAZZY)
    types = store.types
    writer = Writer(path, version=9, storage_plugin=StoragePlugin.MCAP)
    writer.open()
    connection = writer.add_connection(
        '/joint_states', 'sensor_msgs/msg/JointState', typestore=store
    )
    start = 1_700_000_000 * NS
    for k in range(samples):
        stamp, t = start + k * 1_000_000, k * 1e-3
        q = np.array([np.sin(t), 0.3 * np.cos(2 * t), 0.2 * t])
        qd = np.array([np.cos(t), -0.6 * np.sin(2 * t), 0.2])
        header = types['std_msgs/msg/Header'](
            stamp=types['builtin_interfaces/msg/Time'](sec=stamp // NS, nanosec=stamp % NS),
            frame_id='',
        )
        message = types['sensor_msgs/msg/JointState'](
            header=header,
            name=['phi', 'theta1', 'theta2'],
            position=q,
            velocity=qd,
            effort=np.empty(0),
        )
        writer.write(connection, stamp, store.serialize_cdr(message, 'sensor_msgs/msg/JointState'))
    writer.close()


def main() -> None:
    samples = int(sys.argv[1]) if len(sys.argv) > 1 else 300_000
    with tempfile.TemporaryDirectory() as tmp:
        bag = Path(tmp) / 'bag'
        make_bag(bag, samples)
        begin = time.perf_counter()
        with AnyReader([bag]) as reader:
            for connection, _, raw in reader.messages():
                reader.deserialize(raw, connection.msgtype)
        baseline = time.perf_counter() - begin
        print(f'baseline (rosbags read + deserialise): {samples / baseline:,.0f} samples/s')
        runs = [
            ('bag + report + plots (--no-csv)', {'csv': False}),
            ('bag + report + plots + CSV', {}),
            (
                'central, --no-csv --no-plots',
                {'csv': False, 'plots': False, 'differentiator': Differentiator('central')},
            ),
        ]
        for k, (label, options) in enumerate(runs):
            begin = time.perf_counter()
            process_bag(bag, Path(tmp) / f'out{k}', progress=False, **options)
            elapsed = time.perf_counter() - begin
            rate = samples / elapsed
            print(f'{label}: {rate:,.0f} samples/s, {elapsed / baseline:.2f} x baseline, '
                  f'1 h at 1 kHz ~ {HOUR_AT_1KHZ / rate / 60:.1f} min')


if __name__ == '__main__':
    main()
