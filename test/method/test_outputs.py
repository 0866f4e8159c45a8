"""
``compute_outputs`` on one sample and on batches, against each other and Pinocchio.

One sample is a batch of one (2-D products per joint); up to ``SMALL_BATCH`` samples the block
matrices come out of one product, above it they are assembled block by block. Checked here: one
sample row for row equal to the same sample in both batch forms on random chains with prismatic
joints, gripper offsets and payloads, with and without a run-time payload; equal to Pinocchio;
results that stay valid after later calls; every input form; a kept workspace equal to the
per-call one; threads each with a workspace.
"""

from __future__ import annotations

import threading
import types
import zlib

from manip_kinematics.method import kinematics, kinetostatics, outputs
from manip_kinematics.method.kinematics import chain_motion
from manip_kinematics.method.outputs import compute_outputs, make_workspace, Outputs, Workspace
from manip_kinematics.model.description import (
    bundled_descriptions,
    load_description,
    RigidBody,
    Robot,
)
import numpy as np
import pytest
from support.random_chains import random_chain, random_inertia, random_states, seven_joint_chain
from support.reference_pinocchio import build, reference

PATH_TOLERANCE = 1e-12
"""One sample and the same sample in a batch: the same equations up to rounding (m/s, m/s^2,
rad/s, rad/s^2, N, N m; the largest values here are a few hundred)."""
PINOCCHIO_TOLERANCE = 1e-9
"""Absolute agreement with Pinocchio, as in the other core tests."""

GRIPPER_FIELDS = ('pose', 'velocity', 'acceleration', 'omega', 'epsilon',
                  'velocity_local', 'acceleration_local', 'omega_local', 'epsilon_local')
REACTION_FIELDS = ('force', 'moment', 'force_local', 'moment_local', 'effort')
CHAIN_FIELDS = ('T', 'Td', 'Tdd', 'omega', 'epsilon')

RANDOM_CHAIN_SEEDS = range(400, 424)
"""24 random chains of 1 to 7 joints, mixing revolute and prismatic joints, with gripper offsets
and payloads."""
BATCH_SIZES = (5, kinematics.SMALL_BATCH + 9)
"""A batch in the small-batch form and one in the large-batch form of the batch path."""
SMALL_BATCH_PLUS = BATCH_SIZES[1]


ROBOTS: list[tuple[str, Robot]] = [
    *((name, load_description(name)) for name in bundled_descriptions()),
    ('seven_joint', seven_joint_chain()),
    *((f'random_{seed}', random_chain(seed, dof=1 + seed % 7)) for seed in RANDOM_CHAIN_SEEDS),
]
ROBOT_IDS = [name for name, _ in ROBOTS]


def _payload(seed: int) -> RigidBody:
    rng = np.random.default_rng(seed)
    mass = float(rng.uniform(0.3, 3.0))
    return RigidBody(mass, rng.uniform(-0.1, 0.1, 3), random_inertia(rng, mass))


def _fields(outputs: Outputs) -> dict[str, np.ndarray]:
    values = {f'gripper.{name}': getattr(outputs.gripper, name) for name in GRIPPER_FIELDS}
    values.update(
        {f'reactions.{name}': getattr(outputs.reactions, name) for name in REACTION_FIELDS}
    )
    return values


def _assert_rows_equal(single: Outputs, batch: Outputs, k: int, context: object) -> None:
    expected = _fields(batch)
    for name, value in _fields(single).items():
        assert value.shape == expected[name][k:k + 1].shape, (context, name)
        error = np.max(np.abs(value[0] - expected[name][k]))
        assert error < PATH_TOLERANCE, (context, name, error)


def test_random_chains_cover_prismatic_joints_gripper_offsets_and_payloads() -> None:
    chains = [random_chain(seed, dof=1 + seed % 7) for seed in RANDOM_CHAIN_SEEDS]
    assert sum(any(j.type.value == 'prismatic' for j in r.joints) for r in chains) >= 12
    assert all(
        r.payload.mass > 0.0 and np.linalg.norm(r.gripper.origin[:3, 3]) > 1e-3 for r in chains
    )
    assert {r.dof for r in chains} == set(range(1, 8))


@pytest.mark.parametrize('samples', BATCH_SIZES)
@pytest.mark.parametrize(('name', 'robot'), ROBOTS, ids=ROBOT_IDS)
def test_one_sample_equals_the_batch_path_row_for_row(
    name: str, robot: Robot, samples: int
) -> None:
    states = random_states(robot, seed=zlib.crc32(name.encode()) + samples, samples=samples)
    override = _payload(zlib.crc32(name.encode()))
    for payload in (None, override):
        batch = compute_outputs(robot, states.q, states.qd, states.qdd, payload)
        for k in range(samples):
            single = compute_outputs(robot, states.q[k], states.qd[k], states.qdd[k], payload)
            _assert_rows_equal(single, batch, k, (name, payload is None, k))


@pytest.mark.parametrize('samples', BATCH_SIZES)
@pytest.mark.parametrize(('name', 'robot'), ROBOTS[::4], ids=ROBOT_IDS[::4])
def test_a_batch_equals_the_public_stage_functions_composed(
    name: str, robot: Robot, samples: int
) -> None:
    """
    ``compute_outputs`` on N samples skips the angular rates of all but the last link.

    It still equals ``gripper_motion`` and ``reactions`` of the full ``chain_motion``.
    """
    states = random_states(robot, seed=zlib.crc32(name.encode()) + 3, samples=samples)
    payload = _payload(samples)
    outputs = compute_outputs(robot, states.q, states.qd, states.qdd, payload)
    chain = chain_motion(robot, states.q, states.qd, states.qdd)
    composed = Outputs(
        kinematics.gripper_motion(robot, chain), kinetostatics.reactions(robot, chain, payload)
    )
    for name_, value in _fields(outputs).items():
        expected = _fields(composed)[name_]
        assert value.shape == expected.shape, name_
        assert np.max(np.abs(value - expected)) < PATH_TOLERANCE, (name, name_)


@pytest.mark.parametrize(('name', 'robot'), ROBOTS, ids=ROBOT_IDS)
def test_one_sample_chain_motion_equals_the_batch_path(name: str, robot: Robot) -> None:
    states = random_states(robot, seed=zlib.crc32(name.encode()) + 1, samples=6)
    batch = chain_motion(robot, states.q, states.qd, states.qdd)
    for k in range(6):
        single = chain_motion(robot, states.q[k], states.qd[k], states.qdd[k])
        for field in CHAIN_FIELDS:
            value = getattr(single, field)
            assert value.shape == getattr(batch, field)[k:k + 1].shape, field
            assert np.max(np.abs(value[0] - getattr(batch, field)[k])) < PATH_TOLERANCE, (
                name,
                k,
                field,
            )


@pytest.mark.parametrize(('name', 'robot'), ROBOTS, ids=ROBOT_IDS)
def test_one_sample_matches_pinocchio_with_and_without_a_payload_override(
    name: str, robot: Robot
) -> None:
    states = random_states(robot, seed=zlib.crc32(name.encode()) + 2, samples=3)
    override = _payload(zlib.crc32(name.encode()) + 2)
    for payload in (None, override):
        arm = build(robot, payload)
        for k in range(3):
            result = compute_outputs(robot, states.q[k], states.qd[k], states.qdd[k], payload)
            expected = reference(arm, states.q[k], states.qd[k], states.qdd[k])
            for field in GRIPPER_FIELDS[1:]:
                error = np.max(
                    np.abs(getattr(result.gripper, field)[0] - getattr(expected, field))
                )
                assert error < PINOCCHIO_TOLERANCE, (name, payload is None, k, field, error)
            for field in REACTION_FIELDS:
                error = np.max(
                    np.abs(getattr(result.reactions, field)[0] - getattr(expected, field))
                )
                assert error < PINOCCHIO_TOLERANCE, (name, payload is None, k, field, error)


def test_alternating_payloads_on_one_sample_each_match_pinocchio() -> None:
    robot = load_description('ur5e')
    a, b = _payload(1), _payload(2)
    state = random_states(robot, seed=5, samples=1)
    q, qd, qdd = state.q[0], state.qd[0], state.qdd[0]
    for payload in (a, b, None, a, RigidBody.massless(), b):
        expected = reference(build(robot, payload), q, qd, qdd)
        result = compute_outputs(robot, q, qd, qdd, payload).reactions
        for field in REACTION_FIELDS:
            assert (
                np.max(np.abs(getattr(result, field)[0] - getattr(expected, field)))
                < PINOCCHIO_TOLERANCE
            ), field


def test_results_are_safe_to_keep_and_never_alias_the_work_buffers() -> None:
    robot = load_description('ur5e')
    states = random_states(robot, seed=6, samples=4)
    workspace = make_workspace(robot)
    first = compute_outputs(workspace, states.q[0], states.qd[0], states.qdd[0])
    kept = {name: value.copy() for name, value in _fields(first).items()}
    chain = chain_motion(robot, states.q[0], states.qd[0], states.qdd[0])
    kept_chain = {field: getattr(chain, field).copy() for field in CHAIN_FIELDS}
    for k in range(1, 4):
        later = compute_outputs(workspace, states.q[k], states.qd[k], states.qdd[k])
        chain_motion(robot, states.q[k], states.qd[k], states.qdd[k])
        assert not any(np.shares_memory(a, b) for a in _fields(first).values()
                       for b in _fields(later).values())
    for name, value in _fields(first).items():
        assert np.array_equal(value, kept[name]), name
    for field in CHAIN_FIELDS:
        assert np.array_equal(getattr(chain, field), kept_chain[field]), field


def test_every_input_form_of_one_sample_gives_the_same_outputs() -> None:
    """
    Lists, ``(1, n)`` rows, strided views.

    Float32 and big-endian arrays all give what the plain float64 vector of the same values gives.
    """
    robot = seven_joint_chain()
    states = random_states(robot, seed=7, samples=3)
    q, qd, qdd = states.q[1], states.qd[1], states.qdd[1]
    expected = _fields(compute_outputs(robot, q, qd, qdd))
    q32 = q.astype(np.float32)
    expected_32 = _fields(compute_outputs(robot, q32.astype(float), qd, qdd))
    strided = np.repeat(states.q, 2, axis=1)[1, ::2]  # a non-contiguous view of q
    forms = {
        'lists': ((q.tolist(), qd.tolist(), qdd.tolist()), expected),
        'rows': ((q[None], qd[None], qdd[None]), expected),
        'strided': ((strided, qd, qdd), expected),
        'big-endian': ((q.astype('>f8'), qd.astype('>f8'), qdd.astype('>f8')), expected),
        'float32': ((q32, qd, qdd), expected_32),
    }
    for form, (arguments, wanted) in forms.items():
        for name, value in _fields(compute_outputs(robot, *arguments)).items():
            assert value.shape == wanted[name].shape, (form, name)
            assert np.max(np.abs(value - wanted[name])) < PATH_TOLERANCE, (form, name)


def test_one_sample_broadcast_against_a_batch_takes_the_batch_path() -> None:
    robot = load_description('ur5e')
    states = random_states(robot, seed=8, samples=4)
    batch = compute_outputs(robot, states.q[0], states.qd, states.qdd[0])
    assert batch.reactions.effort.shape == (4, robot.dof)
    for k in range(4):
        single = compute_outputs(robot, states.q[0], states.qd[k], states.qdd[0])
        _assert_rows_equal(single, batch, k, k)


def test_threads_each_with_their_own_workspace_get_their_own_results() -> None:
    """
    One workspace per thread (the documented rule): every thread's results match its own samples.

    Though all threads run the same robot at once.
    """
    robot = load_description('ur5e')
    states = random_states(robot, seed=9, samples=16)
    expected = compute_outputs(robot, states.q, states.qd, states.qdd)
    failures: list[str] = []
    barrier = threading.Barrier(4)

    def worker(offset: int) -> None:
        workspace = make_workspace(robot)
        barrier.wait()
        for repeat in range(200):
            k = (offset + repeat) % 16
            result = compute_outputs(workspace, states.q[k], states.qd[k], states.qdd[k])
            for name, value in _fields(result).items():
                if np.max(np.abs(value[0] - _fields(expected)[name][k])) > PATH_TOLERANCE:
                    failures.append(f'thread {offset}, sample {k}: {name}')

    threads = [threading.Thread(target=worker, args=(offset,)) for offset in range(4)]
    for thread in threads:
        thread.start()
    for thread in threads:
        thread.join()
    assert not failures, failures[:5]


@pytest.mark.parametrize('samples', (1,) + BATCH_SIZES)
@pytest.mark.parametrize(('name', 'robot'), ROBOTS[::3], ids=ROBOT_IDS[::3])
def test_a_kept_workspace_gives_what_the_per_call_one_gives(
    name: str, robot: Robot, samples: int
) -> None:
    """
    A kept workspace gives, call after call, what a fresh one per call gives, on both paths.

    ``compute_outputs(workspace, ...)`` equals ``compute_outputs(robot, ..., payload)``, which
    builds a fresh workspace per call; the workspace carries the payload it was made for.
    """
    states = random_states(robot, seed=zlib.crc32(name.encode()) + 12, samples=3 * samples)
    override = _payload(zlib.crc32(name.encode()) + 12)
    for payload in (None, override):
        workspace = make_workspace(robot, payload)
        assert workspace.payload is (robot.payload if payload is None else payload)
        for start in range(0, 3 * samples, samples):
            part = slice(start, start + samples) if samples > 1 else start
            ours = compute_outputs(workspace, states.q[part], states.qd[part], states.qdd[part])
            fresh = compute_outputs(robot, states.q[part], states.qd[part], states.qdd[part],
                                    payload)
            expected = _fields(fresh)
            for field, value in _fields(ours).items():
                assert value.shape == expected[field].shape, (name, field)
                assert np.array_equal(value, expected[field]), (name, payload is None, field)


def test_workspaces_of_one_robot_share_no_buffers() -> None:
    """
    Two workspaces of the same robot are independent.

    Each has its own plan and links, and computing in either (one sample or a batch) leaves the
    constants of both unchanged (nothing is cached in them).
    """
    robot = load_description('ur5e')
    states = random_states(robot, seed=13, samples=2)
    a, b = make_workspace(robot), make_workspace(robot)

    def arrays(workspace: Workspace) -> list[np.ndarray]:
        return [value for part in (workspace.plan, workspace.links)
                for value in vars(part).values() if isinstance(value, np.ndarray)]

    before = [value.copy() for value in arrays(a) + arrays(b)]
    compute_outputs(a, states.q[0], states.qd[0], states.qdd[0])
    compute_outputs(b, states.q[1], states.qd[1], states.qdd[1])
    compute_outputs(a, states.q, states.qd, states.qdd)
    assert all(np.array_equal(x, y) for x, y in zip(arrays(a) + arrays(b), before))
    assert a.plan is not b.plan and a.links is not b.links


def test_a_workspace_refuses_a_payload_argument_and_compute_outputs_other_models() -> None:
    robot = load_description('ur5e')
    workspace = make_workspace(robot)
    assert isinstance(workspace, Workspace)
    with pytest.raises(ValueError, match='payload: a Workspace carries its payload'):
        compute_outputs(workspace, np.zeros(6), np.zeros(6), np.zeros(6), RigidBody.massless())
    with pytest.raises(TypeError, match='model: expected a Workspace or a Robot, got str'):
        compute_outputs('ur5e', np.zeros(6), np.zeros(6), np.zeros(6))  # type: ignore[arg-type]
    with pytest.raises(ValueError, match='qdd: expected shape'):
        compute_outputs(workspace, np.zeros(6), np.zeros(6), np.zeros((2, 7)))


def _fingerprint(value: object, depth: int = 0) -> object:
    """
    Return what a module-level value holds, to compare before and after: arrays by their bytes.

    Containers by their length and (two levels deep) contents, objects by their attributes.
    """
    if isinstance(value, np.ndarray):
        return ('array', value.shape, value.tobytes())
    if isinstance(value, (types.ModuleType, type, types.FunctionType, types.BuiltinFunctionType)):
        return ('name', id(value))
    if isinstance(value, dict):
        if depth >= 2:
            return ('dict', len(value))
        return ('dict', len(value), tuple(_fingerprint(v, depth + 1) for v in value.values()))
    if isinstance(value, (list, tuple, set, frozenset)):
        return (type(value).__name__, len(value))
    if hasattr(value, '__dict__') and depth < 2:
        return ('object', type(value).__name__, _fingerprint(vars(value), depth + 1))
    return ('value', repr(value))


def test_computing_leaves_no_state_in_the_core_modules() -> None:
    """
    No global cache: one sample and a batch, with and without a payload.

    For robots the modules have not seen, change no module-level value of the core (the caller's
    workspace holds everything).
    """
    modules = (kinematics, kinetostatics, outputs)

    def state() -> dict[str, object]:
        return {f'{m.__name__}.{name}': _fingerprint(value)
                for m in modules for name, value in vars(m).items() if not name.startswith('__')}

    before = state()
    for seed in (900, 901):
        robot = random_chain(seed, dof=4 + seed % 2)
        states = random_states(robot, seed=seed, samples=SMALL_BATCH_PLUS)
        for payload in (None, _payload(seed)):
            compute_outputs(robot, states.q[0], states.qd[0], states.qdd[0], payload)
            compute_outputs(robot, states.q, states.qd, states.qdd, payload)
        chain = chain_motion(robot, states.q[0], states.qd[0], states.qdd[0])
        kinetostatics.reactions(robot, chain)
        kinematics.forward_kinematics(robot, states.q)
    after = state()
    changed = sorted(name for name in before.keys() | after.keys()
                     if before.get(name) != after.get(name))
    assert not changed, changed
