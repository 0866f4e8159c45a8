"""
Payload identification.

The regressor against Pinocchio, recovery of the 10 parameters from exact and noisy efforts, honest
standard errors, what static poses and 3-joint arms cannot determine.
"""

from __future__ import annotations

import math

from manip_kinematics.method.identification import Fit, fit_payload, NormalEquations
from manip_kinematics.method.payload_regressor import (
    body_jacobian,
    effort_rows,
    PARAMETER_NAMES,
    payload_body,
    payload_parameters,
)
from manip_kinematics.model.description import load_description, RigidBody, Robot
import numpy as np
import pytest
from support.payload_recordings import pinocchio_efforts, sine_motion, TOOL
from support.random_chains import random_chain, random_states, seven_joint_chain

REGRESSOR_TOLERANCE = 1e-10
"""Agreement of A pi with Pinocchio's payload share of the efforts (N m, N)."""
EXACT_TOLERANCE = 1e-8
"""Recovery of the parameters from exact efforts."""
STANDARD_ERRORS = 4.0
"""A noisy estimate must lie within this many of its standard errors of the truth."""
NOISE = 0.05
"""Effort noise of the noisy cases (N m), about a UR5e's joint torque noise."""

ROBOTS = [
    (name, load_description(name))
    for name in ('ur5e', 'angular_3dof', 'spherical_3dof', 'cylindrical_3dof')
]
ROBOTS += ([('seven_joint', seven_joint_chain())]
           + [(f'random_{s}', random_chain(s, dof=2 + s % 6)) for s in range(400, 406)])
IDS = [name for name, _ in ROBOTS]


def _equations(
    robot: Robot, q: np.ndarray, qd: np.ndarray, qdd: np.ndarray, measured: np.ndarray
) -> NormalEquations:
    rows = effort_rows(robot, q, qd, qdd)
    equations = NormalEquations(robot.dof)
    equations.add(rows.regressor, measured - rows.model_effort)
    return equations


def _static_poses(
    robot: Robot, count: int, seed: int
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    q = random_states(robot, seed=seed, samples=count).q
    return q, np.zeros_like(q), np.zeros_like(q)


@pytest.mark.parametrize(('name', 'robot'), ROBOTS, ids=IDS)
def test_regressor_times_parameters_is_pinocchios_payload_share_of_the_efforts(
    name: str, robot: Robot
) -> None:
    states = random_states(robot, seed=31, samples=6)
    with_tool = pinocchio_efforts(robot, TOOL, states.q, states.qd, states.qdd)
    without = pinocchio_efforts(robot, RigidBody.massless(), states.q, states.qd, states.qdd)
    rows = effort_rows(robot, states.q, states.qd, states.qdd)
    np.testing.assert_allclose(
        rows.regressor @ payload_parameters(TOOL), with_tool - without, atol=REGRESSOR_TOLERANCE
    )
    np.testing.assert_allclose(rows.model_effort, without, atol=REGRESSOR_TOLERANCE)


def test_parameters_and_body_round_trip_and_the_body_jacobian_matches_finite_differences() -> None:
    parameters = payload_parameters(TOOL)
    body = payload_body(parameters)
    np.testing.assert_allclose(body.com, TOOL.com, atol=1e-15)
    np.testing.assert_allclose(body.inertia, TOOL.inertia, atol=1e-15)
    np.testing.assert_allclose(parameters[1:4], TOOL.mass * TOOL.com)

    def flat(p: np.ndarray) -> np.ndarray:
        b = payload_body(p)
        i = b.inertia
        return np.concatenate(
            [[b.mass], b.com, [i[0, 0], i[1, 1], i[2, 2], i[0, 1], i[0, 2], i[1, 2]]]
        )

    step = 1e-7
    numeric = np.array(
        [
            (flat(parameters + step * e) - flat(parameters - step * e)) / (2 * step)
            for e in np.eye(10)
        ]
    ).T
    np.testing.assert_allclose(body_jacobian(parameters), numeric, atol=1e-6)
    with pytest.raises(ValueError, match='not positive'):
        payload_body(np.zeros(10))


@pytest.mark.parametrize('name', ['ur5e', 'seven_joint'])
def test_all_ten_parameters_are_recovered_exactly_from_exciting_motion(name: str) -> None:
    robot = load_description('ur5e') if name == 'ur5e' else seven_joint_chain()
    _, q, qd, qdd = sine_motion(robot, seconds=6.0, rate_hz=50.0, seed=32)
    equations = _equations(robot, q, qd, qdd, pinocchio_efforts(robot, TOOL, q, qd, qdd))
    fit = fit_payload(equations, Fit.ALL)
    assert fit.undetermined == () and fit.problems == ()
    np.testing.assert_allclose(fit.parameters, payload_parameters(TOOL), atol=EXACT_TOLERANCE)
    assert fit.payload is not None
    np.testing.assert_allclose(fit.payload.inertia, TOOL.inertia, atol=EXACT_TOLERANCE)


def test_noisy_estimates_lie_within_their_standard_errors_and_the_errors_are_calibrated() -> None:
    """
    Noisy estimates lie within their standard errors, and the errors are calibrated.

    30 noise draws on one motion: every estimate within STANDARD_ERRORS of the truth, and the
    spread of (estimate - truth) / SE near 1 (the standard errors are neither optimistic nor
    inflated).
    """
    robot = load_description('ur5e')
    _, q, qd, qdd = sine_motion(robot, seconds=8.0, rate_hz=50.0, seed=33)
    exact = pinocchio_efforts(robot, TOOL, q, qd, qdd)
    rows = effort_rows(robot, q, qd, qdd)
    truth = payload_parameters(TOOL)
    scores = []
    rng = np.random.default_rng(34)
    for _ in range(30):
        equations = NormalEquations(robot.dof)
        equations.add(
            rows.regressor, exact + rng.normal(0.0, NOISE, exact.shape) - rows.model_effort
        )
        fit = fit_payload(equations, Fit.ALL)
        z = (fit.parameters - truth) / fit.standard_errors
        assert np.all(np.abs(z) < STANDARD_ERRORS), dict(zip(PARAMETER_NAMES, z))
        np.testing.assert_allclose(fit.joint_noise, NOISE, rtol=0.1)
        scores.append(z)
    spread = np.std(np.array(scores), axis=0)
    assert np.all((spread > 0.6) & (spread < 1.5)), dict(zip(PARAMETER_NAMES, spread))


def test_static_poses_give_mass_and_com_and_auto_says_the_inertia_is_not_determined() -> None:
    robot = load_description('ur5e')
    q, qd, qdd = _static_poses(robot, 12, seed=35)
    measured = pinocchio_efforts(robot, TOOL, q, qd, qdd, noise=NOISE, seed=36)
    equations = _equations(robot, q, qd, qdd, measured)
    full = fit_payload(equations, Fit.ALL)
    assert set(full.undetermined) == set(PARAMETER_NAMES[4:])  # each inertia term, alone
    assert np.all(np.isinf(full.standard_errors[4:])) and np.all(
        np.isfinite(full.standard_errors[:4])
    )
    auto = fit_payload(equations, Fit.AUTO)
    assert auto.fit is Fit.AUTO and auto.inertia_se is None
    assert 'does not determine the inertia' in auto.notes[0]
    assert auto.payload is not None
    assert abs(auto.payload.mass - TOOL.mass) < STANDARD_ERRORS * auto.mass_se
    assert np.all(np.abs(auto.payload.com - TOOL.com) < STANDARD_ERRORS * auto.com_se)
    np.testing.assert_allclose(auto.payload.inertia, 0.0)  # kept from the (massless) prior


def test_mass_and_com_fit_is_exact_with_the_inertia_about_the_com_known_despite_motion() -> None:
    """
    The mass and COM fit is exact, despite motion, with the inertia about the COM known.

    The inertia about M depends on the fitted mass and COM (parallel axes); with the true
    inertia about the COM as prior, the fixed point is exact even on fast motion.
    """
    robot = load_description('ur5e')
    _, q, qd, qdd = sine_motion(robot, seconds=4.0, rate_hz=50.0, seed=37, amplitude=1.5)
    equations = _equations(robot, q, qd, qdd, pinocchio_efforts(robot, TOOL, q, qd, qdd))
    prior = RigidBody(
        0.3, np.zeros(3), TOOL.inertia
    )  # wrong mass and COM, right inertia about the COM
    fit = fit_payload(equations, Fit.MASS_COM, prior=prior)
    assert fit.payload is not None
    np.testing.assert_allclose(fit.payload.mass, TOOL.mass, atol=EXACT_TOLERANCE)
    np.testing.assert_allclose(fit.payload.com, TOOL.com, atol=EXACT_TOLERANCE)
    np.testing.assert_allclose(fit.payload.inertia, TOOL.inertia, atol=1e-15)


def test_three_joint_arm_names_the_com_component_along_its_pitch_axes_as_undetermined() -> None:
    """
    A three-joint arm names the COM component along its pitch axes as undetermined.

    angular_3dof: the base axis is vertical and both pitch axes stay parallel to the gripper's
    y axis, so gravity never gives a moment from m c_y about any joint axis.
    """
    robot = load_description('angular_3dof')
    q, qd, qdd = _static_poses(robot, 10, seed=38)
    measured = pinocchio_efforts(robot, TOOL, q, qd, qdd, noise=0.01, seed=39)
    fit = fit_payload(_equations(robot, q, qd, qdd, measured), Fit.MASS_COM)
    assert fit.undetermined == ('m*cy',)
    assert math.isinf(fit.com_se[1]) and np.isfinite(fit.com_se[[0, 2]]).all()
    assert fit.payload is not None
    assert abs(fit.payload.mass - TOOL.mass) < STANDARD_ERRORS * fit.mass_se
    for axis in (0, 2):
        assert abs(fit.payload.com[axis] - TOOL.com[axis]) < STANDARD_ERRORS * fit.com_se[axis]


def test_cartesian_arm_statics_determine_only_the_mass() -> None:
    robot = load_description('cartesian_3dof')
    q, qd, qdd = _static_poses(robot, 5, seed=40)
    fit = fit_payload(
        _equations(robot, q, qd, qdd, pinocchio_efforts(robot, TOOL, q, qd, qdd)), Fit.MASS_COM
    )
    assert set(fit.undetermined) == {'m*cx', 'm*cy', 'm*cz'}
    assert fit.payload is not None
    np.testing.assert_allclose(fit.payload.mass, TOOL.mass, atol=EXACT_TOLERANCE)


def test_normal_equations_added_in_chunks_equal_one_addition() -> None:
    robot = load_description('ur5e')
    _, q, qd, qdd = sine_motion(robot, seconds=2.0, rate_hz=50.0, seed=41)
    rows = effort_rows(robot, q, qd, qdd)
    residual = np.random.default_rng(42).normal(size=rows.model_effort.shape)
    whole, parts = NormalEquations(robot.dof), NormalEquations(robot.dof)
    whole.add(rows.regressor, residual)
    for start in range(0, len(q), 17):
        parts.add(rows.regressor[start:start + 17], residual[start:start + 17])
    np.testing.assert_allclose(parts.gram, whole.gram, rtol=1e-12)
    np.testing.assert_allclose(parts.moment, whole.moment, rtol=1e-12)
    assert parts.samples == whole.samples == len(q)
    x = np.arange(10.0)
    direct = ((residual - rows.regressor @ x) ** 2).sum(axis=0)
    np.testing.assert_allclose(whole.residual_squares(x), direct, rtol=1e-9)


def test_normal_equations_refuse_mismatched_shapes() -> None:
    with pytest.raises(ValueError, match=r'expected regressor \(N, 3, 10\)'):
        NormalEquations(3).add(np.zeros((4, 6, 10)), np.zeros((4, 6)))


def test_a_negative_mass_estimate_is_reported_not_turned_into_a_body() -> None:
    robot = load_description('ur5e')
    q, qd, qdd = _static_poses(robot, 8, seed=43)
    rows = effort_rows(robot, q, qd, qdd)
    equations = NormalEquations(robot.dof)
    equations.add(rows.regressor, -(rows.regressor @ payload_parameters(TOOL)))  # efforts of -TOOL
    fit = fit_payload(equations, Fit.MASS_COM)
    assert fit.payload is None and any('not positive' in p for p in fit.problems)
