"""
The momentum observer, the wrench from its torques, and collision detection.

Expected values come from closed forms (a pendulum held at rest: the discrete filter's step
response), from Pinocchio (the gripper Jacobian of a known wrench) and from the contact simulator
(:mod:`support.contact_sim`: Pinocchio's forward dynamics with a known force at the gripper, the
drives' friction, armature and offset of docs/drives.md's targets, and the sensor noise of the
issue's targets), never from the observer itself.
"""

from __future__ import annotations

import math

from manip_kinematics.method.drive import DriveModel
from manip_kinematics.method.dynamics import DynamicsModel
from manip_kinematics.method.observer import (
    CalibratingDetector,
    contact_intervals,
    ContactDetector,
    ContactSample,
    ContactThresholds,
    DEFAULT_GAIN,
    external_wrench_from_torques,
    MAX_GAIN,
    MomentumObserver,
    observe,
    ObserverConfig,
    ObserverSample,
    ObserverTrace,
)
from manip_kinematics.model.description import (
    bundled_descriptions,
    DEFAULT_COULOMB_SMOOTHING,
    load_description,
    load_description_text,
    robot_from_dict,
)
import numpy as np
import pinocchio as pin
import pytest
from support.contact_sim import (
    ContactEvent,
    MAX_ACCELERATION,
    Recording,
    SIM_RATE,
    simulate,
    UR5E_HOME,
    VELOCITY_NOISE,
)
from support.drive_sim import Drives
from support.reference_pinocchio import build
from support.small_arms import GRAVITY, PENDULUM, PENDULUM_COM, PENDULUM_MASS
import yaml

STEP_NS = 2_000_000
"""500 Hz."""

# --- the targets of the issue, on the simulated UR5e -------------------------------------------

CALIBRATION = (0.1, 5.0)
"""Free motion whose residuals set the thresholds, s."""
FREE_MOTION = (5.0, 65.0)
"""The 60 s of free motion that must raise no contact, s."""
CONTACT_DIRECTION = np.array([-1.0, 0.5, -0.5]) / math.sqrt(1.5)
"""Direction of the contact force at the gripper centre, base axes."""
STRONG = ContactEvent(66.0, 67.0, tuple(20.0 * CONTACT_DIRECTION))
"""A 20 N contact."""
WEAK = ContactEvent(68.5, 69.5, tuple(10.0 * CONTACT_DIRECTION))
"""A 10 N contact."""
DURATION = 70.5
"""Seconds simulated."""
STRONG_DETECTION_DELAY = 0.020
"""A 20 N contact must be detected within this, s."""
WEAK_DETECTION_DELAY = 0.050
"""A 10 N contact must be detected within this, s."""
STEADY_FORCE_RMS = 2.0
"""During a steady contact, the estimated force within this of the applied one, rms, N."""
SETTLE = 0.2
"""The steady part of a contact starts this long after its onset (10 time constants), s."""
RELEASE_WITHIN = 0.2
"""Contact must be over this long after the force is removed, s."""
CONSISTENCY_TOLERANCE = 0.02
"""Without noise or contact, the observer reads the simulator's free motion to within this, N m
(the simulator's zero-order hold of the torque against the observer's trapezoid)."""

DRIVES = Drives(coulomb=2.0, viscous=1.0, armature=0.05, offset=0.2)
"""The simulated drives: docs/drives.md's targets (Coulomb 2 N m, viscous 1 N m s/rad, armature
0.05 kg m^2, offset 0.2 N m on every joint)."""
FRICTION_ERROR = 0.2
"""The mis-identified model's Coulomb and viscous friction are this fraction off the drives'."""
ARMATURE_BIAS = DRIVES.armature * MAX_ACCELERATION
"""``I_a max|qdd|``, 0.05 kg m^2 times the reference's 3 rad/s^2, N m: what ``r`` carries when the
armature is left out of the observer's momentum (subtracting ``I_a qdd`` would need ``qdd``)."""
SAMPLE_FILTER = DEFAULT_GAIN * STEP_NS / 1e9 / (1.0 + DEFAULT_GAIN * STEP_NS / 1e9)
"""What one sample's unmodelled torque (times ``dt``) moves ``r`` by, ``K dt / (1 + K dt)``."""
THRESHOLD_FLOOR = (DEFAULT_GAIN * 2.0 * DRIVES.coulomb / SIM_RATE
                   + SAMPLE_FILTER * 3.0 * VELOCITY_NOISE * DRIVES.coulomb
                   / DEFAULT_COULOMB_SMOOTHING)
"""The lowest ``high`` of the calibration, N m (0.155). With the armature in the momentum, the
wrist's free-motion ``r`` is rms 0.013-0.015 N m, and 8 times that is below its values at velocity
reversals (up to 0.148 over the 60 s: the factor alone gave 77 samples of false contact): the
simulator's implicit-friction impulse (:data:`REVERSAL_IMPULSE` at its 2 kHz, 0.1) plus one
sample's friction error from 3 sigma of velocity noise on the ``tanh``'s slope ``Fc / eps``
(200 N m s/rad), seen through the filter (0.055)."""
FINE_SIM_RATE = 8000.0
"""Simulation steps per second of the armature's free-motion recording (4 per 2 kHz step)."""
REVERSAL_IMPULSE = DEFAULT_GAIN * 2.0 * DRIVES.coulomb / FINE_SIM_RATE
"""Bound on ``r`` from the simulator's linearly implicit friction, N m: each step ``h`` adds
``h f'(qd) qdd`` to the friction the observer evaluates at the samples, which over a velocity
reversal integrates to ``h (f(qd_after) - f(qd_before))``, at most ``h 2 Fc``; the observer reports
an unmodelled momentum impulse ``J`` as at most ``K_O J`` (its filter), decaying with ``1 / K_O``.
At 8 kHz, ``50 * 2 * 2 / 8000 = 0.025`` N m (at the 2 kHz of the other recordings it is 0.1)."""
ARMATURE_IN_MOMENTUM_TOLERANCE = CONSISTENCY_TOLERANCE + REVERSAL_IMPULSE
"""With matched friction and the armature in the momentum, free motion without noise reads within
this, N m (0.045, three times tighter than ``I_a max|qdd|`` = 0.15): the discretisation of the
simulator against the observer's trapezoid and filter lag (:data:`CONSISTENCY_TOLERANCE`), and the
reversal impulse of its implicit friction (:data:`REVERSAL_IMPULSE`). Measured 0.014."""
MISMATCHED_FORCE_RMS = 5.0
"""With the friction 20 % off, the steady 20 N force is within this, rms, N (measured 3.3-3.5 N:
the 2 N target is not met)."""


def drive_description(coulomb: float, viscous: float) -> dict[str, object]:
    """Return the bundled ur5e's description with a top ``drive:`` block, as a user writes it."""
    data = yaml.safe_load(bundled_descriptions()['ur5e'].read_text())
    data['drive'] = {'coulomb': coulomb, 'viscous': viscous, 'armature': DRIVES.armature,
                     'offset': DRIVES.offset}
    return dict(data)


def observed_torque(drives: DriveModel, effort: np.ndarray, qd: np.ndarray) -> np.ndarray:
    """Return the effort less the drive model's friction and offset: the node's observer input."""
    zeros = np.zeros_like(qd)
    torque: np.ndarray = effort - drives.drive_effort(qd, zeros, zeros)
    return torque


@pytest.fixture(scope='module')
def recording() -> Recording:
    return simulate(load_description('ur5e'), DURATION, [STRONG, WEAK], seed=0, centre=UR5E_HOME,
                    integrator='euler', drives=DRIVES)


@pytest.fixture(scope='module')
def model() -> DynamicsModel:
    return DynamicsModel.build(load_description('ur5e'))


@pytest.fixture(scope='module')
def matched_drives() -> DriveModel:
    return DriveModel.from_robot(robot_from_dict(drive_description(2.0, 1.0)))


def run_observer(recording: Recording, model: DynamicsModel, drives: DriveModel) -> ObserverTrace:
    observer = MomentumObserver(model, ObserverConfig(gain=(DEFAULT_GAIN,) * 6), drives.armature)
    return observe(observer, recording.stamps, recording.q, recording.qd,
                   observed_torque(drives, recording.effort, recording.qd))


@pytest.fixture(scope='module')
def trace(recording: Recording, model: DynamicsModel,
          matched_drives: DriveModel) -> ObserverTrace:
    return run_observer(recording, model, matched_drives)


def window(recording: Recording, start: float, end: float) -> np.ndarray:
    return (recording.times >= start) & (recording.times < end)


def calibrated_thresholds(recording: Recording, trace: ObserverTrace) -> ContactThresholds:
    return ContactThresholds.from_free_motion(
        trace.external_torque[window(recording, *CALIBRATION)], floor=THRESHOLD_FLOOR)


def detect(recording: Recording, trace: ObserverTrace) -> list[ContactSample]:
    detector = ContactDetector(calibrated_thresholds(recording, trace), 6)
    return [
        detector.push(ObserverSample(int(s), r, running, None))
        for s, r, running in zip(trace.stamps, trace.external_torque, trace.running)
    ]


@pytest.fixture(scope='module')
def detected(recording: Recording, trace: ObserverTrace) -> list[ContactSample]:
    return detect(recording, trace)


def detection_delay(recording: Recording, detected: list[ContactSample],
                    event: ContactEvent) -> float:
    during = window(recording, event.start, event.end)
    flags = np.array([sample.contact for sample in detected])
    first = np.flatnonzero(during & flags)
    assert first.size, f'the contact at {event.start} s was not detected'
    return float(recording.times[first[0]] - event.start)


def test_free_motion_of_60_s_at_500_hz_with_friction_raises_no_contact(
    recording: Recording, detected: list[ContactSample]
) -> None:
    free = window(recording, *FREE_MOTION)
    assert free.sum() == 30_000
    assert np.abs(recording.true_qd[free]).max() <= 1.0 + 1e-3  # the target's motion
    assert not any(sample.contact for sample, keep in zip(detected, free) if keep)


def test_without_the_drive_model_the_friction_reads_as_external_torque(
    recording: Recording, model: DynamicsModel
) -> None:
    first = slice(0, int(FREE_MOTION[0] * 1e9 / STEP_NS))  # the calibration's 5 s
    rigid = DriveModel.from_robot(load_description('ur5e'))
    observer = MomentumObserver(model, ObserverConfig(gain=(DEFAULT_GAIN,) * 6))
    part = observe(observer, recording.stamps[first], recording.q[first], recording.qd[first],
                   observed_torque(rigid, recording.effort[first], recording.qd[first]))
    moving = window(recording, 1.0, FREE_MOTION[0])[first, None] & (
        np.abs(recording.true_qd[first]) > 0.1)
    # r = -f(qd) - offset: at least the Coulomb friction where a joint moves
    assert (np.abs(part.external_torque[moving]) > 0.8 * DRIVES.coulomb).mean() > 0.9


def test_a_20_n_contact_is_detected_within_20_ms(
    recording: Recording, detected: list[ContactSample]
) -> None:
    assert detection_delay(recording, detected, STRONG) <= STRONG_DETECTION_DELAY


def test_a_10_n_contact_is_detected_within_50_ms(
    recording: Recording, detected: list[ContactSample]
) -> None:
    assert detection_delay(recording, detected, WEAK) <= WEAK_DETECTION_DELAY


def test_steady_20_n_force_is_estimated_within_2_n_rms(
    recording: Recording, trace: ObserverTrace, model: DynamicsModel
) -> None:
    steady = window(recording, STRONG.start + SETTLE, STRONG.end)
    estimate = external_wrench_from_torques(model, recording.q[steady],
                                            trace.external_torque[steady])
    error = estimate.wrench[:, :3] - recording.force_local[steady]
    assert np.sqrt((error**2).sum(axis=1).mean()) <= STEADY_FORCE_RMS
    # and the moment about M, which is zero
    assert np.sqrt((estimate.wrench[:, 3:] ** 2).sum(axis=1).mean()) <= STEADY_FORCE_RMS * 0.1


def test_contact_intervals_are_the_two_contacts(
    recording: Recording, detected: list[ContactSample]
) -> None:
    intervals = contact_intervals(recording.stamps, [sample.contact for sample in detected])
    assert len(intervals) == 2
    assert sum(sample.onset for sample in detected) == 2
    for (first, last), event in zip(intervals, (STRONG, WEAK)):
        assert event.start <= first / 1e9 <= event.start + WEAK_DETECTION_DELAY
        assert event.end - 0.002 <= last / 1e9 <= event.end + RELEASE_WITHIN


def test_the_joints_in_contact_are_those_the_force_loads_beyond_their_threshold(
    recording: Recording, trace: ObserverTrace, detected: list[ContactSample]
) -> None:
    thresholds = calibrated_thresholds(recording, trace)
    steady = np.flatnonzero(window(recording, STRONG.start + SETTLE, STRONG.end))
    loaded = np.abs(recording.external_torque[steady]) > 2.0 * np.array(thresholds.high)
    unloaded = np.abs(recording.external_torque[steady]) < 0.5 * np.array(thresholds.low)
    exceeding = np.array([detected[k].exceeding for k in steady])
    assert loaded.any()
    assert exceeding[loaded].all()
    assert not exceeding[unloaded].any()


FRICTIONLESS_CONTACT = ContactEvent(2.0, 3.0, STRONG.force)
"""The 20 N contact of the frictionless recording."""


@pytest.fixture(scope='module')
def frictionless() -> Recording:
    return simulate(load_description('ur5e'), FRICTIONLESS_CONTACT.end + 0.5,
                    [FRICTIONLESS_CONTACT], seed=0, centre=UR5E_HOME, integrator='euler')


def test_without_noise_or_friction_the_observer_reads_free_motion_as_no_external_torque(
    frictionless: Recording, model: DynamicsModel
) -> None:
    free = window(frictionless, 0.1, FRICTIONLESS_CONTACT.start)
    observer = MomentumObserver(model, ObserverConfig(gain=(DEFAULT_GAIN,) * 6))
    clean = observe(observer, frictionless.stamps, frictionless.true_q, frictionless.true_qd,
                    frictionless.true_effort)
    assert np.abs(clean.external_torque[free]).max() <= CONSISTENCY_TOLERANCE


FINE_DURATION = 3.0
"""Seconds of free motion in the armature's recording (the reference reaches 2.9 rad/s^2)."""


@pytest.fixture(scope='module')
def fine_driven() -> Recording:
    """Return free motion with the drives' friction, armature and offset, at 8 kHz inside."""
    return simulate(load_description('ur5e'), FINE_DURATION, seed=0, centre=UR5E_HOME,
                    integrator='euler', drives=DRIVES, sim_rate=FINE_SIM_RATE)


def clean_free_motion(recording: Recording, model: DynamicsModel, drives: DriveModel,
                      armature: np.ndarray) -> np.ndarray:
    """Return ``|r|`` of the noise-free samples after the first 0.1 s, the friction matched."""
    observer = MomentumObserver(model, ObserverConfig(gain=(DEFAULT_GAIN,) * 6), armature)
    clean = observe(observer, recording.stamps, recording.true_q, recording.true_qd,
                    observed_torque(drives, recording.true_effort, recording.true_qd))
    after: np.ndarray = np.abs(clean.external_torque[recording.times >= 0.1])
    return after


def test_with_the_armature_in_the_momentum_free_motion_reads_within_the_discretisation(
    fine_driven: Recording, model: DynamicsModel, matched_drives: DriveModel
) -> None:
    # p = (M + diag(I_a)) qd: the drives' I_a qdd is accounted for without qdd
    error = clean_free_motion(fine_driven, model, matched_drives, matched_drives.armature)
    assert error.max() <= ARMATURE_IN_MOMENTUM_TOLERANCE


def test_with_the_armature_left_out_of_the_momentum_free_motion_reads_its_inertia(
    fine_driven: Recording, model: DynamicsModel, matched_drives: DriveModel
) -> None:
    # I_a zeroed in the observer only: r carries -I_a qdd through the filter
    error = clean_free_motion(fine_driven, model, matched_drives, np.zeros(6))
    assert error.max() > ARMATURE_BIAS / 2.0


def test_a_bad_armature_is_refused_with_its_index(model: DynamicsModel) -> None:
    with pytest.raises(ValueError, match=r'armature\[2\]: must be a finite number >= 0'):
        MomentumObserver(model, ObserverConfig((DEFAULT_GAIN,) * 6), [0.0, 0.0, -0.1, 0, 0, 0])
    with pytest.raises(ValueError, match=r'armature: must have one value per joint \(6\)'):
        MomentumObserver(model, ObserverConfig((DEFAULT_GAIN,) * 6), [0.0])


def test_the_observer_follows_the_true_external_torque_during_a_contact(
    frictionless: Recording, model: DynamicsModel
) -> None:
    recording = frictionless
    steady = window(recording, FRICTIONLESS_CONTACT.start + SETTLE, FRICTIONLESS_CONTACT.end)
    observer = MomentumObserver(model, ObserverConfig(gain=(DEFAULT_GAIN,) * 6))
    clean = observe(observer, recording.stamps, recording.true_q, recording.true_qd,
                    recording.true_effort)
    # a first-order filter of gain K lags a signal of rate tau_ext' by at most max|tau_ext'| / K
    rate = np.diff(recording.external_torque[steady], axis=0) * (1e9 / STEP_NS)
    lag = np.abs(rate).max(axis=0) / DEFAULT_GAIN
    error = np.abs(clean.external_torque[steady] - recording.external_torque[steady])
    assert (error <= lag + CONSISTENCY_TOLERANCE).all()


def test_rk4_and_euler_simulations_read_the_same_to_the_consistency_tolerance(
    model: DynamicsModel,
) -> None:
    for integrator in ('rk4', 'euler'):
        short = simulate(load_description('ur5e'), 1.0, seed=3, centre=UR5E_HOME,
                         integrator=integrator)
        observer = MomentumObserver(model, ObserverConfig(gain=(DEFAULT_GAIN,) * 6))
        clean = observe(observer, short.stamps, short.true_q, short.true_qd, short.true_effort)
        assert np.abs(clean.external_torque).max() <= CONSISTENCY_TOLERANCE, integrator


# --- the same targets with the friction mis-identified -----------------------------------------


@pytest.fixture(scope='module', params=[1.0 - FRICTION_ERROR, 1.0 + FRICTION_ERROR],
                ids=['friction_20_percent_low', 'friction_20_percent_high'])
def mismatched(request: pytest.FixtureRequest, recording: Recording,
               model: DynamicsModel) -> tuple[ObserverTrace, list[ContactSample]]:
    scale = request.param
    drives = DriveModel.from_robot(robot_from_dict(drive_description(2.0 * scale, 1.0 * scale)))
    trace = run_observer(recording, model, drives)
    return trace, detect(recording, trace)


def test_mis_identified_friction_raises_the_thresholds_and_no_false_contact(
    recording: Recording, trace: ObserverTrace,
    mismatched: tuple[ObserverTrace, list[ContactSample]],
) -> None:
    wrong, detected = mismatched
    matched = np.array(calibrated_thresholds(recording, trace).high)
    raised = np.array(calibrated_thresholds(recording, wrong).high)
    # 8 rms of a friction error of 0.4 N m (Coulomb) + 0.2 N m s/rad (viscous): about 4 N m
    assert (raised > 2.0 * matched).all()
    assert (raised > 8.0 * FRICTION_ERROR * DRIVES.coulomb).all()
    free = window(recording, *FREE_MOTION)
    assert not any(sample.contact for sample, keep in zip(detected, free) if keep)


def test_mis_identified_friction_still_detects_both_contacts_within_50_ms(
    recording: Recording, mismatched: tuple[ObserverTrace, list[ContactSample]],
) -> None:
    _, detected = mismatched
    for event in (STRONG, WEAK):
        assert detection_delay(recording, detected, event) <= WEAK_DETECTION_DELAY


def steady_force_rms(recording: Recording, model: DynamicsModel, trace: ObserverTrace) -> float:
    steady = window(recording, STRONG.start + SETTLE, STRONG.end)
    estimate = external_wrench_from_torques(model, recording.q[steady],
                                            trace.external_torque[steady])
    error = estimate.wrench[:, :3] - recording.force_local[steady]
    return float(np.sqrt((error**2).sum(axis=1).mean()))


def test_mis_identified_friction_biases_the_steady_force_within_5_n_rms(
    recording: Recording, model: DynamicsModel, trace: ObserverTrace,
    mismatched: tuple[ObserverTrace, list[ContactSample]],
) -> None:
    wrong, _ = mismatched
    matched = steady_force_rms(recording, model, trace)
    assert matched < steady_force_rms(recording, model, wrong) <= MISMATCHED_FORCE_RMS


# --- the filter, by hand ------------------------------------------------------------------------

HELD_TORQUE = 0.7
"""Extra effort on the pendulum held at rest, N m: the environment's tau_ext is minus this."""


def held_pendulum(gain: float, samples: int) -> list[ObserverSample]:
    arm = load_description_text(PENDULUM)
    q = 0.4
    gravity = -PENDULUM_MASS * GRAVITY * PENDULUM_COM * math.sin(q)  # g(q), by hand
    observer = MomentumObserver(DynamicsModel.build(arm), ObserverConfig(gain=(gain,)))
    return [observer.push(k * STEP_NS, [q], [0.0], [gravity + HELD_TORQUE])
            for k in range(samples)]


def test_held_pendulum_follows_the_discrete_first_order_step_response() -> None:
    gain, dt = 50.0, STEP_NS / 1e9
    answers = held_pendulum(gain, 200)
    r = np.array([a.external_torque[0] for a in answers])
    # backward Euler on rd = K (tau_ext - r), tau_ext = -c from the first interval on:
    # r_0 = 0, r_k = (r_{k-1} - K dt c) / (1 + K dt)
    expected = np.zeros(200)
    for k in range(1, 200):
        expected[k] = (expected[k - 1] - gain * dt * HELD_TORQUE) / (1 + gain * dt)
    np.testing.assert_allclose(r, expected, rtol=0, atol=1e-12)
    assert r[-1] == pytest.approx(-HELD_TORQUE, abs=1e-6)
    # and close to the continuous response -c (1 - exp(-K t)) one time constant in
    k_tau = int(round(1 / gain / dt))
    assert r[k_tau] == pytest.approx(-HELD_TORQUE * (1 - math.exp(-1)), rel=0.1)


def test_the_first_sample_starts_the_integral_and_reports_zero() -> None:
    first = held_pendulum(50.0, 1)[0]
    assert first.restart == 'first_sample'
    assert not first.running.any()
    assert first.external_torque.tolist() == [0.0]


# --- the wrench -------------------------------------------------------------------------------


def test_wrench_from_torques_inverts_pinocchios_gripper_jacobian(model: DynamicsModel) -> None:
    robot = model.robot
    q = UR5E_HOME + np.array([0.1, -0.2, 0.3, 0.1, 0.2, -0.3])
    wrench_local = np.array([3.0, -12.0, 7.0, 0.4, -0.9, 1.1])
    arm = build(robot)
    pin.computeJointJacobians(arm.model, arm.data, q)
    pin.updateFramePlacements(arm.model, arm.data)
    jacobian = pin.getFrameJacobian(arm.model, arm.data, arm.gripper_frame, pin.LOCAL)
    torque = jacobian.T @ wrench_local  # tau_ext = J^T W_ext
    estimate = external_wrench_from_torques(model, q, torque)
    np.testing.assert_allclose(estimate.wrench[0], wrench_local, rtol=0, atol=1e-9)


# --- restarts and bad input -------------------------------------------------------------------


def feed(observer: MomentumObserver, recording: Recording, rows: range,
         effort: np.ndarray | None = None) -> list[ObserverSample]:
    effort = recording.effort if effort is None else effort
    return [observer.push(int(recording.stamps[k]), recording.q[k], recording.qd[k], effort[k])
            for k in rows]


@pytest.fixture(scope='module')
def short_recording() -> Recording:
    return simulate(load_description('ur5e'), 0.5, seed=5, centre=UR5E_HOME, integrator='euler')


def test_push_gives_the_answers_of_observe(model: DynamicsModel,
                                           short_recording: Recording) -> None:
    rec = short_recording
    streamed = feed(MomentumObserver(model, ObserverConfig((DEFAULT_GAIN,) * 6)), rec,
                    range(len(rec.stamps)))
    batch = observe(MomentumObserver(model, ObserverConfig((DEFAULT_GAIN,) * 6)), rec.stamps,
                    rec.q, rec.qd, rec.effort)
    np.testing.assert_allclose(np.array([a.external_torque for a in streamed]),
                               batch.external_torque, rtol=0, atol=1e-9)


def test_a_non_finite_effort_stops_only_that_joint_and_is_counted(
    model: DynamicsModel, short_recording: Recording
) -> None:
    rec = short_recording
    effort = rec.effort.copy()
    effort[100:103, 2] = np.nan
    effort[150, 4] = np.inf
    observer = MomentumObserver(model, ObserverConfig((DEFAULT_GAIN,) * 6))
    answers = feed(observer, rec, range(len(rec.stamps)), effort)
    clean = feed(MomentumObserver(model, ObserverConfig((DEFAULT_GAIN,) * 6)), rec,
                 range(len(rec.stamps)))
    torque = np.array([a.external_torque for a in answers])
    running = np.array([a.running for a in answers])
    assert np.isfinite(torque).all()
    assert observer.stopped.tolist() == [0, 0, 3, 0, 1, 0]
    assert not running[100:104, 2].any() and running[104:, 2].all()
    others = [0, 1, 3, 5]
    np.testing.assert_array_equal(torque[:, others],
                                  np.array([a.external_torque for a in clean])[:, others])
    # the stopped joint restarts from its own momentum and reads free motion again
    assert np.abs(torque[110:, 2]).max() < 1.0


def test_a_non_finite_position_restarts_every_joint(model: DynamicsModel,
                                                    short_recording: Recording) -> None:
    rec = short_recording
    observer = MomentumObserver(model, ObserverConfig((DEFAULT_GAIN,) * 6))
    feed(observer, rec, range(10))
    bad = observer.push(int(rec.stamps[10]), np.full(6, np.nan), rec.qd[10], rec.effort[10])
    again = observer.push(int(rec.stamps[11]), rec.q[11], rec.qd[11], rec.effort[11])
    assert not bad.running.any() and bad.external_torque.tolist() == [0.0] * 6
    assert again.restart == 'non_finite_state'
    assert observer.restarts['non_finite_state'] == 1


@pytest.mark.parametrize('cause, stamp_offset_ns', [
    ('stamp_backwards', -3 * STEP_NS), ('gap', 300_000_000),
])
def test_a_time_jump_restarts_the_integral(model: DynamicsModel, short_recording: Recording,
                                           cause: str, stamp_offset_ns: int) -> None:
    rec = short_recording
    observer = MomentumObserver(model, ObserverConfig((DEFAULT_GAIN,) * 6))
    feed(observer, rec, range(20))
    answer = observer.push(int(rec.stamps[19]) + stamp_offset_ns, rec.q[20], rec.qd[20],
                           rec.effort[20])
    assert answer.restart == cause
    assert observer.restarts[cause] == 1
    assert not answer.running.any()


def test_reset_on_demand_restarts_the_integral(model: DynamicsModel,
                                               short_recording: Recording) -> None:
    rec = short_recording
    observer = MomentumObserver(model, ObserverConfig((DEFAULT_GAIN,) * 6))
    feed(observer, rec, range(20))
    observer.reset()
    answer = feed(observer, rec, range(20, 21))[0]
    assert answer.restart == 'reset' and observer.restarts['reset'] == 1


@pytest.mark.parametrize('gain, key', [
    ((50.0, 50.0, 0.0, 50.0, 50.0, 50.0), r'observer\.gain\[2\]'),
    ((50.0, -1.0, 50.0, 50.0, 50.0, 50.0), r'observer\.gain\[1\]'),
    ((50.0, 50.0, 50.0, 50.0, 50.0, math.nan), r'observer\.gain\[5\]'),
    ((50.0, 50.0, 50.0, 2 * MAX_GAIN, 50.0, 50.0), r'observer\.gain\[3\]'),
    ((50.0,) * 5, r'observer\.gain: must have one value per joint \(6\)'),
])
def test_a_bad_gain_is_refused_with_its_parameter_name(model: DynamicsModel, gain: tuple,
                                                       key: str) -> None:
    with pytest.raises(ValueError, match=key):
        MomentumObserver(model, ObserverConfig(gain))
    observer = MomentumObserver(model, ObserverConfig((DEFAULT_GAIN,) * 6))
    with pytest.raises(ValueError, match=key):
        observer.set_gain(gain)
    assert observer.gain.tolist() == [DEFAULT_GAIN] * 6  # the running gain is kept


def test_a_bad_reset_gap_is_refused_with_its_parameter_name(model: DynamicsModel) -> None:
    with pytest.raises(ValueError, match=r'observer\.reset_gap'):
        MomentumObserver(model, ObserverConfig((DEFAULT_GAIN,) * 6, reset_gap=0.0))


def test_observe_refuses_mismatched_shapes_naming_the_argument(model: DynamicsModel) -> None:
    observer = MomentumObserver(model, ObserverConfig((DEFAULT_GAIN,) * 6))
    with pytest.raises(ValueError, match=r'tau_joint: expected shape \(3, 6\)'):
        observe(observer, [0, 1, 2], np.zeros((3, 6)), np.zeros((3, 6)), np.zeros((3, 5)))


# --- collision detection ----------------------------------------------------------------------


def sample(stamp: int, values: list[float], running: bool = True) -> ObserverSample:
    return ObserverSample(stamp, np.array(values), np.full(len(values), running), None)


def test_detector_turns_on_above_high_and_off_below_low_per_joint() -> None:
    detector = ContactDetector(ContactThresholds(high=(1.0, 2.0), low=(0.5, 1.0)), 2)
    sequence = [[0.9, 0.0], [1.1, 0.0], [0.6, 0.0], [0.4, 0.0], [-1.2, 2.1], [0.0, 1.5],
                [0.0, 0.9]]
    expected = [[False, False], [True, False], [True, False], [False, False], [True, True],
                [False, True], [False, False]]
    answers = [detector.push(sample(k, values)) for k, values in enumerate(sequence)]
    assert [a.exceeding.tolist() for a in answers] == expected
    assert [a.contact for a in answers] == [False, True, True, False, True, True, False]
    assert [a.onset for a in answers] == [False, True, False, False, True, False, False]
    assert detector.contacts == 2


def test_a_joint_that_is_not_running_is_not_in_contact() -> None:
    detector = ContactDetector(ContactThresholds(high=(1.0,), low=(0.5,)), 1)
    assert detector.push(sample(0, [3.0])).contact
    assert not detector.push(sample(1, [3.0], running=False)).contact


def test_thresholds_from_free_motion_are_factor_times_the_rms() -> None:
    residuals = np.array([[0.1, -2.0], [-0.1, 2.0], [0.1, 2.0], [-0.1, -2.0]])
    thresholds = ContactThresholds.from_free_motion(residuals, factor=5.0, release_ratio=0.4,
                                                    floor=1.0)
    assert thresholds.high == pytest.approx((1.0, 10.0))  # 5 * 0.1 is below the floor
    assert thresholds.low == pytest.approx((0.4, 4.0))


@pytest.mark.parametrize('high, low, key', [
    ((1.0, 0.0), (0.5, 0.0), r'contact\.high\[1\]'),
    ((1.0, 2.0), (1.5, 1.0), r'contact\.low\[0\]'),
    ((1.0, math.inf), (0.5, 1.0), r'contact\.high\[1\]'),
    ((1.0,), (0.5,), r'contact\.high: must have one value per joint \(2\)'),
])
def test_bad_thresholds_are_refused_with_their_names(high: tuple, low: tuple, key: str) -> None:
    with pytest.raises(ValueError, match=key):
        ContactDetector(ContactThresholds(high, low), 2)


def test_contact_intervals_are_the_runs_of_contact() -> None:
    assert contact_intervals(range(6), [0, 1, 1, 0, 1, 0]) == [(1, 2), (4, 4)]
    assert contact_intervals(range(3), [1, 1, 1]) == [(0, 2)]
    assert contact_intervals(range(3), [0, 0, 0]) == []


def test_calibrating_detector_sets_thresholds_from_the_first_seconds() -> None:
    detector = CalibratingDetector(1, calibration=0.01, factor=2.0, release_ratio=0.5)
    noise = [0.1, -0.1] * 3  # rms 0.1: high = 0.2, low = 0.1
    answers = [detector.push(sample(k * STEP_NS, [value])) for k, value in enumerate(noise)]
    assert answers[:5] == [None] * 5 and not detector.calibrating  # 10 ms reached at sample 5
    assert detector.detector is not None
    assert detector.detector.thresholds.high == pytest.approx((0.2,))
    assert detector.detector.thresholds.low == pytest.approx((0.1,))
    later = [detector.push(sample((6 + k) * STEP_NS, [v])) for k, v in enumerate([0.25, 0.05])]
    assert [a.contact for a in later if a is not None] == [True, False]
    assert detector.contacts == 1


def test_calibrating_detector_sets_no_threshold_below_its_floor() -> None:
    detector = CalibratingDetector(2, calibration=0.01, factor=2.0, release_ratio=0.5, floor=0.5)
    noise = [[0.1, 1.0], [-0.1, -1.0]] * 3  # rms 0.1 and 1.0: 2 x rms = 0.2 (< floor) and 2.0
    for k, values in enumerate(noise):
        detector.push(sample(k * STEP_NS, values))
    assert detector.detector is not None
    assert detector.detector.thresholds.high == pytest.approx((0.5, 2.0))
    assert detector.detector.thresholds.low == pytest.approx((0.25, 1.0))


@pytest.mark.parametrize('options, key', [
    ({'calibration': 0.0}, r'contact\.calibration'),
    ({'factor': -1.0}, r'contact\.factor'),
    ({'floor': -0.1}, r'contact\.floor'),
    ({'thresholds': ContactThresholds((1.0,), (2.0,))}, r'contact\.low\[0\]'),
])
def test_calibrating_detector_refuses_bad_options_by_name(options: dict, key: str) -> None:
    with pytest.raises(ValueError, match=key):
        CalibratingDetector(1, **options)
