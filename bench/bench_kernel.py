"""
Compiled kernel benchmark: one sample, all outputs, and batches.

Against the numpy core and Pinocchio from Python, in the same run.

    .venv/bin/python bench/bench_kernel.py [--quick] [--json results.json]

Single sample (every output the node publishes: gripper twist and classical acceleration in
base and gripper axes, the gripper pose, reactions in link and base axes, efforts):

- kernel: ``Kernel.compute(q, qd, qdd, out)`` into a preallocated buffer (the live path);
- numpy: ``compute_outputs(workspace, q, qd, qdd)`` (the node's one-sample path, a kept workspace);
- Pinocchio: the calls of bench_core.py (``forwardKinematics`` with accelerations, frame
  placements, frame velocity and classical acceleration in two frames, ``rnea``, ``data.f`` read
  into arrays).

Each figure is the median over ``--repeats`` timing blocks, the three interleaved so that they
see the same machine load. Batch: samples per second of the kernel over N samples (one
``compute_many`` call, the C loop; and a Python loop of ``compute``), against the numpy batch
path ``compute_outputs`` on ``(N, n)`` arrays in chunks of ``--chunk``. Robots: ur5e and the
7-joint chain of ``test/random_chains.py``. Savitzky-Golay: one causal update (window 15, the
node's position fit of order 3, jittered stamps so the weights are recomputed every call, and
uniform stamps so they are cached), ``CompiledCausalSavitzkyGolay.update_into`` against
``CausalSavitzkyGolay.update_finite`` (what the stream calls). Before timing, the kernel's
outputs are checked against the numpy core (max |diff| printed; exit 1 above 1e-9).
"""

from __future__ import annotations

import argparse
from collections.abc import Callable
from dataclasses import asdict, dataclass
import json
import os
from pathlib import Path
import statistics
import sys
import time

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / 'test'))  # reference_pinocchio, random_chains
sys.path.insert(0, str(ROOT / 'bench'))  # bench_core

from bench_core import machine, pinocchio_outputs, time_block  # noqa: E402
from manip_kinematics.compiled.kernel import (  # noqa: E402
    BUILD_PROBLEM,
    CompiledCausalSavitzkyGolay,
    GRIPPER_FIELDS,
    Kernel,
    REACTION_FIELDS,
)
from manip_kinematics.method.outputs import compute_outputs, make_workspace  # noqa: E402
from manip_kinematics.model.description import load_description, Robot  # noqa: E402
from manip_kinematics.stream.estimation import CausalSavitzkyGolay  # noqa: E402
import numpy as np  # noqa: E402
from support.random_chains import random_states, seven_joint_chain  # noqa: E402
from support.reference_pinocchio import build  # noqa: E402

SINGLE_TARGET_US = 10.0
"""Issue 15: one sample, all outputs, at most this many microseconds from Python."""
BATCH_TARGET_RATIO = 3.0
"""Issue 15: batch samples/s at least this many times today's numpy batch path."""
SAMPLE_POOL = 64
AGREEMENT_TOLERANCE = 1e-9


@dataclass
class SingleResult:
    robot: str
    dof: int
    kernel_us: float
    numpy_us: float
    pinocchio_us: float
    numpy_over_kernel: float
    pinocchio_over_kernel: float


@dataclass
class BatchResult:
    robot: str
    samples: int
    kernel_c_loop_per_s: float
    kernel_python_loop_per_s: float
    numpy_batch_per_s: float
    c_loop_over_numpy: float
    python_loop_over_numpy: float


def agreement(robot: Robot) -> float:
    """Largest |kernel - numpy core| over a few samples and every output."""
    states = random_states(robot, seed=5, samples=16)
    ours = Kernel(robot).outputs(states.q, states.qd, states.qdd)
    theirs = compute_outputs(robot, states.q, states.qd, states.qdd)
    worst = 0.0
    for name in GRIPPER_FIELDS + REACTION_FIELDS:
        group = 'gripper' if name in GRIPPER_FIELDS else 'reactions'
        a, b = getattr(getattr(ours, group), name), getattr(getattr(theirs, group), name)
        worst = max(worst, float(np.max(np.abs(a - b))))
    return worst


def bench_single(robot: Robot, repeats: int, calls: int) -> SingleResult:
    states = random_states(robot, seed=1, samples=SAMPLE_POOL)
    q, qd, qdd = states.q, states.qd, states.qdd
    rows = [(q[i].copy(), qd[i].copy(), qdd[i].copy()) for i in range(SAMPLE_POOL)]
    kernel = Kernel(robot)
    compute, out = kernel.compute, kernel.layout.new_buffer()
    theirs = pinocchio_outputs(build(robot), robot.dof)
    pool = SAMPLE_POOL

    def kernel_call(k: int) -> object:
        a, b, c = rows[k % pool]
        return compute(a, b, c, out)

    workspace = make_workspace(robot)

    def numpy_call(k: int) -> object:
        a, b, c = rows[k % pool]
        return compute_outputs(workspace, a, b, c)

    def pinocchio_call(k: int) -> object:
        a, b, c = rows[k % pool]
        return theirs(a, b, c)

    functions: list[Callable[[int], object]] = [kernel_call, numpy_call, pinocchio_call]
    for function in functions:
        time_block(function, calls // 4 + 1)  # warm up
    times: list[list[float]] = [[], [], []]
    for _ in range(repeats):
        for slot, function in zip(times, functions):
            slot.append(time_block(function, calls))
    kernel_us, numpy_us, pinocchio_us = (statistics.median(t) * 1e6 for t in times)
    return SingleResult(robot.name, robot.dof, kernel_us, numpy_us, pinocchio_us,
                        numpy_us / kernel_us, pinocchio_us / kernel_us)


def bench_batch(robot: Robot, samples: int, chunk: int, repeats: int) -> BatchResult:
    states = random_states(robot, seed=3, samples=samples)
    q, qd, qdd = states.q, states.qd, states.qdd
    kernel = Kernel(robot)
    out = kernel.layout.new_buffer(samples)
    out.fill(1.0)  # touch the pages before timing

    def c_loop() -> float:
        started = time.perf_counter()
        kernel.compute_many(q, qd, qdd, out)
        return time.perf_counter() - started

    def python_loop() -> float:
        compute = kernel.compute
        started = time.perf_counter()
        for k in range(samples):
            compute(q[k], qd[k], qdd[k], out[k])
        return time.perf_counter() - started

    workspace = make_workspace(robot)

    def numpy_batch() -> float:
        started = time.perf_counter()
        for begin in range(0, samples, chunk):
            end = min(begin + chunk, samples)
            compute_outputs(workspace, q[begin:end], qd[begin:end], qdd[begin:end])
        return time.perf_counter() - started

    runs: list[list[float]] = [[], [], []]
    for _ in range(repeats):
        for slot, run in zip(runs, (c_loop, python_loop, numpy_batch)):
            slot.append(run())
    c_rate, py_rate, np_rate = (samples / statistics.median(t) for t in runs)
    return BatchResult(robot.name, samples, c_rate, py_rate, np_rate, c_rate / np_rate,
                       py_rate / np_rate)


def bench_savgol(dof: int, jitter: bool, repeats: int, calls: int) -> tuple[float, float]:
    """Median µs per update: (compiled, numpy)."""
    window, order = 15, 3
    rng = np.random.default_rng(4)
    if jitter:  # epoch stamps with jitter: new weights every call
        stamps = 1.7e9 + np.cumsum(0.002 + rng.uniform(-2e-4, 2e-4, size=4096))
    else:  # exactly uniform binary steps: equal offsets, cached weights
        stamps = np.arange(4096) * 2.0**-9
    values = [np.ascontiguousarray(v) for v in rng.normal(size=(4096, dof))]
    compiled = CompiledCausalSavitzkyGolay(dof, window, order)
    numpy_fit = CausalSavitzkyGolay(dof, window, order)
    out = np.empty(2 * dof)
    update_into, update = compiled.update_into, numpy_fit.update_finite
    position = [0, 0]

    def compiled_call(k: int) -> object:
        i = position[0] = position[0] + 1
        return update_into(float(stamps[i % 4096] + 8.0 * (i // 4096)), values[i % 4096], out)

    def numpy_call(k: int) -> object:
        i = position[1] = position[1] + 1
        return update(float(stamps[i % 4096] + 8.0 * (i // 4096)), values[i % 4096])

    for function in (compiled_call, numpy_call):
        time_block(function, window + calls // 4)
    times: list[list[float]] = [[], []]
    for _ in range(repeats):
        for slot, function in zip(times, (compiled_call, numpy_call)):
            slot.append(time_block(function, calls))
    compiled_us, numpy_us = (statistics.median(t) * 1e6 for t in times)
    return compiled_us, numpy_us


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--quick', action='store_true', help='fewer repeats and smaller batches')
    parser.add_argument('--repeats', type=int, help='timing blocks per figure; default 9, quick 3')
    parser.add_argument('--calls', type=int,
                        help='calls per single-sample block; default 2000, quick 500')
    parser.add_argument('--batch', type=int, help='batch size; default 200000, quick 20000')
    parser.add_argument('--chunk', type=int, default=100_000, help='samples per numpy batch call')
    parser.add_argument('--json', type=Path, help='also write the results here')
    args = parser.parse_args(argv)
    if BUILD_PROBLEM is not None:
        print(f'bench_kernel: {BUILD_PROBLEM}', file=sys.stderr)
        return 2
    repeats = args.repeats or (3 if args.quick else 9)
    calls = args.calls or (500 if args.quick else 2000)
    samples = args.batch or (20_000 if args.quick else 200_000)
    robots = [load_description('ur5e'), seven_joint_chain()]

    info = machine()
    load_before = os.getloadavg()
    print(f"# kernel benchmark  {info['date']}")
    print(f"machine: {info['cpu']}, {info['cores']} cores; python {info['python']}, "
          f"numpy {info['numpy']}, pinocchio {info['pinocchio']}")
    print('load average (1, 5, 15 min) before: %.2f %.2f %.2f' % load_before)
    worst = max(agreement(robot) for robot in robots)
    print(f'kernel vs numpy core, every output: max |diff| {worst:.1e}')

    print(f'\n## single sample, all outputs (median of {repeats} blocks of {calls} calls)\n')
    print('| robot | joints | kernel (µs) | numpy (µs) | Pinocchio (µs) | numpy / kernel '
          '| Pinocchio / kernel |')
    print('|---|---|---|---|---|---|---|')
    singles = []
    for robot in robots:
        r = bench_single(robot, repeats, calls)
        singles.append(r)
        print(f'| {r.robot} | {r.dof} | {r.kernel_us:.2f} | {r.numpy_us:.1f} '
              f'| {r.pinocchio_us:.1f} '
              f'| {r.numpy_over_kernel:.1f} | {r.pinocchio_over_kernel:.1f} |', flush=True)

    print('\n## Savitzky-Golay causal update, 6 joints, window 15, order 3 '
          f'(median of {repeats} blocks of {calls} calls)\n')
    print('| stamps | compiled (µs) | numpy (µs) | numpy / compiled |')
    print('|---|---|---|---|')
    savgol = {}
    for jitter in (False, True):
        compiled_us, numpy_us = bench_savgol(6, jitter, repeats, calls)
        label = 'jittered (weights every call)' if jitter else 'uniform (weights cached)'
        savgol[label] = {'compiled_us': compiled_us, 'numpy_us': numpy_us}
        print(f'| {label} | {compiled_us:.2f} | {numpy_us:.1f} | {numpy_us / compiled_us:.1f} |',
              flush=True)

    batch_repeats = 3
    print(f'\n## batch of {samples:,} samples (median of {batch_repeats} runs)\n')
    print('| robot | kernel, C loop (samples/s) | kernel, Python loop (samples/s) '
          '| numpy batch (samples/s) | C loop / numpy | Python loop / numpy |')
    print('|---|---|---|---|---|---|')
    batches = []
    for robot in robots:
        b = bench_batch(robot, samples, args.chunk, batch_repeats)
        batches.append(b)
        print(f'| {b.robot} | {b.kernel_c_loop_per_s:,.0f} | {b.kernel_python_loop_per_s:,.0f} '
              f'| {b.numpy_batch_per_s:,.0f} | {b.c_loop_over_numpy:.1f} '
              f'| {b.python_loop_over_numpy:.1f} |', flush=True)

    load_after = os.getloadavg()
    print('\nload average (1, 5, 15 min) after: %.2f %.2f %.2f' % load_after)
    print('\n## targets (issue 15)\n')
    slowest = max(r.kernel_us for r in singles)
    behind = min(r.pinocchio_over_kernel for r in singles)
    print(f'- one sample <= {SINGLE_TARGET_US:.0f} µs and ahead of Pinocchio: slowest '
          f'{slowest:.2f} µs, Pinocchio / kernel >= {behind:.1f} -> '
          f"{'met' if slowest <= SINGLE_TARGET_US and behind > 1.0 else 'NOT met'}")
    worst_batch = min(b.c_loop_over_numpy for b in batches)
    print(f'- batch >= {BATCH_TARGET_RATIO:.0f}x the numpy batch path: {worst_batch:.1f}x -> '
          f"{'met' if worst_batch >= BATCH_TARGET_RATIO else 'NOT met'}")
    if args.json:
        args.json.write_text(json.dumps({
            'machine': info, 'load_before': load_before, 'load_after': load_after,
            'agreement': worst, 'single': [asdict(r) for r in singles],
            'batch': [asdict(b) for b in batches], 'savgol': savgol,
        }, indent=2))
    return 0 if worst <= AGREEMENT_TOLERANCE else 1


if __name__ == '__main__':
    sys.exit(main())
