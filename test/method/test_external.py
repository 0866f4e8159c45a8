"""
Loads from outside the arm.

The gripper Jacobian, an external wrench in the backward pass, and the external wrench estimated
from measured efforts.

References: finite differences of the forward kinematics, Pinocchio's frame Jacobian
(``getFrameJacobian``, LOCAL_WORLD_ALIGNED and LOCAL), Pinocchio's force transport
(``SE3.act`` on a ``Force``) and Pinocchio's RNEA with external forces
(``rnea(q, v, a, fext)``, ``data.f``), with ``fext`` the wrench the environment applies to the last
body, in its joint frame.
"""

from __future__ import annotations

from manip_kinematics.method.external import (
    chain_frames,
    describe_direction,
    EFFORT_NOISE,
    estimate_external_wrench,
    frame_names,
    gripper_jacobian,
    SINGULAR_THRESHOLD,
    to_base_axes,
    to_gripper_axes,
    with_external_wrench,
    wrench_at_gripper,
    WRENCH_NOISE,
    WrenchConvention,
)
from manip_kinematics.method.kinematics import forward_kinematics
from manip_kinematics.method.outputs import compute_outputs
from manip_kinematics.model.description import load_description, Robot
import numpy as np
import pinocchio as pin
import pytest
from support.random_chains import random_chain, random_states, seven_joint_chain
from support.reference_pinocchio import build

JACOBIAN_TOLERANCE = 1e-10
"""Agreement with Pinocchio's frame Jacobian (m, dimensionless)."""
FD_STEP = 1e-6
"""Central-difference step in q (rad or m)."""
FD_TOLERANCE = 1e-8
"""Agreement with central differences of the forward kinematics."""
WRENCH_TOLERANCE = 1e-9
"""Agreement of reactions and efforts with Pinocchio's RNEA with fext (N, N m)."""
ESTIMATE_TOLERANCE = 1e-6
"""The issue's bound on the estimated wrench under constant-acceleration motion (N, N m)."""

BUNDLED = ('ur5e', 'angular_3dof', 'spherical_3dof', 'cylindrical_3dof', 'cartesian_3dof')
ROBOTS = [(name, load_description(name)) for name in BUNDLED]
ROBOTS += [('seven_joint', seven_joint_chain())]
ROBOTS += [(f'random_{seed}', random_chain(seed, dof=2 + seed % 6)) for seed in range(300, 312)]
IDS = [name for name, _ in ROBOTS]


def _pin_fext(
    arm: object, robot: Robot, q: np.ndarray, wrench_base: np.ndarray
) -> list[pin.Force]:
    """Pinocchio's ``fext``: the wrench on the last body, in its joint frame, about its origin."""
    model, data = arm.model, arm.data  # type: ignore[attr-defined]
    pin.forwardKinematics(model, data, q)
    pin.updateFramePlacements(model, data)
    joint = model.njoints - 1
    at_m = pin.Force(wrench_base[:3], wrench_base[3:])  # base axes, about M
    m_point = data.oMf[arm.gripper_frame].translation  # type: ignore[attr-defined]
    world_at_m = pin.SE3(np.eye(3), m_point)
    world = world_at_m.act(at_m)  # about the base origin, base axes
    fext = [pin.Force.Zero() for _ in range(model.njoints)]
    fext[joint] = data.oMi[joint].actInv(world)
    return fext


UR5E_REGULAR_POSE = np.array([0.3, -1.2, 1.4, -0.8, 1.1, 0.2])
"""A ur5e pose far from its singularities (elbow bent, wrist_2 away from 0 and pi)."""


def _constant_acceleration(
    robot: Robot, seed: int, samples: int, start: np.ndarray | None = None, spread: float = 1.0
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """
    Return ``q(t) = q0 + v0 t + a t^2 / 2`` over 1 s with exact ``q``, ``qd``, ``qdd``.

    ``q0``, ``v0``, ``a`` are uniform in ``[-spread, spread]`` (``q0`` about ``start``).
    """
    rng = np.random.default_rng(seed)
    t = np.linspace(0.0, 1.0, samples)[:, None]
    q0, v0, a = rng.uniform(-spread, spread, (3, robot.dof))
    if start is not None:
        q0 = q0 + start
    return (
        q0 + v0 * t + 0.5 * a * t**2,
        v0 + a * t,
        np.broadcast_to(a, (samples, robot.dof)).copy(),
    )


# --- frames and the Jacobian ------------------------------------------------------------


@pytest.mark.parametrize(('name', 'robot'), ROBOTS, ids=IDS)
def test_chain_frames_match_the_kinematics_forward_pass(name: str, robot: Robot) -> None:
    states = random_states(robot, seed=11, samples=5)
    frames = chain_frames(robot, states.q)
    np.testing.assert_allclose(frames.gripper, forward_kinematics(robot, states.q), atol=1e-12)


@pytest.mark.parametrize(('name', 'robot'), ROBOTS, ids=IDS)
def test_jacobian_matches_central_differences_of_the_forward_kinematics(
    name: str, robot: Robot
) -> None:
    q = random_states(robot, seed=12).q[0]
    jacobian = gripper_jacobian(robot, chain_frames(robot, q))[0]
    for i in range(robot.dof):
        step = np.zeros(robot.dof)
        step[i] = FD_STEP
        plus, minus = (
            forward_kinematics(robot, q + step)[0],
            forward_kinematics(robot, q - step)[0],
        )
        linear = (plus[:3, 3] - minus[:3, 3]) / (2 * FD_STEP)
        rate = (
            (plus[:3, :3] - minus[:3, :3])
            / (2 * FD_STEP)
            @ forward_kinematics(robot, q)[0][:3, :3].T
        )
        angular = 0.5 * np.array(
            [rate[2, 1] - rate[1, 2], rate[0, 2] - rate[2, 0], rate[1, 0] - rate[0, 1]]
        )
        np.testing.assert_allclose(
            jacobian[:3, i], linear, atol=FD_TOLERANCE, err_msg=f'v column {i}'
        )
        np.testing.assert_allclose(
            jacobian[3:, i], angular, atol=FD_TOLERANCE, err_msg=f'omega column {i}'
        )


@pytest.mark.parametrize(('name', 'robot'), ROBOTS, ids=IDS)
def test_jacobian_matches_pinocchio_frame_jacobian(name: str, robot: Robot) -> None:
    arm = build(robot)
    states = random_states(robot, seed=13, samples=3)
    frames = chain_frames(robot, states.q)
    base, local = gripper_jacobian(robot, frames), gripper_jacobian(
        robot, frames, in_gripper_axes=True
    )
    for k, q in enumerate(states.q):
        pin.computeJointJacobians(arm.model, arm.data, q)
        pin.updateFramePlacements(arm.model, arm.data)
        expected = pin.getFrameJacobian(
            arm.model, arm.data, arm.gripper_frame, pin.LOCAL_WORLD_ALIGNED
        )
        expected_local = pin.getFrameJacobian(arm.model, arm.data, arm.gripper_frame, pin.LOCAL)
        np.testing.assert_allclose(base[k], expected, atol=JACOBIAN_TOLERANCE)
        np.testing.assert_allclose(local[k], expected_local, atol=JACOBIAN_TOLERANCE)


def test_jacobian_of_a_turntable_by_hand() -> None:
    """One joint about z, M at (0.4, 0, 0) of the link: J = [-0.4 sin q, 0.4 cos q, 0, 0, 0, 1]."""
    from manip_kinematics.model.description import load_description_text
    from support.small_arms import TURNTABLE, TURNTABLE_RADIUS

    robot = load_description_text(TURNTABLE)
    q = np.array([[0.0], [0.5]])
    jacobian = gripper_jacobian(robot, chain_frames(robot, q))
    r = TURNTABLE_RADIUS
    np.testing.assert_allclose(
        jacobian[:, :, 0],
        [[0, r, 0, 0, 0, 1], [-r * np.sin(0.5), r * np.cos(0.5), 0, 0, 0, 1]],
        atol=1e-15,
    )


# --- an external wrench in the backward pass ----------------------------------------


@pytest.mark.parametrize(('name', 'robot'), ROBOTS, ids=IDS)
def test_external_wrench_reactions_and_efforts_match_pinocchio_rnea_with_fext(
    name: str, robot: Robot
) -> None:
    arm = build(robot)
    states = random_states(robot, seed=14, samples=3)
    rng = np.random.default_rng(15)
    wrench = rng.normal(0.0, 20.0, (3, 6))  # base axes, about M
    frames = chain_frames(robot, states.q)
    loaded = with_external_wrench(
        robot, compute_outputs(robot, states.q, states.qd, states.qdd).reactions, frames, wrench
    )
    jacobian = gripper_jacobian(robot, frames)
    for k in range(3):
        q, qd, qdd = states.q[k], states.qd[k], states.qdd[k]
        fext = _pin_fext(arm, robot, q, wrench[k])
        tau = pin.rnea(arm.model, arm.data, q, qd, qdd, fext)
        force_local = np.array([arm.data.f[i + 1].linear for i in range(robot.dof)])
        moment_local = np.array([arm.data.f[i + 1].angular for i in range(robot.dof)])
        np.testing.assert_allclose(loaded.effort[k], tau, atol=WRENCH_TOLERANCE)
        np.testing.assert_allclose(loaded.force_local[k], force_local, atol=WRENCH_TOLERANCE)
        np.testing.assert_allclose(loaded.moment_local[k], moment_local, atol=WRENCH_TOLERANCE)
        # the sign convention, by the Jacobian: rnea(q, v, a, fext) = rnea(q, v, a) - J^T W_ext
        tau_free = pin.rnea(arm.model, arm.data, q, qd, qdd)
        np.testing.assert_allclose(
            tau, tau_free - jacobian[k].T @ wrench[k], atol=WRENCH_TOLERANCE
        )


def test_a_downward_push_on_a_horizontal_arm_adds_to_the_gravity_effort() -> None:
    """
    A downward push on a horizontal arm adds to the gravity effort, like a weight.

    angular_3dof with both arm links horizontal along +x (README worked example): 10 N down at
    M, 0.7 m from the shoulder and 0.3 m from the elbow, adds -7 N m and -3 N m, like a weight.
    """
    robot = load_description('angular_3dof')
    q = np.array([[0.0, np.pi / 2, 0.0]])
    frames = chain_frames(robot, q)
    rest = compute_outputs(robot, q, np.zeros((1, 3)), np.zeros((1, 3))).reactions
    pushed = with_external_wrench(
        robot, rest, frames, np.array([[0.0, 0.0, -10.0, 0.0, 0.0, 0.0]])
    )
    np.testing.assert_allclose(pushed.effort - rest.effort, [[0.0, -7.0, -3.0]], atol=1e-12)
    np.testing.assert_allclose(pushed.force[0, :, 2] - rest.force[0, :, 2], [10.0] * 3, atol=1e-12)


@pytest.mark.parametrize(('name', 'robot'), ROBOTS[:6], ids=IDS[:6])
def test_wrench_in_any_chain_frame_is_transported_to_m_as_pinocchio_transports_forces(
    name: str, robot: Robot
) -> None:
    arm = build(robot)
    q = random_states(robot, seed=16).q[0]
    frames = chain_frames(robot, q)
    pin.forwardKinematics(arm.model, arm.data, q)
    pin.updateFramePlacements(arm.model, arm.data)
    placements = [pin.SE3.Identity()] + [arm.data.oMi[i + 1] for i in range(robot.dof)]
    placements.append(arm.data.oMf[arm.gripper_frame])
    given = np.array([1.0, -2.0, 3.0, 0.4, -0.5, 0.6])
    at_m = pin.SE3(np.eye(3), arm.data.oMf[arm.gripper_frame].translation)
    for name_, placement in zip(frame_names(robot), placements):
        expected = at_m.actInv(placement.act(pin.Force(given[:3], given[3:])))
        got = wrench_at_gripper(robot, frames, given, name_)[0]
        np.testing.assert_allclose(
            got, np.concatenate([expected.linear, expected.angular]), atol=1e-12, err_msg=name_
        )
        by_gripper = wrench_at_gripper(robot, frames, given, name_, WrenchConvention.BY_GRIPPER)[0]
        np.testing.assert_allclose(by_gripper, -got, atol=1e-12)


def test_gripper_axes_round_trip_and_a_wrench_given_at_m_in_the_gripper_frame() -> None:
    robot = load_description('ur5e')
    q = random_states(robot, seed=17, samples=2).q
    frames = chain_frames(robot, q)
    local = np.array([[1.0, 2.0, 3.0, 4.0, 5.0, 6.0], [-1.0, 0.5, 0.0, 0.2, 0.0, -3.0]])
    base = wrench_at_gripper(robot, frames, local, robot.gripper.name)
    np.testing.assert_allclose(to_gripper_axes(frames, base), local, atol=1e-12)
    np.testing.assert_allclose(to_base_axes(frames, local), base, atol=1e-12)
    np.testing.assert_allclose(
        wrench_at_gripper(robot, frames, local, robot.gripper.name, in_gripper_axes=True),
        local,
        atol=1e-12,
    )


def test_unknown_wrench_frame_is_refused_naming_the_known_frames() -> None:
    robot = load_description('angular_3dof')
    frames = chain_frames(robot, np.zeros(3))
    with pytest.raises(ValueError, match=r"unknown frame 'tool0'.*'base'.*'column'.*'gripper'"):
        wrench_at_gripper(robot, frames, np.zeros(6), 'tool0')


# --- the external wrench from measured efforts ----------------------------------------


def _pinocchio_efforts_with(
    robot: Robot, q: np.ndarray, qd: np.ndarray, qdd: np.ndarray, wrench_local: np.ndarray
) -> np.ndarray:
    """Pinocchio's efforts with ``W_ext`` (gripper axes, about M) on the gripper, per sample."""
    arm = build(robot)
    frames = chain_frames(robot, q)
    wrench_base = to_base_axes(frames, wrench_local)
    return np.array(
        [
            pin.rnea(
                arm.model,
                arm.data,
                q[k],
                qd[k],
                qdd[k],
                _pin_fext(arm, robot, q[k], wrench_base[k]),
            )
            for k in range(q.shape[0])
        ]
    )


def test_estimate_recovers_the_external_wrench_of_a_ur5e_under_constant_acceleration() -> None:
    robot = load_description('ur5e')
    q, qd, qdd = _constant_acceleration(
        robot, seed=18, samples=20, start=UR5E_REGULAR_POSE, spread=0.2
    )
    rng = np.random.default_rng(19)
    true = rng.normal(0.0, 1.0, (20, 6)) * [30.0, 30.0, 30.0, 3.0, 3.0, 3.0]
    measured = _pinocchio_efforts_with(robot, q, qd, qdd, true)
    model = compute_outputs(robot, q, qd, qdd).reactions.effort
    frames = chain_frames(robot, q)
    estimate = estimate_external_wrench(
        gripper_jacobian(robot, frames, in_gripper_axes=True), measured - model
    )
    assert np.all(estimate.damping == 0.0)  # a non-singular motion is not damped
    np.testing.assert_allclose(estimate.wrench, true, atol=ESTIMATE_TOLERANCE)
    np.testing.assert_allclose(estimate.effort_residual, measured - model)
    np.testing.assert_allclose(estimate.unexplained, 0.0, atol=1e-9)
    assert estimate.unobservable(0).shape == (0, 6)
    assert np.all(np.isfinite(estimate.condition)) and np.all(estimate.condition >= 1.0)


@pytest.mark.parametrize(
    'name', ['angular_3dof', 'spherical_3dof', 'cylindrical_3dof', 'cartesian_3dof']
)
def test_estimate_for_three_joints_matches_the_observable_components(name: str) -> None:
    robot = load_description(name)
    q, qd, qdd = _constant_acceleration(robot, seed=20, samples=10)
    q[
        :, [i for i, j in enumerate(robot.joints) if j.type.value == 'prismatic']
    ] += 1.5  # reach out
    true = np.random.default_rng(21).normal(0.0, 10.0, (10, 6))
    measured = _pinocchio_efforts_with(robot, q, qd, qdd, true)
    model = compute_outputs(robot, q, qd, qdd).reactions.effort
    jacobian = gripper_jacobian(robot, chain_frames(robot, q), in_gripper_axes=True)
    estimate = estimate_external_wrench(jacobian, measured - model)
    for k in range(10):
        unseen = estimate.unobservable(k)
        assert unseen.shape == (3, 6)
        np.testing.assert_allclose(
            unseen @ jacobian[k], 0.0, atol=1e-12
        )  # J^T d = 0: unseen indeed
        seen = np.linalg.svd(jacobian[k].T)[2][:3]  # the row space of J^T, independently
        np.testing.assert_allclose(
            seen @ estimate.wrench[k], seen @ true[k], atol=ESTIMATE_TOLERANCE
        )
        np.testing.assert_allclose(unseen @ estimate.wrench[k], 0.0, atol=1e-9)  # minimum norm
    np.testing.assert_allclose(estimate.unexplained, 0.0, atol=1e-9)


def test_seven_joints_overdetermined_fit_leaves_the_inconsistent_part_unexplained() -> None:
    robot = seven_joint_chain()
    q = random_states(robot, seed=22, samples=4).q
    jacobian = gripper_jacobian(robot, chain_frames(robot, q), in_gripper_axes=True)
    true = np.random.default_rng(23).normal(0.0, 5.0, (4, 6))
    explained = -np.einsum('sjn,sj->sn', jacobian, true)
    null = np.array(
        [np.linalg.svd(jacobian[k])[2][-1] for k in range(4)]
    )  # J null: no wrench makes it
    estimate = estimate_external_wrench(jacobian, explained + 0.3 * null)
    np.testing.assert_allclose(estimate.wrench, true, atol=1e-9)
    np.testing.assert_allclose(estimate.unexplained, 0.3 * null, atol=1e-9)


def test_damping_only_near_a_singularity_and_the_estimate_stays_bounded() -> None:
    robot = load_description('ur5e')
    regular = UR5E_REGULAR_POSE
    singular = regular.copy()
    singular[4] = 0.0  # wrist singularity: wrist_1 and wrist_3 axes aligned
    near = regular.copy()
    near[4] = 1e-4
    q = np.array([regular, singular, near])
    jacobian = gripper_jacobian(robot, chain_frames(robot, q), in_gripper_axes=True)
    u, s, _ = np.linalg.svd(jacobian.swapaxes(1, 2))
    residual = u[:, :, -1]  # the efforts that only the weakest wrench direction explains
    estimate = estimate_external_wrench(jacobian, residual)
    assert estimate.damping[0] == 0.0 and estimate.damping[1] > 0.0 and estimate.damping[2] > 0.0
    assert estimate.condition[1] > 1e12 and estimate.unobservable(1).shape[0] == 1
    assert s[2, -1] < 1e-3  # near: an undamped fit would give |W| = 1 / s_min > 1000
    assert np.linalg.norm(estimate.wrench[2]) <= 1.0 / SINGULAR_THRESHOLD  # the damping's bound
    np.testing.assert_allclose(np.linalg.norm(estimate.wrench[0]), 1.0 / s[0, -1], rtol=1e-9)
    assert np.all(np.isfinite(estimate.wrench))


DAMPED_TOLERANCE = 1e-9
"""Agreement of the damped estimate with its closed form solved directly (N, N m)."""


@pytest.mark.parametrize('wrist_2', [1e-4, 2e-3, 6e-3])
def test_damping_near_a_singularity_is_the_documented_lambda_squared_and_the_closed_form(
    wrist_2: float,
) -> None:
    robot = load_description('ur5e')
    pose = UR5E_REGULAR_POSE.copy()
    pose[4] = wrist_2  # near the wrist singularity: 0 < s_min < SINGULAR_THRESHOLD
    jacobian = gripper_jacobian(robot, chain_frames(robot, pose[None]), in_gripper_axes=True)
    residual = np.random.default_rng(24).normal(0.0, 2.0, (1, 6))
    estimate = estimate_external_wrench(
        jacobian, residual, singular_threshold=1e-2, max_damping=1e-1
    )
    s_min = np.linalg.svd(jacobian[0], compute_uv=False)[-1]
    assert 0.0 < s_min < 1e-2
    lambda_squared = 1e-1**2 * (1.0 - (s_min / 1e-2) ** 2)  # the docstring's formula
    np.testing.assert_allclose(estimate.damping[0], lambda_squared, rtol=1e-9)
    j, r = jacobian[0], residual[0]
    closed_form = -np.linalg.solve(j @ j.T + lambda_squared * np.eye(6), j @ r)
    np.testing.assert_allclose(estimate.wrench[0], closed_form, atol=DAMPED_TOLERANCE)


NOISE_GAIN_TOLERANCE = 1e-9
"""Relative agreement of ``noise_gain`` with the spectral norm of the map, formed column by
column from unit residuals."""


@pytest.mark.parametrize('wrist_2', [0.0, 1e-4, 6e-3, 0.015, 0.03, 0.3, 1.1])
def test_noise_gain_is_the_largest_gain_of_the_fit_and_never_exceeds_the_threshold_bound(
    wrist_2: float,
) -> None:
    robot = load_description('ur5e')
    pose = UR5E_REGULAR_POSE.copy()
    pose[4] = wrist_2  # from the wrist singularity to a regular pose
    jacobian = gripper_jacobian(robot, chain_frames(robot, pose[None]), in_gripper_axes=True)
    estimate = estimate_external_wrench(jacobian, np.zeros((1, 6)))
    unit = np.eye(6)[:, None, :]  # the fit is linear in r: its matrix, column by column
    columns = [estimate_external_wrench(jacobian, e).wrench[0] for e in unit]
    spectral_norm = np.linalg.norm(np.array(columns).T, ord=2)
    np.testing.assert_allclose(estimate.noise_gain[0], spectral_norm, rtol=NOISE_GAIN_TOLERANCE)
    assert spectral_norm <= (1.0 + NOISE_GAIN_TOLERANCE) / SINGULAR_THRESHOLD


def test_the_default_threshold_keeps_the_wrench_noise_within_its_budget() -> None:
    robot = load_description('ur5e')
    pose = UR5E_REGULAR_POSE.copy()
    pose[4] = 0.03  # s_min 0.013: undamped, as before issue 21, this gave 3.8 N of noise
    jacobian = gripper_jacobian(robot, chain_frames(robot, pose[None]), in_gripper_axes=True)
    rng = np.random.default_rng(25)
    noise = rng.normal(0.0, EFFORT_NOISE, (NOISE_DRAWS, 6))
    estimate = estimate_external_wrench(np.repeat(jacobian, NOISE_DRAWS, axis=0), noise)
    spread = np.std(estimate.wrench, axis=0)  # per component, over independent draws
    direction = estimate.directions[0, 5]  # of the smallest singular value
    along = np.std(estimate.wrench @ direction)
    assert along <= WRENCH_NOISE * (1.0 + SAMPLING_SLACK)
    assert np.all(spread <= WRENCH_NOISE * (1.0 + SAMPLING_SLACK))


NOISE_DRAWS = 4000
SAMPLING_SLACK = 0.1
"""Relative slack for a standard deviation estimated from :data:`NOISE_DRAWS` draws (its own
relative error is about ``1 / sqrt(2 * NOISE_DRAWS)`` = 1.1 %)."""


def test_estimate_refuses_mismatched_shapes() -> None:
    with pytest.raises(ValueError, match='effort_residual'):
        estimate_external_wrench(np.zeros((2, 6, 3)), np.zeros((2, 4)))


def test_direction_description_names_the_components() -> None:
    assert describe_direction([0, 0, 0, -0.6, -0.8, 0]) == '0.60 Mx + 0.80 My'
    assert describe_direction([0, 0, 1.0, 0, 0, 0]) == '1.00 Fz'
    assert describe_direction([0.8, 0, 0, 0, -0.6, 0.01]) == '0.80 Fx - 0.60 My'
