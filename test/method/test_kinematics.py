"""
Matrix-method kinematics against finite differences and Pinocchio.

* Finite differences: along smooth sine trajectories, the velocity and classical acceleration of
  the gripper centre M, the angular velocity (from the rotation ``R``) and the angular acceleration
  (from the angular velocity) are compared with fourth-order central differences of
  ``forward_kinematics`` poses.
* Pinocchio (``test/reference_pinocchio.py``): gripper twist and classical acceleration, base and
  gripper-frame axes, on the UR5e and on random chains with prismatic joints and gripper offsets.
"""

from __future__ import annotations

import zlib

from manip_kinematics.method import kinematics
from manip_kinematics.method.kinematics import chain_motion, forward_kinematics, gripper_motion
from manip_kinematics.method.outputs import compute_outputs
from manip_kinematics.model.description import load_description, Robot
import numpy as np
import pytest
from support.random_chains import random_chain, random_states, random_trajectory, seven_joint_chain
from support.reference_pinocchio import build, reference

FD_STEP = 1e-3
"""Time step of the finite-difference stencils, s."""
FD_TOLERANCE = 1e-7
"""
Absolute tolerance against five-point central differences at ``FD_STEP``.

Truncation error ``~h^4 f^(5) / 30 ~ 1e-12`` (first derivative) and ``~h^4 f^(6) / 90``
(second); rounding ``~eps |f| / h^2 ~ 1e-10`` dominates for the second derivative. Units m/s,
m/s^2, rad/s, rad/s^2.
"""
PINOCCHIO_TOLERANCE = 1e-9
"""Absolute agreement with Pinocchio (m/s, m/s^2, rad/s, rad/s^2)."""
BATCH_TOLERANCE = 1e-12
"""A batch of N samples and N single samples go through the same arithmetic, up to rounding."""
SKEW_TOLERANCE = 1e-12
"""``Rd R^T + (Rd R^T)^T`` vanishes up to rounding, rad/s."""

RANDOM_CHAIN_SEEDS = range(100, 124)
"""
24 random chains (>= 20 required).

Each mixes revolute and prismatic joints, with a gripper offset.
"""
PINOCCHIO_SAMPLES = 4
"""Random joint states per chain compared with Pinocchio."""
TRAJECTORY_TIMES = np.linspace(0.0, 3.0, 7)
"""Instants, s, at which finite differences are taken along each trajectory."""

GRIPPER_VECTORS = ('velocity', 'omega', 'acceleration', 'epsilon',
                   'velocity_local', 'omega_local', 'acceleration_local', 'epsilon_local')


FD_ROBOTS = ('ur5e', 'angular_3dof', 'spherical_3dof', 'cylindrical_3dof', 'seven_joint',
             'random_4')
"""Robots followed along trajectories for the finite-difference checks."""


def _fd_robot(name: str) -> Robot:
    if name == 'seven_joint':
        return seven_joint_chain()
    if name == 'random_4':
        return random_chain(5, dof=4)
    return load_description(name)


def _random_dof(seed: int) -> int:
    return int(np.random.default_rng(seed).integers(2, 8))


# --- finite differences -----------------------------------------------------------------------

_OFFSETS = np.array([-2.0, -1.0, 0.0, 1.0, 2.0])
_FIRST = np.array([1.0, -8.0, 0.0, 8.0, -1.0]) / 12.0  # times 1/h
_SECOND = np.array([-1.0, 16.0, -30.0, 16.0, -1.0]) / 12.0  # times 1/h^2


def _first_derivative(values: np.ndarray, h: float) -> np.ndarray:
    """Five-point central difference along axis 1 of ``values`` (shape ``(T, 5, ...)``)."""
    return np.tensordot(_FIRST, values, axes=([0], [1])) / h


def _second_derivative(values: np.ndarray, h: float) -> np.ndarray:
    return np.tensordot(_SECOND, values, axes=([0], [1])) / h**2


def _vee(m: np.ndarray) -> np.ndarray:
    """Vector of a skew-symmetric matrix (written out here, independent of the core's)."""
    return np.stack([m[..., 2, 1], m[..., 0, 2], m[..., 1, 0]], axis=-1)


@pytest.fixture(scope='module', params=FD_ROBOTS)
def fd_case(request: pytest.FixtureRequest) -> dict[str, np.ndarray]:
    """
    Finite differences of forward_kinematics poses and the core's outputs at the same instants.

    Epsilon is the time difference of the core's omega, itself checked against ``vee(Rd R^T)``
    from differences of ``R``.
    """
    robot = _fd_robot(request.param)
    trajectory = random_trajectory(robot, seed=zlib.crc32(request.param.encode()))
    stencil = (TRAJECTORY_TIMES[:, None] + FD_STEP * _OFFSETS[None, :]).ravel()
    poses = forward_kinematics(robot, trajectory.q(stencil)).reshape(
        len(TRAJECTORY_TIMES), 5, 4, 4
    )
    position, rotation = poses[..., :3, 3], poses[..., :3, :3]
    rotation_rate = _first_derivative(rotation, FD_STEP)
    centre = rotation[:, 2]
    # omega of the core at every stencil point, differentiated in time for epsilon.
    stencil_chain = chain_motion(
        robot, trajectory.q(stencil), trajectory.qd(stencil), trajectory.qdd(stencil)
    )
    stencil_omega = gripper_motion(robot, stencil_chain).omega.reshape(len(TRAJECTORY_TIMES), 5, 3)
    chain = chain_motion(robot, trajectory.q(TRAJECTORY_TIMES), trajectory.qd(TRAJECTORY_TIMES),
                         trajectory.qdd(TRAJECTORY_TIMES))
    link_T = chain_motion(robot, trajectory.q(stencil), np.zeros((len(stencil), robot.dof)),
                          np.zeros((len(stencil), robot.dof))).T
    link_T = link_T.reshape(len(TRAJECTORY_TIMES), 5, robot.dof, 4, 4)
    return {
        'motion': gripper_motion(robot, chain),
        'chain': chain,
        'velocity': _first_derivative(position, FD_STEP),
        'acceleration': _second_derivative(position, FD_STEP),
        'omega': _vee(rotation_rate @ np.swapaxes(centre, -1, -2)),
        'epsilon': _first_derivative(stencil_omega, FD_STEP),
        'pose': poses[:, 2],
        'Td': _first_derivative(link_T, FD_STEP),
        'Tdd': _second_derivative(link_T, FD_STEP),
    }


@pytest.mark.parametrize('vector', ['velocity', 'acceleration', 'omega', 'epsilon'])
def test_gripper_motion_matches_finite_differences_of_forward_kinematics(
    fd_case: dict, vector: str
) -> None:
    ours = getattr(fd_case['motion'], vector)
    assert np.max(np.abs(ours - fd_case[vector])) < FD_TOLERANCE


def test_gripper_pose_of_the_chain_equals_forward_kinematics(fd_case: dict) -> None:
    assert np.allclose(fd_case['motion'].pose, fd_case['pose'], rtol=0.0, atol=BATCH_TOLERANCE)


@pytest.mark.parametrize('derivative', ['Td', 'Tdd'])
def test_every_link_frame_derivative_matches_finite_differences(
    fd_case: dict, derivative: str
) -> None:
    ours = getattr(fd_case['chain'], derivative)
    assert np.max(np.abs(ours - fd_case[derivative])) < FD_TOLERANCE


def test_finite_differences_tell_classical_from_spatial_acceleration(fd_case: dict) -> None:
    """
    Finite differences tell classical from spatial acceleration.

    The check has teeth: the spatial acceleration ``a - omega x v`` (what a twist derivative
    gives) misses the finite differences by far more than FD_TOLERANCE.
    """
    motion = fd_case['motion']
    spatial = motion.acceleration - np.cross(motion.omega, motion.velocity)
    assert np.max(np.abs(spatial - fd_case['acceleration'])) > 1e3 * FD_TOLERANCE


# --- Pinocchio --------------------------------------------------------------------------------


def _pinocchio_robots() -> list[tuple[str, Robot]]:
    robots = [
        (name, load_description(name))
        for name in ('ur5e', 'angular_3dof', 'spherical_3dof', 'cylindrical_3dof',
                     'cartesian_3dof')
    ]
    robots.append(('seven_joint', seven_joint_chain()))
    robots += [
        (f'random_{seed}', random_chain(seed, dof=_random_dof(seed)))
        for seed in RANDOM_CHAIN_SEEDS
    ]
    return robots


def test_random_chains_have_prismatic_joints_and_gripper_offsets() -> None:
    for seed in RANDOM_CHAIN_SEEDS:
        robot = random_chain(seed, dof=_random_dof(seed))
        assert any(j.type.value == 'prismatic' for j in robot.joints)
        assert any(j.type.value == 'revolute' for j in robot.joints)
        assert np.linalg.norm(robot.gripper.origin[:3, 3]) > 1e-3
        assert not np.allclose(robot.gripper.origin[:3, :3], np.eye(3))


@pytest.mark.parametrize(
    ('name', 'robot'), _pinocchio_robots(), ids=[n for n, _ in _pinocchio_robots()]
)
def test_gripper_motion_matches_pinocchio(name: str, robot: Robot) -> None:
    arm = build(robot)
    states = random_states(robot, seed=zlib.crc32(name.encode()), samples=PINOCCHIO_SAMPLES)
    motion = compute_outputs(robot, states.q, states.qd, states.qdd).gripper
    for k in range(PINOCCHIO_SAMPLES):
        expected = reference(arm, states.q[k], states.qd[k], states.qdd[k])
        for vector in GRIPPER_VECTORS:
            error = np.max(np.abs(getattr(motion, vector)[k] - getattr(expected, vector)))
            assert error < PINOCCHIO_TOLERANCE, (name, k, vector, error)


def test_gripper_pose_matches_pinocchio_frame_placement() -> None:
    import pinocchio as pin

    for seed in RANDOM_CHAIN_SEEDS:
        robot = random_chain(seed, dof=_random_dof(seed))
        arm = build(robot)
        q = random_states(robot, seed=seed, samples=1).q[0]
        pin.framesForwardKinematics(arm.model, arm.data, q)
        expected = arm.data.oMf[arm.gripper_frame].homogeneous
        assert np.max(np.abs(forward_kinematics(robot, q)[0] - expected)) < PINOCCHIO_TOLERANCE


# --- batch, structure, inputs -----------------------------------------------------------------


@pytest.mark.parametrize(
    'robot', [load_description('ur5e'), seven_joint_chain()], ids=['ur5e', 'seven_joint']
)
def test_batch_of_samples_equals_samples_one_by_one(robot: Robot) -> None:
    states = random_states(robot, seed=3, samples=9)
    batch = compute_outputs(robot, states.q, states.qd, states.qdd)
    for k in range(9):
        single = compute_outputs(robot, states.q[k], states.qd[k], states.qdd[k])
        for vector in GRIPPER_VECTORS + ('pose',):
            assert getattr(single.gripper, vector).shape[0] == 1
            assert np.allclose(getattr(batch.gripper, vector)[k],
                               getattr(single.gripper, vector)[0], rtol=0.0, atol=BATCH_TOLERANCE)
        for name in ('force', 'moment', 'force_local', 'moment_local', 'effort'):
            assert np.allclose(getattr(batch.reactions, name)[k],
                               getattr(single.reactions, name)[0], rtol=0.0, atol=BATCH_TOLERANCE)


@pytest.mark.parametrize(
    'robot', [load_description('ur5e'), seven_joint_chain()], ids=['ur5e', 'seven_joint']
)
def test_velocity_and_acceleration_of_a_link_point_at_the_gripper_centre_are_the_gripper_s(
    robot: Robot,
) -> None:
    states = random_states(robot, seed=4, samples=6)
    chain = chain_motion(robot, states.q, states.qd, states.qdd)
    gripper = gripper_motion(robot, chain)
    centre = robot.gripper.origin[:3, 3]  # M in the last link frame
    last = robot.dof - 1
    np.testing.assert_allclose(
        chain.point_velocity(last, centre), gripper.velocity, rtol=0, atol=BATCH_TOLERANCE
    )
    np.testing.assert_allclose(
        chain.point_acceleration(last, centre), gripper.acceleration, rtol=0, atol=BATCH_TOLERANCE
    )


def _chunk_boundary_indices(samples_per_chunk: int, samples: int) -> list[int]:
    return sorted(
        {0, samples_per_chunk - 1, samples_per_chunk, 2 * samples_per_chunk - 1,
         2 * samples_per_chunk, samples - 1}
    )


LARGE_BATCH_CHUNK = int(getattr(kinematics, 'CHUNK_SAMPLES', 2048))
"""The core's internal batch chunk, if it has one; the large-batch tests straddle its edges."""


def test_a_batch_larger_than_the_internal_chunk_matches_pinocchio_at_the_chunk_edges() -> None:
    robot = seven_joint_chain()
    samples = 2 * LARGE_BATCH_CHUNK + 5
    states = random_states(robot, seed=13, samples=samples)
    motion = compute_outputs(robot, states.q, states.qd, states.qdd).gripper
    arm = build(robot)
    for k in _chunk_boundary_indices(LARGE_BATCH_CHUNK, samples):
        expected = reference(arm, states.q[k], states.qd[k], states.qdd[k])
        single = compute_outputs(robot, states.q[k], states.qd[k], states.qdd[k]).gripper
        for vector in GRIPPER_VECTORS:
            assert (
                np.max(np.abs(getattr(motion, vector)[k] - getattr(expected, vector)))
                < PINOCCHIO_TOLERANCE
            ), (k, vector)
            assert np.allclose(getattr(motion, vector)[k], getattr(single, vector)[0], rtol=0.0,
                               atol=BATCH_TOLERANCE), (k, vector)


def test_a_single_sample_argument_broadcasts_against_a_batch() -> None:
    robot = load_description('ur5e')
    states = random_states(robot, seed=14, samples=5)
    batch = compute_outputs(robot, states.q[0], states.qd, states.qdd[0])
    for k in range(5):
        single = compute_outputs(robot, states.q[0], states.qd[k], states.qdd[0])
        for vector in GRIPPER_VECTORS:
            assert np.allclose(getattr(batch.gripper, vector)[k],
                               getattr(single.gripper, vector)[0], rtol=0.0, atol=BATCH_TOLERANCE)


def test_many_short_lived_robots_each_get_their_own_kinematics() -> None:
    """
    Many short-lived robots each get their own kinematics.

    Robots built and dropped one after another (object ids get reused) never share cached
    constants: each matches its own Pinocchio model.
    """
    for seed in range(300, 330):
        robot = random_chain(seed, dof=2 + seed % 6)
        states = random_states(robot, seed=seed, samples=1)
        motion = compute_outputs(robot, states.q, states.qd, states.qdd).gripper
        expected = reference(build(robot), states.q[0], states.qd[0], states.qdd[0])
        for vector in GRIPPER_VECTORS:
            assert (
                np.max(np.abs(getattr(motion, vector)[0] - getattr(expected, vector)))
                < PINOCCHIO_TOLERANCE
            ), (seed, vector)
        del robot


def test_outputs_have_the_documented_shapes() -> None:
    robot = seven_joint_chain()
    states = random_states(robot, seed=4, samples=5)
    chain = chain_motion(robot, states.q, states.qd, states.qdd)
    assert chain.T.shape == chain.Td.shape == chain.Tdd.shape == (5, 7, 4, 4)
    assert chain.omega.shape == chain.epsilon.shape == (5, 7, 3)
    motion = gripper_motion(robot, chain)
    assert motion.pose.shape == (5, 4, 4)
    assert all(getattr(motion, v).shape == (5, 3) for v in GRIPPER_VECTORS)


def test_angular_velocity_matrix_rd_rt_is_skew_symmetric() -> None:
    robot = seven_joint_chain()
    states = random_states(robot, seed=5, samples=20)
    chain = chain_motion(robot, states.q, states.qd, states.qdd)
    R, Rd = chain.T[..., :3, :3], chain.Td[..., :3, :3]
    w = Rd @ np.swapaxes(R, -1, -2)
    assert np.max(np.abs(w + np.swapaxes(w, -1, -2))) < SKEW_TOLERANCE
    # ... and omega is its vector: [omega]x u = Rd R^T u.
    u = np.array([0.3, -0.2, 0.9])
    assert np.allclose(np.cross(chain.omega, u), w @ u, rtol=0.0, atol=SKEW_TOLERANCE)


def test_link_rotations_stay_orthonormal() -> None:
    robot = seven_joint_chain()
    chain = chain_motion(
        robot, *(getattr(random_states(robot, seed=6, samples=10), k) for k in ('q', 'qd', 'qdd'))
    )
    R = chain.T[..., :3, :3]
    assert np.allclose(R @ np.swapaxes(R, -1, -2), np.eye(3), rtol=0.0, atol=BATCH_TOLERANCE)


@pytest.mark.parametrize('argument', ['q', 'qd', 'qdd'])
@pytest.mark.parametrize(
    'bad_shape', [(4,), (2, 4), (2, 3, 3), ()], ids=['short', 'wide', '3d', 'scalar']
)
def test_chain_motion_rejects_bad_shapes_naming_the_argument(
    argument: str, bad_shape: tuple[int, ...]
) -> None:
    robot = load_description('angular_3dof')
    arrays = {'q': np.zeros(3), 'qd': np.zeros(3), 'qdd': np.zeros(3)}
    arrays[argument] = np.zeros(bad_shape)
    with pytest.raises(ValueError, match=rf'^{argument}: expected shape \(N, 3\) or \(3,\)'):
        chain_motion(robot, arrays['q'], arrays['qd'], arrays['qdd'])


def test_forward_kinematics_rejects_a_bad_shape_naming_q() -> None:
    with pytest.raises(ValueError, match=r'^q: expected shape'):
        forward_kinematics(load_description('ur5e'), np.zeros(5))


def test_compute_outputs_rejects_a_bad_shape_naming_the_argument() -> None:
    with pytest.raises(ValueError, match=r'^qdd: expected shape'):
        compute_outputs(load_description('ur5e'), np.zeros(6), np.zeros(6), np.zeros((2, 7)))


def test_chain_motion_rejects_mismatched_sample_counts_naming_the_argument() -> None:
    robot = load_description('angular_3dof')
    with pytest.raises(ValueError, match=r'^(q|qd|qdd)\b'):
        chain_motion(robot, np.zeros((5, 3)), np.zeros((3, 3)), np.zeros((5, 3)))
