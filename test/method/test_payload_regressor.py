"""
``effort_rows_of``: the payload's effort rows of a batch whose outputs and link frames are given.

Against Pinocchio (the payload a body of its own on the gripper), from numpy's outputs and
frames and from the compiled kernel's ``outputs_and_frames``, on the arms
test/method/test_identification.py checks :func:`effort_rows` on.
"""

from __future__ import annotations

from collections.abc import Callable

from manip_kinematics.compiled.kernel import Kernel, kernel_available, max_joints
from manip_kinematics.method.external import chain_frames, ChainFrames
from manip_kinematics.method.outputs import compute_outputs, Outputs
from manip_kinematics.method.payload_regressor import effort_rows_of, payload_parameters
from manip_kinematics.model.description import load_description, RigidBody, Robot
import numpy as np
import pytest
from support.payload_recordings import pinocchio_efforts, TOOL
from support.random_chains import random_chain, random_states, seven_joint_chain

REGRESSOR_TOLERANCE = 1e-10
"""Agreement of ``A pi`` and the payload-free efforts with Pinocchio's (N m, N)."""

ROBOTS = [(name, load_description(name)) for name in ('ur5e', 'angular_3dof', 'cylindrical_3dof')]
ROBOTS += [('seven_joint', seven_joint_chain())] + [
    (f'random_{s}', random_chain(s, dof=2 + s % 6)) for s in range(410, 414)
]
IDS = [name for name, _ in ROBOTS]


Batch = Callable[[Robot, np.ndarray, np.ndarray, np.ndarray], tuple[Outputs, ChainFrames]]


def _numpy_batch(robot: Robot, q: np.ndarray, qd: np.ndarray,
                 qdd: np.ndarray) -> tuple[Outputs, ChainFrames]:
    return compute_outputs(robot, q, qd, qdd, payload=RigidBody.massless()), chain_frames(robot, q)


def _kernel_batch(robot: Robot, q: np.ndarray, qd: np.ndarray,
                  qdd: np.ndarray) -> tuple[Outputs, ChainFrames]:
    assert kernel_available(), 'CI builds the kernel (test/compiled/test_kernel.py)'
    limit = max_joints()
    assert limit is not None and robot.dof <= limit
    return Kernel(robot, RigidBody.massless()).outputs_and_frames(q, qd, qdd)


@pytest.mark.parametrize('batch', [_numpy_batch, _kernel_batch], ids=['numpy', 'compiled'])
@pytest.mark.parametrize(('name', 'robot'), ROBOTS, ids=IDS)
def test_rows_of_a_computed_batch_times_the_parameters_are_pinocchios_payload_share(
    name: str, robot: Robot, batch: Batch
) -> None:
    states = random_states(robot, seed=37, samples=8)
    with_tool = pinocchio_efforts(robot, TOOL, states.q, states.qd, states.qdd)
    without = pinocchio_efforts(robot, RigidBody.massless(), states.q, states.qd, states.qdd)
    outputs, frames = batch(robot, states.q, states.qd, states.qdd)
    rows = effort_rows_of(robot, outputs, frames)
    assert rows.regressor.shape == (8, robot.dof, 10)
    np.testing.assert_allclose(
        rows.regressor @ payload_parameters(TOOL), with_tool - without, atol=REGRESSOR_TOLERANCE
    )
    np.testing.assert_allclose(rows.model_effort, without, atol=REGRESSOR_TOLERANCE)


def test_rows_of_a_batch_with_the_payload_in_its_efforts_are_told_apart_by_pinocchio() -> None:
    """
    Positive control: the check above fails on outputs computed with the payload lumped in.

    Their efforts miss Pinocchio's payload-free ones by the payload's share.
    """
    robot = load_description('ur5e')
    states = random_states(robot, seed=38, samples=4)
    outputs = compute_outputs(robot, states.q, states.qd, states.qdd, payload=TOOL)
    rows = effort_rows_of(robot, outputs, chain_frames(robot, states.q))
    without = pinocchio_efforts(robot, RigidBody.massless(), states.q, states.qd, states.qdd)
    assert np.abs(rows.model_effort - without).max() > 1.0
