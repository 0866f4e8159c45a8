"""
Joint-space dynamics by the matrix method: ``M(q)``, ``C(q, qd) qd``, ``C(q, qd)^T qd``, ``g(q)``.

The equation of motion of the chain, with ``tau`` the drive efforts (the sign of a measured
``effort`` and of Pinocchio's ``rnea``) and ``tau_ext`` the joint torques of the loads from outside
(``tau_ext = J^T W_ext`` for a wrench on the gripper, :mod:`~manip_kinematics.method.external`):

    M(q) qdd + C(q, qd) qd + g(q) = tau + tau_ext.

Every term comes from the link frames ``T_i`` of the matrix method and their rates ``Td_i``
(:func:`~manip_kinematics.method.kinematics.chain_motion`), through the Jacobians of each link's
centre of mass ``S_i``.

**Joint twists.** A joint moves every frame after it: with ``Lambda_j`` the generator of joint
``j`` (``J_j = exp(Lambda_j q_j)``, which commutes with ``Lambda_j``),

    dT_i/dq_j = T_{j-1} O_j Lambda_j J_j (T_j^-1 T_i) = U_j T_i,   U_j = T_j Lambda_j T_j^-1

for ``j <= i``, and ``dT_i/dq_j = 0`` for ``j > i``. ``U_j`` is joint ``j``'s unit twist in base
axes: for a revolute joint ``[[ [z_j]x, -[z_j]x p_j ], [0, 0]]``, for a prismatic one
``[[0, z_j], [0, 0]]``.
Its rate follows from ``d(T^-1)/dt = -T^-1 Td T^-1``:

    Ud_j = Td_j Lambda_j T_j^-1 - T_j Lambda_j T_j^-1 Td_j T_j^-1 = V_j U_j - U_j V_j,
    V_j = Td_j T_j^-1.

**Jacobians of the centre of mass.** With ``s_i = T_i [c_i; 1]`` the homogeneous position of S_i
(``c_i`` its link-frame coordinates) and ``sd_i = Td_i [c_i; 1]`` its velocity ``v_S,i``, column
``j <= i`` of the 3 x n Jacobians ``v_S,i = J_v,i qd``, ``omega_i = J_w,i qd`` is

    J_v,i[:, j] = (U_j s_i)[:3],             Jd_v,i[:, j] = (Ud_j s_i + U_j sd_i)[:3],
    J_w,i[:, j] = vee(U_j[:3, :3]),          Jd_w,i[:, j] = vee(Ud_j[:3, :3])

(``[omega_i]x = Rd_i R_i^T = sum_j qd_j U_j[:3, :3]``), zero for ``j > i``.

**The terms.** With the inertia about S_i in base axes ``I_i = R_i I_S,i R_i^T``, the kinetic
energy ``T = 1/2 qd^T M qd = sum_i 1/2 m_i v_S,i^T v_S,i + 1/2 omega_i^T I_i omega_i`` and the
potential ``-sum_i m_i g^T s_i`` give, by Lagrange,

    M     = sum_i m_i J_v,i^T J_v,i + J_w,i^T I_i J_w,i,
    g(q)  = -sum_i m_i J_v,i^T g_vec                                (g_vec: gravity, base axes),
    C qd  = sum_i m_i J_v,i^T Jd_v,i qd + J_w,i^T (I_i Jd_w,i qd + omega_i x I_i omega_i),
    Md    = sum_i m_i (Jd_v,i^T J_v,i + J_v,i^T Jd_v,i)
                  + Jd_w,i^T I_i J_w,i + J_w,i^T I_i Jd_w,i + J_w,i^T Id_i J_w,i,
    Id_i  = [omega_i]x I_i - I_i [omega_i]x.

``C qd`` is the velocity term of the Newton-Euler equations written through the Jacobians
(``m a_S = m (J_v qdd + Jd_v qd)``, ``d(I omega)/dt = I (J_w qdd + Jd_w qd) + omega x I omega``).
With the Christoffel ``C`` (``C_kj = sum_i 1/2 (dM_kj/dq_i + dM_ki/dq_j - dM_ij/dq_k) qd_i``),
``Md = C + C^T``, so the term the momentum observer needs is

    C^T qd = Md qd - C qd = sum_i m_i Jd_v,i^T v_S,i + Jd_w,i^T I_i omega_i

(the gyroscopic terms cancel: ``Id_i omega_i = omega_i x I_i omega_i``). ``C^T qd`` is the same
for every factorization with ``Md = C + C^T`` (Pinocchio's ``computeCoriolisMatrix`` is one),
since ``Md qd`` and ``C qd`` are. The generalized momentum is ``p = M qd`` and its rate

    pd = M qdd + Md qd = tau + tau_ext + C^T qd - g.

The payload (gripper frame) is lumped into the last link, as in the kinetostatics. Every function
takes one sample (``(n,)``) or ``N`` samples (``(N, n)``) and loops over links only.

Example (``PENDULUM`` of ``test/support/small_arms.py``: a rod of 2 kg swinging about y with
its centre of mass 0.25 m out along z, at ``q = 0.5``: ``g = -m |g_vec| c sin q``,
``M = I_yy + m c^2``)::

    >>> arm = load_description_text(PENDULUM)
    >>> terms = joint_space_dynamics(DynamicsModel.build(arm), [0.5], [0.0])
    >>> float(terms.gravity[0, 0]), float(terms.mass_matrix[0, 0, 0])
    (-2.3507..., 0.135)
"""

from __future__ import annotations

from dataclasses import dataclass

from manip_kinematics.arrays import FloatArray
from manip_kinematics.method.kinematics import chain_motion, ChainPlan, joint_generator, skew, vee
from manip_kinematics.method.kinetostatics import link_bodies
from manip_kinematics.model.description import RigidBody, Robot
import numpy as np
import numpy.typing as npt


@dataclass(frozen=True)
class DynamicsModel:
    """
    The constants of the dynamics of one robot, built once (module doc); the caller keeps it.

    ``robot``; ``generators`` ``Lambda_j`` ``(n, 4, 4)`` in the link frames; ``masses`` ``m_i``
    ``(n,)``; ``centres`` ``[c_i; 1]`` ``(n, 4)`` and ``inertias`` ``I_S,i`` ``(n, 3, 3)`` in the
    link frames, the payload lumped into the last link; ``gravity`` ``g_vec`` ``(3,)``, base axes;
    ``below`` ``(n, n)``, 1 where joint ``j`` moves link ``i`` (``j <= i``), else 0; ``plan`` the
    robot's :class:`~manip_kinematics.method.kinematics.ChainPlan`, made once.
    """

    robot: Robot
    generators: FloatArray
    masses: FloatArray
    centres: FloatArray
    inertias: FloatArray
    gravity: FloatArray
    below: FloatArray
    plan: ChainPlan

    @staticmethod
    def build(robot: Robot, payload: RigidBody | None = None) -> DynamicsModel:
        """Build the constants of ``robot``; ``payload`` overrides ``robot.payload``."""
        bodies = link_bodies(robot, payload)
        generators = np.array([joint_generator(j.type, j.axis) for j in robot.joints])
        masses = np.array([body.mass for body in bodies], dtype=np.float64)
        centres = np.array([np.append(body.com, 1.0) for body in bodies], dtype=np.float64)
        inertias = np.array([body.inertia for body in bodies], dtype=np.float64)
        below = np.tril(np.ones((robot.dof, robot.dof)))  # [i, j]: j <= i
        return DynamicsModel(
            robot, generators, masses, centres, inertias,
            np.asarray(robot.gravity, dtype=np.float64), below, ChainPlan.build(robot),
        )


@dataclass(frozen=True)
class JointSpaceDynamics:
    """
    The terms of ``M qdd + C qd + g = tau + tau_ext`` for ``N`` samples (module doc).

    ``mass_matrix`` ``M`` and ``mass_matrix_rate`` ``Md`` ``(N, n, n)``; ``coriolis`` ``C qd``,
    ``coriolis_transpose`` ``C^T qd``, ``gravity`` ``g`` and ``momentum`` ``p = M qd``, ``(N, n)``
    (N m or N; N m s or N s for ``p``).
    """

    mass_matrix: FloatArray
    mass_matrix_rate: FloatArray
    coriolis: FloatArray
    coriolis_transpose: FloatArray
    gravity: FloatArray
    momentum: FloatArray


@dataclass(frozen=True)
class CentreJacobians:
    """
    The Jacobians of every link's centre of mass and their rates, ``(N, n, 3, n)`` each.

    ``[sample, link i, row, joint j]``: ``linear`` ``J_v,i``, ``linear_rate`` ``Jd_v,i``,
    ``angular`` ``J_w,i``, ``angular_rate`` ``Jd_w,i`` (base axes); ``velocity`` ``v_S,i`` and
    ``omega`` ``omega_i`` ``(N, n, 3)``; ``rotation`` ``R_i`` ``(N, n, 3, 3)``.
    """

    linear: FloatArray
    linear_rate: FloatArray
    angular: FloatArray
    angular_rate: FloatArray
    velocity: FloatArray
    omega: FloatArray
    rotation: FloatArray


def _inverse(T: FloatArray) -> FloatArray:
    """Return ``T^-1 = [[R^T, -R^T p], [0, 1]]`` of homogeneous transforms ``(..., 4, 4)``."""
    inverse = np.zeros(T.shape)
    rotation_t = T[..., :3, :3].swapaxes(-1, -2)
    inverse[..., :3, :3] = rotation_t
    inverse[..., :3, 3] = -(rotation_t @ T[..., :3, 3:])[..., 0]
    inverse[..., 3, 3] = 1.0
    return inverse


def centre_jacobians(
    model: DynamicsModel, q: npt.ArrayLike, qd: npt.ArrayLike
) -> CentreJacobians:
    """
    Compute the Jacobians of every link's centre of mass by the matrix method (module doc).

    ``q``, ``qd``: ``(n,)`` or ``(N, n)``; the chain by the model's plan.
    """
    q_samples = np.atleast_2d(np.asarray(q, dtype=np.float64))
    qd_samples = np.atleast_2d(np.asarray(qd, dtype=np.float64))
    chain = chain_motion(model.robot, q_samples, qd_samples, np.zeros_like(q_samples), model.plan)
    T, Td = chain.T, chain.Td  # (N, n, 4, 4)
    T_inv = _inverse(T)
    U = T @ model.generators @ T_inv  # U_j = T_j Lambda_j T_j^-1
    V = Td @ T_inv  # V_j = Td_j T_j^-1
    Ud = V @ U - U @ V  # Ud_j = V_j U_j - U_j V_j
    s = T @ model.centres[:, :, None]  # s_i = T_i [c_i; 1], (N, n, 4, 1)
    sd = Td @ model.centres[:, :, None]  # sd_i = Td_i [c_i; 1]
    below = model.below[None, :, None, :]  # [., i, ., j]: j <= i
    # [N, i, j, 4, 1] -> [N, i, row, j]
    linear = (U[:, None] @ s[:, :, None])[..., :3, 0].swapaxes(2, 3) * below  # J_v,i
    linear_rate = ((Ud[:, None] @ s[:, :, None] + U[:, None] @ sd[:, :, None])
                   [..., :3, 0].swapaxes(2, 3) * below)  # Jd_v,i
    angular = vee(U[..., :3, :3]).swapaxes(1, 2)[:, None] * below  # J_w,i
    angular_rate = vee(Ud[..., :3, :3]).swapaxes(1, 2)[:, None] * below  # Jd_w,i
    return CentreJacobians(
        linear, linear_rate, angular, angular_rate, sd[..., :3, 0], chain.omega, T[..., :3, :3]
    )


def joint_space_dynamics(
    model: DynamicsModel, q: npt.ArrayLike, qd: npt.ArrayLike
) -> JointSpaceDynamics:
    """
    Compute ``M``, ``Md``, ``C qd``, ``C^T qd``, ``g`` and ``p = M qd`` (module doc).

    ``model``: :meth:`DynamicsModel.build`; ``q``, ``qd``: ``(n,)`` or ``(N, n)``.

    Example: ``joint_space_dynamics(DynamicsModel.build(load_description('ur5e')), q, qd)
    .coriolis_transpose`` is ``C(q, qd)^T qd``, ``(1, 6)`` for one sample.
    """
    jac = centre_jacobians(model, q, qd)
    m = model.masses[None, :, None, None]
    Jv, Jvd, Jw, Jwd = jac.linear, jac.linear_rate, jac.angular, jac.angular_rate
    Jv_t, Jvd_t, Jw_t, Jwd_t = (x.swapaxes(-1, -2) for x in (Jv, Jvd, Jw, Jwd))
    R = jac.rotation
    I_base = R @ model.inertias @ R.swapaxes(-1, -2)  # I_i = R_i I_S,i R_i^T
    omega, v_s = jac.omega[..., None], jac.velocity[..., None]  # (N, n, 3, 1)
    qd_col = np.atleast_2d(np.asarray(qd, dtype=np.float64))[:, None, :, None]
    I_omega = I_base @ omega  # I_i omega_i
    omega_x = skew(jac.omega)  # [omega_i]x
    I_rate = omega_x @ I_base - I_base @ omega_x  # Id_i = [omega]x I - I [omega]x
    mass_matrix = (m * Jv_t @ Jv + Jw_t @ I_base @ Jw).sum(axis=1)
    mass_matrix_rate = (
        m * (Jvd_t @ Jv + Jv_t @ Jvd) + Jwd_t @ I_base @ Jw + Jw_t @ I_base @ Jwd
        + Jw_t @ I_rate @ Jw
    ).sum(axis=1)
    gyroscopic = omega_x @ I_omega  # omega_i x I_i omega_i
    coriolis = (m * Jv_t @ Jvd @ qd_col + Jw_t @ (I_base @ Jwd @ qd_col + gyroscopic)).sum(axis=1)
    coriolis_transpose = (m * Jvd_t @ v_s + Jwd_t @ I_omega).sum(axis=1)  # C^T qd
    gravity = -(m * Jv_t @ model.gravity[:, None]).sum(axis=1)  # g = -sum m J_v^T g_vec
    momentum = mass_matrix @ qd_col[:, 0]  # p = M qd
    return JointSpaceDynamics(
        mass_matrix, mass_matrix_rate, coriolis[..., 0], coriolis_transpose[..., 0],
        gravity[..., 0], momentum[..., 0],
    )


@dataclass(frozen=True)
class MomentumTerms:
    """
    What the momentum observer needs of one or ``N`` samples, ``(N, n)`` each (module doc).

    ``momentum`` ``p = M qd``, ``coriolis_transpose`` ``C^T qd``, ``gravity`` ``g``.
    """

    momentum: FloatArray
    coriolis_transpose: FloatArray
    gravity: FloatArray


def momentum_terms(
    model: DynamicsModel, q: npt.ArrayLike, qd: npt.ArrayLike
) -> MomentumTerms:
    """
    Compute ``p = M qd``, ``C^T qd`` and ``g`` without forming ``M`` or ``Md``.

    With each link's momentum ``h_i = [m_i v_S,i; I_i omega_i]`` (about its centre of mass,
    base axes) and ``J_i = [J_v,i; J_w,i]`` (6 x n), ``v_S,i = J_v,i qd`` and
    ``omega_i = J_w,i qd`` give

        p      = M qd = sum_i J_i^T h_i,
        C^T qd = sum_i Jd_i^T h_i                      (module doc),
        g      = -sum_i m_i J_v,i^T g_vec.

    Example: ``momentum_terms(model, q, qd).momentum`` is
    ``joint_space_dynamics(model, q, qd).momentum``, at a fraction of the cost.
    """
    jac = centre_jacobians(model, q, qd)
    m = model.masses[None, :, None]
    R = jac.rotation
    I_base = R @ model.inertias @ R.swapaxes(-1, -2)  # I_i = R_i I_S,i R_i^T
    h = np.concatenate((m * jac.velocity, (I_base @ jac.omega[..., None])[..., 0]), axis=-1)
    J = np.concatenate((jac.linear, jac.angular), axis=-2)  # (N, n, 6, n)
    Jd = np.concatenate((jac.linear_rate, jac.angular_rate), axis=-2)
    momentum = (h[:, :, None, :] @ J)[:, :, 0].sum(axis=1)  # sum_i J_i^T h_i
    coriolis_transpose = (h[:, :, None, :] @ Jd)[:, :, 0].sum(axis=1)  # sum_i Jd_i^T h_i
    weight = m * model.gravity  # m_i g_vec, (1, n, 3) -> broadcast over samples
    gravity = -(weight[:, :, None, :] @ jac.linear)[:, :, 0].sum(axis=1)
    return MomentumTerms(momentum, coriolis_transpose, gravity)
