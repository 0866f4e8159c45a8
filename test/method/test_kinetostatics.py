"""
d'Alembert kinetostatics.

Statics by hand, the payload's share, Pinocchio RNEA, and the gyroscopic term the paper leaves out.

Expected values come from link poses computed here (a few lines of Rodrigues, independent of the
core's recursion), from Pinocchio (RNEA efforts and the joint wrenches ``data.f``) and from a
closed form for a body spinning about a non-principal axis.

Every wrench test runs on both evaluation forms (``path``): a batch (``reactions`` of a
``chain_motion`` of several samples) and one sample (``compute_outputs`` of one sample, the 2-D
form of the batch path and the numpy fallback of the node's compiled kernel).
"""

from __future__ import annotations

import dataclasses
import zlib

from manip_kinematics.method.kinematics import chain_motion, ChainMotion
from manip_kinematics.method.kinetostatics import Reactions, reactions
from manip_kinematics.method.outputs import compute_outputs
from manip_kinematics.model.description import (
    Gripper,
    load_description,
    RigidBody,
    Robot,
    robot_from_dict,
)
from manip_kinematics.model.transforms import transform
import numpy as np
import pytest
from support.random_chains import random_chain, random_inertia, random_states, seven_joint_chain
from support.reference_pinocchio import build, reference

STATICS_TOLERANCE = 1e-9
"""Absolute agreement of the rest wrenches with the hand sums (N, N m)."""
PINOCCHIO_TOLERANCE = 1e-9
"""Absolute agreement with Pinocchio's RNEA efforts and joint wrenches (N, N m)."""
PAYLOAD_TOLERANCE = 1e-9
"""Absolute agreement of the payload's share of every joint wrench (N, N m)."""
GYROSCOPIC_SIGNIFICANCE = 1e3
"""Dropping omega x I omega must miss Pinocchio by at least this many PINOCCHIO_TOLERANCEs."""

RANDOM_CHAIN_SEEDS = range(200, 222)
"""22 random chains with prismatic joints, gripper offsets and payloads."""
SAMPLES = 4
"""Random joint states per chain."""

WRENCHES = ('force', 'moment', 'force_local', 'moment_local', 'effort')

PATHS = ('batch', 'one_sample')
"""The two evaluation paths of the reactions (module doc)."""


def solve(robot: Robot, q, qd, qdd, path: str, payload: RigidBody | None = None) -> Reactions:
    """Reactions of ``(N, n)`` samples on ``path``: one batch, or N one-sample calls stacked."""
    q, qd, qdd = (np.atleast_2d(np.asarray(x, dtype=float)) for x in (q, qd, qdd))
    if path == 'batch':
        return reactions(robot, chain_motion(robot, q, qd, qdd), payload=payload)
    rows = [
        compute_outputs(robot, q[k], qd[k], qdd[k], payload).reactions for k in range(q.shape[0])
    ]
    return Reactions(*(np.concatenate([getattr(r, field) for r in rows]) for field in WRENCHES))


def _bundled_and_random() -> list[tuple[str, Robot]]:
    robots = [
        (name, load_description(name))
        for name in ('ur5e', 'angular_3dof', 'spherical_3dof', 'cylindrical_3dof',
                     'cartesian_3dof')
    ]
    robots.append(('seven_joint', seven_joint_chain()))
    robots += [
        (f'random_{seed}', random_chain(seed, dof=2 + seed % 6)) for seed in RANDOM_CHAIN_SEEDS
    ]
    return robots


ROBOTS = _bundled_and_random()
ROBOT_IDS = [name for name, _ in ROBOTS]


def _rotation(axis: np.ndarray, angle: float) -> np.ndarray:
    """Rodrigues' formula, written out here."""
    x, y, z = axis
    k = np.array([[0.0, -z, y], [z, 0.0, -x], [-y, x, 0.0]])
    return np.eye(3) + np.sin(angle) * k + (1.0 - np.cos(angle)) * (k @ k)


def _link_poses(robot: Robot, q: np.ndarray) -> list[np.ndarray]:
    """Base-frame poses of every link frame for one sample, by the plain product of placements."""
    pose, poses = np.eye(4), []
    for joint, qi in zip(robot.joints, q):
        motion = np.eye(4)
        if joint.type.value == 'revolute':
            motion[:3, :3] = _rotation(joint.axis, qi)
        else:
            motion[:3, 3] = joint.axis * qi
        pose = pose @ joint.origin @ motion
        poses.append(pose)
    return poses


def _point(pose: np.ndarray, local: np.ndarray) -> np.ndarray:
    return pose[:3, :3] @ local + pose[:3, 3]


# --- statics ----------------------------------------------------------------------------------


@pytest.mark.parametrize('path', PATHS)
@pytest.mark.parametrize(('name', 'robot'), ROBOTS, ids=ROBOT_IDS)
def test_rest_wrenches_balance_the_weight_of_everything_downstream(
    name: str, robot: Robot, path: str
) -> None:
    """
    The rest wrenches balance the weight of everything downstream.

    At rest ``F_i = -g sum_{k>=i} m_k`` and ``M_i = -sum_{k>=i} (S_k - O_i) x m_k g``, payload
    included; the base joint carries the whole weight.
    """
    states = random_states(robot, seed=zlib.crc32(name.encode()), samples=SAMPLES)
    zero = np.zeros_like(states.q)
    result = solve(robot, states.q, zero, zero, path)
    g = robot.gravity
    for k, q in enumerate(states.q):
        poses = _link_poses(robot, q)
        bodies = [
            (j.link.body.mass, _point(pose, j.link.body.com))
            for j, pose in zip(robot.joints, poses)
        ]
        gripper = poses[-1] @ robot.gripper.origin
        payload = (robot.payload.mass, _point(gripper, robot.payload.com))
        for i in range(robot.dof):
            downstream = bodies[i:] + [payload]
            origin = poses[i][:3, 3]
            weight = sum(m for m, _ in downstream) * g
            moment = -sum(np.cross(s - origin, m * g) for m, s in downstream)
            assert np.max(np.abs(result.force[k, i] + weight)) < STATICS_TOLERANCE, (name, i)
            assert np.max(np.abs(result.moment[k, i] - moment)) < STATICS_TOLERANCE, (name, i)
            axis = poses[i][:3, :3] @ robot.joints[i].axis
            along = moment if robot.joints[i].type.value == 'revolute' else -weight
            assert abs(result.effort[k, i] - along @ axis) < STATICS_TOLERANCE, (name, i)


@pytest.mark.parametrize('path', PATHS)
def test_base_joint_of_the_angular_arm_carries_its_total_weight(path: str) -> None:
    robot = load_description('angular_3dof')
    total_mass = sum(j.link.body.mass for j in robot.joints) + robot.payload.mass
    assert total_mass == pytest.approx(18.0)  # 10 + 4 + 3 kg links and a 1 kg payload (YAML)
    result = solve(robot, [0.3, 0.4, -0.5], np.zeros(3), np.zeros(3), path)
    assert np.allclose(
        result.force[0, 0], [0.0, 0.0, total_mass * 9.80665], rtol=0.0, atol=STATICS_TOLERANCE
    )


# --- payload ----------------------------------------------------------------------------------


def _without_payload(robot: Robot) -> Robot:
    return dataclasses.replace(robot, payload=RigidBody.massless())


def _frame_at(robot: Robot, point_in_gripper: np.ndarray) -> Robot:
    """
    Return the same robot with its gripper frame moved to a point fixed in the gripper frame.

    Pinocchio then reports that point's classical acceleration.
    """
    origin = robot.gripper.origin @ transform(None, point_in_gripper)
    return dataclasses.replace(robot, gripper=Gripper(robot.gripper.name, origin))


@pytest.mark.parametrize('path', PATHS)
@pytest.mark.parametrize(('name', 'robot'), ROBOTS[:12], ids=ROBOT_IDS[:12])
def test_point_payload_adds_m_times_a_minus_g_at_every_upstream_joint(
    name: str, robot: Robot, path: str
) -> None:
    """
    A point payload adds ``m (a - g)`` at every upstream joint.

    A point mass ``m`` at P adds ``m (a_P - g)`` to every joint force and
    ``(P - O_i) x m (a_P - g)`` to every joint moment; ``a_P`` is Pinocchio's classical
    acceleration of P.
    """
    rng = np.random.default_rng(zlib.crc32(name.encode()))
    mass, point = 1.7, rng.uniform(-0.2, 0.2, size=3)
    bare = _without_payload(robot)
    arm = build(_frame_at(bare, point))
    states = random_states(robot, seed=rng.integers(2**31), samples=SAMPLES)
    without = solve(bare, states.q, states.qd, states.qdd, path)
    with_payload = solve(
        bare, states.q, states.qd, states.qdd, path, RigidBody(mass, point, np.zeros((3, 3)))
    )
    for k in range(SAMPLES):
        a_point = reference(arm, states.q[k], states.qd[k], states.qdd[k]).acceleration
        poses = _link_poses(bare, states.q[k])
        p = _point(poses[-1] @ bare.gripper.origin, point)
        share = mass * (a_point - bare.gravity)
        for i in range(robot.dof):
            df = with_payload.force[k, i] - without.force[k, i]
            dm = with_payload.moment[k, i] - without.moment[k, i]
            assert np.max(np.abs(df - share)) < PAYLOAD_TOLERANCE, (name, i)
            assert np.max(np.abs(dm - np.cross(p - poses[i][:3, 3], share))) < PAYLOAD_TOLERANCE, (
                name,
                i,
            )


@pytest.mark.parametrize('path', PATHS)
@pytest.mark.parametrize(('name', 'robot'), [r for r in ROBOTS if r[1].payload.mass > 0.0][:8])
def test_payload_argument_equals_the_description_payload(
    name: str, robot: Robot, path: str
) -> None:
    states = random_states(robot, seed=8, samples=SAMPLES)
    from_description = solve(robot, states.q, states.qd, states.qdd, path)
    from_argument = solve(
        _without_payload(robot), states.q, states.qd, states.qdd, path, robot.payload
    )
    for field in WRENCHES:
        assert np.array_equal(
            getattr(from_description, field), getattr(from_argument, field)
        ), field


@pytest.mark.parametrize('path', PATHS)
def test_payload_argument_overrides_the_description_payload(path: str) -> None:
    robot = load_description('angular_3dof')
    other = RigidBody(2.5, np.array([0.01, 0.0, 0.05]), np.diag([0.002, 0.003, 0.004]))
    states = random_states(robot, seed=9, samples=SAMPLES)
    motion = (states.q, states.qd, states.qdd, path)
    overridden = solve(robot, *motion, other)
    described = solve(dataclasses.replace(robot, payload=other), *motion)
    dropped = solve(robot, *motion, RigidBody.massless())
    bare = solve(_without_payload(robot), *motion)
    for field in WRENCHES:
        assert np.array_equal(getattr(overridden, field), getattr(described, field)), field
        assert np.array_equal(getattr(dropped, field), getattr(bare, field)), field
    assert not np.allclose(overridden.force, solve(robot, *motion).force)


# --- Pinocchio --------------------------------------------------------------------------------


@pytest.mark.parametrize('path', PATHS)
@pytest.mark.parametrize(('name', 'robot'), ROBOTS, ids=ROBOT_IDS)
def test_reactions_match_pinocchio_rnea_and_joint_wrenches(
    name: str, robot: Robot, path: str
) -> None:
    arm = build(robot)
    states = random_states(robot, seed=zlib.crc32(name.encode()) + 1, samples=SAMPLES)
    result = solve(robot, states.q, states.qd, states.qdd, path)
    for k in range(SAMPLES):
        expected = reference(arm, states.q[k], states.qd[k], states.qdd[k])
        for field in WRENCHES:
            error = np.max(np.abs(getattr(result, field)[k] - getattr(expected, field)))
            assert error < PINOCCHIO_TOLERANCE, (name, k, field, error)


def test_random_chains_for_reactions_have_prismatic_joints_and_payloads() -> None:
    for seed in RANDOM_CHAIN_SEEDS:
        robot = random_chain(seed, dof=2 + seed % 6)
        assert any(j.type.value == 'prismatic' for j in robot.joints)
        assert robot.payload.mass > 0.0
        assert np.linalg.norm(robot.gripper.origin[:3, 3]) > 1e-3


@pytest.mark.parametrize('path', PATHS)
@pytest.mark.parametrize('robot_name', ['ur5e', 'seven_joint'])
@pytest.mark.parametrize('payload_seed', [1, 2, 3])
def test_reactions_with_a_payload_argument_match_pinocchio(
    payload_seed: int, robot_name: str, path: str
) -> None:
    """
    Reactions with a payload argument match Pinocchio.

    ur5e's gripper frame has the last link's axes; the seven-joint chain's is turned (rpy), so
    a payload left in gripper axes would miss there.
    """
    robot = load_description(robot_name) if robot_name == 'ur5e' else seven_joint_chain()
    if robot_name == 'seven_joint':
        assert np.linalg.norm(robot.gripper.origin[:3, :3] - np.eye(3)) > 0.5
    rng = np.random.default_rng(payload_seed)
    payload = RigidBody(
        float(rng.uniform(0.5, 3.0)), rng.uniform(-0.1, 0.1, 3), random_inertia(rng, 1.0)
    )
    arm = build(robot, payload)
    states = random_states(robot, seed=payload_seed, samples=SAMPLES)
    result = solve(robot, states.q, states.qd, states.qdd, path, payload)
    for k in range(SAMPLES):
        expected = reference(arm, states.q[k], states.qd[k], states.qdd[k])
        for field in WRENCHES:
            assert (
                np.max(np.abs(getattr(result, field)[k] - getattr(expected, field)))
                < PINOCCHIO_TOLERANCE
            ), field


@pytest.mark.parametrize('path', PATHS)
def test_alternating_payload_arguments_each_match_pinocchio(path: str) -> None:
    """Payloads passed in turn (A, B, A, none, B) each give their own reactions."""
    robot = load_description('angular_3dof')
    rng = np.random.default_rng(17)
    a = RigidBody(1.5, rng.uniform(-0.05, 0.05, 3), random_inertia(rng, 1.5))
    b = RigidBody(0.4, rng.uniform(-0.05, 0.05, 3), random_inertia(rng, 0.4))
    states = random_states(robot, seed=17, samples=2)
    for payload in (a, b, a, None, b, RigidBody(a.mass, a.com.copy(), a.inertia.copy())):
        arm = build(robot, payload)
        expected = reference(arm, states.q[0], states.qd[0], states.qdd[0])
        result = solve(robot, states.q, states.qd, states.qdd, path, payload)
        for field in WRENCHES:
            assert (
                np.max(np.abs(getattr(result, field)[0] - getattr(expected, field)))
                < PINOCCHIO_TOLERANCE
            ), field


def test_a_batch_larger_than_the_internal_chunk_matches_pinocchio_at_the_chunk_edges() -> None:
    from manip_kinematics.method import kinematics

    chunk = int(getattr(kinematics, 'CHUNK_SAMPLES', 2048))
    samples = 2 * chunk + 5
    robot = seven_joint_chain()
    arm = build(robot)
    states = random_states(robot, seed=18, samples=samples)
    result = reactions(robot, chain_motion(robot, states.q, states.qd, states.qdd))
    for k in sorted({0, chunk - 1, chunk, 2 * chunk - 1, 2 * chunk, samples - 1}):
        expected = reference(arm, states.q[k], states.qd[k], states.qdd[k])
        for field in WRENCHES:
            assert (
                np.max(np.abs(getattr(result, field)[k] - getattr(expected, field)))
                < PINOCCHIO_TOLERANCE
            ), (k, field)


# --- the gyroscopic term ----------------------------------------------------------------------


def test_body_spinning_about_a_non_principal_axis_needs_the_gyroscopic_moment() -> None:
    """
    A body spinning about a non-principal axis needs the gyroscopic moment.

    One link spinning at constant rate w about z, centre of mass on the axis, no gravity: the
    bearing must supply ``M = d/dt (I w) = w x I w = w^2 (-I_yz, I_xz, 0)`` and no force. The
    paper's ``-I_S eps`` alone gives zero here.
    """
    i_xz, i_yz, rate = 0.004, -0.003, 3.0
    inertia = np.array([[0.05, 0.0, i_xz], [0.0, 0.06, i_yz], [i_xz, i_yz, 0.02]])
    data = {
        'name': 'spinner',
        'gravity': [0.0, 0.0, 0.0],
        'joints': [
            {
                'name': 'spin',
                'type': 'revolute',
                'axis': [0.0, 0.0, 1.0],
                'link': {
                    'name': 'rotor',
                    'mass': 2.0,
                    'com': [0.0, 0.0, 0.1],
                    'inertia': {'ixx': 0.05, 'iyy': 0.06, 'izz': 0.02, 'ixz': i_xz, 'iyz': i_yz},
                },
            }
        ],
    }
    robot = robot_from_dict(data)
    assert np.array_equal(robot.joints[0].link.body.inertia, inertia)
    result = reactions(robot, chain_motion(robot, [0.0], [rate], [0.0]))
    expected = rate**2 * np.array([-i_yz, i_xz, 0.0])
    assert np.allclose(result.moment[0, 0], expected, rtol=0.0, atol=STATICS_TOLERANCE)
    assert np.allclose(result.force[0, 0], 0.0, rtol=0.0, atol=STATICS_TOLERANCE)
    assert np.linalg.norm(expected) > GYROSCOPIC_SIGNIFICANCE * PINOCCHIO_TOLERANCE


def _gyroscopic_share(robot: Robot, chain: ChainMotion) -> np.ndarray:
    """
    Return ``sum_{k>=i} omega_k x I_k omega_k`` in base axes, ``(N, n, 3)``.

    ``sum_{k>=i} omega_k x I_k omega_k`` in base axes, ``(N, n, 3)``, over every link body and
    the payload (a body of the last link, in gripper axes): what each joint moment loses when
    the inertia moment of every body is only the paper's ``-I_S eps``.
    """
    R = chain.T[..., :3, :3]
    rotations = [R[:, i] for i in range(robot.dof)] + [R[:, -1] @ robot.gripper.origin[:3, :3]]
    inertias = [j.link.body.inertia for j in robot.joints] + [robot.payload.inertia]
    omegas = [chain.omega[:, i] for i in range(robot.dof)] + [chain.omega[:, -1]]
    terms = [
        np.cross(w, np.einsum('nij,jk,nlk,nl->ni', r, inertia, r, w))
        for r, inertia, w in zip(rotations, inertias, omegas)
    ]
    per_link = np.stack(terms[:-1], axis=1)
    per_link[:, -1] += terms[-1]
    return np.cumsum(per_link[:, ::-1], axis=1)[:, ::-1]


@pytest.mark.parametrize('name', ['ur5e', 'angular_3dof', 'spherical_3dof', 'seven_joint'])
def test_dropping_the_gyroscopic_term_fails_the_pinocchio_comparison(name: str) -> None:
    robot = seven_joint_chain() if name == 'seven_joint' else load_description(name)
    arm = build(robot)
    states = random_states(robot, seed=21, samples=SAMPLES)
    chain = chain_motion(robot, states.q, states.qd, states.qdd)
    full = reactions(robot, chain)
    paper_moment = full.moment - _gyroscopic_share(robot, chain)
    for k in range(SAMPLES):
        expected = reference(arm, states.q[k], states.qd[k], states.qdd[k])
        assert np.max(np.abs(full.moment[k] - expected.moment)) < PINOCCHIO_TOLERANCE
        miss = np.max(np.abs(paper_moment[k] - expected.moment))
        assert miss > GYROSCOPIC_SIGNIFICANCE * PINOCCHIO_TOLERANCE, (name, k, miss)
