"""
Core benchmark: single-sample latency and batch throughput of ``compute_outputs``.

Against Pinocchio called from Python in the same run.

    .venv/bin/python bench/bench_core.py [--quick] [--json results.json]

Single sample: every output the node publishes (gripper twist and classical acceleration in base
and gripper axes, joint reactions in both axes, efforts) for one ``(q, qd, qdd)``, through a
workspace kept across calls as the node keeps one (``compute_outputs(workspace, ...)``), against
Pinocchio computing the same quantities: ``forwardKinematics`` with accelerations,
``updateFramePlacements``, frame velocity and classical acceleration in LOCAL_WORLD_ALIGNED and
LOCAL, ``rnea``, and reading the joint wrenches ``data.f`` (link axes) into arrays. Robots: the
bundled descriptions and the 7-joint chain of ``test/random_chains.py``. Each figure is the
median over ``--repeats`` timing blocks (ours and Pinocchio's blocks interleaved, so both see
the same machine load); the ratio is ours / Pinocchio's.

Batch: samples per second of ``compute_outputs`` on 10^5 and 10^6 samples (handed over in chunks
of ``--chunk`` samples to bound memory, one workspace for all chunks as the tools keep one),
against a Python loop of the Pinocchio calls above. The
loop is timed on a subset of ``--loop-samples`` samples and scaled (it is linear in the count).

Speed is noisy on a shared machine: the script prints the load average before and after, and only
same-run ratios are meant to be compared across runs.
"""

from __future__ import annotations

import argparse
from collections.abc import Callable
from dataclasses import asdict, dataclass
import json
import os
from pathlib import Path
import platform
import statistics
import sys
import time

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / 'test'))  # reference_pinocchio, random_chains

from manip_kinematics.method.kinematics import chain_motion, gripper_motion  # noqa: E402
from manip_kinematics.method.kinetostatics import reactions  # noqa: E402
from manip_kinematics.method.outputs import compute_outputs, make_workspace  # noqa: E402
from manip_kinematics.model.description import (  # noqa: E402
    bundled_descriptions,
    load_description,
    Robot,
)
import numpy as np  # noqa: E402
import pinocchio as pin  # noqa: E402
from support.random_chains import random_states, seven_joint_chain  # noqa: E402
from support.reference_pinocchio import build, PinocchioArm  # noqa: E402

TARGET_ROBOT = 'ur5e'
SINGLE_TARGET_US = 150.0
"""Issue 6: all outputs of one ur5e sample within this many microseconds."""
BATCH_TARGET_RATIO = 3.0
"""Issue 6: batch throughput at least this many times the Pinocchio Python loop's."""
AGREEMENT_TOLERANCE = 1e-9
"""Largest difference to Pinocchio accepted by the sanity check (the tests hold 1e-12 and
better)."""
SAMPLE_POOL = 64
"""Distinct random samples cycled through by the single-sample loops."""


@dataclass
class SingleResult:
    robot: str
    dof: int
    ours_us: float
    pinocchio_us: float
    ratio: float
    ours_spread_us: tuple[float, float]
    max_difference: float


@dataclass
class BatchResult:
    robot: str
    samples: int
    ours_samples_per_s: float
    pinocchio_loop_samples_per_s: float
    ratio: float
    pinocchio_loop_timed_samples: int


def pinocchio_outputs(
    arm: PinocchioArm, dof: int
) -> Callable[[np.ndarray, np.ndarray, np.ndarray], tuple]:
    """Return the Pinocchio calls that give the same quantities as ``compute_outputs``."""
    model, data, frame = arm.model, arm.data, arm.gripper_frame
    world, local = pin.LOCAL_WORLD_ALIGNED, pin.LOCAL
    joints = range(1, dof + 1)

    def outputs(q: np.ndarray, qd: np.ndarray, qdd: np.ndarray) -> tuple:
        pin.forwardKinematics(model, data, q, qd, qdd)
        pin.updateFramePlacements(model, data)
        v = pin.getFrameVelocity(model, data, frame, world)
        a = pin.getFrameClassicalAcceleration(model, data, frame, world)
        v_local = pin.getFrameVelocity(model, data, frame, local)
        a_local = pin.getFrameClassicalAcceleration(model, data, frame, local)
        tau = pin.rnea(model, data, q, qd, qdd)
        force = np.array([data.f[i].linear for i in joints])
        moment = np.array([data.f[i].angular for i in joints])
        return v, a, v_local, a_local, tau, force, moment

    return outputs


def max_difference(
    robot: Robot, arm: PinocchioArm, q: np.ndarray, qd: np.ndarray, qdd: np.ndarray
) -> float:
    """Return the largest difference between our outputs and Pinocchio's over the samples."""
    ours = compute_outputs(robot, q, qd, qdd)
    theirs = pinocchio_outputs(arm, robot.dof)
    worst = 0.0
    g, r = ours.gripper, ours.reactions
    for k in range(q.shape[0]):
        v, a, v_local, a_local, tau, force, moment = theirs(q[k], qd[k], qdd[k])
        pairs = [
            (g.velocity[k], v.linear), (g.omega[k], v.angular), (g.acceleration[k], a.linear),
            (g.epsilon[k], a.angular), (g.velocity_local[k], v_local.linear),
            (g.acceleration_local[k], a_local.linear), (r.effort[k], tau),
            (r.force_local[k], force), (r.moment_local[k], moment),
        ]
        worst = max(worst, *(float(np.max(np.abs(x - y))) for x, y in pairs))
    return worst


def time_block(function: Callable[[int], object], calls: int) -> float:
    """Return the seconds per call of ``function(k)`` over ``calls`` calls."""
    started = time.perf_counter()
    for k in range(calls):
        function(k)
    return (time.perf_counter() - started) / calls


def bench_single(robot: Robot, repeats: int, calls: int) -> SingleResult:
    states = random_states(robot, seed=1, samples=SAMPLE_POOL)
    q, qd, qdd = states.q, states.qd, states.qdd
    arm = build(robot)
    theirs = pinocchio_outputs(arm, robot.dof)
    pool = SAMPLE_POOL
    workspace = make_workspace(robot)

    def ours_call(k: int) -> object:
        i = k % pool
        return compute_outputs(workspace, q[i], qd[i], qdd[i])

    def theirs_call(k: int) -> object:
        i = k % pool
        return theirs(q[i], qd[i], qdd[i])

    time_block(ours_call, calls // 4 + 1)  # warm up (allocator, branch caches)
    time_block(theirs_call, calls // 4 + 1)
    ours_t, theirs_t = [], []
    for _ in range(repeats):
        ours_t.append(time_block(ours_call, calls))
        theirs_t.append(time_block(theirs_call, calls))
    ours_us = statistics.median(ours_t) * 1e6
    theirs_us = statistics.median(theirs_t) * 1e6
    return SingleResult(
        robot.name, robot.dof, ours_us, theirs_us, ours_us / theirs_us,
        (min(ours_t) * 1e6, max(ours_t) * 1e6), max_difference(robot, arm, q[:8], qd[:8], qdd[:8]),
    )


def bench_stages(robot: Robot, repeats: int, calls: int) -> dict[str, float]:
    """
    Return the median µs per single-sample call of each core stage (where the time goes).

    The public stage functions (they build the robot's constants per call), then
    ``compute_outputs(workspace, ...)`` (one sample is a batch of one), and the one-off forms:
    making a workspace, and ``compute_outputs(robot, ...)``, which makes one per call.
    """
    states = random_states(robot, seed=2, samples=1)
    q, qd, qdd = states.q[0], states.qd[0], states.qdd[0]
    chain = chain_motion(robot, q, qd, qdd)
    workspace = make_workspace(robot)
    stages: dict[str, Callable[[int], object]] = {
        'chain_motion': lambda k: chain_motion(robot, q, qd, qdd),
        'gripper_motion': lambda k: gripper_motion(robot, chain),
        'reactions': lambda k: reactions(robot, chain),
        'compute_outputs': lambda k: compute_outputs(workspace, q, qd, qdd),
        'make_workspace': lambda k: make_workspace(robot),
        'compute_outputs(robot, ...)': lambda k: compute_outputs(robot, q, qd, qdd),
    }
    return {
        name: statistics.median(time_block(f, calls) for _ in range(repeats)) * 1e6
        for name, f in stages.items()
    }


def bench_batch(
    robot: Robot, samples: int, chunk: int, loop_samples: int, repeats: int
) -> BatchResult:
    states = random_states(robot, seed=3, samples=min(samples, chunk))
    q, qd, qdd = states.q, states.qd, states.qdd
    theirs = pinocchio_outputs(build(robot), robot.dof)
    loop_samples = min(loop_samples, samples, q.shape[0])
    workspace = make_workspace(robot)

    def ours_run() -> float:
        started = time.perf_counter()
        done = 0
        while done < samples:
            count = min(chunk, samples - done)
            compute_outputs(workspace, q[:count], qd[:count], qdd[:count])
            done += count
        return time.perf_counter() - started

    def theirs_run() -> float:
        started = time.perf_counter()
        for k in range(loop_samples):
            theirs(q[k], qd[k], qdd[k])
        return (time.perf_counter() - started) * samples / loop_samples

    compute_outputs(workspace, q[:16], qd[:16], qdd[:16])
    ours_t, theirs_t = [], []
    for _ in range(repeats):
        ours_t.append(ours_run())
        theirs_t.append(theirs_run())
    ours_rate = samples / statistics.median(ours_t)
    theirs_rate = samples / statistics.median(theirs_t)
    return BatchResult(
        robot.name, samples, ours_rate, theirs_rate, ours_rate / theirs_rate, loop_samples
    )


def machine() -> dict[str, object]:
    model = 'unknown'
    try:
        for line in Path('/proc/cpuinfo').read_text().splitlines():
            if line.startswith('model name'):
                model = line.split(':', 1)[1].strip()
                break
    except OSError:
        pass
    return {
        'cpu': model,
        'cores': os.cpu_count(),
        'python': platform.python_version(),
        'numpy': np.__version__,
        'pinocchio': pin.__version__,
        'date': time.strftime('%Y-%m-%d %H:%M %Z'),
    }


def robots() -> list[Robot]:
    return [load_description(name) for name in bundled_descriptions()] + [seven_joint_chain()]


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--quick', action='store_true',
                        help='fewer repeats and smaller batches (a smoke run)')
    parser.add_argument('--repeats', type=int,
                        help='timing blocks per figure (median taken); default 9, quick 3')
    parser.add_argument('--calls', type=int,
                        help='calls per single-sample timing block; default 400, quick 100')
    parser.add_argument('--batch', type=int, nargs='+',
                        help='batch sizes; default 100000 1000000, quick 20000')
    parser.add_argument('--chunk', type=int, default=100_000,
                        help='samples per compute_outputs call in a batch')
    parser.add_argument('--loop-samples', type=int,
                        help='samples of the timed Pinocchio loop; default 20000, quick 2000')
    parser.add_argument('--json', type=Path, help='also write the results here')
    args = parser.parse_args(argv)
    repeats = args.repeats or (3 if args.quick else 9)
    calls = args.calls or (100 if args.quick else 400)
    batches = args.batch or ([20_000] if args.quick else [100_000, 1_000_000])
    loop_samples = args.loop_samples or (2_000 if args.quick else 20_000)

    info = machine()
    load_before = os.getloadavg()
    print(f"# core benchmark  {info['date']}")
    print(f"machine: {info['cpu']}, {info['cores']} cores; python {info['python']}, "
          f"numpy {info['numpy']}, pinocchio {info['pinocchio']}")
    print('load average (1, 5, 15 min) before: %.2f %.2f %.2f' % load_before)
    print(f'\n## single sample, all outputs (median of {repeats} blocks of {calls} calls)\n')
    print('| robot | joints | ours (µs) | Pinocchio (µs) | ours / Pinocchio | ours min..max (µs) '
          '| max |diff| |')
    print('|---|---|---|---|---|---|---|')
    singles = []
    for robot in robots():
        result = bench_single(robot, repeats, calls)
        singles.append(result)
        print(f'| {result.robot} | {result.dof} | {result.ours_us:.1f} | '
              f'{result.pinocchio_us:.1f} | {result.ratio:.2f} | '
              f'{result.ours_spread_us[0]:.1f}..{result.ours_spread_us[1]:.1f} | '
              f'{result.max_difference:.1e} |', flush=True)
    target = load_description(TARGET_ROBOT)
    stages = bench_stages(target, repeats, calls)
    print(f'\n{TARGET_ROBOT} stages (µs per call): '
          + ', '.join(f'{k} {v:.1f}' for k, v in stages.items()))

    batch_repeats = 3
    print(f'\n## batch, {TARGET_ROBOT} (median of {batch_repeats} runs; Pinocchio loop timed '
          f'on {loop_samples} samples and scaled)\n')
    print('| samples | ours (samples/s) | Pinocchio loop (samples/s) | ours / Pinocchio |')
    print('|---|---|---|---|')
    batch_results = []
    for samples in batches:
        result = bench_batch(target, samples, args.chunk, loop_samples, batch_repeats)
        batch_results.append(result)
        print(f'| {samples:,} | {result.ours_samples_per_s:,.0f} | '
              f'{result.pinocchio_loop_samples_per_s:,.0f} | {result.ratio:.2f} |', flush=True)

    load_after = os.getloadavg()
    print('\nload average (1, 5, 15 min) after: %.2f %.2f %.2f' % load_after)
    single_target = next(r for r in singles if r.robot == TARGET_ROBOT)
    agreement = max(r.max_difference for r in singles)
    print('\n## targets (issue 6)\n')
    print(f'- single sample {TARGET_ROBOT} <= {SINGLE_TARGET_US:.0f} µs: '
          f'{single_target.ours_us:.1f} µs -> '
          f"{'met' if single_target.ours_us <= SINGLE_TARGET_US else 'NOT met'}")
    worst_batch = min(r.ratio for r in batch_results)
    print(f'- batch >= {BATCH_TARGET_RATIO:.0f}x the Pinocchio loop: {worst_batch:.2f}x -> '
          f"{'met' if worst_batch >= BATCH_TARGET_RATIO else 'NOT met'}")
    print(f'- agreement with Pinocchio: max |diff| {agreement:.1e} '
          f"({'ok' if agreement <= AGREEMENT_TOLERANCE else 'MISMATCH'})")
    if args.json:
        args.json.write_text(json.dumps({
            'machine': info, 'load_before': load_before, 'load_after': load_after,
            'single': [asdict(r) for r in singles], 'stages_us': stages,
            'batch': [asdict(r) for r in batch_results],
        }, indent=2))
    return 0 if agreement <= AGREEMENT_TOLERANCE else 1


if __name__ == '__main__':
    sys.exit(main())
