"""Everything the node publishes for one or N samples, and the topic contract shared by the live
node and the offline tools (same topic names, message types and frame ids).

    q, qd, qdd --kinematics--> GripperMotion --kinetostatics--> Reactions

Who owns what, as Pinocchio's ``model = ...; data = model.createData(); pin.rnea(model, data, q,
v, a)``: the :class:`~manip_kinematics.description.Robot` is the model, immutable and shared
freely; a :class:`Workspace` from :func:`make_workspace` is the data, owned by its caller::

    workspace = make_workspace(robot, payload)        # once: at start, and on a payload change
    outputs = compute_outputs(workspace, q, qd, qdd)  # per sample (or per batch)

No module keeps a cache, a weak reference or a lock. A workspace's buffers are overwritten by
every one-sample call (its results are fresh arrays), so one thread uses a workspace at a time:
make one per thread. ``compute_outputs(robot, q, qd, qdd, payload)`` is the convenience for a
one-off or batch call: it builds what the call needs and drops it, which costs little next to a
batch but several times a one-sample computation; a caller computing sample after sample keeps
a workspace.
"""

from __future__ import annotations

from dataclasses import dataclass
from enum import Enum

import numpy as np
import numpy.typing as npt

from manip_kinematics.description import RigidBody, Robot
from manip_kinematics.kinematics import ChainPlan, GripperMotion, batch_motion, joint_samples
from manip_kinematics.kinetostatics import (
    LinkArrays,
    Reactions,
    SampleReactionWork,
    frame_reactions,
)
from manip_kinematics.names import topic_tokens

FloatArray = npt.NDArray[np.float64]


class WrenchFrame(Enum):
    """Axes the reaction wrenches are expressed in. The moment is always about the joint origin."""

    LINK = "link"
    BASE = "base"


@dataclass(frozen=True)
class Outputs:
    """All outputs for ``N`` samples: the gripper motion and the joint reactions."""

    gripper: GripperMotion
    reactions: Reactions


@dataclass(frozen=True)
class Workspace:
    """What :func:`compute_outputs` needs besides the robot, made once by :func:`make_workspace`
    and owned by its caller (module doc): the robot and the payload it was made for, the chain's
    constants ``plan`` (:class:`~manip_kinematics.kinematics.ChainPlan`), the link bodies with
    the payload lumped into the last link ``links``
    (:class:`~manip_kinematics.kinetostatics.LinkArrays`) and the one-sample work buffers
    ``sample`` (:class:`~manip_kinematics.kinetostatics.SampleReactionWork`). A batch uses the
    plan and the links only. One thread at a time; a new payload is a new workspace."""

    robot: Robot
    payload: RigidBody
    plan: ChainPlan
    links: LinkArrays
    sample: SampleReactionWork


def make_workspace(robot: Robot, payload: RigidBody | None = None) -> Workspace:
    """A :class:`Workspace` for ``robot`` carrying ``payload`` (``None``: the description's),
    as Pinocchio's ``model.createData()``."""
    plan = ChainPlan.build(robot)
    return Workspace(
        robot, robot.payload if payload is None else payload, plan,
        LinkArrays.build(robot, payload), SampleReactionWork(robot, plan),
    )


def compute_outputs(
    model: Workspace | Robot,
    q: npt.ArrayLike,
    qd: npt.ArrayLike,
    qdd: npt.ArrayLike,
    payload: RigidBody | None = None,
) -> Outputs:
    """Gripper twist and classical acceleration, joint reactions and efforts for ``(n,)`` or
    ``(N, n)`` joint samples, in fresh arrays.

    ``q -> T_i = T_{i-1} A_i, Td_i, Tdd_i`` (product rule) ``-> v_M = Td_n [g; 1]``,
    ``a_M = Tdd_n [g; 1]``, ``[w]x = Rd R^T`` ``->`` d'Alembert from the gripper back to the base.

    ``model``: a :class:`Workspace` (its robot and payload; ``payload`` must then be ``None``),
    or a ``Robot`` with ``payload`` overriding the description's, for which the call builds what
    it needs and drops it (module doc). One sample goes through the workspace's work buffers
    (:class:`~manip_kinematics.kinetostatics.SampleReactionWork`), a batch through the batch
    path (:func:`~manip_kinematics.kinematics.batch_motion`,
    :func:`~manip_kinematics.kinetostatics.frame_reactions`)."""
    workspace: Workspace | None
    if isinstance(model, Workspace):
        if payload is not None:
            raise ValueError("payload: a Workspace carries its payload; "
                             "make_workspace(robot, payload) for another one")
        workspace, robot = model, model.robot
    elif isinstance(model, Robot):
        workspace, robot = None, model
    else:
        raise TypeError(f"model: expected a Workspace or a Robot, got {type(model).__name__}")
    q, qd, qdd = joint_samples(robot, q, qd, qdd)
    if q.shape[0] == 1:
        if workspace is None:
            workspace = make_workspace(robot, payload)
        return Outputs(*workspace.sample.run(q, qd, qdd).outputs(workspace.links))
    if workspace is None:
        plan, links = ChainPlan.build(robot), LinkArrays.build(robot, payload)
    else:
        plan, links = workspace.plan, workspace.links
    T, Tdd, gripper = batch_motion(plan, q, qd, qdd)
    return Outputs(gripper, frame_reactions(links, T, Tdd))


# --- topic contract (relative names: they remap and namespace cleanly) --------------------------

INPUT_TOPIC = "joint_states"
TWIST_TOPIC = "gripper/twist"
ACCEL_TOPIC = "gripper/accel"
TWIST_LOCAL_TOPIC = "gripper/twist_local"
ACCEL_LOCAL_TOPIC = "gripper/accel_local"
TWIST_STAMPED_TOPIC = "gripper/twist_stamped"
ACCEL_STAMPED_TOPIC = "gripper/accel_stamped"
TWIST_LOCAL_STAMPED_TOPIC = "gripper/twist_local_stamped"
ACCEL_LOCAL_STAMPED_TOPIC = "gripper/accel_local_stamped"
EFFORTS_TOPIC = "joint_efforts"
REACTIONS_PREFIX = "reactions/"

TWIST_TYPE = "geometry_msgs/msg/Twist"
ACCEL_TYPE = "geometry_msgs/msg/Accel"
TWIST_STAMPED_TYPE = "geometry_msgs/msg/TwistStamped"
ACCEL_STAMPED_TYPE = "geometry_msgs/msg/AccelStamped"
WRENCH_STAMPED_TYPE = "geometry_msgs/msg/WrenchStamped"
JOINT_STATE_TYPE = "sensor_msgs/msg/JointState"


GRIPPER_FIELDS: dict[str, tuple[str, str]] = {
    TWIST_TOPIC: ("velocity", "omega"),
    ACCEL_TOPIC: ("acceleration", "epsilon"),
    TWIST_LOCAL_TOPIC: ("velocity_local", "omega_local"),
    ACCEL_LOCAL_TOPIC: ("acceleration_local", "epsilon_local"),
    TWIST_STAMPED_TOPIC: ("velocity", "omega"),
    ACCEL_STAMPED_TOPIC: ("acceleration", "epsilon"),
    TWIST_LOCAL_STAMPED_TOPIC: ("velocity_local", "omega_local"),
    ACCEL_LOCAL_STAMPED_TOPIC: ("acceleration_local", "epsilon_local"),
}
"""Gripper topic -> the :class:`GripperMotion` fields of its (linear, angular) parts."""


@dataclass(frozen=True)
class Topic:
    """One output topic: relative name, ROS type name, and the ``frame_id`` its header carries
    (``None`` for unstamped types)."""

    name: str
    type: str
    frame_id: str | None


def output_topics(
    robot: Robot, wrench_frame: WrenchFrame = WrenchFrame.LINK, frame_prefix: str = ""
) -> list[Topic]:
    """Every topic the node publishes, in publication order.

    Stamped gripper twins carry the base frame (``*_stamped``) or the gripper frame
    (``*_local_stamped``). ``reactions/<joint>`` carries the frame of the link that joint moves,
    or the base frame when ``wrench_frame`` is ``BASE``; ``<joint>`` is the joint's topic-name
    token (:func:`~manip_kinematics.names.topic_tokens`: the name itself when it is a valid
    token). ``joint_efforts`` carries the base frame. Every frame id is ``frame_prefix + name``,
    a plain concatenation with no separator added, as robot_state_publisher prefixes each frame
    it publishes (``frame_prefix`` parameter).
    """
    base, tip = frame_prefix + robot.base_frame, frame_prefix + robot.gripper.name
    topics = [
        Topic(TWIST_TOPIC, TWIST_TYPE, None),
        Topic(ACCEL_TOPIC, ACCEL_TYPE, None),
        Topic(TWIST_LOCAL_TOPIC, TWIST_TYPE, None),
        Topic(ACCEL_LOCAL_TOPIC, ACCEL_TYPE, None),
        Topic(TWIST_STAMPED_TOPIC, TWIST_STAMPED_TYPE, base),
        Topic(ACCEL_STAMPED_TOPIC, ACCEL_STAMPED_TYPE, base),
        Topic(TWIST_LOCAL_STAMPED_TOPIC, TWIST_STAMPED_TYPE, tip),
        Topic(ACCEL_LOCAL_STAMPED_TOPIC, ACCEL_STAMPED_TYPE, tip),
    ]
    for joint, token in zip(robot.joints, topic_tokens(robot.joint_names)):
        frame = frame_prefix + joint.link.name if wrench_frame is WrenchFrame.LINK else base
        topics.append(Topic(REACTIONS_PREFIX + token, WRENCH_STAMPED_TYPE, frame))
    topics.append(Topic(EFFORTS_TOPIC, JOINT_STATE_TYPE, base))
    return topics


def wrench_arrays(outputs: Outputs, wrench_frame: WrenchFrame) -> tuple[FloatArray, FloatArray]:
    """Reaction force and moment, ``(N, n, 3)`` each, in the chosen axes."""
    r = outputs.reactions
    if wrench_frame is WrenchFrame.LINK:
        return r.force_local, r.moment_local
    return r.force, r.moment


# --- loads from outside the arm (issue 14; docs/external_loads.md) ------------------------------

TOOL_WRENCH_TOPIC = "tool_wrench"
"""Input: ``geometry_msgs/WrenchStamped``, a wrench on the gripper (a wrist F/T sensor)."""
EXTERNAL_WRENCH_TOPIC = "gripper/external_wrench"
EFFORT_RESIDUAL_TOPIC = "joint_efforts_residual"


def external_topics(robot: Robot, frame_prefix: str = "") -> list[Topic]:
    """The topics published for samples whose JointState carries a finite effort for every joint:
    ``gripper/external_wrench`` (the estimated wrench on the gripper, gripper frame: force at M,
    moment about M, gripper axes) and ``joint_efforts_residual`` (measured minus model efforts,
    base frame as ``joint_efforts``). Frame ids are prefixed as in :func:`output_topics`."""
    return [
        Topic(EXTERNAL_WRENCH_TOPIC, WRENCH_STAMPED_TYPE, frame_prefix + robot.gripper.name),
        Topic(EFFORT_RESIDUAL_TOPIC, JOINT_STATE_TYPE, frame_prefix + robot.base_frame),
    ]
