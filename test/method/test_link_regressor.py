"""
The links' joint-effort regressor against Pinocchio's ``computeJointTorqueRegressor``.

Pinocchio orders each body's parameters ``m, m c, I_xx, I_xy, I_yy, I_xz, I_yz, I_zz`` (inertia
about the joint frame origin), ours ``m, m c, I_xx, I_yy, I_zz, I_xy, I_xz, I_yz``.
"""

from __future__ import annotations

from manip_kinematics.method.link_regressor import (
    link_body,
    link_parameter_names,
    link_parameters,
    link_regressor,
)
from manip_kinematics.model.description import load_description, RigidBody, Robot
import numpy as np
import pinocchio as pin
import pytest
from support.random_chains import random_chain, random_states, seven_joint_chain
from support.reference_pinocchio import build

REGRESSOR_TOLERANCE = 1e-9
"""Agreement with Pinocchio's regressor (N m per unit parameter), entry by entry."""
PINOCCHIO_ORDER = [0, 1, 2, 3, 4, 6, 9, 5, 7, 8]
"""Our column ``k`` is Pinocchio's column ``PINOCCHIO_ORDER[k]`` of each body."""

ROBOTS = [(name, load_description(name))
          for name in ('ur5e', 'angular_3dof', 'spherical_3dof', 'cylindrical_3dof')]
ROBOTS += [('seven_joint', seven_joint_chain())] + [
    (f'random_{s}', random_chain(s, dof=2 + s % 6)) for s in range(410, 414)]


def _pinocchio_regressor(robot: Robot, q: np.ndarray, qd: np.ndarray,
                         qdd: np.ndarray) -> np.ndarray:
    arm = build(robot)
    rows = []
    for sample in range(q.shape[0]):
        full = pin.computeJointTorqueRegressor(arm.model, arm.data, q[sample], qd[sample],
                                               qdd[sample])
        rows.append(np.concatenate([full[:, 10 * i:10 * i + 10][:, PINOCCHIO_ORDER]
                                    for i in range(robot.dof)], axis=1))
    return np.array(rows)


@pytest.mark.parametrize(('name', 'robot'), ROBOTS, ids=[n for n, _ in ROBOTS])
def test_the_regressor_is_pinocchios_joint_torque_regressor(name: str, robot: Robot) -> None:
    states = random_states(robot, seed=3, samples=5)
    ours = link_regressor(robot, states.q, states.qd, states.qdd)
    theirs = _pinocchio_regressor(robot, states.q, states.qd, states.qdd)
    assert ours.shape == (5, robot.dof, 10 * robot.dof)
    assert np.abs(ours - theirs).max() < REGRESSOR_TOLERANCE * max(1.0, np.abs(theirs).max())


def test_the_links_parameters_give_pinocchios_efforts_without_the_payload() -> None:
    robot = load_description('ur5e')
    states = random_states(robot, seed=5, samples=4)
    arm = build(robot, payload=RigidBody.massless())
    expected = np.array([pin.rnea(arm.model, arm.data, q, v, a)
                         for q, v, a in zip(states.q, states.qd, states.qdd)])
    tau = link_regressor(robot, states.q, states.qd, states.qdd) @ link_parameters(robot)
    assert np.abs(tau - expected).max() < REGRESSOR_TOLERANCE * np.abs(expected).max()


def test_a_links_body_is_read_back_from_its_parameters() -> None:
    robot = load_description('ur5e')
    parameters = link_parameters(robot).reshape(robot.dof, 10)
    for joint, p in zip(robot.joints, parameters):
        body = link_body(p)
        assert body.mass == pytest.approx(joint.link.body.mass)
        assert np.allclose(body.com, joint.link.body.com, atol=1e-12)
        assert np.allclose(body.inertia, joint.link.body.inertia, atol=1e-12)
    assert link_parameter_names(robot)[11] == 'upper_arm_link.m*cx'
