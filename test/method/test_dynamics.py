"""
Joint-space dynamics by the matrix method: ``M``, ``Md``, ``C qd``, ``C^T qd``, ``g``.

Held to Pinocchio (``crba``, ``computeCoriolisMatrix``, ``computeGeneralizedGravity``, ``rnea``)
on the bundled arms and on random chains with prismatic joints, gripper offsets and payloads, and
to finite differences of Pinocchio's ``crba`` (``Md = dM/dt`` along a motion, ``C^T qd`` the
gradient of the kinetic energy ``1/2 qd^T M qd``), and to a pendulum by hand.
"""

from __future__ import annotations

from manip_kinematics.method.dynamics import DynamicsModel, joint_space_dynamics, momentum_terms
from manip_kinematics.model.description import (
    load_description,
    load_description_text,
    RigidBody,
    Robot,
)
import numpy as np
import pinocchio as pin
import pytest
from support.random_chains import random_chain, random_states
from support.reference_pinocchio import build
from support.small_arms import GRAVITY, PENDULUM, PENDULUM_COM, PENDULUM_MASS

PINOCCHIO_TOLERANCE = 1e-9
"""Absolute agreement with Pinocchio's terms (kg m^2, N m, N)."""
FINITE_DIFFERENCE_STEP = 1e-6
"""Step of the central differences of Pinocchio's ``crba`` (s, or rad and m)."""
FINITE_DIFFERENCE_TOLERANCE = 1e-6
"""Agreement with the central differences (their error is ~ step^2 times the third derivative)."""

BUNDLED_ARMS = ('ur5e', 'angular_3dof', 'cartesian_3dof', 'cylindrical_3dof', 'spherical_3dof')
RANDOM_CHAIN_SEEDS = range(300, 316)
"""16 random chains (6 joints) with prismatic joints, gripper offsets and payloads."""
SAMPLES = 4
"""Random joint states per chain, evaluated as one batch."""


def pinocchio_terms(robot: Robot, q: np.ndarray, qd: np.ndarray) -> dict[str, np.ndarray]:
    """Return Pinocchio's ``M``, ``C``, ``g`` and ``C qd + g`` (``rnea`` at ``qdd = 0``)."""
    arm = build(robot)
    model, data = arm.model, arm.data
    mass = np.array(pin.crba(model, data, q))
    mass = np.triu(mass) + np.triu(mass, 1).T
    coriolis = np.array(pin.computeCoriolisMatrix(model, data, q, qd))
    gravity = np.array(pin.computeGeneralizedGravity(model, data, q))
    bias = np.array(pin.rnea(model, data, q, qd, np.zeros_like(q)))
    return {'M': mass, 'C': coriolis, 'g': gravity, 'bias': bias}


def pinocchio_mass(robot: Robot, q: np.ndarray) -> np.ndarray:
    arm = build(robot)
    mass = np.array(pin.crba(arm.model, arm.data, q))
    return np.triu(mass) + np.triu(mass, 1).T


def robots() -> list[Robot]:
    return [load_description(name) for name in BUNDLED_ARMS] + [
        random_chain(seed) for seed in RANDOM_CHAIN_SEEDS
    ]


@pytest.mark.parametrize('robot', robots(), ids=lambda robot: robot.name)
def test_terms_match_pinocchio_on_every_sample_of_a_batch(robot: Robot) -> None:
    states = random_states(robot, seed=len(robot.name) + robot.dof, samples=SAMPLES)
    terms = joint_space_dynamics(DynamicsModel.build(robot), states.q, states.qd)
    for k in range(SAMPLES):
        q, qd = states.q[k], states.qd[k]
        ref = pinocchio_terms(robot, q, qd)
        np.testing.assert_allclose(terms.mass_matrix[k], ref['M'], rtol=0,
                                   atol=PINOCCHIO_TOLERANCE)
        np.testing.assert_allclose(terms.gravity[k], ref['g'], rtol=0, atol=PINOCCHIO_TOLERANCE)
        np.testing.assert_allclose(
            terms.coriolis[k], ref['C'] @ qd, rtol=0, atol=PINOCCHIO_TOLERANCE
        )
        np.testing.assert_allclose(
            terms.coriolis[k] + terms.gravity[k], ref['bias'], rtol=0, atol=PINOCCHIO_TOLERANCE
        )
        np.testing.assert_allclose(
            terms.coriolis_transpose[k], ref['C'].T @ qd, rtol=0, atol=PINOCCHIO_TOLERANCE
        )
        np.testing.assert_allclose(
            terms.mass_matrix_rate[k], ref['C'] + ref['C'].T, rtol=0, atol=PINOCCHIO_TOLERANCE
        )
        np.testing.assert_allclose(terms.momentum[k], ref['M'] @ qd, rtol=0,
                                   atol=PINOCCHIO_TOLERANCE)


@pytest.mark.parametrize('robot', [load_description('ur5e'), random_chain(301)],
                         ids=lambda robot: robot.name)
def test_one_sample_gives_the_terms_of_the_batch_row(robot: Robot) -> None:
    states = random_states(robot, seed=11, samples=3)
    model = DynamicsModel.build(robot)
    batch = joint_space_dynamics(model, states.q, states.qd)
    single = joint_space_dynamics(model, states.q[1], states.qd[1])
    assert single.mass_matrix.shape == (1, robot.dof, robot.dof)
    ref = pinocchio_terms(robot, states.q[1], states.qd[1])
    np.testing.assert_allclose(single.mass_matrix[0], ref['M'], rtol=0, atol=PINOCCHIO_TOLERANCE)
    np.testing.assert_allclose(single.coriolis_transpose[0], batch.coriolis_transpose[1], rtol=0,
                               atol=PINOCCHIO_TOLERANCE)


@pytest.mark.parametrize('robot', [load_description('ur5e'), random_chain(307)],
                         ids=lambda robot: robot.name)
def test_mass_matrix_rate_is_the_time_derivative_of_pinocchios_mass_matrix(robot: Robot) -> None:
    states = random_states(robot, seed=5, samples=2)
    terms = joint_space_dynamics(DynamicsModel.build(robot), states.q, states.qd)
    h = FINITE_DIFFERENCE_STEP
    for k in range(2):
        q, qd = states.q[k], states.qd[k]
        rate = (pinocchio_mass(robot, q + h * qd) - pinocchio_mass(robot, q - h * qd)) / (2 * h)
        np.testing.assert_allclose(terms.mass_matrix_rate[k], rate, rtol=0,
                                   atol=FINITE_DIFFERENCE_TOLERANCE)


@pytest.mark.parametrize('robot', [load_description('ur5e'), random_chain(309)],
                         ids=lambda robot: robot.name)
def test_coriolis_transpose_is_the_gradient_of_the_kinetic_energy(robot: Robot) -> None:
    # With the Christoffel C: C^T qd = Md qd - C qd = d/dq (1/2 qd^T M(q) qd)
    states = random_states(robot, seed=8, samples=2)
    terms = joint_space_dynamics(DynamicsModel.build(robot), states.q, states.qd)
    h = FINITE_DIFFERENCE_STEP
    for k in range(2):
        q, qd = states.q[k], states.qd[k]
        gradient = np.empty(robot.dof)
        for j in range(robot.dof):
            step = np.zeros(robot.dof)
            step[j] = h
            energy_up = 0.5 * qd @ pinocchio_mass(robot, q + step) @ qd
            energy_down = 0.5 * qd @ pinocchio_mass(robot, q - step) @ qd
            gradient[j] = (energy_up - energy_down) / (2 * h)
        np.testing.assert_allclose(terms.coriolis_transpose[k], gradient, rtol=0,
                                   atol=FINITE_DIFFERENCE_TOLERANCE)


def test_pendulum_terms_match_the_closed_form() -> None:
    arm = load_description_text(PENDULUM)
    q, qd = 0.5, 1.3
    terms = joint_space_dynamics(DynamicsModel.build(arm), [q], [qd])
    inertia_yy = 0.01
    np.testing.assert_allclose(
        terms.mass_matrix[0, 0, 0], inertia_yy + PENDULUM_MASS * PENDULUM_COM**2, atol=1e-12
    )
    np.testing.assert_allclose(
        terms.gravity[0, 0], -PENDULUM_MASS * GRAVITY * PENDULUM_COM * np.sin(q), atol=1e-12
    )
    # one joint: M is constant, so C qd = 0 and C^T qd = 0
    np.testing.assert_allclose(terms.coriolis[0], 0.0, atol=1e-12)
    np.testing.assert_allclose(terms.coriolis_transpose[0], 0.0, atol=1e-12)


def test_a_payload_override_changes_the_terms_like_pinocchios_payload_body() -> None:
    robot = load_description('ur5e')
    payload = RigidBody(1.5, np.array([0.01, 0.02, 0.05]), np.diag([0.004, 0.005, 0.003]))
    states = random_states(robot, seed=21, samples=1)
    q, qd = states.q[0], states.qd[0]
    terms = joint_space_dynamics(DynamicsModel.build(robot, payload), q, qd)
    arm = build(robot, payload)
    mass = np.array(pin.crba(arm.model, arm.data, q))
    mass = np.triu(mass) + np.triu(mass, 1).T
    np.testing.assert_allclose(terms.mass_matrix[0], mass, rtol=0, atol=PINOCCHIO_TOLERANCE)
    np.testing.assert_allclose(
        terms.gravity[0], pin.computeGeneralizedGravity(arm.model, arm.data, q), rtol=0,
        atol=PINOCCHIO_TOLERANCE,
    )


@pytest.mark.parametrize('robot', robots()[::3], ids=lambda robot: robot.name)
def test_momentum_terms_match_pinocchio(robot: Robot) -> None:
    states = random_states(robot, seed=17, samples=SAMPLES)
    terms = momentum_terms(DynamicsModel.build(robot), states.q, states.qd)
    for k in range(SAMPLES):
        q, qd = states.q[k], states.qd[k]
        ref = pinocchio_terms(robot, q, qd)
        np.testing.assert_allclose(terms.momentum[k], ref['M'] @ qd, rtol=0,
                                   atol=PINOCCHIO_TOLERANCE)
        np.testing.assert_allclose(terms.coriolis_transpose[k], ref['C'].T @ qd, rtol=0,
                                   atol=PINOCCHIO_TOLERANCE)
        np.testing.assert_allclose(terms.gravity[k], ref['g'], rtol=0, atol=PINOCCHIO_TOLERANCE)
