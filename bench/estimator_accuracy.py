"""
Accuracy and lag of the live joint-acceleration estimate (JointStream) on a smooth motion.

The motion is a sinusoid per frequency, ``q = A sin(2 pi f t)``, sampled at each rate with
wall-clock epoch stamps (plus optional stamp jitter and position quantisation). Each case runs the
real :class:`manip_kinematics.stream.joint_stream.JointStream` twice: with measured velocities
(``qdd`` from a fit of ``order`` to ``qd``) and with positions only (``qd``, ``qdd`` from a fit of
``order + 1`` to ``q``). Printed per case, against the closed form ``qdd = -A (2 pi f)^2 sin(2 pi f
t)``:

- max and RMS acceleration error, in % of the acceleration amplitude ``A (2 pi f)^2``;
- lag: the delay ``d`` minimising ``sum (qdd_est(t_k) - qdd(t_k - d))^2`` (golden-section search
  on the closed form), in ms; positive means the estimate lags.

Run: ``.venv/bin/python bench/estimator_accuracy.py`` (``--help`` for options).

``--arm`` (issue 21, item 6) measures what the estimate costs downstream instead: the simulated
ur5e of ``test/support/drive_sim.py`` (the evaluation trajectory of ``bench/drive_accuracy.py``,
noise-free, once per rate), positions with white noise ``--position-noise``, through the real
``JointStream`` with measured velocities and without, for each Savitzky-Golay ``--windows`` x
``--orders`` and each ``CausalKalman`` ``--kalman`` density; printed: the drive effort error at
the estimated state (the simulator's own drive model) against the simulator's motor torque (rms
of the worst joint, largest) and the free-motion force estimated from efforts with 0.05 N m of
noise (rms, peak). Tables in docs/estimation.md.

    .venv/bin/python bench/estimator_accuracy.py --arm --rates 100 500 1000 \
        --position-noise 2e-6 2e-5 --windows 5 15 31 61 --kalman 10 100 1000
"""

from __future__ import annotations

import argparse
import math

from manip_kinematics.stream.joint_stream import JointStream, StreamConfig
import numpy as np

EPOCH = 1.7e9  # s, wall-clock stamps as a ROS node sees them
LAG_SEARCH = 0.2  # s, the lag is searched in [-LAG_SEARCH, LAG_SEARCH]
GOLDEN_TOLERANCE = 1e-7  # s


def run_case(rate: float, freq: float, window: int, order: int, measured_velocity: bool,
             args: argparse.Namespace):
    rng = np.random.default_rng(args.seed)
    count = int(args.duration * rate)
    local = np.arange(count) / rate
    if args.jitter > 0:
        local = local + rng.uniform(-args.jitter, args.jitter, count) / rate
    epoch_ns = round(EPOCH * 1e9)
    stamps_ns = [epoch_ns + round(x * 1e9) for x in local]  # integer ns, as the node passes them
    local = (np.array(stamps_ns, dtype=np.int64) - epoch_ns) * 1e-9  # the times the stamps denote
    omega = 2.0 * math.pi * freq
    q = args.amplitude * np.sin(omega * local)
    qd = args.amplitude * omega * np.cos(omega * local)
    if args.resolution > 0:
        q = np.round(q / args.resolution) * args.resolution
    if args.velocity_noise > 0:
        qd = qd + rng.normal(scale=args.velocity_noise, size=count)
    stream = JointStream(['j'], StreamConfig(window=window, order=order))
    times, estimates = [], []
    for k in range(count):
        velocity = [qd[k]] if measured_velocity else []
        sample = stream.push(stamps_ns[k], stamps_ns[k], ['j'], [q[k]], velocity, [])
        if sample is not None:
            times.append((sample.stamp - epoch_ns) * 1e-9)
            estimates.append(sample.qdd[0])
    t = np.asarray(times)
    est = np.asarray(estimates)
    amplitude = args.amplitude * omega**2
    keep = t >= args.settle
    t, est = t[keep], est[keep]
    truth = -amplitude * np.sin(omega * t)
    error = est - truth
    lag = fit_lag(t, est, lambda s: -amplitude * np.sin(omega * s))
    return (
        100.0 * np.max(np.abs(error)) / amplitude,
        100.0 * np.sqrt(np.mean(error**2)) / amplitude,
        1e3 * lag,
    )


def fit_lag(t, estimate, truth) -> float:
    """
    Return the delay ``d`` in ``[-LAG_SEARCH, LAG_SEARCH]`` minimising the squared error.

    The squared error: ``|estimate - truth(t - d)|^2``.
    """

    def cost(d: float) -> float:
        return float(np.sum((estimate - truth(t - d)) ** 2))

    grid = np.linspace(-LAG_SEARCH, LAG_SEARCH, 801)
    best = grid[int(np.argmin([cost(d) for d in grid]))]
    low, high = best - (grid[1] - grid[0]), best + (grid[1] - grid[0])
    ratio = (math.sqrt(5.0) - 1.0) / 2.0
    while high - low > GOLDEN_TOLERANCE:
        a, b = high - ratio * (high - low), low + ratio * (high - low)
        if cost(a) < cost(b):
            high = b
        else:
            low = a
    return 0.5 * (low + high)


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument('--rates', type=float, nargs='+', default=[100.0, 1000.0], help='Hz')
    parser.add_argument(
        '--freqs', type=float, nargs='+', default=[1.0, 2.0], help='motion frequencies, Hz'
    )
    parser.add_argument('--windows', type=int, nargs='+', default=[5, 7, 15, 31])
    parser.add_argument('--order', type=int, default=2, help='StreamConfig.order')
    parser.add_argument('--amplitude', type=float, default=1.0, help='rad')
    parser.add_argument('--duration', type=float, default=3.0, help='s per case')
    parser.add_argument('--settle', type=float, default=0.5, help='s ignored at the start')
    parser.add_argument('--jitter', type=float, default=0.0,
                        help='stamp jitter, fraction of the period (uniform +-)')
    parser.add_argument(
        '--resolution', type=float, default=0.0, help='position quantisation step, rad (0: none)'
    )
    parser.add_argument('--velocity-noise', type=float, default=0.0,
                        help='std of white noise on measured qd, rad/s')
    parser.add_argument('--seed', type=int, default=1)
    parser.add_argument('--arm', action='store_true',
                        help='effort error and free-motion force on the simulated ur5e')
    parser.add_argument('--position-noise', type=float, nargs='+', default=[2e-6, 2e-5],
                        help='--arm: white position noise, rad')
    parser.add_argument('--orders', type=int, nargs='+', default=[2],
                        help='--arm: StreamConfig.order values')
    parser.add_argument('--kalman', type=float, nargs='*', default=[],
                        help='--arm: process noise densities of CausalKalman to try')
    args = parser.parse_args()
    if args.arm:
        arm_main(args)
        return
    print(
        f'motion q = {args.amplitude} sin(2 pi f t); order {args.order}; jitter {args.jitter}; '
        f'resolution {args.resolution} rad; velocity noise {args.velocity_noise} rad/s; '
        'errors in % of the acceleration amplitude'
    )
    header = (
        f"{'rate Hz':>8} {'f Hz':>5} {'window':>6} {'span ms':>8} | {'qd measured: max%':>17} "
        f"{'rms%':>7} {'lag ms':>7} | {'positions only: max%':>20} {'rms%':>7} {'lag ms':>7}"
    )
    print(header)
    print('-' * len(header))
    for rate in args.rates:
        for freq in args.freqs:
            for window in args.windows:
                if window < args.order + 3:
                    continue
                measured = run_case(rate, freq, window, args.order, True, args)
                positions = run_case(rate, freq, window, args.order, False, args)
                span = 1e3 * (window - 1) / rate
                print(
                    f'{rate:8.0f} {freq:5.1f} {window:6d} {span:8.1f} | {measured[0]:17.3f} '
                    f'{measured[1]:7.3f} {measured[2]:7.2f}'
                    f' | {positions[0]:20.3f} {positions[1]:7.3f} {positions[2]:7.2f}'
                )


# --- effort error on the simulated ur5e (issue 21 item 6) ----------------------------------------

ARM_SECONDS = 12.0
"""Length of each simulated run (the first :data:`ARM_SETTLE` s are not scored)."""
ARM_SETTLE = 1.0
EFFORT_NOISE = 0.05
"""Effort noise (N m, white), on the efforts the free-motion force is estimated from."""


def arm_runs(rates):  # type: ignore[no-untyped-def]
    """Simulate the evaluation trajectory of bench/drive_accuracy.py at each rate, noise-free."""
    import sys
    from pathlib import Path
    sys.path.insert(0, str(Path(__file__).resolve().parent.parent / 'test'))
    from support.drive_sim import Drives, fourier_reference, simulate
    from manip_kinematics.model.description import load_description
    robot = load_description('ur5e')
    truth = Drives(coulomb=2.0, viscous=1.0, armature=0.05, offset=0.2)
    reference = fourier_reference(robot, 101, amplitude=0.6, base_hz=0.13)
    return robot, truth, {rate: simulate(robot, reference, ARM_SECONDS, truth, rate_hz=rate)
                          for rate in rates}


def arm_case(robot, truth, run, estimator, sigma_q, measured_velocity, rng):  # type: ignore
    """
    Return the drive effort error and the free-motion force of one estimator on one run.

    ``estimator``: ``('savgol', window, order)`` or ``('kalman', order, process_noise)``: what
    :class:`JointStream` differentiates with (``order`` is ``StreamConfig.order``; positions are
    fitted with ``order + 1``).
    """
    from manip_kinematics.method.drive import DriveModel
    from manip_kinematics.method.external import (chain_frames, estimate_external_wrench,
                                                  gripper_jacobian, to_base_axes)
    from manip_kinematics.method.outputs import compute_outputs
    from manip_kinematics.stream.estimation import CausalKalman
    names = list(robot.joint_names)
    q = run.true_q + rng.normal(0.0, sigma_q, run.true_q.shape)
    effort = run.motor_torque + 0.2 + rng.normal(0.0, EFFORT_NOISE, run.true_q.shape)
    kind = estimator[0]
    if kind == 'savgol':
        config = StreamConfig(window=estimator[1], order=estimator[2])
        stream = JointStream(names, config)
    else:
        order, density = estimator[1], estimator[2]
        config = StreamConfig(window=order + 3, order=order)
        velocity_noise = 1e-12  # the simulated velocities are exact: a tiny measurement noise

        def fit(dof: int, window: int, fit_order: int) -> CausalKalman:
            noise = sigma_q if fit_order == order + 1 else velocity_noise
            return CausalKalman(dof, fit_order, noise, density, warmup=max(window, 50))
        stream = JointStream(names, config, fit=fit)
    index = {int(s): k for k, s in enumerate(run.stamps_ns)}
    rows, qd, qdd = [], [], []
    for k, stamp in enumerate(run.stamps_ns.tolist()):
        velocity = list(run.true_qd[k]) if measured_velocity else []
        sample = stream.push(stamp, stamp, names, list(q[k]), velocity, [])
        if sample is not None:
            rows.append(index[sample.stamp])
            qd.append(sample.qd)
            qdd.append(sample.qdd)
    rows_arr = np.array(rows)
    keep = run.stamps_ns[rows_arr] - run.stamps_ns[0] >= ARM_SETTLE * 1e9
    rows_arr = rows_arr[keep]
    qd_arr, qdd_arr = np.array(qd)[keep], np.array(qdd)[keep]
    model = DriveModel.from_robot(robot).with_values(
        coulomb=[2.0] * 6, viscous=[1.0] * 6, armature=[0.05] * 6, offset=[0.2] * 6,
        smoothing=[truth.eps] * 6)
    q_used = q[rows_arr]
    rigid = compute_outputs(robot, q_used, qd_arr, qdd_arr).reactions.effort
    drive = model.drive_effort(qd_arr, qdd_arr, rigid)
    error = drive - (run.motor_torque[rows_arr] + 0.2)
    frames = chain_frames(robot, q_used)
    fit_w = estimate_external_wrench(gripper_jacobian(robot, frames, in_gripper_axes=True),
                                     effort[rows_arr] - drive)
    force = np.linalg.norm(to_base_axes(frames, fit_w.wrench)[:, :3], axis=1)
    return (float(np.sqrt(np.mean(error ** 2, axis=0)).max()), float(np.abs(error).max()),
            float(np.sqrt(np.mean(force ** 2))), float(force.max()))


def arm_main(args: argparse.Namespace) -> None:
    runs = arm_runs(args.rates)
    robot, truth, by_rate = runs
    print(f'ur5e, {ARM_SECONDS:g} s per run (first {ARM_SETTLE:g} s not scored), effort noise '
          f'{EFFORT_NOISE} N m; drive error: worst joint rms / max over joints [N m]; '
          'free |F| rms / peak [N]\n')
    print('| rate [Hz] | sigma_q [rad] | velocities | estimator | drive error rms / max '
          '[N m] | free \\|F\\| rms / peak [N] |')
    print('| --- | --- | --- | --- | --- | --- |')
    estimators = [('savgol', w, o) for w in args.windows for o in args.orders]
    estimators += [('kalman', 2, d) for d in args.kalman]
    for rate in args.rates:
        for sigma_q in args.position_noise:
            for measured in (True, False):
                for estimator in estimators:
                    if estimator[0] == 'savgol' and estimator[1] < estimator[2] + 3:
                        continue
                    rng = np.random.default_rng(args.seed)
                    rms, peak, f_rms, f_peak = arm_case(robot, truth, by_rate[rate], estimator,
                                                        sigma_q, measured, rng)
                    if estimator[0] == 'savgol':
                        label = f'SG window {estimator[1]}, order {estimator[2]}'
                    else:
                        label = f'Kalman order {estimator[1]}, q {estimator[2]:g}'
                    print(f"| {rate:g} | {sigma_q:g} | {'measured' if measured else 'from q'} "
                          f'| {label} | {rms:.3f} / {peak:.2f} | {f_rms:.2f} / {f_peak:.1f} |',
                          flush=True)


if __name__ == '__main__':
    main()
