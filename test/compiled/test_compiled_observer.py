"""
The momentum observer in C (``compiled/observer.py``, ``observer.c``).

Its terms ``p = M qd``, ``C^T qd``, ``g`` are held to the numpy reference
(:func:`~manip_kinematics.method.dynamics.momentum_terms`) to rounding and, independently, to
Pinocchio's ``crba``, ``computeCoriolisMatrix`` and ``computeGeneralizedGravity``, and with the
drives' armature ``p = (M + diag(I_a)) qd`` to ``crba`` of a model whose ``armature`` holds
``I_a``; its answers (with and without armature),
sample by sample over long recordings with restarts, stops, resets and gain changes, to the numpy
:class:`~manip_kinematics.method.observer.MomentumObserver`; its drive model to
:class:`~manip_kinematics.method.drive.DriveModel`; its contact hysteresis to
:class:`~manip_kinematics.method.observer.ContactDetector`.
"""

from __future__ import annotations

from dataclasses import replace

from manip_kinematics.compiled import kernel
from manip_kinematics.compiled.observer import CompiledMomentumObserver
from manip_kinematics.method.drive import DriveModel
from manip_kinematics.method.dynamics import DynamicsModel, momentum_terms
from manip_kinematics.method.external import WrenchEstimate
from manip_kinematics.method.observer import (
    CalibratingDetector,
    ContactDetector,
    ContactThresholds,
    MomentumObserver,
    ObserverConfig,
    ObserverSample,
)
from manip_kinematics.method.outputs import compute_outputs
from manip_kinematics.model.description import (
    EffortMeaning,
    load_description,
    load_description_text,
    Robot,
)
from manip_kinematics.stream.external_loads import ExternalLoads
import numpy as np
import pinocchio as pin
import pytest
from support.contact_sim import ContactEvent, Recording, simulate, UR5E_HOME
from support.random_chains import random_chain, random_states, seven_joint_chain
from support.reference_pinocchio import build
from support.small_arms import PENDULUM

pytestmark = pytest.mark.skipif(not kernel.kernel_available(), reason=str(kernel.BUILD_PROBLEM))

REFERENCE_TOLERANCE = 1e-12
"""Agreement with the numpy reference (N m, N m s): the same equations, another summation."""
RESIDUAL_TOLERANCE_PER_GAIN = 2e-14
"""Agreement of ``r`` with the numpy observer per 1/s of ``K_O`` (N m s): ``r = K_O e / (1 + K_O
dt)`` scales the rounding of ``e = p - p_0 - s`` (a few ulps of a momentum of ~10 N m s) by
``K_O``; 1e-12 N m at the default 50 1/s."""
REFERENCE_RELATIVE = 1e-12
"""Relative part of the agreement of ``r``."""
WRENCH_TOLERANCE = 1e-9
"""Agreement of the wrench fitted to ``r`` (N, N m): ``r``'s agreement through the gripper
Jacobian's pseudo-inverse."""
PINOCCHIO_TOLERANCE = 1e-9
"""Agreement with Pinocchio's terms (N m, N m s), as test/method/test_dynamics.py."""
GAIN = 50.0
"""``K_O`` of the recordings, 1/s."""
STEP_NS = 2_000_000
"""The recordings' sample period (500 Hz)."""

BUNDLED_ARMS = ('ur5e', 'angular_3dof', 'cartesian_3dof', 'cylindrical_3dof', 'spherical_3dof')
RANDOM_CHAIN_SEEDS = range(400, 412)
"""Random 6-joint chains with prismatic joints, gripper offsets and payloads."""


def robots() -> list[Robot]:
    return [load_description(name) for name in BUNDLED_ARMS] + [
        random_chain(seed) for seed in RANDOM_CHAIN_SEEDS] + [
        load_description_text(PENDULUM), seven_joint_chain(),
        *(random_chain(430 + dof, dof=dof) for dof in (1, 2, 4, 5))]


def test_the_robots_cover_every_kind_of_chain() -> None:
    arms = robots()
    kinds = [{j.type.value for j in robot.joints} for robot in arms]
    assert {'revolute'} in kinds and {'prismatic'} in kinds and {'revolute', 'prismatic'} in kinds
    assert any(robot.payload.mass > 0.0 for robot in arms)
    assert any(robot.payload.mass == 0.0 for robot in arms)
    assert {robot.dof for robot in arms} >= set(range(1, 8))


@pytest.mark.parametrize('robot', robots(), ids=lambda robot: robot.name)
def test_terms_equal_the_numpy_reference(robot: Robot) -> None:
    observer = CompiledMomentumObserver(robot, ObserverConfig((GAIN,) * robot.dof))
    model = DynamicsModel.build(robot)
    states = random_states(robot, seed=robot.dof + len(robot.name), samples=6)
    for q, qd in zip(states.q, states.qd):
        ours, reference = observer.terms(q, qd), momentum_terms(model, q, qd)
        for name in ('momentum', 'coriolis_transpose', 'gravity'):
            np.testing.assert_allclose(getattr(ours, name), getattr(reference, name), rtol=0,
                                       atol=REFERENCE_TOLERANCE, err_msg=name)


@pytest.mark.parametrize('with_armature', [False, True], ids=['rigid', 'armature'])
@pytest.mark.parametrize('robot', robots(), ids=lambda robot: robot.name)
def test_terms_match_pinocchio(robot: Robot, with_armature: bool) -> None:
    arm = build(robot)
    armature = some_armature(robot, robot.dof + 17) if with_armature else np.zeros(robot.dof)
    observer = CompiledMomentumObserver(robot, ObserverConfig((GAIN,) * robot.dof),
                                        armature=armature if with_armature else None)
    states = random_states(robot, seed=3 * robot.dof + 1 + with_armature, samples=4)
    for q, qd in zip(states.q, states.qd):
        # Pinocchio's M(q) (without model.armature: the noble stack's crba does not add it)
        mass = np.array(pin.crba(arm.model, arm.data, q))
        mass = np.triu(mass) + np.triu(mass, 1).T + np.diag(armature)
        coriolis = np.array(pin.computeCoriolisMatrix(arm.model, arm.data, q, qd))
        gravity = np.array(pin.computeGeneralizedGravity(arm.model, arm.data, q))
        terms = observer.terms(q, qd)
        # p = (M(q) + diag(I_a)) qd; C^T qd and g without it
        np.testing.assert_allclose(terms.momentum[0], mass @ qd, rtol=0,
                                   atol=PINOCCHIO_TOLERANCE)
        np.testing.assert_allclose(terms.coriolis_transpose[0], coriolis.T @ qd, rtol=0,
                                   atol=PINOCCHIO_TOLERANCE)
        np.testing.assert_allclose(terms.gravity[0], gravity, rtol=0, atol=PINOCCHIO_TOLERANCE)


def test_terms_with_a_payload_match_pinocchio_with_that_payload() -> None:
    robot = load_description('ur5e')
    payload = replace(robot.payload, mass=3.0, com=(0.01, -0.02, 0.05))
    observer = CompiledMomentumObserver(robot, ObserverConfig((GAIN,) * 6), payload)
    arm = build(robot, payload)
    states = random_states(robot, seed=8, samples=3)
    for q, qd in zip(states.q, states.qd):
        mass = np.array(pin.crba(arm.model, arm.data, q))
        mass = np.triu(mass) + np.triu(mass, 1).T
        gravity = np.array(pin.computeGeneralizedGravity(arm.model, arm.data, q))
        terms = observer.terms(q, qd)
        np.testing.assert_allclose(terms.momentum[0], mass @ qd, rtol=0,
                                   atol=PINOCCHIO_TOLERANCE)
        np.testing.assert_allclose(terms.gravity[0], gravity, rtol=0, atol=PINOCCHIO_TOLERANCE)


@pytest.fixture(scope='module')
def recording() -> Recording:
    """4 s of the UR5e at 500 Hz with a 20 N contact, noisy (support.contact_sim)."""
    return simulate(load_description('ur5e'), 4.0, [ContactEvent(2.0, 3.0, (0.0, 0.0, -20.0))],
                    seed=11, centre=UR5E_HOME, integrator='euler')


def both(robot: Robot, gain: float = GAIN, armature: np.ndarray | None = None
         ) -> tuple[MomentumObserver, CompiledMomentumObserver]:
    config = ObserverConfig((gain,) * robot.dof)
    return MomentumObserver(DynamicsModel.build(robot), config, armature), \
        CompiledMomentumObserver(robot, config, armature=armature)


def some_armature(robot: Robot, seed: int) -> np.ndarray:
    """Return an ``I_a`` per joint, 0.01-0.2 (kg m^2, kg for a prismatic joint)."""
    armature: np.ndarray = np.random.default_rng(seed).uniform(0.01, 0.2, size=robot.dof)
    return armature


def assert_same(ours: ObserverSample, reference: ObserverSample, context: object,
                gain: float = GAIN) -> None:
    np.testing.assert_allclose(ours.external_torque, reference.external_torque,
                               rtol=REFERENCE_RELATIVE, atol=RESIDUAL_TOLERANCE_PER_GAIN * gain,
                               err_msg=str(context))
    np.testing.assert_array_equal(ours.running, reference.running, err_msg=str(context))
    assert ours.restart == reference.restart, context


def test_a_long_recording_gives_the_answers_of_the_numpy_observer(recording: Recording) -> None:
    reference, ours = both(load_description('ur5e'))
    for k, stamp in enumerate(recording.stamps.tolist()):
        args = (stamp, recording.q[k], recording.qd[k], recording.effort[k])
        assert_same(ours.push(*args), reference.push(*args), k)
    assert ours.restarts == reference.restarts == {
        'first_sample': 1, 'reset': 0, 'stamp_backwards': 0, 'gap': 0, 'non_finite_state': 0}


def test_the_contact_reads_the_same_on_both(recording: Recording) -> None:
    reference, ours = both(load_description('ur5e'))
    thresholds = ContactThresholds((3.0,) * 6, (1.5,) * 6)
    detector = ContactDetector(thresholds, 6)
    ours.set_thresholds(thresholds)
    onsets = 0
    for k, stamp in enumerate(recording.stamps.tolist()):
        args = (stamp, recording.q[k], recording.qd[k], recording.effort[k])
        expected = detector.push(reference.push(*args))
        ours.push(*args)
        found = ours.detect(stamp)
        np.testing.assert_array_equal(found.exceeding, expected.exceeding, err_msg=str(k))
        assert (found.contact, found.onset) == (expected.contact, expected.onset), k
        onsets += found.onset
    assert onsets >= 1 and ours.contacts == detector.contacts == onsets


def hostile_sequence(recording: Recording, seed: int) -> list[tuple[str, tuple]]:
    """Return the recording's samples with restarts, stops, resets and gain changes mixed in."""
    rng = np.random.default_rng(seed)
    events: list[tuple[str, tuple]] = []
    offset = 0
    for k, stamp in enumerate(recording.stamps.tolist()):
        q, qd, effort = (x[k].copy() for x in (recording.q, recording.qd, recording.effort))
        roll = rng.uniform()
        if roll < 0.01:
            effort[rng.integers(6)] = rng.choice([np.nan, np.inf, -np.inf])
        elif roll < 0.012:
            q[rng.integers(6)] = np.nan
        elif roll < 0.014:
            qd[rng.integers(6)] = np.inf
        elif roll < 0.016:
            offset -= 5 * STEP_NS  # a stamp going backwards
        elif roll < 0.018:
            offset += 400_000_000  # a gap longer than reset_gap
        elif roll < 0.020:
            events.append(('reset', ()))
        elif roll < 0.022:
            events.append(('set_gain', (tuple(rng.uniform(1.0, 500.0, size=6)),)))
        events.append(('push', (stamp + offset, q, qd, effort)))
    return events


@pytest.mark.parametrize('seed', [1, 2, 3])
def test_restarts_stops_resets_and_gain_changes_agree(recording: Recording, seed: int) -> None:
    reference, ours = both(load_description('ur5e'))
    for k, (what, args) in enumerate(hostile_sequence(recording, seed)):
        if what == 'push':
            assert_same(ours.push(*args), reference.push(*args), k, float(ours.gain.max()))
        else:
            getattr(ours, what)(*args)
            getattr(reference, what)(*args)
    assert ours.restarts == reference.restarts
    assert sum(ours.restarts.values()) > 3
    np.testing.assert_array_equal(ours.stopped, reference.stopped)
    assert ours.stopped.sum() > 0


@pytest.mark.parametrize('seed', [420, 421, 422])
@pytest.mark.parametrize('with_armature', [False, True], ids=['rigid', 'armature'])
def test_random_chains_with_random_efforts_agree(seed: int, with_armature: bool) -> None:
    robot = random_chain(seed)
    armature = some_armature(robot, seed) if with_armature else None
    reference, ours = both(robot, gain=200.0, armature=armature)
    rng = np.random.default_rng(seed)
    t = np.arange(1500) * 1e-3
    phase = rng.uniform(0, 2 * np.pi, size=robot.dof)
    q = np.sin(2.0 * t[:, None] + phase) * 0.8
    qd = 1.6 * np.cos(2.0 * t[:, None] + phase)
    effort = rng.normal(scale=5.0, size=q.shape)
    for k in range(t.size):
        args = (k * 1_000_000, q[k], qd[k], effort[k])
        assert_same(ours.push(*args), reference.push(*args), k, gain=200.0)


def test_the_drive_model_turns_efforts_into_the_torque_the_numpy_observer_is_given(
    recording: Recording,
) -> None:
    robot = load_description('ur5e')
    base = DriveModel.from_robot(robot)
    meanings = (EffortMeaning.TORQUE, EffortMeaning.CURRENT, EffortMeaning.GRAVITY_COMPENSATED,
                EffortMeaning.TORQUE, EffortMeaning.CURRENT, EffortMeaning.TORQUE)
    drives = replace(base.with_values(
        coulomb=[1.0, 2.0, 0.5, 0.3, 0.2, 0.1], viscous=[0.5, 0.4, 0.3, 0.2, 0.1, 0.05],
        armature=[0.2, 0.15, 0.1, 0.05, 0.02, 0.01],
        smoothing=[0.01, 0.02, 0.01, 0.05, 0.01, 0.01], offset=[0.1, -0.2, 0.0, 0.05, 0.0, 0.3],
        scale=[1.0, 12.5, 1.0, 1.0, -8.0, 1.0], current_offset=[0.0, 0.1, 0.0, 0.0, -0.05, 0.0],
    ), meaning=meanings)
    reference, ours = both(robot, armature=drives.armature)
    ours.set_drive(drives)
    zeros = np.zeros((1, 6))
    for k, stamp in enumerate(recording.stamps[:600].tolist()):
        q, qd, effort = recording.q[k], recording.qd[k], recording.effort[k]
        gravity = compute_outputs(robot, q, np.zeros(6), np.zeros(6)).reactions.effort
        torque = drives.joint_torque_from_effort(effort[None], gravity)
        tau = (torque - drives.drive_effort(qd[None], zeros, zeros))[0]
        assert_same(ours.push_effort(stamp, q, qd, effort), reference.push(stamp, q, qd, tau), k)


def test_a_long_recording_with_armature_gives_the_answers_of_the_numpy_observer(
    recording: Recording,
) -> None:
    robot = load_description('ur5e')
    reference, ours = both(robot, armature=some_armature(robot, 5))
    for k, stamp in enumerate(recording.stamps.tolist()):
        args = (stamp, recording.q[k], recording.qd[k], recording.effort[k])
        assert_same(ours.push(*args), reference.push(*args), k)


def test_a_drive_model_of_another_armature_is_refused_naming_it() -> None:
    robot = load_description('ur5e')
    observer = CompiledMomentumObserver(robot, ObserverConfig((GAIN,) * 6),
                                        armature=[0.05] * 6)
    with pytest.raises(ValueError, match=r"drives\.armature: .* is not the observer's"):
        observer.set_drive(DriveModel.from_robot(robot).with_values(armature=[0.04] * 6))
    observer.set_drive(DriveModel.from_robot(robot).with_values(armature=[0.05] * 6))


def test_a_bad_armature_is_refused_with_its_index_here_and_in_c() -> None:
    robot = load_description('ur5e')
    with pytest.raises(ValueError, match=r'armature\[4\]: must be a finite number >= 0'):
        CompiledMomentumObserver(robot, ObserverConfig((GAIN,) * 6),
                                 armature=[0.0, 0.0, 0.0, 0.0, float('nan'), 0.0])
    extension = kernel.extension()
    assert extension is not None
    native = kernel.Kernel(robot).native
    with pytest.raises(ValueError, match=r'armature\[1\]: expected a finite number >= 0'):
        extension.MomentumObserver(native, np.full(6, GAIN), np.array([0, -1.0, 0, 0, 0, 0]),
                                   1_000_000, ('a', 'b', 'c', 'd', 'e'))
    with pytest.raises(ValueError, match='armature: expected 6 values'):
        extension.MomentumObserver(native, np.full(6, GAIN), np.zeros(5), 1_000_000,
                                   ('a', 'b', 'c', 'd', 'e'))


def test_an_effort_meaning_none_stops_that_joint_and_counts_it(recording: Recording) -> None:
    robot = load_description('ur5e')
    meanings = (EffortMeaning.TORQUE,) * 5 + (EffortMeaning.NONE,)
    ours = CompiledMomentumObserver(robot, ObserverConfig((GAIN,) * 6))
    ours.set_drive(replace(DriveModel.from_robot(robot), meaning=meanings))
    answers = [ours.push_effort(s, recording.q[k], recording.qd[k], recording.effort[k])
               for k, s in enumerate(recording.stamps[:50].tolist())]
    assert not any(a.running[5] for a in answers) and answers[-1].running[:5].all()
    assert ours.stopped.tolist() == [0, 0, 0, 0, 0, 50]


def test_the_held_pendulum_step_is_the_module_example() -> None:
    observer = CompiledMomentumObserver(load_description('ur5e'), ObserverConfig((GAIN,) * 6))
    q, rest = np.array([0.0, -1.2, 1.0, -1.4, -1.6, 0.0]), np.zeros(6)
    gravity = observer.terms(q, rest).gravity[0]
    first = observer.push(0, q, rest, gravity)
    second = observer.push(2_000_000, q, rest, gravity + 1.0)
    dt = 0.002
    assert first.external_torque.tolist() == [0.0] * 6 and first.restart == 'first_sample'
    # e = -dt (beta_0 + beta_1) / 2 + ... with p constant: r = -K dt / 2 / (1 + K dt)
    np.testing.assert_allclose(second.external_torque, -GAIN * dt / 2 / (1 + GAIN * dt),
                               rtol=0, atol=RESIDUAL_TOLERANCE_PER_GAIN * GAIN)


@pytest.mark.parametrize('gain, key', [
    ((50.0, 50.0, 0.0, 50.0, 50.0, 50.0), r'observer\.gain\[2\]'),
    ((50.0,) * 5 + (1e9,), r'observer\.gain\[5\]'),
    ((50.0,) * 5, r'observer\.gain: must have one value per joint'),
])
def test_a_bad_gain_is_refused_with_its_parameter_name(gain: tuple, key: str) -> None:
    robot = load_description('ur5e')
    with pytest.raises(ValueError, match=key):
        CompiledMomentumObserver(robot, ObserverConfig(gain))
    observer = CompiledMomentumObserver(robot, ObserverConfig((GAIN,) * 6))
    with pytest.raises(ValueError, match=key):
        observer.set_gain(gain)
    assert observer.gain.tolist() == [GAIN] * 6


def test_bad_thresholds_are_refused_with_their_names() -> None:
    observer = CompiledMomentumObserver(load_description('ur5e'), ObserverConfig((GAIN,) * 6))
    with pytest.raises(ValueError, match=r'contact\.low\[1\]'):
        observer.set_thresholds(ContactThresholds((1.0,) * 6, (0.5, 2.0, 0.5, 0.5, 0.5, 0.5)))
    with pytest.raises(ValueError, match='no thresholds set'):
        observer.detect(0)


def test_arrays_of_the_wrong_length_are_refused_naming_the_argument() -> None:
    observer = CompiledMomentumObserver(load_description('ur5e'), ObserverConfig((GAIN,) * 6))
    with pytest.raises(ValueError, match='qd: expected 6 values'):
        observer.push(0, np.zeros(6), np.zeros(5), np.zeros(6))


CONDITION_RELATIVE = 1e-9
"""Agreement of the fit's condition number (a ratio of singular values near 1e2 on the UR5e)."""
CALIBRATION_S = 1.0
"""Calibration of the detector in the ExternalLoads test: free motion (the contact is at 2 s)."""


@pytest.mark.parametrize('given', [True, False], ids=['given_thresholds', 'calibrated'])
def test_external_loads_estimate_and_detect_the_same_with_the_compiled_observer(
    recording: Recording, given: bool,
) -> None:
    """
    The compiled observer drops into ExternalLoads (the node's path) for the numpy one.

    Once the thresholds are known (given, or calibrated from the first second) the compiled
    observer carries the hysteresis (``ExternalLoads.shared_detector``), and its contact flags
    and onset count are those of the numpy ContactDetector.
    """
    robot = load_description('ur5e')
    config = ObserverConfig((GAIN,) * 6)
    thresholds = ContactThresholds((3.0,) * 6, (1.5,) * 6) if given else None
    compiled = CompiledMomentumObserver(robot, config)
    fitted: list[int] = []

    def compiled_fit(q: np.ndarray, residual: np.ndarray) -> WrenchEstimate:
        fitted.append(1)
        return compiled.kernel.external_wrench(q, residual)

    loads = [ExternalLoads(robot, None, observer=observer,
                           detector=CalibratingDetector(6, thresholds, CALIBRATION_S),
                           wrench_fit=fit)
             for observer, fit in ((MomentumObserver(DynamicsModel.build(robot), config), None),
                                   (compiled, compiled_fit))]
    assert loads[0].shared_detector is None and loads[1].shared_detector is not None
    # one sample per apply (as live), then batches of 25 (a backlog)
    starts = list(range(0, 50)) + list(range(50, 1500, 25))
    contacts = flagged = 0
    for start, end in zip(starts, starts[1:] + [1500]):
        rows = slice(start, end)
        q, qd, qdd = recording.q[rows], recording.qd[rows], np.zeros_like(recording.q[rows])
        outputs = compute_outputs(robot, q, qd, qdd)
        stamps = recording.stamps[rows].tolist()
        efforts = list(recording.effort[rows])
        (_, reference), (_, ours) = (load.apply(outputs, q, stamps, efforts, qd, qdd)
                                     for load in loads)
        for k, (mine, theirs) in enumerate(zip(ours, reference)):
            assert (mine is None) == (theirs is None), start + k
            if mine is not None and theirs is not None and theirs.wrench is not None:
                assert mine.wrench is not None
                np.testing.assert_allclose(mine.wrench, theirs.wrench, rtol=REFERENCE_RELATIVE,
                                           atol=WRENCH_TOLERANCE, err_msg=str(start + k))
        for k, (mine_observed, their_observed) in enumerate(zip(loads[1].observed.batch,
                                                                loads[0].observed.batch)):
            assert (mine_observed.contact is None) == (their_observed.contact is None), start + k
            if mine_observed.contact is None or their_observed.contact is None:
                continue
            flagged += 1
            assert mine_observed.contact.contact == their_observed.contact.contact, start + k
            np.testing.assert_array_equal(mine_observed.contact.exceeding,
                                          their_observed.contact.exceeding, err_msg=str(start + k))
            assert mine_observed.contact.onset == their_observed.contact.onset, start + k
            contacts += mine_observed.contact.contact
    assert contacts > 0
    # calibrating: the samples up to the one CALIBRATION_S after the first, that one included
    assert flagged == (1500 if given else 1500 - round(CALIBRATION_S * 500) - 1)
    shared = loads[1].shared_detector
    calibrated = loads[0].detector.detector if loads[0].detector is not None else None
    assert shared is not None and calibrated is not None
    assert shared.thresholds is not None
    for ours, theirs in ((shared.thresholds.high, calibrated.thresholds.high),
                         (shared.thresholds.low, calibrated.thresholds.low)):
        # from each observer's own r in free motion: r's agreement
        np.testing.assert_allclose(ours, theirs, rtol=REFERENCE_RELATIVE,
                                   atol=RESIDUAL_TOLERANCE_PER_GAIN * GAIN)
    assert loads[1].contacts == loads[0].contacts == calibrated.contacts > 0
    assert loads[1].observed.not_running == loads[0].observed.not_running
    assert loads[0].fit.estimates == loads[1].fit.estimates > 1000
    assert len(fitted) >= loads[1].fit.estimates  # the compiled fit made them
    # the figures /diagnostics shows of the last fit (the compiled one's own SVD)
    ours_fit, their_fit = loads[1].fit, loads[0].fit
    assert ours_fit.estimate is not None and their_fit.estimate is not None
    np.testing.assert_allclose(ours_fit.estimate.singular_values[ours_fit.sample],
                               their_fit.estimate.singular_values[their_fit.sample],
                               rtol=REFERENCE_RELATIVE)
    np.testing.assert_allclose(ours_fit.period_max_condition, their_fit.period_max_condition,
                               rtol=CONDITION_RELATIVE)
