"""
The readable reference implementation (``manip_kinematics.method.reference``) as a second oracle.

Two directions:

- the fast paths are held to the reference: ``compute_outputs`` of one sample (the live node's
  work-buffer path), ``compute_outputs`` of a batch (the block-matrix and pseudo-inertia path),
  and ``chain_motion`` on both paths for every link frame, on the bundled arms and on random
  chains (revolute only, prismatic only, mixed, DH rows, with and without a payload, a payload
  passed at run time, default and other gravity), to :data:`FAST_PATH_TOLERANCE`;
- the reference itself is held to sources outside the package: Pinocchio (gripper motion, every
  link's pose, velocity and acceleration, RNEA efforts and joint wrenches), the paper's printed
  formulas for the angular arm (Fig. 3, all correct as printed), and the README's hand sums.
"""

from __future__ import annotations

import copy
from typing import Any
import zlib

from manip_kinematics.method import reference
from manip_kinematics.method.kinematics import chain_motion
from manip_kinematics.method.outputs import compute_outputs
from manip_kinematics.model.description import (
    bundled_descriptions,
    load_description,
    RigidBody,
    Robot,
    robot_from_dict,
)
import numpy as np
import pinocchio as pin
import pytest
from support.independent_model import build_from_dict
from support.random_chains import (
    random_chain_dict,
    random_inertia,
    random_states,
    SEVEN_JOINT_SEED,
)
from support.reference_pinocchio import build
from support.reference_pinocchio import reference as pinocchio_reference
import yaml

FAST_PATH_TOLERANCE = 1e-10
"""Absolute agreement of the fast paths with the reference (m/s, m/s^2, rad/s, N, N m)."""
PINOCCHIO_TOLERANCE = 1e-9
"""Absolute agreement of the reference with Pinocchio and with the paper's formulas."""
HAND_TOLERANCE = 5e-4
"""The README's worked example is printed to 3 decimals (N, N m)."""

SAMPLES = 4
"""Random joint states per robot."""
BATCH_SIZES = (5, 40)
"""Batch sizes for the batch path: below and above ``kinematics.SMALL_BATCH`` (16), which
switch between two ways of building the block matrices."""

GRIPPER_FIELDS = ('velocity', 'acceleration', 'omega', 'epsilon',
                  'velocity_local', 'acceleration_local', 'omega_local', 'epsilon_local')
WRENCH_FIELDS = ('force', 'moment', 'force_local', 'moment_local', 'effort')
LINK_FIELDS = ('T', 'Td', 'Tdd', 'omega', 'epsilon')

BUNDLED = ('angular_3dof', 'spherical_3dof', 'cylindrical_3dof', 'cartesian_3dof', 'ur5e')


def dh_chain_dict(seed: int, dof: int) -> dict[str, Any]:
    """
    Return a random chain placed by standard DH rows ``{a, alpha, d, theta}``.

    A random chain placed by standard DH rows ``{a, alpha, d, theta}`` instead of
    origin/axis: the bodies, gripper, payload and gravity of :func:`random_chain_dict`.
    """
    rng = np.random.default_rng(seed + 10_000)
    data = random_chain_dict(seed, dof)
    for joint in data['joints']:
        del joint['origin'], joint['axis']
        joint['dh'] = {
            'a': float(rng.uniform(-0.4, 0.4)), 'alpha': float(rng.uniform(-np.pi, np.pi)),
            'd': float(rng.uniform(-0.4, 0.4)), 'theta': float(rng.uniform(-np.pi, np.pi)),
        }
    return data


def _descriptions() -> list[tuple[str, dict[str, Any]]]:
    """
    Return the description mappings that the reference is checked on.

    Description mappings: the bundled YAML files as read by ``yaml.safe_load``, the
    seven-joint chain and random chains of every kind.
    """
    files = bundled_descriptions()
    found = [(name, yaml.safe_load(files[name].read_text(encoding='utf-8'))) for name in BUNDLED]
    found.append(('seven_joint', random_chain_dict(SEVEN_JOINT_SEED, dof=7)))
    found += [(f'mixed_{s}', random_chain_dict(s, dof=1 + s % 7)) for s in range(300, 308)]
    found += [
        (f'revolute_{s}', random_chain_dict(s, 2 + s % 5, prismatic_fraction=0.0, mixed=False))
        for s in range(310, 313)
    ]
    found += [
        (f'prismatic_{s}', random_chain_dict(s, 1 + s % 4, prismatic_fraction=1.0, mixed=False))
        for s in range(320, 323)
    ]
    found += [(f'no_payload_{s}', random_chain_dict(s, 4, payload=False)) for s in (330, 331)]
    found += [
        (f'standard_gravity_{s}', random_chain_dict(s, 5, gravity=(0.0, 0.0, -9.80665)))
        for s in (340, 341)
    ]
    found += [(f'dh_{s}', dh_chain_dict(s, dof=2 + s % 6)) for s in range(350, 356)]
    return found


DESCRIPTIONS = _descriptions()
"""``(name, mapping)``; :data:`ROBOTS` holds the loader's models of the same mappings."""


def _robots() -> list[tuple[str, Robot]]:
    return [(name, robot_from_dict(copy.deepcopy(data), name)) for name, data in DESCRIPTIONS]


ROBOTS = _robots()
ROBOT_IDS = [name for name, _ in ROBOTS]


def _states(name: str, robot: Robot, samples: int = SAMPLES) -> Any:
    return random_states(robot, seed=zlib.crc32(name.encode()), samples=samples)


def _assert_close(actual: Any, expected: Any, tolerance: float, what: str) -> None:
    error = float(np.max(np.abs(np.asarray(actual) - np.asarray(expected))))
    assert error <= tolerance, f'{what}: off by {error:.3g} (tolerance {tolerance:g})'


def _random_payload(seed: int) -> RigidBody:
    rng = np.random.default_rng(seed)
    mass = float(rng.uniform(0.2, 3.0))
    return RigidBody(mass, rng.uniform(-0.1, 0.1, size=3), random_inertia(rng, mass))


# --- the fast paths held to the reference -------------------------------------------------------


@pytest.mark.parametrize(('name', 'robot'), ROBOTS, ids=ROBOT_IDS)
def test_one_sample_path_equals_the_reference(name: str, robot: Robot) -> None:
    """
    The one-sample path equals the reference.

    ``compute_outputs`` of one sample (the node's numpy fallback): every gripper vector in both
    axes, the gripper pose, every reaction in both axes and every effort.
    """
    states = _states(name, robot)
    for k in range(SAMPLES):
        q, qd, qdd = states.q[k], states.qd[k], states.qdd[k]
        expected = reference.compute(robot, q, qd, qdd)
        fast = compute_outputs(robot, q, qd, qdd)
        _assert_close(fast.gripper.pose[0], expected.pose, FAST_PATH_TOLERANCE, f'{name} pose')
        for field in GRIPPER_FIELDS:
            actual = getattr(fast.gripper, field)[0]
            _assert_close(actual, getattr(expected, field), FAST_PATH_TOLERANCE, f'{name} {field}')
        for field in WRENCH_FIELDS:
            actual = getattr(fast.reactions, field)[0]
            _assert_close(actual, getattr(expected, field), FAST_PATH_TOLERANCE, f'{name} {field}')


@pytest.mark.parametrize('samples', BATCH_SIZES)
@pytest.mark.parametrize(('name', 'robot'), ROBOTS, ids=ROBOT_IDS)
def test_batch_path_equals_the_reference_row_by_row(name: str, robot: Robot, samples: int) -> None:
    """
    The batch path equals the reference row by row.

    ``compute_outputs`` of a batch (block matrices, pseudo-inertia suffix sums): each row
    equals the reference of that sample.
    """
    states = _states(name, robot, samples)
    fast = compute_outputs(robot, states.q, states.qd, states.qdd)
    for k in range(samples):
        expected = reference.compute(robot, states.q[k], states.qd[k], states.qdd[k])
        _assert_close(fast.gripper.pose[k], expected.pose, FAST_PATH_TOLERANCE, f'{name} pose')
        for field in GRIPPER_FIELDS:
            actual = getattr(fast.gripper, field)[k]
            _assert_close(actual, getattr(expected, field), FAST_PATH_TOLERANCE, f'{name} {field}')
        for field in WRENCH_FIELDS:
            actual = getattr(fast.reactions, field)[k]
            _assert_close(actual, getattr(expected, field), FAST_PATH_TOLERANCE, f'{name} {field}')


@pytest.mark.parametrize(('name', 'robot'), ROBOTS, ids=ROBOT_IDS)
def test_every_link_frame_equals_the_reference_on_both_paths(name: str, robot: Robot) -> None:
    """
    Every link frame equals the reference on both paths.

    ``chain_motion``: ``T_i``, ``Td_i``, ``Tdd_i``, ``omega_i``, ``epsilon_i`` of every link,
    for a batch and for one sample at a time.
    """
    states = _states(name, robot)
    batch = chain_motion(robot, states.q, states.qd, states.qdd)
    for k in range(SAMPLES):
        expected = reference.compute(robot, states.q[k], states.qd[k], states.qdd[k]).links
        one = chain_motion(robot, states.q[k], states.qd[k], states.qdd[k])
        for path, chain, row in (('batch', batch, k), ('one_sample', one, 0)):
            for i, link in enumerate(expected):
                for field in LINK_FIELDS:
                    actual = getattr(chain, field)[row, i]
                    _assert_close(actual, getattr(link, field), FAST_PATH_TOLERANCE,
                                  f'{name} {path} link {i} {field}')


PAYLOAD_ROBOTS = [
    (name, robot)
    for name, robot in ROBOTS
    if name in ('ur5e', 'seven_joint', 'dh_351', 'mixed_303')
]


@pytest.mark.parametrize(('name', 'robot'), PAYLOAD_ROBOTS, ids=[n for n, _ in PAYLOAD_ROBOTS])
def test_a_payload_passed_at_run_time_gives_the_reference_s_reactions(
    name: str, robot: Robot
) -> None:
    """A run-time payload (the ``payload.*`` parameters) on both paths, two payloads in turn."""
    states = _states(name, robot)
    for seed in (1, 2):
        payload = _random_payload(seed)
        batch = compute_outputs(robot, states.q, states.qd, states.qdd, payload)
        for k in range(SAMPLES):
            q, qd, qdd = states.q[k], states.qd[k], states.qdd[k]
            expected = reference.compute(robot, q, qd, qdd, payload)
            one = compute_outputs(robot, q, qd, qdd, payload)
            for path, fast, row in (('batch', batch, k), ('one_sample', one, 0)):
                for field in WRENCH_FIELDS:
                    actual = getattr(fast.reactions, field)[row]
                    _assert_close(actual, getattr(expected, field), FAST_PATH_TOLERANCE,
                                  f'{name} {path} payload {seed} {field}')


# --- the reference held to sources outside the package ----------------------------------------


@pytest.mark.parametrize(('name', 'robot'), ROBOTS, ids=ROBOT_IDS)
def test_reference_matches_pinocchio(name: str, robot: Robot) -> None:
    """
    The reference matches Pinocchio.

    Gripper motion (``getFrameVelocity``, ``getFrameClassicalAcceleration``, base and gripper
    axes), RNEA efforts and the joint wrenches ``data.f`` (link and base axes).
    """
    arm = build(robot)
    states = _states(name, robot)
    for k in range(SAMPLES):
        q, qd, qdd = states.q[k], states.qd[k], states.qdd[k]
        ours = reference.compute(robot, q, qd, qdd)
        theirs = pinocchio_reference(arm, q, qd, qdd)
        for field in GRIPPER_FIELDS + WRENCH_FIELDS:
            _assert_close(getattr(ours, field), getattr(theirs, field), PINOCCHIO_TOLERANCE,
                          f'{name} {field}')


@pytest.mark.parametrize(('name', 'data'), DESCRIPTIONS, ids=ROBOT_IDS)
def test_reference_matches_pinocchio_on_a_model_built_without_the_loader(
    name: str, data: dict[str, Any]
) -> None:
    """
    The reference matches Pinocchio on a model built without the loader.

    The same comparison against ``independent_model``'s Pinocchio model of the description
    mapping itself (its own rpy and DH placements, Pinocchio moving the bodies), so that a
    loader bug, which the reference and ``reference_pinocchio`` would share, shows too.
    """
    robot = robot_from_dict(copy.deepcopy(data), name)
    arm = build_from_dict(data)
    states = _states(name, robot)
    for k in range(SAMPLES):
        q, qd, qdd = states.q[k], states.qd[k], states.qdd[k]
        ours = reference.compute(robot, q, qd, qdd)
        theirs = pinocchio_reference(arm, q, qd, qdd)
        _assert_close(ours.pose, theirs.pose, PINOCCHIO_TOLERANCE, f'{name} pose')
        for field in GRIPPER_FIELDS + WRENCH_FIELDS:
            _assert_close(getattr(ours, field), getattr(theirs, field), PINOCCHIO_TOLERANCE,
                          f'{name} {field}')


@pytest.mark.parametrize(('name', 'robot'), ROBOTS, ids=ROBOT_IDS)
def test_every_link_frame_of_the_reference_matches_pinocchio(name: str, robot: Robot) -> None:
    """
    Every link frame of the reference matches Pinocchio.

    Link ``i``: ``T_i`` is ``oMi``; ``Td_i [0; 1]``, ``Tdd_i [0; 1]`` are the velocity and
    classical acceleration of ``O_i``; ``omega_i``, ``epsilon_i`` are the angular parts of the
    joint's velocity and acceleration (world-aligned axes at ``O_i``).
    """
    arm = build(robot)
    model, data = arm.model, arm.data
    world = pin.LOCAL_WORLD_ALIGNED
    states = _states(name, robot)
    for k in range(SAMPLES):
        q, qd, qdd = states.q[k], states.qd[k], states.qdd[k]
        links = reference.compute(robot, q, qd, qdd).links
        pin.forwardKinematics(model, data, q, qd, qdd)
        for i, link in enumerate(links):
            joint = i + 1
            velocity = pin.getVelocity(model, data, joint, world)
            classical = pin.getClassicalAcceleration(model, data, joint, world)
            spatial = pin.getAcceleration(model, data, joint, world)
            pairs = (('T', link.T, data.oMi[joint].homogeneous),
                     ('v_O', link.Td[:3, 3], velocity.linear),
                     ('a_O', link.Tdd[:3, 3], classical.linear),
                     ('omega', link.omega, velocity.angular),
                     ('epsilon', link.epsilon, spatial.angular))
            for what, ours, theirs in pairs:
                _assert_close(ours, theirs, PINOCCHIO_TOLERANCE, f'{name} link {i} {what}')


def test_reference_matches_the_paper_s_formulas_for_the_angular_arm() -> None:
    """
    Fig.

    3: ``x``, ``y``, ``z`` and their first and second time derivatives as the paper prints them
    (all correct as printed; ``docs/verification.md``), at random states.
    """
    robot = load_description('angular_3dof')
    l, l1, l2 = 0.5, 0.4, 0.3  # config/robots/angular_3dof.yaml
    states = random_states(robot, seed=3, samples=16)
    sin, cos = np.sin, np.cos
    for (f, t1, t2), (fd, t1d, t2d), (fdd, t1dd, t2dd) in zip(states.q, states.qd, states.qdd):
        reach = l1 * sin(t1) + l2 * sin(t1 + t2)  # l1 sin th1 + l2 sin(th1 + th2)
        rate = l1 * t1d * cos(t1) + l2 * (t1d + t2d) * cos(t1 + t2)
        rate2 = (l1 * t1dd * cos(t1) - l1 * t1d**2 * sin(t1) + l2 * (t1dd + t2dd) * cos(t1 + t2)
                 - l2 * (t1d + t2d) ** 2 * sin(t1 + t2))
        position = [reach * cos(f), reach * sin(f), l + l1 * cos(t1) + l2 * cos(t1 + t2)]
        velocity = [-reach * fd * sin(f) + rate * cos(f), reach * fd * cos(f) + rate * sin(f),
                    -l1 * t1d * sin(t1) - l2 * (t1d + t2d) * sin(t1 + t2)]
        acceleration = [
            -reach * (fdd * sin(f) + fd**2 * cos(f)) - 2 * rate * fd * sin(f) + rate2 * cos(f),
            reach * (fdd * cos(f) - fd**2 * sin(f)) + 2 * rate * fd * cos(f) + rate2 * sin(f),
            -l1 * t1dd * sin(t1) - l1 * t1d**2 * cos(t1) - l2 * (t1dd + t2dd) * sin(t1 + t2)
            - l2 * (t1d + t2d) ** 2 * cos(t1 + t2),
        ]
        ours = reference.compute(robot, [f, t1, t2], [fd, t1d, t2d], [fdd, t1dd, t2dd])
        _assert_close(ours.pose[:3, 3], position, PINOCCHIO_TOLERANCE, 'r_M')
        _assert_close(ours.velocity, velocity, PINOCCHIO_TOLERANCE, 'v_M')
        _assert_close(ours.acceleration, acceleration, PINOCCHIO_TOLERANCE, 'a_M')


def test_reference_reproduces_the_readme_worked_example() -> None:
    """
    The reference reproduces the README's worked example.

    ``angular_3dof`` at rest, ``theta1 = pi/2``, ``theta2 = 0``: both arm links horizontal
    along +x. Hand sums: elbow ``-g (3 * 0.15 + 1 * 0.33)``, shoulder ``-g (4 * 0.2 + 3 * 0.55 +
    1 * 0.73)``, base 0; the elbow carries ``(3 + 1) g``, the shoulder ``(4 + 3 + 1) g``, the
    base ``18 g``, upward, which the forearm and upper arm axes (x pointing down) read as
    ``(-F, 0, 0)``.
    """
    robot = load_description('angular_3dof')
    g = 9.80665
    out = reference.compute(robot, [0.0, np.pi / 2, 0.0], [0.0] * 3, [0.0] * 3)
    elbow, shoulder = -g * (3 * 0.15 + 1 * 0.33), -g * (4 * 0.2 + 3 * 0.55 + 1 * 0.73)
    _assert_close(out.effort, [0.0, shoulder, elbow], 1e-12, 'efforts')
    _assert_close(out.force_local[2], [-4 * g, 0.0, 0.0], 1e-12, 'elbow force')
    _assert_close(out.force_local[1], [-8 * g, 0.0, 0.0], 1e-12, 'shoulder force')
    _assert_close(out.force_local[0], [0.0, 0.0, 18 * g], 1e-12, 'base force')
    _assert_close(out.moment_local[2], [0.0, elbow, 0.0], 1e-12, 'elbow moment')
    _assert_close(out.moment_local[0], [0.0, shoulder, 0.0], 1e-12, 'base moment')
    # and the README's printed table
    _assert_close(out.effort, [0.0, -31.1851, -7.6492], HAND_TOLERANCE, 'README efforts')
    _assert_close(out.force_local[2], [-39.227, 0.0, 0.0], HAND_TOLERANCE, 'README elbow F')
    _assert_close(out.force_local[0], [0.0, 0.0, 176.520], HAND_TOLERANCE, 'README base F')


def test_reference_keeps_the_gyroscopic_term() -> None:
    """
    The reference keeps the gyroscopic term.

    One body spinning at a constant rate ``w`` about z with products of inertia ``I_xz``,
    ``I_yz``, its COM on the axis, no gravity: the bearing moment is ``w^2 (-I_yz, I_xz, 0)``
    and the force zero. The paper's ``-I_S eps`` alone gives 0 here (``eps = 0``).
    """
    ixz, iyz, w = 0.02, -0.03, 3.0
    data = {
        'name': 'spinner', 'gravity': [0.0, 0.0, 0.0],
        'joints': [{
            'name': 'spin', 'type': 'revolute', 'axis': [0.0, 0.0, 1.0],
            'link': {'name': 'rotor', 'mass': 2.0, 'com': [0.0, 0.0, 0.1],
                     'inertia': {'ixx': 0.1, 'iyy': 0.12, 'izz': 0.15, 'ixz': ixz, 'iyz': iyz}},
        }],
    }
    out = reference.compute(robot_from_dict(data), [0.4], [w], [0.0])
    _assert_close(out.force_local[0], [0.0, 0.0, 0.0], 1e-12, 'force')
    _assert_close(out.moment_local[0], [-(w**2) * iyz, w**2 * ixz, 0.0], 1e-12, 'moment')


@pytest.mark.parametrize('argument', ['q', 'qd', 'qdd'])
def test_reference_names_the_argument_of_a_wrong_shape(argument: str) -> None:
    robot = load_description('ur5e')
    values = {'q': np.zeros(6), 'qd': np.zeros(6), 'qdd': np.zeros(6)}
    values[argument] = np.zeros(5)
    with pytest.raises(ValueError, match=rf'^{argument}: expected shape \(6,\), got \(5,\)'):
        reference.compute(robot, values['q'], values['qd'], values['qdd'])
