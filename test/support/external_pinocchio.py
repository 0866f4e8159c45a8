"""
Pinocchio with an external wrench on the gripper: the reference of the tool-wrench tests.

``fext`` is formed by Pinocchio's own force transport (``SE3.act`` of a ``Force`` from the frame
it is given in), so no package code builds the expected values.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import pinocchio as pin
from support.reference_pinocchio import build, reference, topic_values

#: A wrench on the gripper: [F (N); M (N m)] in the axes of the frame it is given in.
WRENCH = np.array([12.0, -7.0, 25.0, 1.5, -2.0, 0.8])


def pin_fext(arm: Any, q: Any, frame: str, robot: Any, wrench: Any) -> list[Any]:
    """
    Return ``fext`` for ``wrench`` ``[F; M]`` given in ``frame``, by Pinocchio's transport.

    The frame is the base, a link or the gripper frame: its axes, moment about its origin.
    """
    model, data = arm.model, arm.data
    pin.forwardKinematics(model, data, q)
    pin.updateFramePlacements(model, data)
    force = pin.Force(np.array(wrench[:3]), np.array(wrench[3:]))
    if frame == robot.base_frame:
        world = force
    elif frame == robot.gripper.name:
        world = data.oMf[arm.gripper_frame].act(force)
    else:
        world = data.oMi[list(robot.link_names).index(frame) + 1].act(force)
    fext = [pin.Force.Zero() for _ in range(model.njoints)]
    last = model.njoints - 1
    fext[last] = data.oMi[last].actInv(world)
    return fext


def pin_expected(
    robot: Any, q: Any, qd: Any, qdd: Any, fext: Any = None
) -> dict[str, Any]:
    """Every contract topic's value (base-axes wrenches) by Pinocchio, with ``fext`` applied."""
    arm = build(robot)
    ref = reference(arm, q, qd, qdd)
    if fext is not None:
        ref.effort = pin.rnea(arm.model, arm.data, q, qd, qdd, fext).copy()
        n = robot.dof
        rotations = [arm.data.oMi[i + 1].rotation for i in range(n)]
        ref.force = np.array([r @ arm.data.f[i + 1].linear for i, r in enumerate(rotations)])
        ref.moment = np.array([r @ arm.data.f[i + 1].angular for i, r in enumerate(rotations)])
    return topic_values(robot, ref, 'base')


def pin_efforts(robot: Any, q: Any, qd: Any, qdd: Any, wrench_gripper: Any) -> Any:
    """Pinocchio's efforts with ``wrench_gripper`` (gripper axes, about M) on the gripper."""
    arm = build(robot)
    return pin.rnea(
        arm.model,
        arm.data,
        q,
        qd,
        qdd,
        pin_fext(arm, q, robot.gripper.name, robot, wrench_gripper),
    ).copy()
