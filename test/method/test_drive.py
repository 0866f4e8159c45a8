"""The drive model (method/drive.py): friction, armature, offset, what an effort means."""

from __future__ import annotations

import copy

from manip_kinematics.errors import DescriptionError
from manip_kinematics.method.drive import DriveModel
from manip_kinematics.method.outputs import compute_outputs
from manip_kinematics.model.description import (
    EffortMeaning,
    load_description,
    robot_from_dict,
)
from manip_kinematics.model.urdf import robot_from_urdf, robot_to_dict
import numpy as np
import pytest
from support.drive_sim import Drives, fourier_reference, rnea_with_armature, simulate
from support.reference_pinocchio import build
import yaml

EXACT = 1e-9
"""Two computations of the same number by different code (N m)."""
SIM_STEP_FRICTION = 0.2
"""The simulator linearizes its friction over a 0.5 ms step: dt Fc/eps |qdd| near rest (N m)."""
FRICTION = {'coulomb': 2.0, 'viscous': 1.0, 'armature': 0.05}


def _ur5e_with_drives(**drive: object) -> dict[str, object]:
    data = yaml.safe_load(open('config/robots/ur5e.yaml'))
    data['drive'] = dict(drive)
    return data


@pytest.fixture(scope='module')
def recording():  # type: ignore[no-untyped-def]
    robot = load_description('ur5e')
    drives = Drives(coulomb=2.0, viscous=1.0, armature=0.05, offset=0.3,
                    torque_constant=np.array([0.12, 0.12, 0.1, 0.09, 0.09, 0.09]),
                    gear_ratio=101.0, sign=np.array([1, -1, 1, 1, -1, 1]),
                    current_offset=0.02)
    runs = {report: simulate(robot, fourier_reference(robot, 3), 2.0, drives, report=report)
            for report in ('torque', 'current', 'gravity_compensated')}
    return robot, drives, runs


def test_drive_effort_adds_friction_armature_and_offset_to_the_rigid_body_effort(
        recording) -> None:  # type: ignore[no-untyped-def]
    robot, drives, runs = recording
    run = runs['torque']
    model = DriveModel.from_robot(robot_from_dict(_ur5e_with_drives(**FRICTION, offset=0.3)))
    rigid = compute_outputs(robot, run.true_q, run.true_qd, run.true_qdd).reactions.effort
    predicted = model.drive_effort(run.true_qd, run.true_qdd, rigid)
    # the simulator's motor torque, plus its offset: what a torque-reporting drive says
    assert np.abs(predicted - (run.motor_torque + 0.3)).max() < SIM_STEP_FRICTION
    # without the friction, the rest is Pinocchio's rnea with the armature
    arm = build(robot)
    for k in range(0, run.true_q.shape[0], 97):
        tau = rnea_with_armature(arm.model, arm.data, run.true_q[k], run.true_qd[k],
                                 run.true_qdd[k], np.full(6, 0.05))
        no_friction = predicted[k] - model.friction(run.true_qd[k]) - 0.3
        assert np.abs(no_friction - tau).max() < EXACT


def test_coulomb_friction_is_smoothed_below_eps_and_saturates_above() -> None:
    model = DriveModel.from_robot(robot_from_dict(_ur5e_with_drives(coulomb=2.0)))
    eps = model.smoothing[0]
    assert eps == 0.01
    assert np.allclose(model.friction(np.full(6, 0.0)), 0.0)
    assert np.allclose(model.friction(np.full(6, 20 * eps)), 2.0, atol=1e-12)
    assert np.allclose(model.friction(np.full(6, -20 * eps)), -2.0, atol=1e-12)
    # the slope at rest is Fc / eps: a central difference
    h = 1e-7
    slope = (model.friction(np.full(6, h)) - model.friction(np.full(6, -h))) / (2 * h)
    assert np.allclose(slope, 2.0 / eps, rtol=1e-6)


def test_currents_become_the_joint_torques_the_drive_applied(
        recording) -> None:  # type: ignore[no-untyped-def]
    _, drives, runs = recording
    data = _ur5e_with_drives(effort_meaning='current', gear_ratio=101.0, current_offset=0.02)
    for j, (k, s) in enumerate(zip(drives.torque_constant, drives.sign)):
        data['joints'][j]['drive'] = {'torque_constant': float(k), 'sign': int(s)}
    model = DriveModel.from_robot(robot_from_dict(data))
    torque = model.joint_torque_from_effort(runs['current'].effort)
    assert np.abs(torque - runs['torque'].effort).max() < EXACT


def test_gravity_compensated_efforts_get_the_model_gravity_back(
        recording) -> None:  # type: ignore[no-untyped-def]
    robot, _, runs = recording
    run = runs['gravity_compensated']
    model = DriveModel.from_robot(robot).with_meaning(EffortMeaning.GRAVITY_COMPENSATED)
    zeros = np.zeros_like(run.q)
    gravity = compute_outputs(robot, run.q, zeros, zeros).reactions.effort
    torque = model.joint_torque_from_effort(run.effort, gravity)
    assert np.abs(torque - runs['torque'].effort).max() < EXACT
    with pytest.raises(ValueError, match='gravity torque is needed for shoulder_pan_joint'):
        model.joint_torque_from_effort(run.effort)


def test_effort_meaning_none_gives_no_torque() -> None:
    model = DriveModel.from_robot(load_description('ur5e')).with_meaning(EffortMeaning.NONE)
    assert not model.reads_efforts
    assert np.isnan(model.joint_torque_from_effort(np.ones(6))).all()


def test_a_current_of_unknown_torque_constant_is_named() -> None:
    model = DriveModel.from_robot(load_description('ur5e')).with_meaning(EffortMeaning.CURRENT)
    assert model.unknown_scales() == list(load_description('ur5e').joint_names)
    with pytest.raises(DescriptionError, match=r'joints\[0\]\.drive\.torque_constant: '
                       'effort_meaning current needs the motor torque constant'):
        robot_from_dict(_ur5e_with_drives(effort_meaning='current'))


def test_negative_friction_or_armature_is_refused_with_its_key_path() -> None:
    data = _ur5e_with_drives(armature=-0.1)
    data['joints'][2]['drive'] = {'coulomb': -1.0}
    with pytest.raises(DescriptionError) as info:
        robot_from_dict(data)
    text = str(info.value)
    assert 'drive.armature: -0.1 is negative' in text
    assert 'joints[2].drive.coulomb: -1 is negative (coulomb of a revolute joint, in N m)' in text


def test_a_prismatic_drive_is_in_newtons_and_says_so() -> None:
    data = yaml.safe_load(open('config/robots/cartesian_3dof.yaml'))
    data['joints'][0]['drive'] = {'viscous': -2.0}
    with pytest.raises(DescriptionError, match=r'joints\[0\]\.drive\.viscous: -2 is negative '
                       r'\(viscous of a prismatic joint, in N s/m\)'):
        robot_from_dict(data)
    data['joints'][0]['drive'] = {'viscous': 2.0, 'armature': 1.5}
    model = DriveModel.from_robot(robot_from_dict(data))
    assert model.units(0) == ('N', 'N s/m', 'kg')
    assert model.drive_effort([0.1, 0, 0], [1.0, 0, 0], [0.0, 0, 0])[0] == pytest.approx(1.7)


def test_urdf_dynamics_are_the_joint_friction() -> None:
    text = open('urdf/ur5e.urdf').read()
    marked = text.replace('<joint name="elbow_joint" type="revolute">',
                          '<joint name="elbow_joint" type="revolute">'
                          '<dynamics friction="1.5" damping="0.3"/>', 1)
    robot = robot_from_urdf(marked, 'base', 'tool0')
    assert robot.joints[2].drive.coulomb == 1.5 and robot.joints[2].drive.viscous == 0.3
    assert robot.joints[1].drive.coulomb == 0.0
    # and the YAML it converts to keeps them
    again = robot_from_dict(robot_to_dict(robot))
    assert again.joints[2].drive == robot.joints[2].drive
    bad = marked.replace('friction="1.5"', 'friction="-1.5"')
    with pytest.raises(DescriptionError, match="joint 'elbow_joint': <dynamics friction='-1.5'>"):
        robot_from_urdf(bad, 'base', 'tool0')


def test_a_joint_drive_overrides_the_robot_drive() -> None:
    data = _ur5e_with_drives(coulomb=2.0, viscous=1.0)
    data = copy.deepcopy(data)
    data['joints'][5]['drive'] = {'coulomb': 0.5, 'effort_meaning': 'none'}
    model = DriveModel.from_robot(robot_from_dict(data))
    assert list(model.coulomb) == [2.0] * 5 + [0.5]
    assert list(model.viscous) == [1.0] * 6
    assert model.meaning[5] is EffortMeaning.NONE and model.meaning[0] is EffortMeaning.TORQUE
