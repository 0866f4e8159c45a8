"""
What the ``kalman`` estimator costs per input, against ``savgol``, in the same run.

``JointStream.push`` of a 6-joint JointState (positions only, 1 kHz epoch stamps, a smooth motion)
with ``StreamConfig(estimator='savgol')`` (Python's ``CausalSavitzkyGolay``, the baseline),
``estimator='kalman'`` (``CausalKalman``) and, when the kernel is built,
``CompiledCausalSavitzkyGolay`` (what the node's stream uses with ``savgol`` and the compiled
kernel; the node's compiled fast path does the whole input in C and is faster still, see
docs/benchmarks.md). Printed: the median over ``--repeats`` interleaved runs of the mean time per
push and its ratio to the baseline.

    .venv/bin/python bench/estimator_cost.py [--samples 20000] [--repeats 5]
"""

from __future__ import annotations

import argparse
from collections.abc import Callable
import statistics
import time
from typing import Any

from manip_kinematics.stream.joint_stream import JointStream, StreamConfig
import numpy as np

NAMES = [f'joint_{k}' for k in range(6)]
EPOCH_NS = 1_700_000_000 * 1_000_000_000
PERIOD_NS = 1_000_000  # 1 kHz


def time_per_push(make: Callable[[], JointStream], samples: int) -> float:
    """Return the mean seconds per ``push`` over ``samples`` messages of a fresh stream."""
    t = np.arange(samples) * PERIOD_NS / 1e9
    positions = 0.5 * np.sin(2.0 * np.pi * 0.5 * t[:, None] + np.arange(len(NAMES)))
    rows = [list(row) for row in positions]
    stream = make()
    started = time.perf_counter()
    for k in range(samples):
        stamp = EPOCH_NS + k * PERIOD_NS
        stream.push(stamp, stamp, NAMES, rows[k], [], [])
    return (time.perf_counter() - started) / samples


def main() -> None:
    """Print the cost of each estimator per push and its ratio to Python savgol."""
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--samples', type=int, default=20_000)
    parser.add_argument('--repeats', type=int, default=5)
    args = parser.parse_args()
    cases: dict[str, Callable[[], JointStream]] = {
        'savgol (Python)': lambda: JointStream(NAMES, StreamConfig()),
        'kalman (Python)': lambda: JointStream(NAMES, StreamConfig(estimator='kalman')),
    }
    try:
        from manip_kinematics.compiled import kernel
        if kernel.kernel_available():
            compiled: Any = kernel.CompiledCausalSavitzkyGolay
            cases['savgol (compiled fit)'] = lambda: JointStream(NAMES, StreamConfig(),
                                                                 fit=compiled)
    except ImportError:
        pass
    runs: dict[str, list[float]] = {name: [] for name in cases}
    for _ in range(args.repeats):  # interleaved, so a change of the machine's load hits all
        for name, make in cases.items():
            runs[name].append(time_per_push(make, args.samples))
    results = {name: statistics.median(times) for name, times in runs.items()}
    baseline = results['savgol (Python)']
    print(f'{len(NAMES)} joints, positions only, {args.samples} pushes, median of '
          f'{args.repeats}')
    print('| estimator | per push | ratio to savgol (Python) |')
    print('| --- | --- | --- |')
    for name, seconds in results.items():
        print(f'| {name} | {seconds * 1e6:.1f} µs | {seconds / baseline:.2f}× |')


if __name__ == '__main__':
    main()
