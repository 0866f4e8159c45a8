"""
Base parameters and physically consistent links.

The number of base parameters against the numerical rank of Pinocchio's regressor, the
log-Cholesky parameters of physically consistent links, the consistent fit.
"""

from __future__ import annotations

from manip_kinematics.method.base_parameters import (
    base_parameters,
    consistent_fit,
    from_log_cholesky,
    to_log_cholesky,
)
from manip_kinematics.method.link_regressor import link_body, link_parameters
from manip_kinematics.model.description import load_description, Robot
import numpy as np
import pinocchio as pin
import pytest
from support.random_chains import random_chain, random_states
from support.reference_pinocchio import build

RANK_TOLERANCE = 1e-9
"""A singular value of the column-normalised Pinocchio regressor below this times the largest
is zero."""
ZERO_COLUMN = 1e-10
"""A Pinocchio regressor column this small next to the largest holds only rounding errors."""
RECONSTRUCTION_TOLERANCE = 1e-9
"""``W_b B`` against ``W``, relative to the largest entry."""
ROUNDING = 1e-12
"""A pseudo-inertia eigenvalue above minus this times the largest is non-negative (a fit that
the data push to the boundary ends there, to rounding)."""
PRIOR_BIAS = 1e-3
"""What the prior term (REGULARIZATION) moves a determined base parameter, for a truth about 10 %
from the prior."""
ROBOTS = [(name, load_description(name)) for name in ('ur5e', 'angular_3dof', 'cylindrical_3dof')]
ROBOTS += [(f'random_{s}', random_chain(s, dof=2 + s % 5)) for s in range(420, 423)]


def _pinocchio_stack(robot: Robot, seed: int, samples: int = 80) -> np.ndarray:
    arm = build(robot)
    states = random_states(robot, seed=seed, samples=samples)
    order = [0, 1, 2, 3, 4, 6, 9, 5, 7, 8]
    rows = [pin.computeJointTorqueRegressor(arm.model, arm.data, q, v, a)
            for q, v, a in zip(states.q, states.qd, states.qdd)]
    return np.concatenate([np.concatenate([r[:, 10 * i:10 * i + 10][:, order]
                                           for i in range(robot.dof)], axis=1) for r in rows])


@pytest.mark.parametrize(('name', 'robot'), ROBOTS, ids=[n for n, _ in ROBOTS])
def test_the_count_is_the_rank_of_pinocchios_regressor(name: str, robot: Robot) -> None:
    stacked = _pinocchio_stack(robot, seed=7)
    norms = np.linalg.norm(stacked, axis=0)
    used = norms > ZERO_COLUMN * norms.max()  # a column of rounding errors is no column
    singular = np.linalg.svd(stacked[:, used] / norms[used], compute_uv=False)
    assert base_parameters(robot).count == int((singular > RANK_TOLERANCE * singular[0]).sum())


@pytest.mark.parametrize(('name', 'robot'), ROBOTS, ids=[n for n, _ in ROBOTS])
def test_the_base_columns_rebuild_every_effort(name: str, robot: Robot) -> None:
    stacked = _pinocchio_stack(robot, seed=8, samples=20)
    base = base_parameters(robot)
    rebuilt = base.columns(stacked) @ base.matrix
    assert np.abs(rebuilt - stacked).max() < RECONSTRUCTION_TOLERANCE * np.abs(stacked).max()


def test_a_ur5e_has_36_base_parameters() -> None:
    base = base_parameters(load_description('ur5e'))
    assert base.count == 36
    assert 'upper_arm_link.m*cz' in base.unseen  # along the three parallel axes: no effort


def test_the_first_joints_armature_is_not_separable_from_the_links() -> None:
    assert 0 in base_parameters(load_description('ur5e')).inseparable_armature
    assert 5 not in base_parameters(load_description('ur5e')).inseparable_armature


def _is_body(parameters: np.ndarray) -> bool:
    """Tell a body by its pseudo-inertia ``[[tr(I)/2 E - I, h], [h^T, m]]`` (positive definite)."""
    m, h = parameters[0], parameters[1:4]
    xx, yy, zz, xy, xz, yz = parameters[4:]
    inertia = np.array([[xx, xy, xz], [xy, yy, yz], [xz, yz, zz]])
    pseudo = np.zeros((4, 4))
    pseudo[:3, :3] = 0.5 * np.trace(inertia) * np.eye(3) - inertia
    pseudo[:3, 3] = pseudo[3, :3] = h
    pseudo[3, 3] = m
    values = np.linalg.eigvalsh(pseudo)
    return bool(m > 0.0 and values.min() > -ROUNDING * values.max())


def test_a_body_passes_the_textbook_conditions() -> None:
    for p in link_parameters(load_description('ur5e')).reshape(-1, 10):
        body = link_body(p)
        principal = np.linalg.eigvalsh(body.inertia)
        assert body.mass > 0.0 and principal.min() > 0.0
        assert all(principal[k] <= principal[(k + 1) % 3] + principal[(k + 2) % 3]
                   for k in range(3))
        assert _is_body(p)


def test_every_log_cholesky_value_is_a_body() -> None:
    rng = np.random.default_rng(2)
    for phi in rng.normal(0.0, 1.5, (200, 10)):
        assert _is_body(from_log_cholesky(phi))


def test_log_cholesky_parameters_round_trip_the_links() -> None:
    parameters = link_parameters(load_description('ur5e')).reshape(-1, 10)
    for p in parameters:
        assert np.allclose(from_log_cholesky(to_log_cholesky(p)), p, rtol=1e-9, atol=1e-12)


def test_a_link_against_the_triangle_inequality_has_no_log_cholesky_parameters() -> None:
    p = np.array([1.0, 0, 0, 0, 1.0, 0.1, 0.1, 0, 0, 0])  # I_xx > I_yy + I_zz about the COM
    with pytest.raises(ValueError, match='not a physical body'):
        to_log_cholesky(p)


def test_the_consistent_fit_reproduces_a_physical_solution() -> None:
    robot = load_description('angular_3dof')
    base = base_parameters(robot)
    prior = link_parameters(robot)
    rng = np.random.default_rng(4)
    truth = np.concatenate([from_log_cholesky(to_log_cholesky(p) + rng.normal(0.0, 0.1, 10))
                            for p in prior.reshape(-1, 10)])
    solution = base.base(truth)
    fit = consistent_fit(base, np.eye(base.count), solution, prior)
    assert np.abs(base.base(fit.parameters) - solution).max() < PRIOR_BIAS


def test_the_consistent_fit_of_an_impossible_solution_is_still_bodies() -> None:
    robot = load_description('ur5e')
    base = base_parameters(robot)
    prior = link_parameters(robot)
    solution = base.base(prior)
    last = list(base.independent).index(base.names.index('wrist_3_link.Izz'))
    solution[last] = -0.01  # no body has a negative moment of inertia about its axis
    fit = consistent_fit(base, np.eye(base.count), solution, prior)
    for p in fit.parameters.reshape(-1, 10):
        assert _is_body(p)
    assert base.base(fit.parameters)[last] > 0.0
