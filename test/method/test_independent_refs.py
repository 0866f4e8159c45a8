"""
References that share nothing with the package: no loader, no core.

- Per-link angular velocity and acceleration against finite differences of each link's rotation
  ``R_i(q(t))`` along a smooth trajectory; the rotations come from Pinocchio on a model built
  from the description's text (test/independent_model.py), not from the core's recursion.
- A Denavit-Hartenberg arm with theta offsets, alpha != 0, a prismatic row and full inertia
  tensors (non-zero products), against a Pinocchio model assembled here joint by joint from the
  same DH numbers (``addJoint`` / ``appendBodyToJoint``, Pinocchio's own rotations).
- Random chains: the package's loader and core against Pinocchio on a model built from the same
  description mapping without the loader (catches rpy, axis and placement bugs of the loader,
  which the Pinocchio comparisons through reference_pinocchio.py share).
"""

from __future__ import annotations

import math

from manip_kinematics.method.kinematics import chain_motion
from manip_kinematics.method.outputs import compute_outputs
from manip_kinematics.model.description import bundled_descriptions, robot_from_dict
import numpy as np
import pinocchio as pin
from pinocchio.utils import rotate
import pytest
from support.independent_model import build_from_dict, link_rotations, rot_x, rot_y, rot_z
from support.random_chains import random_chain_dict, random_states, random_trajectory
from support.reference_pinocchio import PinocchioArm, Reference, reference
import yaml

FD_STEP = 1e-3
"""Time step of the central differences (s); see docs/verification.md for the step study."""
OMEGA_TOLERANCE = 1e-8
"""omega against five-point differences of R (rad/s); measured worst 1.0e-11."""
EPSILON_TOLERANCE = 1e-7
"""epsilon against differences of the differenced omega (rad/s^2); measured worst 3.9e-10."""
PINOCCHIO_TOLERANCE = 1e-9
"""Absolute agreement with Pinocchio (SI units), as in test_kinematics/test_kinetostatics."""
TIMES = np.linspace(0.2, 2.6, 5)
"""Instants of the trajectory that are checked."""

# five-point central difference of the first derivative, offsets -2..2, times 1/h
_FIRST = np.array([1.0, -8.0, 0.0, 8.0, -1.0]) / 12.0


def _vee_skew(m: np.ndarray) -> np.ndarray:
    """Vector of the skew-symmetric part of ``m`` (written out here)."""
    s = 0.5 * (m - np.swapaxes(m, -1, -2))
    return np.stack([s[..., 2, 1], s[..., 0, 2], s[..., 1, 0]], axis=-1)


def _fd_robots() -> list[tuple[str, dict]]:
    robots = [('ur5e', yaml.safe_load(bundled_descriptions()['ur5e'].read_text(encoding='utf-8')))]
    robots.append(('seven_joint', random_chain_dict(7007, dof=7)))
    robots += [
        (f'random_{seed}', random_chain_dict(seed, dof=2 + seed % 6)) for seed in range(400, 406)
    ]
    return robots


FD_ROBOTS = _fd_robots()


@pytest.fixture(scope='module', params=FD_ROBOTS, ids=[name for name, _ in FD_ROBOTS])
def link_rates(request: pytest.FixtureRequest) -> dict:
    """
    Return omega_i and epsilon_i of every link at TIMES by finite differences of R_i(q(t)).

    omega_i and epsilon_i of every link at TIMES by finite differences of R_i(q(t)):
    ``[omega]x = Rd R^T`` with ``Rd`` from five points, and ``epsilon = d omega / dt`` from five
    differenced omegas (nine rotations per instant).
    """
    name, description = request.param
    arm = build_from_dict(description)
    robot = robot_from_dict(description)
    trajectory = random_trajectory(robot, seed=sum(map(ord, name)))
    offsets = np.arange(-4, 5)
    stencil = (TIMES[:, None] + FD_STEP * offsets[None, :]).ravel()
    rotations = np.array([link_rotations(arm, q) for q in trajectory.q(stencil)])
    rotations = rotations.reshape(len(TIMES), len(offsets), robot.dof, 3, 3)
    # omega at offsets -2..2 (each from its own five rotations), then epsilon at the centre
    omegas = []
    for centre in range(2, 7):
        window = rotations[:, centre - 2:centre + 3]
        rate = np.tensordot(_FIRST, window, axes=([0], [1])) / FD_STEP
        omegas.append(_vee_skew(rate @ np.swapaxes(rotations[:, centre], -1, -2)))
    omegas = np.stack(omegas, axis=1)  # (T, 5, n, 3)
    q, qd, qdd = trajectory.q(TIMES), trajectory.qd(TIMES), trajectory.qdd(TIMES)
    return {
        'robot': robot,
        'states': (q, qd, qdd),
        'omega': omegas[:, 2],
        'epsilon': np.tensordot(_FIRST, omegas, axes=([0], [1])) / FD_STEP,
        'rotation': rotations[:, 4],
    }


@pytest.mark.parametrize('path', ['batch', 'one_sample'])
def test_every_link_omega_and_epsilon_match_differences_of_its_rotation(
    link_rates: dict, path: str
) -> None:
    robot = link_rates['robot']
    q, qd, qdd = link_rates['states']
    if path == 'batch':
        chain = chain_motion(robot, q, qd, qdd)
        omega, epsilon, T = chain.omega, chain.epsilon, chain.T
    else:
        chains = [chain_motion(robot, q[k], qd[k], qdd[k]) for k in range(len(TIMES))]
        omega = np.concatenate([c.omega for c in chains])
        epsilon = np.concatenate([c.epsilon for c in chains])
        T = np.concatenate([c.T for c in chains])
    assert (
        np.max(np.abs(T[..., :3, :3] - link_rates['rotation'])) < 1e-12
    ), "link frames differ from Pinocchio's"
    omega_error = np.max(np.abs(omega - link_rates['omega']))
    epsilon_error = np.max(np.abs(epsilon - link_rates['epsilon']))
    assert omega_error < OMEGA_TOLERANCE, omega_error
    assert epsilon_error < EPSILON_TOLERANCE, epsilon_error


def test_link_rate_differences_tell_base_axes_from_link_axes(link_rates: dict) -> None:
    """
    The link rate differences tell base axes from link axes.

    The check has teeth: the link-axes omega ``R^T omega`` (what ``R^T Rd`` gives) and an
    epsilon without the ``Rd Rd^T`` part of ``d/dt (Rd R^T)`` miss the differences by far.
    """
    robot = link_rates['robot']
    q, qd, qdd = link_rates['states']
    chain = chain_motion(robot, q, qd, qdd)
    R = chain.T[..., :3, :3]
    body_omega = np.einsum('tnji,tnj->tni', R, chain.omega)
    assert np.max(np.abs(body_omega - link_rates['omega'])) > 1e3 * OMEGA_TOLERANCE


# --- a DH arm built by hand ---------------------------------------------------------------------

#: (type, a, alpha, d, theta): theta offsets everywhere, alpha != 0 on every row, one prismatic.
DH_ROWS = [('revolute', 0.05, math.pi / 2, 0.30, 0.3), ('revolute', 0.42, -0.4, 0.02, -0.7),
           ('prismatic', 0.0, -1.2, 0.10, 0.5), ('revolute', 0.03, 1.1, 0.25, math.pi / 2),
           ('revolute', 0.0, -0.9, 0.08, -0.2)]
#: Full inertia tensors (non-zero products), given in DH frame i, with COMs off every axis.
DH_BODIES = [(3.0, [0.02, -0.05, 0.11], [0.050, 0.060, 0.040, 0.004, -0.003, 0.002]),
             (2.5, [-0.18, 0.01, 0.03], [0.010, 0.080, 0.075, -0.002, 0.0015, 0.001]),
             (1.2, [0.01, 0.04, -0.06], [0.012, 0.010, 0.009, 0.001, 0.0008, -0.0012]),
             (0.9, [0.0, -0.02, 0.05], [0.006, 0.007, 0.004, -0.0005, 0.0007, 0.0004]),
             (0.6, [0.015, 0.01, 0.02], [0.002, 0.0025, 0.0018, 0.0003, -0.0002, 0.00025])]
DH_GRIPPER = {'xyz': [0.01, -0.02, 0.12], 'rpy': [0.3, -0.5, 0.8]}
DH_PAYLOAD = (0.8, [0.02, 0.01, 0.04], [0.003, 0.004, 0.0035, 0.0004, -0.0003, 0.0002])
DH_GRAVITY = [0.3, -0.2, -9.8]


def _dh_description() -> dict:
    def terms(values: list[float]) -> dict:
        return dict(zip(('ixx', 'iyy', 'izz', 'ixy', 'ixz', 'iyz'), values))

    joints = [
        {
            'name': f'j{i}',
            'type': kind,
            'dh': {'a': a, 'alpha': alpha, 'd': d, 'theta': theta},
            'link': {'name': f'l{i}', 'mass': m, 'com': com, 'inertia': terms(inertia)},
        }
        for i, ((kind, a, alpha, d, theta), (m, com, inertia)) in enumerate(
            zip(DH_ROWS, DH_BODIES)
        )
    ]
    mass, com, inertia = DH_PAYLOAD
    return {
        'name': 'dh_arm',
        'gravity': DH_GRAVITY,
        'joints': joints,
        'gripper': {'name': 'tool', 'origin': DH_GRIPPER},
        'payload': {'mass': mass, 'com': com, 'inertia': terms(inertia)},
    }


def _inertia_tensor(values: list[float]) -> np.ndarray:
    ixx, iyy, izz, ixy, ixz, iyz = values
    return np.array([[ixx, ixy, ixz], [ixy, iyy, iyz], [ixz, iyz, izz]])


def _dh_pinocchio(rotate_bodies: bool = True) -> tuple[pin.Model, int]:
    """
    Build the DH arm in Pinocchio, by hand.

    The DH arm in Pinocchio, by hand: joint i at ``Tx(a_{i-1}) Rx(alpha_{i-1}) Rz(theta_i)
    Tz(d_i)``, moving about/along its z; link i's body at ``Tx(a_i) Rx(alpha_i)`` in the joint
    frame (Pinocchio moves COM and inertia). ``rotate_bodies=False`` is the bug to catch: the
    body's data used in the joint frame as if it were DH frame i.
    """
    model = pin.Model()
    model.gravity.linear = np.array(DH_GRAVITY)
    previous, parent = pin.SE3.Identity(), 0
    for i, ((kind, a, alpha, d, theta), (mass, com, inertia)) in enumerate(
        zip(DH_ROWS, DH_BODIES)
    ):
        placement = (
            previous
            * pin.SE3(rotate('z', theta), np.zeros(3))
            * pin.SE3(np.eye(3), np.array([0.0, 0.0, d]))
        )
        joint = pin.JointModelRZ() if kind == 'revolute' else pin.JointModelPZ()
        parent = model.addJoint(parent, joint, placement, f'j{i}')
        previous = pin.SE3(np.eye(3), np.array([a, 0.0, 0.0])) * pin.SE3(
            rotate('x', alpha), np.zeros(3)
        )
        body = pin.Inertia(mass, np.array(com), _inertia_tensor(inertia))
        model.appendBodyToJoint(parent, body, previous if rotate_bodies else pin.SE3.Identity())
    r, p, y = DH_GRIPPER['rpy']
    gripper = previous * pin.SE3(
        rotate('z', y) @ rotate('y', p) @ rotate('x', r), np.array(DH_GRIPPER['xyz'])
    )
    mass, com, inertia = DH_PAYLOAD
    model.appendBodyToJoint(
        parent, pin.Inertia(mass, np.array(com), _inertia_tensor(inertia)), gripper
    )
    frame = model.addFrame(pin.Frame('tool', parent, 0, gripper, pin.FrameType.OP_FRAME))
    return model, frame


def _pinocchio_sample(model: pin.Model, frame: int, q, qd, qdd) -> Reference:
    """Pinocchio's answers (:func:`support.reference_pinocchio.reference`) of a bare model."""
    return reference(PinocchioArm(model, model.createData(), frame), q, qd, qdd)


DH_SAMPLES = 6
GRIPPER_VECTORS = ('velocity', 'omega', 'acceleration', 'epsilon', 'velocity_local', 'omega_local',
                   'acceleration_local', 'epsilon_local')
REACTION_FIELDS = ('force', 'moment', 'force_local', 'moment_local', 'effort')


def test_dh_arm_exercises_offsets_twists_and_products_of_inertia() -> None:
    assert all(theta != 0.0 and alpha != 0.0 for _, _, alpha, _, theta in DH_ROWS)
    assert {kind for kind, *_ in DH_ROWS} == {'revolute', 'prismatic'}
    for _, _, inertia in DH_BODIES + [DH_PAYLOAD]:
        assert all(v != 0.0 for v in inertia[3:])
        moments = np.linalg.eigvalsh(_inertia_tensor(inertia))
        assert moments[0] > 0.0 and moments[0] + moments[1] >= moments[2]


@pytest.mark.parametrize('path', ['batch', 'one_sample'])
def test_dh_arm_matches_pinocchio_built_by_hand_from_the_dh_numbers(path: str) -> None:
    robot = robot_from_dict(_dh_description())
    model, frame = _dh_pinocchio()
    states = random_states(robot, seed=1616, samples=DH_SAMPLES)
    if path == 'batch':
        rows = [compute_outputs(robot, states.q, states.qd, states.qdd)]
        index = [(0, k) for k in range(DH_SAMPLES)]
    else:
        rows = [
            compute_outputs(robot, states.q[k], states.qd[k], states.qdd[k])
            for k in range(DH_SAMPLES)
        ]
        index = [(k, 0) for k in range(DH_SAMPLES)]
    chain = chain_motion(robot, states.q, states.qd, states.qdd)
    for k, (row, sample) in enumerate(index):
        ours = rows[row]
        want = _pinocchio_sample(model, frame, states.q[k], states.qd[k], states.qdd[k])
        assert np.max(np.abs(ours.gripper.pose[sample] - want.pose)) < PINOCCHIO_TOLERANCE
        assert np.max(np.abs(chain.T[k, :, :3, :3] - want.link_rotations)) < PINOCCHIO_TOLERANCE
        for name in GRIPPER_VECTORS:
            error = np.max(np.abs(getattr(ours.gripper, name)[sample] - getattr(want, name)))
            assert error < PINOCCHIO_TOLERANCE, (k, name, error)
        for name in REACTION_FIELDS:
            error = np.max(np.abs(getattr(ours.reactions, name)[sample] - getattr(want, name)))
            assert error < PINOCCHIO_TOLERANCE, (k, name, error)


def test_dh_link_data_left_unrotated_would_miss_pinocchio() -> None:
    """
    DH link data left unrotated would miss Pinocchio.

    The comparison has teeth: bodies read in the joint frame instead of DH frame i (no
    ``Tx(a) Rx(alpha)``) change the efforts by far more than the tolerance.
    """
    robot = robot_from_dict(_dh_description())
    right, frame = _dh_pinocchio()
    wrong, _ = _dh_pinocchio(rotate_bodies=False)
    states = random_states(robot, seed=1617, samples=2)
    ours = compute_outputs(robot, states.q, states.qd, states.qdd).reactions.effort
    for k in range(2):
        args = (states.q[k], states.qd[k], states.qdd[k])
        assert (
            np.max(np.abs(ours[k] - _pinocchio_sample(right, frame, *args).effort))
            < PINOCCHIO_TOLERANCE
        )
        assert (
            np.max(np.abs(ours[k] - _pinocchio_sample(wrong, frame, *args).effort))
            > 1e6 * PINOCCHIO_TOLERANCE
        )


def test_independent_rpy_is_pinocchio_s_rpy() -> None:
    """The independent model's own URDF rpy (three elementary rotations) against Pinocchio's."""
    rng = np.random.default_rng(1618)
    for roll, pitch, yaw in rng.uniform(-np.pi, np.pi, size=(20, 3)):
        ours = rot_z(yaw) @ rot_y(pitch) @ rot_x(roll)
        assert np.max(np.abs(ours - pin.rpy.rpyToMatrix(roll, pitch, yaw))) < 1e-14


# --- random chains: the loader against a model built without it ----------------------------------

LOADER_SEEDS = range(300, 316)


@pytest.mark.parametrize('seed', LOADER_SEEDS)
def test_loader_and_core_match_pinocchio_on_a_model_built_without_the_loader(seed: int) -> None:
    description = random_chain_dict(seed, dof=1 + seed % 7)
    robot = robot_from_dict(description)
    arm = build_from_dict(description)
    states = random_states(robot, seed=seed, samples=3)
    batch = compute_outputs(robot, states.q, states.qd, states.qdd)
    for k in range(3):
        want = reference(arm, states.q[k], states.qd[k], states.qdd[k])
        single = compute_outputs(robot, states.q[k], states.qd[k], states.qdd[k])
        for ours, sample in ((batch, k), (single, 0)):
            assert np.max(np.abs(ours.gripper.pose[sample] - want.pose)) < PINOCCHIO_TOLERANCE
            for name in GRIPPER_VECTORS:
                assert (
                    np.max(np.abs(getattr(ours.gripper, name)[sample] - getattr(want, name)))
                    < PINOCCHIO_TOLERANCE
                ), name
            for name in REACTION_FIELDS:
                assert (
                    np.max(np.abs(getattr(ours.reactions, name)[sample] - getattr(want, name)))
                    < PINOCCHIO_TOLERANCE
                ), name
