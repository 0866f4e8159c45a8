"""
Everything the node publishes for one or N samples.

The topic contract (topic names, message types, frame ids) is the output table of
:mod:`manip_kinematics.wire.output_table`, one layer up, shared by the live node and the offline
tools.

    q, qd, qdd --kinematics--> GripperMotion --kinetostatics--> Reactions

Who owns what, as Pinocchio's ``model = ...; data = model.createData(); pin.rnea(model, data, q,
v, a)``: the :class:`~manip_kinematics.model.description.Robot` is the model, immutable and shared
freely; a :class:`Workspace` from :func:`make_workspace` is the data, owned by its caller::

    workspace = make_workspace(robot, payload)        # once: at start, and on a payload change
    outputs = compute_outputs(workspace, q, qd, qdd)  # per sample (or per batch)

No module keeps a cache, a weak reference or a lock. A workspace holds constants only (every
result is a fresh array), so threads may share one. ``compute_outputs(robot, q, qd, qdd,
payload)`` is the convenience for a one-off or batch call: it builds what the call needs and drops
it, which costs little next to a batch but several times a one-sample computation; a caller
computing sample after sample keeps a workspace.
"""

from __future__ import annotations

from dataclasses import dataclass
from enum import Enum

from manip_kinematics.arrays import FloatArray
from manip_kinematics.method.kinematics import (
    batch_motion,
    ChainPlan,
    GripperMotion,
    joint_samples,
)
from manip_kinematics.method.kinetostatics import frame_reactions, LinkArrays, Reactions
from manip_kinematics.model.description import RigidBody, Robot
import numpy.typing as npt

__all__ = [
    'Outputs', 'Workspace', 'WrenchFrame', 'compute_outputs', 'make_workspace', 'wrench_arrays',
]


class WrenchFrame(Enum):
    """Axes the reaction wrenches are expressed in. The moment is always about the joint origin."""

    LINK = 'link'
    BASE = 'base'


@dataclass(frozen=True)
class Outputs:
    """All outputs for ``N`` samples: the gripper motion and the joint reactions."""

    gripper: GripperMotion
    reactions: Reactions


@dataclass(frozen=True)
class Workspace:
    """
    What :func:`compute_outputs` needs besides the robot.

    Made once by :func:`make_workspace` and owned by its caller (module doc): the robot and the
    payload it was made for, the chain's constants ``plan``
    (:class:`~manip_kinematics.method.kinematics.ChainPlan`), the link bodies with the payload
    lumped into the last link ``links``
    (:class:`~manip_kinematics.method.kinetostatics.LinkArrays`). A new payload is a new
    workspace.
    """

    robot: Robot
    payload: RigidBody
    plan: ChainPlan
    links: LinkArrays


def make_workspace(robot: Robot, payload: RigidBody | None = None) -> Workspace:
    """
    Return a :class:`Workspace` for ``robot`` carrying ``payload`` (``None``: the description's).

    As Pinocchio's ``model.createData()``.
    """
    return Workspace(robot, robot.payload if payload is None else payload, ChainPlan.build(robot),
                     LinkArrays.build(robot, payload))


def compute_outputs(
    model: Workspace | Robot,
    q: npt.ArrayLike,
    qd: npt.ArrayLike,
    qdd: npt.ArrayLike,
    payload: RigidBody | None = None,
) -> Outputs:
    """
    Gripper twist and classical acceleration.

    Joint reactions and efforts for ``(n,)`` or ``(N, n)`` joint samples, in fresh arrays.

    ``q -> T_i = T_{i-1} A_i, Td_i, Tdd_i`` (product rule) ``-> v_M = Td_n [g; 1]``,
    ``a_M = Tdd_n [g; 1]``, ``[w]x = Rd R^T`` ``->`` d'Alembert from the gripper back to the base.

    ``model``: a :class:`Workspace` (its robot and payload; ``payload`` must then be ``None``),
    or a ``Robot`` with ``payload`` overriding the description's, for which the call builds what
    it needs and drops it (module doc). One sample is a batch of one
    (:func:`~manip_kinematics.method.kinematics.batch_motion`,
    :func:`~manip_kinematics.method.kinetostatics.frame_reactions`).

    Example::

        >>> outputs = compute_outputs(load_description('ur5e'), np.zeros(6), np.zeros(6),
        ...                           np.zeros(6))
        >>> outputs.reactions.effort.shape
        (1, 6)
    """
    workspace: Workspace | None
    if isinstance(model, Workspace):
        if payload is not None:
            raise ValueError('payload: a Workspace carries its payload; '
                             'make_workspace(robot, payload) for another one')
        workspace, robot = model, model.robot
    elif isinstance(model, Robot):
        workspace, robot = None, model
    else:
        raise TypeError(f'model: expected a Workspace or a Robot, got {type(model).__name__}')
    q, qd, qdd = joint_samples(robot, q, qd, qdd)
    if workspace is None:
        plan, links = ChainPlan.build(robot), LinkArrays.build(robot, payload)
    else:
        plan, links = workspace.plan, workspace.links
    T, Tdd, gripper = batch_motion(plan, q, qd, qdd)
    return Outputs(gripper, frame_reactions(links, T, Tdd))


def wrench_arrays(outputs: Outputs, wrench_frame: WrenchFrame) -> tuple[FloatArray, FloatArray]:
    """Reaction force and moment, ``(N, n, 3)`` each, in the chosen axes."""
    r = outputs.reactions
    if wrench_frame is WrenchFrame.LINK:
        return r.force_local, r.moment_local
    return r.force, r.moment
