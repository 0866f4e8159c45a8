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

How it is evaluated (same equations, fewer numpy calls): the inertia terms of all links are formed
at once (``I_S,i x = R_i I_i R_i^T x``); then the recursion is a suffix sum,
``F_i = -sum_{k >= i} (m_k g + F_in,k)``. For the moments, the same equations taken about the base
origin, ``M0_i = M_i + O_i x F_i``, read ``M0_i = M0_{i+1} - S_i x (m_i g + F_in,i) - M_in,i`` (the
lever terms of the recursion above cancel), another suffix sum; then ``M_i = M0_i - O_i x F_i``.
The link bodies (payload lumped in) are cached per robot and payload object. Large batches run in
chunks of ``CHUNK_SAMPLES`` samples.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from manip_kinematics.description import JointType, RigidBody, Robot, combine_bodies
from manip_kinematics.kinematics import CHUNK_SAMPLES, SMALL_BATCH, ChainMotion, RobotCache, cross_sum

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


@dataclass(frozen=True)
class LinkArrays:
    """The link bodies of :func:`link_bodies` as arrays: ``weight`` ``m g`` ``(n, 3)``,
    ``com_pair`` the columns ``[c; 1]`` and ``[m c; m]`` ``(n, 4, 2)``, ``inertia_t`` the transposed
    inertias ``(n, 3, 3)``, and ``axis_pick`` ``(n, 6)``, which picks ``M . z`` (revolute) or
    ``F . z`` (prismatic) out of the link-axes wrench ``[F; M]``."""

    weight: FloatArray
    com_pair: FloatArray
    inertia_t: FloatArray
    axis_pick: FloatArray

    @staticmethod
    def build(robot: Robot, payload: RigidBody | None) -> LinkArrays:
        bodies = link_bodies(robot, payload)
        dof = robot.dof
        mass = np.array([body.mass for body in bodies], dtype=float)
        com_pair = np.ones((dof, 4, 2))
        com_pair[:, :3, 0] = [body.com for body in bodies]
        com_pair[:, :, 1] = mass[:, None] * com_pair[:, :, 0]
        axis_pick = np.zeros((dof, 6))
        for i, joint in enumerate(robot.joints):
            offset = 3 if joint.type is JointType.REVOLUTE else 0
            axis_pick[i, offset : offset + 3] = joint.axis
        return LinkArrays(
            mass[:, None] * np.asarray(robot.gravity, dtype=float),
            com_pair,
            np.array([np.asarray(body.inertia, dtype=float).T for body in bodies]),
            axis_pick,
        )


class _RobotLinks:
    """The robot's :class:`LinkArrays` for its own payload, and for the last payload passed in
    (a run-time payload is usually the same object call after call)."""

    def __init__(self, robot: Robot) -> None:
        self.own = LinkArrays.build(robot, None)
        self.last: tuple[RigidBody, LinkArrays] | None = None

    def get(self, robot: Robot, payload: RigidBody | None) -> LinkArrays:
        if payload is None or payload is robot.payload:
            return self.own
        last = self.last
        if last is not None and last[0] is payload:
            return last[1]
        arrays = LinkArrays.build(robot, payload)
        self.last = (payload, arrays)
        return arrays


_robot_links: RobotCache[_RobotLinks] = RobotCache(_RobotLinks)


def per_joint_product(x: FloatArray, matrices: FloatArray) -> FloatArray:
    """``x[:, i] @ matrices[i]`` for every sample and joint: ``x`` ``(N, n, ..., k)``, ``matrices``
    ``(n, k, j)``. One ``(N ..., k) @ (k, j)`` product per joint instead of one per sample."""
    samples, dof = x.shape[:2]
    if samples <= SMALL_BATCH:
        if x.ndim == 4:
            return x @ matrices
        flat = x.reshape(samples, dof, -1, x.shape[-1]) @ matrices
        return flat.reshape(x.shape[:-1] + matrices.shape[-1:])
    product = np.swapaxes(x, 0, 1).reshape(dof, -1, x.shape[-1]) @ matrices
    return product.reshape((dof, samples) + x.shape[2:-1] + matrices.shape[-1:]).swapaxes(0, 1)


def suffix_sum(x: FloatArray) -> FloatArray:
    """``y_i = sum_{k >= i} x_k`` along axis 1 of ``x`` ``(N, n, 3)``, as one product with the
    upper-triangular matrix of ones."""
    samples, dof = x.shape[:2]
    upper = _upper_ones(dof)
    if samples <= SMALL_BATCH:
        return upper @ x
    flat = upper @ np.swapaxes(x, 0, 1).reshape(dof, -1)
    return flat.reshape((dof, samples) + x.shape[2:]).swapaxes(0, 1)


_UPPER: dict[int, FloatArray] = {}


def _upper_ones(dof: int) -> FloatArray:
    upper = _UPPER.get(dof)
    if upper is None:
        upper = _UPPER.setdefault(dof, np.triu(np.ones((dof, dof))))
    return upper


def _solve(
    links: LinkArrays, T: FloatArray, Tdd: FloatArray, omega: FloatArray, epsilon: FloatArray
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Wrenches ``[F_i; M_i]`` in base and link axes, ``(N, n, 2, 3)`` each, and the efforts."""
    samples, dof = T.shape[:2]
    R = T[..., :3, :3]
    origin = T[..., :3, 3]
    # S_i = T_i [c; 1] and m_i a_S,i = Tdd_i [m c; m] in one product
    points = per_joint_product(np.concatenate((T[..., :3, :], Tdd[..., :3, :]), axis=2), links.com_pair)
    com = points[:, :, 0:3, 0]
    applied = links.weight - points[:, :, 3:6, 1]  # m g + F_in = m g - m a_S
    rates = np.concatenate((omega[:, :, None], epsilon[:, :, None]), axis=2)
    inertia_rates = per_joint_product(rates @ R, links.inertia_t) @ R.mT  # rows (R I R^T w)^T, (R I R^T e)^T
    # F_i = -sum_{k >= i} (m_k g + F_in,k)
    lost = -applied  # -(m g + F_in)
    wrench = np.empty((samples, dof, 2, 3))  # F_i, M_i
    force = wrench[:, :, 0]
    force[...] = suffix_sum(lost)
    # about the base origin, M0_i = M_i + O_i x F_i = sum_{k >= i} [S_k x -(m g + F_in)_k - M_in,k]
    # with -M_in = I e + w x I w (both cross products in one call); then M_i = M0_i + F_i x O_i
    left = np.concatenate((com[:, :, None], omega[:, :, None]), axis=2)
    right = np.concatenate((lost[:, :, None], inertia_rates[:, :, 0:1]), axis=2)
    about_base = suffix_sum(cross_sum(left, right) + inertia_rates[:, :, 1])
    wrench[:, :, 1] = about_base + cross_sum(force[:, :, None], origin[:, :, None])
    local = wrench @ R  # rows: x^T R = (R^T x)^T
    effort = (local.reshape(samples, dof, 6) * links.axis_pick).sum(axis=-1)
    return wrench, local, effort


def reactions(robot: Robot, chain: ChainMotion, payload: RigidBody | None = None) -> Reactions:
    """Solve the kinetostatic equations (module doc) from the gripper back to the base:
    ``F_i = F_{i+1} - m_i g - F_in,i``,
    ``M_i = M_{i+1} + (O_{i+1} - O_i) x F_{i+1} - (S_i - O_i) x (m_i g + F_in,i) - M_in,i``,
    ``effort_i = M_i . z_i`` (revolute) or ``F_i . z_i`` (prismatic).

    ``payload`` overrides ``robot.payload`` (a part picked up at run time).
    """
    links = _robot_links(robot).get(robot, payload)
    samples, dof = chain.samples, robot.dof
    if samples <= CHUNK_SAMPLES:
        wrench, local, effort = _solve(links, chain.T, chain.Tdd, chain.omega, chain.epsilon)
    else:
        wrench = np.empty((samples, dof, 2, 3))
        local = np.empty((samples, dof, 2, 3))
        effort = np.empty((samples, dof))
        for start in range(0, samples, CHUNK_SAMPLES):
            part = slice(start, start + CHUNK_SAMPLES)
            wrench[part], local[part], effort[part] = _solve(
                links, chain.T[part], chain.Tdd[part], chain.omega[part], chain.epsilon[part]
            )
    return Reactions(wrench[:, :, 0], wrench[:, :, 1], local[:, :, 0], local[:, :, 1], effort)
