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

Then the cost per sample of :meth:`MomentumObserver.push` (the live node's path) and of the
compiled observer (``compiled/observer.py``), against the one-sample ``compute_outputs`` of the
same workspace and the compiled kernel's ``compute``, interleaved in the same run (the ratios
are what to read on a shared machine); and the live node's compiled fast path of one input
(``StreamFastPath.push``: the stream's checks and fits, the kernel and the output bytes) without
and with the observer's part (``attach_observer``: the observer's step, the misfit rules and the
friction hint, the wrench fit and the bytes of the estimate's and the observer's topics).

``--friction``: instead, the issue's targets with the drives' friction (docs/drives.md's targets:
Coulomb 2 N m, viscous 1 N m s/rad, armature 0.05 kg m^2, offset 0.2 N m; the simulator's drives,
linearly implicit Euler at 2 kHz, the sensor noise of the targets), the observer fed the effort
less the friction and offset of a drive model: the simulator's, its Coulomb and viscous friction
``--friction-error`` low and high, and none (the rigid body only); ``K_O`` 50 1/s, ``k`` 8.

Run: ``.venv/bin/python bench/observer_accuracy.py`` (``--help`` for options; ``--quick`` for a
shorter free motion; ``--cost-only`` for the cost alone; ``--friction`` for the friction table).
"""

from __future__ import annotations

import argparse
from collections.abc import Callable
from pathlib import Path
import sys
import timeit
from typing import Any

from manip_kinematics.compiled.fast_path import FastPathStatus, StreamFastPath
from manip_kinematics.compiled.kernel import (
    CompiledCausalSavitzkyGolay,
    Kernel,
    kernel_available,
    make_computer,
)
from manip_kinematics.compiled.observer import CompiledMomentumObserver
from manip_kinematics.method.drive import DriveModel
from manip_kinematics.method.dynamics import DynamicsModel
from manip_kinematics.method.external import (
    chain_frames,
    estimate_external_wrench,
    gripper_jacobian,
    MAX_DAMPING,
    SINGULAR_THRESHOLD,
)
from manip_kinematics.method.observer import (
    CalibratingDetector,
    ContactDetector,
    ContactThresholds,
    external_wrench_from_torques,
    MomentumObserver,
    observe,
    ObserverConfig,
    ObserverSample,
)
from manip_kinematics.method.outputs import compute_outputs, make_workspace
from manip_kinematics.model.description import load_description, Robot
from manip_kinematics.ros.joint_state_input import JointStateReader
from manip_kinematics.ros.messages import (
    ContactOutputMessages,
    ExternalOutputMessages,
    SerializedOutputMessages,
)
from manip_kinematics.stream.external_loads import ExternalLoads, JointObserver, WrenchFit
from manip_kinematics.stream.joint_stream import JointStream, StreamConfig
from manip_kinematics.wire.output_table import (
    contact_topics,
    external_topics,
    output_topics,
    selected_topics,
)
import numpy as np
from rclpy.serialization import serialize_message
from sensor_msgs.msg import JointState

sys.path.insert(0, str(Path(__file__).resolve().parent.parent / 'test'))

from support.contact_sim import (  # noqa: E402
    ContactEvent,
    EFFORT_NOISE,
    POSITION_NOISE,
    simulate,
    UR5E_HOME,
    VELOCITY_NOISE,
)
from support.drive_sim import Drives  # noqa: E402

CALIBRATION_S = 5.0
DIRECTION = np.array([-1.0, 0.5, -0.5]) / np.sqrt(1.5)
SETTLE_S = 0.2


def cost(repeats: int) -> None:
    """
    Print the per-sample cost of the observer against one-sample compute_outputs.

    The numpy observer's push, the compiled one's (its Python face, which returns a fresh
    ObserverSample, and the bare C call, what a fast path makes), the numpy compute_outputs
    and the compiled kernel's compute of one sample, the wrench fit (numpy: frames, Jacobian,
    SVD; compiled: Kernel.external_wrench's C call) and ExternalLoads.apply with either
    observer, interleaved in the same run.
    """
    robot = load_description('ur5e')
    model = DynamicsModel.build(robot)
    config = ObserverConfig((50.0,) * robot.dof)
    observer = MomentumObserver(model, config)
    workspace = make_workspace(robot)
    q, qd, qdd = UR5E_HOME.copy(), np.full(robot.dof, 0.3), np.full(robot.dof, 0.5)
    effort = np.ones(robot.dof)
    stamp = [0]
    cases: dict[str, Callable[[], object]] = {}

    def push() -> None:
        stamp[0] += 2_000_000
        observer.push(stamp[0], q, qd, effort)

    cases['numpy observer push'] = push
    cases['numpy compute_outputs'] = lambda: compute_outputs(workspace, q, qd, qdd)
    if kernel_available():
        compiled_observer = CompiledMomentumObserver(robot, config)
        native = compiled_observer.native
        kernel = Kernel(robot)
        out = kernel.layout.new_buffer()

        def compiled_push() -> None:
            stamp[0] += 2_000_000
            compiled_observer.push(stamp[0], q, qd, effort)

        def native_push() -> None:
            stamp[0] += 2_000_000
            native.push(stamp[0], q, qd, effort)  # type: ignore[attr-defined]

        cases['compiled observer push'] = compiled_push
        cases['compiled observer C call'] = native_push
        cases['compiled kernel compute'] = lambda: kernel.compute(q, qd, qdd, out)
        fit = np.zeros(6 + robot.dof + 6 + 36 + 2)
        cases['compiled wrench fit C call'] = lambda: kernel.native.external_wrench(
            q, effort, fit, SINGULAR_THRESHOLD, MAX_DAMPING)

    def numpy_fit() -> object:
        jacobian = gripper_jacobian(robot, chain_frames(robot, q), in_gripper_axes=True)
        return estimate_external_wrench(jacobian, effort[None])

    cases['numpy wrench fit'] = numpy_fit
    for name, chosen in (('numpy', MomentumObserver(model, config)),
                         ('compiled', CompiledMomentumObserver(robot, config)
                          if kernel_available() else None)):
        if chosen is not None:
            cases[f'ExternalLoads.apply, {name} observer'] = _loads_apply(robot, chosen, stamp)
    if kernel_available():  # as the node wires it: the compiled observer and its kernel's fit
        wired = CompiledMomentumObserver(robot, config)
        cases['ExternalLoads.apply, compiled obs.+fit'] = _loads_apply(
            robot, wired, stamp, wired.kernel.external_wrench)
        for observed in (False, True):
            name = 'fast path push' + (', observer on' if observed else '')
            cases[name] = _fast_path_push(robot, observed, 20 * repeats * 3 + 100)
    best = dict.fromkeys(cases, float('inf'))
    for _ in range(5):  # interleaved, the best of each
        for name, case in cases.items():
            best[name] = min(best[name], min(timeit.repeat(case, number=repeats, repeat=3)))
    per = {name: seconds / repeats for name, seconds in best.items()}
    baseline = per['numpy compute_outputs']
    print(f'\nper sample (UR5e, best of 5 interleaved rounds of {repeats} calls):')
    for name, seconds in per.items():
        print(f'  {name:38s} {seconds * 1e6:8.2f} us  ratio to numpy compute_outputs '
              f'{seconds / baseline:6.3f}')
    if 'compiled kernel compute' in per:
        ratio = per['compiled observer C call'] / per['compiled kernel compute']
        print(f'  compiled observer C call / compiled kernel compute: {ratio:.2f}')


MINIMAL_TOPICS = {'publish_unstamped': False, 'publish_local': False, 'publish_stamped': True,
                  'publish_reactions': False, 'publish_efforts': True}
"""bench_live.py's ``minimal`` topic set."""


def _fast_path_push(robot: Robot, observed: bool, count: int) -> Callable[[], object]:
    """
    Return one call of the node's compiled fast path on the next of ``count`` JointStates.

    A 1 kHz motion with efforts, on a warm stream (the ``minimal`` topics); ``observed``: with
    the observer's part attached (thresholds given, its integral running), as the node does with
    ``external_estimator:=momentum_observer`` and its default topics.
    """
    names, dof = list(robot.joint_names), robot.dof
    start, reader = 1_700_000_000 * 10**9, JointStateReader()
    raws = []
    for k in range(count):
        t = k * 1e-3
        message = JointState(name=names,  # never at rest (a misfit at rest goes to Python)
                             position=(UR5E_HOME + 0.3 * t + 0.2 * np.sin(t)).tolist(),
                             velocity=np.full(dof, 0.3 + 0.2 * np.cos(t)).tolist(),
                             effort=(10.0 + np.sin(t + np.arange(dof))).tolist())
        message.header.stamp.sec, message.header.stamp.nanosec = divmod(start + k * 10**6, 10**9)
        raws.append(bytes(serialize_message(message)))
    stream = JointStream(robot.joint_names, StreamConfig(), fit=CompiledCausalSavitzkyGolay)
    computer = make_computer(robot)
    assert computer.kernel is not None
    messages = SerializedOutputMessages(names, selected_topics(output_topics(robot),
                                                               MINIMAL_TOPICS),
                                        computer.wrench_frame)
    fast = StreamFastPath(stream, computer.kernel, messages)
    warm = 0
    while not fast.armed:  # the Python path warms the stream
        fields = reader.read(raws[warm])
        sample = stream.push(fields.sec * 10**9 + fields.nanosec, 0, fields.name,
                             fields.position, fields.velocity, fields.effort)
        fast.rearm(fields.layout, sample is not None)
        warm += 1
    if observed:
        observer = CompiledMomentumObserver(robot, ObserverConfig((50.0,) * dof))
        thresholds = ContactThresholds((500.0,) * dof, (250.0,) * dof)
        loads = ExternalLoads(robot, None, observer=observer,
                              detector=CalibratingDetector(dof, thresholds),
                              wrench_fit=observer.kernel.external_wrench)
        given = [ExternalOutputMessages(names, external_topics(robot)),
                 ContactOutputMessages(names, contact_topics(robot))]
        assert fast.attach_observer(loads, given)
        steady = stream.steady_state()
        assert steady is not None
        observer.push(steady.last_time, steady.q, steady.qd, np.zeros(dof))  # running
    remaining = iter(raws[warm:])
    publish = FastPathStatus.PUBLISH

    def push() -> object:
        status = fast.push(next(remaining), 0)
        assert status == publish, status
        return status

    return push


def _loads_apply(robot: Robot, observer: JointObserver, stamp: list[int],
                 wrench_fit: WrenchFit | None = None) -> Callable[[], object]:
    """
    Return one call of the node's per-sample external loads with ``observer``.

    :meth:`ExternalLoads.apply` of one sample with efforts: the observer, the detector (its
    thresholds given), the drive model and the wrench fit, what the live node's Python path runs
    per input with ``external_estimator:=momentum_observer`` beyond the outputs. The compiled
    observer stands in for the numpy one by its interface (``JointObserver``); ``wrench_fit``
    the compiled kernel's fit for the numpy one, as the node wires it with the compiled observer.
    """
    thresholds = ContactThresholds((5.0,) * robot.dof, (2.5,) * robot.dof)
    loads = ExternalLoads(robot, None, observer=observer,
                          detector=CalibratingDetector(robot.dof, thresholds),
                          wrench_fit=wrench_fit)
    q, qd, qdd = (x[None] for x in (UR5E_HOME.copy(), np.full(robot.dof, 0.3),
                                    np.full(robot.dof, 0.5)))
    outputs = compute_outputs(robot, q, qd, qdd)
    effort = [np.ones(robot.dof)]

    def apply() -> object:
        stamp[0] += 2_000_000
        return loads.apply(outputs, q, [stamp[0]], list(effort), qd, qdd)

    return apply


FRICTION_DRIVES = Drives(coulomb=2.0, viscous=1.0, armature=0.05, offset=0.2)
"""The simulated drives of ``--friction``: docs/drives.md's targets."""


def contact_events(free: float) -> tuple[ContactEvent, ContactEvent]:
    """Return the 20 N and the 10 N contact, after the calibration and ``free`` s free motion."""
    strong_start = CALIBRATION_S + free + 1.0
    strong = ContactEvent(strong_start, strong_start + 1.0, tuple(20.0 * DIRECTION))
    weak = ContactEvent(strong_start + 2.5, strong_start + 3.5, tuple(10.0 * DIRECTION))
    return strong, weak


def windows(times: np.ndarray, free: float,
            strong: ContactEvent) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Return the calibration, the free-motion and the steady-contact masks of ``times``."""
    calibration = (times >= 0.1) & (times < CALIBRATION_S)
    free_window = (times >= CALIBRATION_S) & (times < CALIBRATION_S + free)
    steady = (times >= strong.start + SETTLE_S) & (times < strong.end)
    return calibration, free_window, steady


def detections(trace: Any, thresholds: ContactThresholds, times: np.ndarray,
               free_window: np.ndarray, events: tuple[Any, ...]) -> tuple[int, list[str]]:
    """
    Run the detector over ``trace``; return the false contacts and each event's delay.

    The false contacts: the onsets within ``free_window``; the delays: ms from each event's start
    to its first flagged sample (``'missed'``: none within the event).
    """
    detector = ContactDetector(thresholds, len(thresholds.high))
    flags = np.array([
        detector.push(ObserverSample(int(s), r, running, None)).contact
        for s, r, running in zip(trace.stamps, trace.external_torque, trace.running)
    ])
    onsets = np.flatnonzero(np.diff(flags[free_window].astype(int)) == 1).size + int(
        flags[free_window][0])
    delays = []
    for event in events:
        during = np.flatnonzero((times >= event.start) & (times < event.end) & flags)
        delays.append(f'{1e3 * (times[during[0]] - event.start):.0f}' if during.size
                      else 'missed')
    return onsets, delays


def friction_targets(free: float, seed: int, error: float) -> None:
    """Print the targets with friction, for drive models matched, ``error`` off, and none."""
    strong, weak = contact_events(free)
    robot = load_description('ur5e')
    recording = simulate(robot, weak.end + 1.0, [strong, weak], seed=seed, centre=UR5E_HOME,
                         integrator='euler', drives=FRICTION_DRIVES)
    model = DynamicsModel.build(robot)
    times = recording.times
    calibration, free_window, steady = windows(times, free, strong)
    print(f'UR5e with friction (Coulomb {FRICTION_DRIVES.coulomb} N m, viscous '
          f'{FRICTION_DRIVES.viscous} N m s/rad, armature {FRICTION_DRIVES.armature} kg m^2, '
          f'offset {FRICTION_DRIVES.offset} N m), 500 Hz, noise {POSITION_NOISE:g} rad, '
          f'{VELOCITY_NOISE:g} rad/s, {EFFORT_NOISE:g} N m; {free:g} s of free motion; '
          f'K_O 50 1/s, k 8; seed {seed}')
    print('| drive model (Coulomb, viscous) | high per joint (N m) | false contacts '
          '| delay 20 N (ms) | delay 10 N (ms) | force error 20 N (N rms) |')
    print('|---|---|---|---|---|---|')
    zeros = np.zeros_like(recording.qd)
    rigid = DriveModel.from_robot(robot)
    for label, scale in (('matched', 1.0), (f'{100 * error:g} % low', 1.0 - error),
                         (f'{100 * error:g} % high', 1.0 + error), ('none (rigid body)', None)):
        drives = rigid if scale is None else rigid.with_values(
            coulomb=np.full(robot.dof, float(FRICTION_DRIVES.coulomb) * scale),
            viscous=np.full(robot.dof, float(FRICTION_DRIVES.viscous) * scale),
            offset=np.full(robot.dof, float(FRICTION_DRIVES.offset)))
        torque = recording.effort - drives.drive_effort(recording.qd, zeros, zeros)
        observer = MomentumObserver(model, ObserverConfig((50.0,) * robot.dof))
        trace = observe(observer, recording.stamps, recording.q, recording.qd, torque)
        thresholds = ContactThresholds.from_free_motion(trace.external_torque[calibration])
        onsets, delays = detections(trace, thresholds, times, free_window, (strong, weak))
        wrench = external_wrench_from_torques(model, recording.q[steady],
                                              trace.external_torque[steady])
        force_error = np.sqrt(((wrench.wrench[:, :3] - recording.force_local[steady]) ** 2)
                              .sum(axis=1).mean())
        high = ', '.join(f'{h:.2f}' for h in thresholds.high)
        print(f'| {label} | {high} | {onsets} | {delays[0]} | {delays[1]} '
              f'| {force_error:.2f} |', flush=True)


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
    parser.add_argument('--friction', action='store_true',
                        help="only the targets with the drives' friction (module doc)")
    parser.add_argument('--friction-error', type=float, default=0.2,
                        help="the mis-identified model's friction error, a fraction")
    args = parser.parse_args()
    if args.cost_only:
        cost(args.repeats)
        return
    free = 10.0 if args.quick else args.free
    if args.friction:
        friction_targets(free, args.seed, args.friction_error)
        return
    strong, weak = contact_events(free)
    robot = load_description('ur5e')
    clean = simulate(robot, weak.end + 1.0, [strong, weak], seed=args.seed, centre=UR5E_HOME,
                     position_noise=0.0, velocity_noise=0.0, effort_noise=0.0)
    model = DynamicsModel.build(robot)
    times = clean.times
    calibration, free_window, steady = windows(times, free, strong)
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
            onsets, delays = detections(trace, thresholds, times, free_window, (strong, weak))
            print(f'| {gain:g} | {velocity_noise:g} | {effort_noise:g} | {factor:g} '
                  f'| {max(thresholds.high):.3f} | {onsets} | {delays[0]} | {delays[1]} '
                  f'| {force_error:.2f} |')
    cost(args.repeats)


if __name__ == '__main__':
    main()
