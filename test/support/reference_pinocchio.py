"""
Pinocchio as the independent reference, used only in tests and benchmarks.

The robot model is rebuilt joint by joint from the description's placements, axes and inertias;
Pinocchio then does its own kinematics (forwardKinematics, frame velocity and classical
acceleration) and dynamics (RNEA, joint wrenches ``data.f``).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol

from manip_kinematics.model.description import JointType, RigidBody, Robot
from manip_kinematics.wire import output_table as contract
import numpy as np
import pinocchio as pin


@dataclass
class PinocchioArm:
    model: pin.Model
    data: pin.Data
    gripper_frame: int


def _se3(t: np.ndarray) -> pin.SE3:
    return pin.SE3(np.array(t[:3, :3]), np.array(t[:3, 3]))


def build(robot: Robot, payload: RigidBody | None = None) -> PinocchioArm:
    """Build a Pinocchio model of ``robot``; the payload is a separate body on the last joint."""
    model = pin.Model()
    model.gravity.linear = np.array(robot.gravity)
    parent = 0
    for joint in robot.joints:
        if joint.type is JointType.REVOLUTE:
            joint_model = pin.JointModelRevoluteUnaligned(np.array(joint.axis))
        else:
            joint_model = pin.JointModelPrismaticUnaligned(np.array(joint.axis))
        parent = model.addJoint(parent, joint_model, _se3(joint.origin), joint.name)
        body = joint.link.body
        model.appendBodyToJoint(
            parent, pin.Inertia(body.mass, body.com, body.inertia), pin.SE3.Identity()
        )
    payload = robot.payload if payload is None else payload
    gripper = _se3(robot.gripper.origin)
    model.appendBodyToJoint(
        parent, pin.Inertia(payload.mass, payload.com, payload.inertia), gripper
    )
    frame = model.addFrame(pin.Frame('gripper_M', parent, 0, gripper, pin.FrameType.OP_FRAME))
    return PinocchioArm(model, model.createData(), frame)


@dataclass
class Reference:
    """
    Pinocchio's answers for one sample, named like the package's outputs.

    Base-frame axes unless ``_local`` (gripper axes for the gripper vectors, link axes for the
    wrenches); wrenches on link i by link i-1, moment about the joint origin.
    """

    pose: np.ndarray
    velocity: np.ndarray
    omega: np.ndarray
    acceleration: np.ndarray
    epsilon: np.ndarray
    velocity_local: np.ndarray
    omega_local: np.ndarray
    acceleration_local: np.ndarray
    epsilon_local: np.ndarray
    effort: np.ndarray
    force_local: np.ndarray
    moment_local: np.ndarray
    force: np.ndarray
    moment: np.ndarray
    link_rotations: np.ndarray


class Arm(Protocol):
    """A Pinocchio model and data with the gripper centre M as an operational frame."""

    model: pin.Model
    data: pin.Data
    gripper_frame: int


def reference(arm: Arm, q: np.ndarray, qd: np.ndarray, qdd: np.ndarray) -> Reference:
    """
    Gripper motion and joint wrenches for one sample by Pinocchio alone.

    The one answer builder of the tests, for an arm built from a ``Robot`` (:func:`build`) or
    from the YAML text without the package's loader
    (:func:`support.independent_model.build_from_text`): frame velocity and classical
    acceleration of M, RNEA efforts and the joint wrenches ``data.f``.
    """
    model, data = arm.model, arm.data
    q, qd, qdd = (np.asarray(x, dtype=float) for x in (q, qd, qdd))
    pin.forwardKinematics(model, data, q, qd, qdd)
    pin.updateFramePlacements(model, data)
    world, local = pin.LOCAL_WORLD_ALIGNED, pin.LOCAL
    v = pin.getFrameVelocity(model, data, arm.gripper_frame, world)
    a = pin.getFrameClassicalAcceleration(model, data, arm.gripper_frame, world)
    v_local = pin.getFrameVelocity(model, data, arm.gripper_frame, local)
    a_local = pin.getFrameClassicalAcceleration(model, data, arm.gripper_frame, local)
    pose = data.oMf[arm.gripper_frame].homogeneous.copy()
    effort = pin.rnea(model, data, q, qd, qdd).copy()
    n = model.njoints - 1
    rotations = np.array([data.oMi[i + 1].rotation for i in range(n)])
    force_local = np.array([data.f[i + 1].linear for i in range(n)])
    moment_local = np.array([data.f[i + 1].angular for i in range(n)])
    return Reference(
        pose,
        v.linear.copy(),
        v.angular.copy(),
        a.linear.copy(),
        a.angular.copy(),
        v_local.linear.copy(),
        v_local.angular.copy(),
        a_local.linear.copy(),
        a_local.angular.copy(),
        effort,
        force_local,
        moment_local,
        np.einsum('nij,nj->ni', rotations, force_local),
        np.einsum('nij,nj->ni', rotations, moment_local),
        rotations,
    )


def topic_values(robot: Robot, ref: Reference, wrench_frame: str = 'link') -> dict[str, object]:
    """
    Return Pinocchio's value of every contract topic.

    ``(linear, angular)`` for the gripper topics, ``(force, moment)`` for ``reactions/<joint>``
    (link or base axes), the efforts for ``joint_efforts``. ``Reference`` names its fields like
    ``GripperMotion``.
    """
    values: dict[str, object] = {
        topic: (getattr(ref, linear), getattr(ref, angular))
        for topic, (linear, angular) in contract.GRIPPER_FIELDS.items()
    }
    force, moment = (
        (ref.force_local, ref.moment_local) if wrench_frame == 'link' else (ref.force, ref.moment)
    )
    for i, joint in enumerate(robot.joints):
        values[contract.REACTIONS_PREFIX + joint.name] = (force[i], moment[i])
    values[contract.EFFORTS_TOPIC] = ref.effort
    return values
