"""Joint reactions by d'Alembert kinetostatics.

To each link's weight ``m_i g`` the method adds the inertia force and the inertia moment

    F_in,i = -m_i a_S,i,        M_in,i = -(I_S,i eps_i + omega_i x I_S,i omega_i),

with ``a_S,i`` the classical acceleration of the link's centre of mass S_i and ``I_S,i`` its inertia
about S_i in base-frame axes (``R_i I R_i^T``). The paper writes only ``-I_S eps``; for spatial
motion the gyroscopic term ``omega x I_S omega`` belongs too. The payload, fixed in the gripper
frame, is lumped into the last link.

The chain is then in quasi-static equilibrium. Starting at the gripper and going back to the base,
the 6 equations of link ``i`` give the force ``F_i`` and moment ``M_i`` (about the joint origin
``O_i``) that link ``i-1`` exerts on link ``i``; link ``i+1`` pushes back with ``-F_{i+1}``,
``-M_{i+1}`` at ``O_{i+1}``:

    F_i = F_{i+1} - m_i g - F_in,i
    M_i = M_{i+1} + (O_{i+1} - O_i) x F_{i+1} - (S_i - O_i) x (m_i g + F_in,i) - M_in,i

(``F_{n+1} = M_{n+1} = 0``). The drive effort is the component along the joint axis ``z_i``:
``M_i . z_i`` (the paper's M_o, N m) for a revolute joint, ``F_i . z_i`` (N) for a prismatic one.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from manip_kinematics.description import JointType, RigidBody, Robot, combine_bodies
from manip_kinematics.kinematics import ChainMotion

FloatArray = npt.NDArray[np.float64]


@dataclass(frozen=True)
class Reactions:
    """Wrench on link ``i`` by link ``i-1`` at joint ``i``, moment about the joint origin ``O_i``.

    ``force``, ``moment``: base-frame axes, ``(N, n, 3)`` (N, N m). ``force_local``,
    ``moment_local``: the same vectors in link-``i`` frame axes. ``effort``: ``(N, n)``, the
    components along each joint axis (N m for revolute, N for prismatic joints).
    """

    force: FloatArray
    moment: FloatArray
    force_local: FloatArray
    moment_local: FloatArray
    effort: FloatArray


def link_bodies(robot: Robot, payload: RigidBody | None = None) -> list[RigidBody]:
    """Each link's body in its link frame, the payload (gripper frame) lumped into the last link."""
    payload = robot.payload if payload is None else payload
    bodies = [joint.link.body for joint in robot.joints]
    if payload.mass > 0.0 or np.any(payload.inertia):
        g = robot.gripper.origin
        in_last = RigidBody(payload.mass, g[:3, :3] @ payload.com + g[:3, 3], g[:3, :3] @ payload.inertia @ g[:3, :3].T)
        bodies[-1] = combine_bodies(bodies[-1], in_last)
    return bodies


def reactions(robot: Robot, chain: ChainMotion, payload: RigidBody | None = None) -> Reactions:
    """Solve the kinetostatic equations (module doc) from the gripper back to the base.

    ``payload`` overrides ``robot.payload`` (a part picked up at run time).
    """
    bodies = link_bodies(robot, payload)
    samples, dof = chain.samples, robot.dof
    R = chain.T[..., :3, :3]
    origins = chain.T[..., :3, 3]
    gravity = robot.gravity
    force = np.empty((samples, dof, 3))
    moment = np.empty((samples, dof, 3))
    next_force = np.zeros((samples, 3))
    next_moment = np.zeros((samples, 3))
    next_origin = origins[:, -1]
    for i in range(dof - 1, -1, -1):
        body = bodies[i]
        Ri = R[:, i]
        com = Ri @ body.com + origins[:, i]
        a_com = chain.point_acceleration(i, body.com)
        inertia = Ri @ body.inertia @ np.swapaxes(Ri, -1, -2)
        omega, epsilon = chain.omega[:, i], chain.epsilon[:, i]
        applied = body.mass * (gravity - a_com)  # m g + F_in
        inertia_moment = -(
            np.einsum("nij,nj->ni", inertia, epsilon)
            + np.cross(omega, np.einsum("nij,nj->ni", inertia, omega))
        )
        force[:, i] = next_force - applied
        moment[:, i] = (
            next_moment
            + np.cross(next_origin - origins[:, i], next_force)
            - np.cross(com - origins[:, i], applied)
            - inertia_moment
        )
        next_force, next_moment, next_origin = force[:, i], moment[:, i], origins[:, i]
    force_local = np.einsum("nkji,nkj->nki", R, force)  # R^T f
    moment_local = np.einsum("nkji,nkj->nki", R, moment)
    effort = np.empty((samples, dof))
    for i, joint in enumerate(robot.joints):
        local = moment_local if joint.type is JointType.REVOLUTE else force_local
        effort[:, i] = local[:, i] @ joint.axis
    return Reactions(force, moment, force_local, moment_local, effort)

