"""
The link frames the compiled kernel returns with its outputs, against the numpy chain.

:meth:`Kernel.outputs_and_frames` hands the external wrench estimate the frames ``T_i`` of the
pass that computed the outputs; they are held to
:func:`~manip_kinematics.method.external.chain_frames` and to Pinocchio's placements.
"""

from __future__ import annotations

from manip_kinematics.compiled.kernel import Kernel, kernel_available
from manip_kinematics.method.external import chain_frames, gripper_jacobian
from manip_kinematics.model.description import load_description
import numpy as np
import pinocchio as pin
import pytest
from support.reference_pinocchio import build

#: Two float64 products along a six-joint chain in a different order.
FRAME_AGREEMENT = 1e-12
SAMPLES = 50


@pytest.fixture(scope='module')
def ur5e():
    assert kernel_available(), 'CI builds the kernel (test/compiled/test_kernel.py)'
    robot = load_description('ur5e')
    rng = np.random.default_rng(24)
    q, qd, qdd = (rng.uniform(-3.0, 3.0, (SAMPLES, robot.dof)) for _ in range(3))
    return robot, Kernel(robot), q, qd, qdd


def test_the_kernel_frames_are_the_numpy_chain_frames(ur5e):
    robot, kernel, q, qd, qdd = ur5e
    outputs, frames = kernel.outputs_and_frames(q, qd, qdd)
    want = chain_frames(robot, q)
    np.testing.assert_allclose(frames.link, want.link, rtol=0, atol=FRAME_AGREEMENT)
    np.testing.assert_allclose(frames.gripper, want.gripper, rtol=0, atol=FRAME_AGREEMENT)
    np.testing.assert_allclose(
        gripper_jacobian(robot, frames, in_gripper_axes=True),
        gripper_jacobian(robot, want, in_gripper_axes=True), rtol=0, atol=FRAME_AGREEMENT)


def test_the_outputs_with_frames_are_the_outputs_alone(ur5e):
    robot, kernel, q, qd, qdd = ur5e
    outputs, _ = kernel.outputs_and_frames(q, qd, qdd)
    alone = kernel.outputs(q, qd, qdd)
    for group in ('gripper', 'reactions'):
        for name, value in vars(getattr(alone, group)).items():
            np.testing.assert_array_equal(getattr(getattr(outputs, group), name), value,
                                          err_msg=f'{group}.{name}')


def test_the_kernel_frames_are_pinocchios_placements(ur5e):
    robot, kernel, q, qd, qdd = ur5e
    _, frames = kernel.outputs_and_frames(q, qd, qdd)
    arm = build(robot)
    for k in range(SAMPLES):
        pin.framesForwardKinematics(arm.model, arm.data, q[k])
        for i in range(robot.dof):
            np.testing.assert_allclose(frames.link[k, i], arm.data.oMi[i + 1].homogeneous,
                                       rtol=0, atol=FRAME_AGREEMENT)
        np.testing.assert_allclose(frames.gripper[k], arm.data.oMf[arm.gripper_frame].homogeneous,
                                   rtol=0, atol=FRAME_AGREEMENT)


def test_a_links_buffer_of_the_wrong_size_is_refused_naming_it(ur5e):
    robot, kernel, q, qd, qdd = ur5e
    out = kernel.layout.new_buffer(SAMPLES)
    with pytest.raises(ValueError, match='links: expected 72 values per sample'):
        kernel.compute_many(q, qd, qdd, out, np.empty((SAMPLES, robot.dof, 3, 3)))
