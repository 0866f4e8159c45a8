"""Everything the node publishes for one or N samples, and the topic contract shared by the live
node and the offline tools (same topic names, message types and frame ids).

    q, qd, qdd --kinematics--> GripperMotion --kinetostatics--> Reactions
"""

from __future__ import annotations

from dataclasses import dataclass
from enum import Enum

import numpy as np
import numpy.typing as npt

from manip_kinematics.description import RigidBody, Robot
from manip_kinematics.kinematics import GripperMotion, batch_motion, joint_samples
from manip_kinematics.kinetostatics import Reactions, frame_reactions, sample_outputs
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


def compute_outputs(
    robot: Robot,
    q: npt.ArrayLike,
    qd: npt.ArrayLike,
    qdd: npt.ArrayLike,
    payload: RigidBody | None = None,
) -> Outputs:
    """Gripper twist and classical acceleration, joint reactions and efforts for ``(n,)`` or
    ``(N, n)`` joint samples. ``payload`` overrides the description's payload.

    ``q -> T_i = T_{i-1} A_i, Td_i, Tdd_i`` (product rule) ``-> v_M = Td_n [g; 1]``,
    ``a_M = Tdd_n [g; 1]``, ``[w]x = Rd R^T`` ``->`` d'Alembert from the gripper back to the base.
    One sample goes through :func:`~manip_kinematics.kinetostatics.sample_outputs` (work buffers
    shared by the stages), a batch through the batch path; both return fresh arrays."""
    q, qd, qdd = joint_samples(robot, q, qd, qdd)
    if q.shape[0] == 1:
        return Outputs(*sample_outputs(robot, q, qd, qdd, payload))
    T, Tdd, gripper = batch_motion(robot, q, qd, qdd)
    return Outputs(gripper, frame_reactions(robot, T, Tdd, payload))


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
