"""
The external wrench estimate of process_bag on the kernel's frames against numpy's, per sample.

One chunk of random ur5e samples; each round computes the outputs by the compiled kernel and
the estimate (frames, Jacobian, fit) twice, interleaved: once with the frames run again in numpy
(``chain_frames``, as before issue 24) and once with the frames of the kernel's own pass
(``Kernel.outputs_and_frames``), and a third time with the fit in C too
(``Kernel.external_wrenches``, what process_bag runs when the kernel is built). Prints the median
CPU time per sample of each, their ratio, and how far the compiled fit's wrenches are from
numpy's (relative to the largest).

    python bench/bench_offline_estimate.py [--samples 20000] [--rounds 5]
"""

from __future__ import annotations

import argparse
import statistics
import time

from manip_kinematics.compiled.kernel import Kernel
from manip_kinematics.model.description import load_description
from manip_kinematics.tools.external_estimate import EstimateWriter
import numpy as np


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[1])
    parser.add_argument('--samples', type=int, default=20_000)
    parser.add_argument('--rounds', type=int, default=5)
    args = parser.parse_args()
    robot = load_description('ur5e')
    n = args.samples
    rng = np.random.default_rng(24)
    q = rng.uniform(-2.0, 2.0, (n, robot.dof))
    qd, qdd, effort = (rng.normal(size=(n, robot.dof)) for _ in range(3))
    stamps = np.arange(n, dtype=np.int64)
    found = np.ones(n, dtype=bool)
    kernel = Kernel(robot)
    writer = EstimateWriter(None, robot)
    compiled = EstimateWriter(None, robot, kernel=kernel)
    times: dict[str, list[float]] = {'numpy frames (before)': [], 'kernel frames': [],
                                     'kernel frames and fit': []}
    for _ in range(args.rounds):
        begin = time.process_time()
        outputs = kernel.outputs(q, qd, qdd)
        writer.write(outputs, q, qd, found, effort, stamps, stamps, qdd)
        times['numpy frames (before)'].append(time.process_time() - begin)
        begin = time.process_time()
        outputs, frames = kernel.outputs_and_frames(q, qd, qdd)
        writer.write(outputs, q, qd, found, effort, stamps, stamps, qdd, frames)
        times['kernel frames'].append(time.process_time() - begin)
        begin = time.process_time()
        outputs = kernel.outputs(q, qd, qdd)
        compiled.write(outputs, q, qd, found, effort, stamps, stamps, qdd)
        times['kernel frames and fit'].append(time.process_time() - begin)
    base = statistics.median(times['numpy frames (before)'])
    print(f'{n} samples, median of {args.rounds} interleaved rounds, kernel outputs + estimate:')
    print('| frames | CPU us / sample | vs. numpy frames |\n|---|---|---|')
    assert writer.last is not None and compiled.last is not None
    for label, values in times.items():
        median = statistics.median(values)
        print(f'| {label} | {median / n * 1e6:.1f} | {median / base:.2f} x |')
    same_rows = np.array_equal(writer.last.rows, compiled.last.rows)
    scale = float(np.abs(writer.last.wrench).max())
    print(f'the same samples estimated: {same_rows}; compiled fit against the numpy fit, '
          'largest difference / largest wrench: '
          f'{float(np.abs(compiled.last.wrench - writer.last.wrench).max()) / scale:.1e}')


if __name__ == '__main__':
    main()
