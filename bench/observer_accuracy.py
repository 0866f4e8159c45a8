"""
Detection delay and force accuracy of the momentum observer, against threshold and noise.

One seeded simulation of the UR5e (``test/support/contact_sim.py``: Pinocchio ``aba``, RK4 at
2 kHz, computed-torque tracking at up to 1 rad/s and 3 rad/s^2, sampled at 500 Hz): calibration
free motion (5 s), 60 s of free motion, then a 20 N and a 10 N contact at the gripper (1 s each).
The sensor noise is added afterwards, so every case sees the same motion: positions 2e-6 rad,
efforts ``--effort-noise`` N m, velocities ``--velocity-noise`` rad/s (the simulator's velocity
plus noise; 5.7e-3 rad/s is the noise of a finite difference of the noisy positions at 500 Hz).

For each gain ``K_O``, noise level and threshold factor ``k`` (``high = k rms(r)`` of the
calibration window, ``low = high / 2``), printed: the largest ``high`` (N m), false contacts in
the 60 s of free motion, the detection delay of each contact (ms, from its onset to the first
sample in contact), and the rms error of the estimated force during the steady 20 N contact (N).

Then the cost per sample of :meth:`MomentumObserver.push` (the live node's path), against the
one-sample ``compute_outputs`` of the same workspace in the same run (the ratio is what to read
on a shared machine).

Run: ``.venv/bin/python bench/observer_accuracy.py`` (``--help`` for options; ``--quick`` for a
shorter free motion; ``--cost-only`` for the cost alone).
"""

from __future__ import annotations

import argparse
from pathlib import Path
import sys
import timeit

from manip_kinematics.method.dynamics import DynamicsModel
from manip_kinematics.method.observer import (
    ContactDetector,
    ContactThresholds,
    external_wrench_from_torques,
    MomentumObserver,
    observe,
    ObserverConfig,
    ObserverSample,
)
from manip_kinematics.method.outputs import compute_outputs, make_workspace
from manip_kinematics.model.description import load_description
import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent / 'test'))

from support.contact_sim import (  # noqa: E402
    ContactEvent,
    EFFORT_NOISE,
    POSITION_NOISE,
    simulate,
    UR5E_HOME,
    VELOCITY_NOISE,
)

CALIBRATION_S = 5.0
DIRECTION = np.array([-1.0, 0.5, -0.5]) / np.sqrt(1.5)
SETTLE_S = 0.2


def cost(repeats: int) -> None:
    """Print the per-sample cost of the observer against one-sample compute_outputs."""
    robot = load_description('ur5e')
    model = DynamicsModel.build(robot)
    observer = MomentumObserver(model, ObserverConfig((50.0,) * robot.dof))
    workspace = make_workspace(robot)
    q, qd, qdd = UR5E_HOME.copy(), np.full(robot.dof, 0.3), np.full(robot.dof, 0.5)
    effort = np.ones(robot.dof)
    stamp = [0]

    def push() -> None:
        stamp[0] += 2_000_000
        observer.push(stamp[0], q, qd, effort)

    def outputs() -> None:
        compute_outputs(workspace, q, qd, qdd)

    rounds = []
    for _ in range(5):  # interleaved, the best of each
        rounds.append((min(timeit.repeat(push, number=repeats, repeat=3)),
                       min(timeit.repeat(outputs, number=repeats, repeat=3))))
    observer_s = min(r[0] for r in rounds) / repeats
    outputs_s = min(r[1] for r in rounds) / repeats
    print(f'\nper sample (UR5e, best of 5 interleaved rounds of {repeats}): observer push '
          f'{observer_s * 1e6:.0f} us, compute_outputs (one sample) {outputs_s * 1e6:.0f} us, '
          f'ratio {observer_s / outputs_s:.1f}')


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--free', type=float, default=60.0, help='free motion, s')
    parser.add_argument('--quick', action='store_true', help='10 s of free motion')
    parser.add_argument('--gains', type=float, nargs='+', default=[25.0, 50.0, 100.0])
    parser.add_argument('--velocity-noise', type=float, nargs='+',
                        default=[0.0, VELOCITY_NOISE, 2.0 * VELOCITY_NOISE, 5.7e-3])
    parser.add_argument('--effort-noise', type=float, nargs='+', default=[EFFORT_NOISE, 0.2])
    parser.add_argument('--factors', type=float, nargs='+', default=[5.0, 8.0, 12.0])
    parser.add_argument('--seed', type=int, default=0)
    parser.add_argument('--cost-only', action='store_true', help='only the cost per sample')
    parser.add_argument('--repeats', type=int, default=200, help='calls per timing round')
    args = parser.parse_args()
    if args.cost_only:
        cost(args.repeats)
        return
    free = 10.0 if args.quick else args.free
    strong_start = CALIBRATION_S + free + 1.0
    strong = ContactEvent(strong_start, strong_start + 1.0, tuple(20.0 * DIRECTION))
    weak = ContactEvent(strong_start + 2.5, strong_start + 3.5, tuple(10.0 * DIRECTION))
    robot = load_description('ur5e')
    clean = simulate(robot, weak.end + 1.0, [strong, weak], seed=args.seed, centre=UR5E_HOME,
                     position_noise=0.0, velocity_noise=0.0, effort_noise=0.0)
    model = DynamicsModel.build(robot)
    times = clean.times
    calibration = (times >= 0.1) & (times < CALIBRATION_S)
    free_window = (times >= CALIBRATION_S) & (times < CALIBRATION_S + free)
    steady = (times >= strong.start + SETTLE_S) & (times < strong.end)
    print(f'UR5e, 500 Hz, position noise {POSITION_NOISE:g} rad, {free:g} s of free motion '
          f'({int(free_window.sum())} samples), contacts of 20 N and 10 N; seed {args.seed}')
    print('| K_O (1/s) | velocity noise (rad/s) | effort noise (N m) | k | max high (N m) '
          '| false contacts | delay 20 N (ms) | delay 10 N (ms) | force error 20 N (N rms) |')
    print('|---|---|---|---|---|---|---|---|---|')
    cases = [(gain, v, e) for gain in args.gains for v in args.velocity_noise
             for e in args.effort_noise
             if gain == 50.0 or (v == VELOCITY_NOISE and e == EFFORT_NOISE)]
    for gain, velocity_noise, effort_noise in cases:
        rng = np.random.default_rng(args.seed + 1)
        q = clean.true_q + rng.normal(0.0, POSITION_NOISE, clean.true_q.shape)
        qd = clean.true_qd + rng.normal(0.0, velocity_noise, clean.true_qd.shape)
        effort = clean.true_effort + rng.normal(0.0, effort_noise, clean.true_effort.shape)
        observer = MomentumObserver(model, ObserverConfig((gain,) * robot.dof))
        trace = observe(observer, clean.stamps, q, qd, effort)
        wrench = external_wrench_from_torques(model, q[steady], trace.external_torque[steady])
        force_error = np.sqrt(((wrench.wrench[:, :3] - clean.force_local[steady]) ** 2)
                              .sum(axis=1).mean())
        for factor in args.factors:
            thresholds = ContactThresholds.from_free_motion(trace.external_torque[calibration],
                                                            factor=factor)
            detector = ContactDetector(thresholds, robot.dof)
            flags = np.array([
                detector.push(ObserverSample(int(s), r, running, None)).contact
                for s, r, running in zip(trace.stamps, trace.external_torque, trace.running)
            ])
            onsets = np.flatnonzero(np.diff(flags[free_window].astype(int)) == 1).size + int(
                flags[free_window][0])
            delays = []
            for event in (strong, weak):
                during = np.flatnonzero((times >= event.start) & (times < event.end) & flags)
                delays.append(f'{1e3 * (times[during[0]] - event.start):.0f}' if during.size
                              else 'missed')
            print(f'| {gain:g} | {velocity_noise:g} | {effort_noise:g} | {factor:g} '
                  f'| {max(thresholds.high):.3f} | {onsets} | {delays[0]} | {delays[1]} '
                  f'| {force_error:.2f} |')
    cost(args.repeats)


if __name__ == '__main__':
    main()
