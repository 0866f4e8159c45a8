"""
Joint reactions by d'Alembert kinetostatics.

To each link's weight ``m_i g`` the method adds the inertia force and the inertia moment

    F_in,i = -m_i a_S,i,        M_in,i = -(I_S,i eps_i + omega_i x I_S,i omega_i),

with ``a_S,i`` the classical acceleration of the link's centre of mass S_i and ``I_S,i`` its
inertia about S_i in base-frame axes (``R_i I R_i^T``). The paper writes only ``-I_S eps``; for
spatial motion the gyroscopic term ``omega x I_S omega`` belongs too. The payload, fixed in the
gripper frame, is lumped into the last link.

The chain is then in quasi-static equilibrium. Starting at the gripper and going back to the base,
the 6 equations of link ``i`` give the force ``F_i`` and moment ``M_i`` (about the joint origin
``O_i``) that link ``i-1`` exerts on link ``i``; link ``i+1`` pushes back with ``-F_{i+1}``,
``-M_{i+1}`` at ``O_{i+1}``:

    F_i = F_{i+1} - m_i g - F_in,i
    M_i = M_{i+1} + (O_{i+1} - O_i) x F_{i+1} - (S_i - O_i) x (m_i g + F_in,i) - M_in,i

(``F_{n+1} = M_{n+1} = 0``). The drive effort is the component along the joint axis ``z_i``:
``M_i . z_i`` (the paper's M_o, N m) for a revolute joint, ``F_i . z_i`` (N) for a prismatic one.

How it is evaluated (same equations, fewer numpy calls). With ``rho`` a homogeneous point of link
``i`` in its link frame, ``r = T_i rho`` its position and ``a - g = H_i rho`` its acceleration
relative to free fall, ``H_i = Tdd_i - g e4^T``, and the link's pseudo-inertia
``J_i = int rho rho^T dm = [[Sigma_i, m_i c_i], [m_i c_i^T, m_i]]`` (``Sigma = tr(I)/2 E - I +
m c c^T``, constant in the link frame), the d'Alembert terms of every link come out of

    Phi_i = H_i J_i T_i^T = int (a - g) r^T dm          (3x4, the top rows):
    Phi_i e4 = m_i (a_S,i - g) = -(m_i g + F_in,i),
    2 vee(Phi_i, 3x3) = int r x (a - g) dm
                      = S_i x m_i (a_S,i - g) + I_S,i eps_i + omega_i x I_S,i omega_i
                      = -(S_i x (m_i g + F_in,i) + M_in,i)

(``2 vee(b r^T) = r x b``; the last line is the rigid body's ``d/dt (I_S omega)``, gyroscopic term
included). Taken about the base origin, ``M0_i = M_i + O_i x F_i``, the recursion above reads
``M0_i = M0_{i+1} - S_i x (m_i g + F_in,i) - M_in,i`` (its lever terms cancel), so both the force
and the moment are suffix sums of the same terms:

    F_i = sum_{k >= i} Phi_k e4,   M_i = M0_i - O_i x F_i = 2 vee(sum_{k >= i} Phi_k - F_i O_i^T),

one linear map of ``(sum Phi, F O^T)``. The link bodies (payload lumped in) become
:class:`LinkArrays` once per robot and payload, kept by the caller (in a
:class:`~manip_kinematics.method.outputs.Workspace`); nothing is cached here. Large batches run in
chunks of ``CHUNK_SAMPLES`` samples; one sample is a batch of one.
"""

from __future__ import annotations

from dataclasses import dataclass

from manip_kinematics.arrays import FloatArray
from manip_kinematics.method.kinematics import ChainMotion, CHUNK_SAMPLES, SMALL_BATCH
from manip_kinematics.model.description import combine_bodies, JointType, RigidBody, Robot
import numpy as np


@dataclass(frozen=True)
class Reactions:
    """
    Wrench on link ``i`` by link ``i-1`` at joint ``i``, moment about the joint origin ``O_i``.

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
    """
    Return each link's body in its link frame, the payload lumped into the last link.

    The payload is given in the gripper frame.
    """
    payload = robot.payload if payload is None else payload
    bodies = [joint.link.body for joint in robot.joints]
    if payload.mass > 0.0 or np.any(payload.inertia):
        g = robot.gripper.origin
        in_last = RigidBody(payload.mass, g[:3, :3] @ payload.com + g[:3, 3],
                            g[:3, :3] @ payload.inertia @ g[:3, :3].T)
        bodies[-1] = combine_bodies(bodies[-1], in_last)
    return bodies


@dataclass(frozen=True)
class LinkArrays:
    """
    Arrays of the link bodies of :func:`link_bodies`.

    ``pseudo_inertia`` ``J = [[Sigma, m c],
    [m c^T, m]]`` ``(n, 4, 4)`` with the second moments ``Sigma = int rho rho^T dm = tr(I)/2 E - I
    + m c c^T`` (link frame); ``gravity_column`` ``g e4^T`` ``(3, 4)``; ``axis_pick`` ``(n, 6)``,
    which picks ``M . z`` (revolute) or ``F . z`` (prismatic) out of the link-axes wrench
    ``[F; M]``, and the same as ``axis_column`` ``(n, 6, 1)``; ``upper`` ``(n, n)``, the
    upper-triangular matrix of ones (:func:`suffix_sum`).
    """

    pseudo_inertia: FloatArray
    gravity_column: FloatArray
    axis_pick: FloatArray
    axis_column: FloatArray
    upper: FloatArray

    @staticmethod
    def build(robot: Robot, payload: RigidBody | None = None) -> LinkArrays:
        """Build the arrays of ``robot``'s links; ``payload`` overrides ``robot.payload``."""
        bodies = link_bodies(robot, payload)
        dof = robot.dof
        pseudo_inertia = np.empty((dof, 4, 4))
        for i, body in enumerate(bodies):
            inertia, com = np.asarray(body.inertia, dtype=float), np.asarray(body.com, dtype=float)
            pseudo_inertia[i, :3, :3] = (
                0.5 * np.trace(inertia) * np.eye(3) - inertia + body.mass * np.outer(com, com)
            )
            pseudo_inertia[i, :, 3] = pseudo_inertia[i, 3, :] = body.mass * np.append(com, 1.0)
        gravity_column = np.zeros((3, 4))
        gravity_column[:, 3] = robot.gravity
        axis_pick = np.zeros((dof, 6))
        for i, joint in enumerate(robot.joints):
            offset = 3 if joint.type is JointType.REVOLUTE else 0
            axis_pick[i, offset:offset + 3] = joint.axis
        return LinkArrays(
            pseudo_inertia, gravity_column, axis_pick, axis_pick[:, :, None].copy(),
            np.triu(np.ones((dof, dof))),
        )


def per_joint_product(x: FloatArray, matrices: FloatArray) -> FloatArray:
    """
    Return ``x[:, i] @ matrices[i]`` for every sample and joint.

    ``x``: ``(N, n, ..., k)``, ``matrices``: ``(n, k, j)``. One ``(N ..., k) @ (k, j)`` product per
    joint instead of one per sample.
    """
    samples, dof = x.shape[:2]
    if samples <= SMALL_BATCH:
        if x.ndim == 4:
            return x @ matrices
        flat = x.reshape(samples, dof, -1, x.shape[-1]) @ matrices
        return flat.reshape(x.shape[:-1] + matrices.shape[-1:])
    product = np.swapaxes(x, 0, 1).reshape(dof, -1, x.shape[-1]) @ matrices
    return product.reshape((dof, samples) + x.shape[2:-1] + matrices.shape[-1:]).swapaxes(0, 1)


def suffix_sum(x: FloatArray, upper: FloatArray | None = None) -> FloatArray:
    """
    Return ``y_i = sum_{k >= i} x_k`` along axis 1 of ``x`` ``(N, n, k)``.

    One product with the upper-triangular matrix of ones ``upper`` ``(n, n)`` (made when
    ``None``).
    """
    samples, dof = x.shape[:2]
    if upper is None:
        upper = np.triu(np.ones((dof, dof)))
    if samples <= SMALL_BATCH:
        return upper @ x
    flat = upper @ np.swapaxes(x, 0, 1).reshape(dof, -1)
    return flat.reshape((dof, samples) + x.shape[2:]).swapaxes(0, 1)


def _solve(
    links: LinkArrays, T: FloatArray, Tdd: FloatArray
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Return the wrenches ``[F_i; M_i]`` in base and link axes (``(N, n, 2, 3)``), the efforts."""
    samples, dof = T.shape[:2]
    relative = Tdd[..., :3, :] - links.gravity_column  # H = Tdd - g e4^T
    phi = per_joint_product(relative, links.pseudo_inertia) @ T.swapaxes(-1, -2)  # Phi = H J T^T
    sums = suffix_sum(phi.reshape(samples, dof, 12), links.upper)  # sum_{k >= i} Phi_k
    shift = sums[..., 3::4, None] * T[..., None, :3, 3]  # F_i O_i^T
    wrench = (
        np.concatenate((sums, shift.reshape(samples, dof, 9)), axis=2) @ _WRENCH_MAP
    ).reshape(samples, dof, 2, 3)
    local = wrench @ T[..., :3, :3]  # rows: x^T R = (R^T x)^T
    effort = (local.reshape(samples, dof, 6) * links.axis_pick).sum(axis=-1)
    return wrench, local, effort


def _wrench_map() -> FloatArray:
    """
    Build the linear map of ``[sum Phi (3x4), F O^T (3x3)]`` (flattened) to ``[F, M]``.

    ``F = (sum Phi) e4``, ``M = 2 vee(sum Phi_3x3) - 2 vee(F O^T)`` (module doc).
    """
    out = np.zeros((21, 6))
    # 2 vee(m) = (m_21 - m_12, m_02 - m_20, m_10 - m_01)
    for j, (a, b) in enumerate(((2, 1), (0, 2), (1, 0))):
        out[4 * j + 3, j] = 1.0
        out[4 * a + b, 3 + j], out[4 * b + a, 3 + j] = 1.0, -1.0
        out[12 + 3 * a + b, 3 + j], out[12 + 3 * b + a, 3 + j] = -1.0, 1.0
    return out


_WRENCH_MAP = _wrench_map()


def reactions(robot: Robot, chain: ChainMotion, payload: RigidBody | None = None) -> Reactions:
    """
    Solve the kinetostatic equations (module doc) from the gripper back to the base.

    ``F_i = F_{i+1} - m_i g - F_in,i``,
    ``M_i = M_{i+1} + (O_{i+1} - O_i) x F_{i+1} - (S_i - O_i) x (m_i g + F_in,i) - M_in,i``,
    ``effort_i = M_i . z_i`` (revolute) or ``F_i . z_i`` (prismatic); evaluated as
    ``F_i = sum_{k >= i} Phi_k e4``, ``M_i = 2 vee(sum_{k >= i} Phi_k - F_i O_i^T)`` with
    ``Phi_k = (Tdd_k - g e4^T) J_k T_k^T`` (module doc).

    ``payload`` overrides ``robot.payload`` (a part picked up at run time). Builds the
    :class:`LinkArrays` per call.
    """
    return frame_reactions(LinkArrays.build(robot, payload), chain.T, chain.Tdd)


def frame_reactions(links: LinkArrays, T: FloatArray, Tdd: FloatArray) -> Reactions:
    """
    Compute :func:`reactions` from the link bodies and the link frames alone.

    ``links``: the robot's :class:`LinkArrays` (payload lumped in); ``T_i`` and ``Tdd_i``:
    ``(N, n, 4, 4)``.
    """
    samples, dof = T.shape[:2]
    if samples <= CHUNK_SAMPLES:
        wrench, local, effort = _solve(links, T, Tdd)
    else:
        wrench = np.empty((samples, dof, 2, 3))
        local = np.empty((samples, dof, 2, 3))
        effort = np.empty((samples, dof))
        for start in range(0, samples, CHUNK_SAMPLES):
            part = slice(start, start + CHUNK_SAMPLES)
            wrench[part], local[part], effort[part] = _solve(links, T[part], Tdd[part])
    return Reactions(wrench[:, :, 0], wrench[:, :, 1], local[:, :, 0], local[:, :, 1], effort)
