"""
The payload's 10 inertial parameters and their effort regressor, linear in them.

The payload is a rigid body fixed in the gripper frame. Its inertial parameters about the
gripper centre M, in gripper axes, are

    pi = (m, m c_x, m c_y, m c_z, I_xx, I_yy, I_zz, I_xy, I_xz, I_yz)        (PARAMETER_NAMES)

with ``I = I_M = I_C + m (c^T c E - c c^T)`` the inertia about M (``I_C`` about the payload's
COM ``c``). With ``a`` the classical acceleration of M, ``omega``, ``eps`` the gripper's angular
velocity and acceleration and ``g`` gravity, all in gripper axes, and ``h = m c``, the wrench the
gripper must exert on the payload (force, moment about M) is linear in ``pi``:

    F = m (a - g) + eps x h + omega x (omega x h),
    N = h x (a - g) + I eps + omega x (I omega),         [F; N] = Y(a - g, omega, eps) pi.

The payload pushes on the gripper with ``-[F; N]``, an external wrench
(:mod:`manip_kinematics.method.external`: ``tau = tau_model - J^T W_ext``), so it adds ``J_local^T
Y pi`` to the drive efforts, ``J_local`` the gripper Jacobian in gripper axes. For samples ``k``
with measured efforts,

    tau_meas,k - tau_model,k (no payload) = A_k pi + noise,     A_k = J_local,k^T Y_k   (n x 10),

(:func:`effort_rows`; :func:`effort_rows_of` from a batch's outputs and link frames computed
elsewhere, the compiled kernel's), fitted by linear least squares in
:mod:`manip_kinematics.method.identification`. At rest ``a = omega = eps = 0`` and ``Y`` reduces to
``[[-g, 0], [0, [g]x]]`` in ``(m, h)``: static poses determine mass and COM, never the inertia.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

from manip_kinematics.arrays import FloatArray
from manip_kinematics.method.external import chain_frames, ChainFrames, gripper_jacobian
from manip_kinematics.method.kinematics import skew
from manip_kinematics.method.outputs import compute_outputs, Outputs
from manip_kinematics.model.description import RigidBody, Robot
import numpy as np
import numpy.typing as npt

PARAMETER_NAMES = ('m', 'm*cx', 'm*cy', 'm*cz', 'Ixx', 'Iyy', 'Izz', 'Ixy', 'Ixz', 'Iyz')
"""The payload's inertial parameters about M in gripper axes (kg, kg m, kg m^2; I about M)."""
PARAMETERS = len(PARAMETER_NAMES)
MASS_COM = slice(0, 4)
INERTIA = slice(4, 10)


def inertia_terms(inertia: FloatArray) -> FloatArray:
    """Return ``(I_xx, I_yy, I_zz, I_xy, I_xz, I_yz)`` of a 3x3 tensor."""
    i = np.asarray(inertia, dtype=np.float64)
    return np.array([i[0, 0], i[1, 1], i[2, 2], i[0, 1], i[0, 2], i[1, 2]])


def _inertia_tensor(terms: FloatArray) -> FloatArray:
    xx, yy, zz, xy, xz, yz = terms
    return np.array([[xx, xy, xz], [xy, yy, yz], [xz, yz, zz]])


def parallel_axis_terms(h: FloatArray, mass: float) -> FloatArray:
    """Return the parallel-axis terms ``(h^T h E - h h^T) / m = m (c^T c E - c c^T)`` (6)."""
    return inertia_terms((h @ h * np.eye(3) - np.outer(h, h)) / mass)


def payload_parameters(body: RigidBody) -> FloatArray:
    """
    Return ``pi`` of a body given in the gripper frame (module doc).

    ``m``, ``m c``, and the inertia about M, ``I_C + m (c^T c E - c c^T)``.
    """
    com = np.asarray(body.com, dtype=np.float64)
    h = body.mass * com
    about_m = np.asarray(body.inertia, dtype=np.float64) + body.mass * (
        com @ com * np.eye(3) - np.outer(com, com)
    )
    parameters: FloatArray = np.concatenate((np.array([body.mass]), h, inertia_terms(about_m)))
    return parameters


def payload_body(parameters: Sequence[float] | FloatArray) -> RigidBody:
    """
    Return the body of ``pi``.

    Mass ``m``, COM ``c = h / m``, inertia about the COM ``I_C = I_M - (h^T h E - h h^T) / m``;
    ``ValueError`` for ``m <= 0``.
    """
    p = np.asarray(parameters, dtype=np.float64)
    mass, h = float(p[0]), p[1:4]
    if not mass > 0.0:
        raise ValueError(
            f'mass {mass:.6g} kg is not positive: no centre of mass or inertia about it'
        )
    return RigidBody(mass, h / mass, _inertia_tensor(p[INERTIA] - parallel_axis_terms(h, mass)))


def body_jacobian(parameters: FloatArray) -> FloatArray:
    """
    Return ``d (m, c, I_C terms) / d pi`` (10 x 10) at ``pi``.

    For the standard errors of the body (delta method): ``dc/dm = -h / m^2``, ``dc/dh = E / m``,
    ``dI_C/dI_M = E``, ``dI_C/dm = S(h) / m^2``, ``dI_C/dh_k = -(2 h_k E - e_k h^T - h e_k^T) / m``
    with ``S(h) = h^T h E - h h^T``.
    """
    mass, h = float(parameters[0]), np.asarray(parameters[1:4], dtype=np.float64)
    out = np.zeros((PARAMETERS, PARAMETERS))
    out[0, 0] = 1.0
    out[1:4, 0] = -h / mass**2
    out[1:4, 1:4] = np.eye(3) / mass
    out[4:10, 4:10] = np.eye(6)
    out[4:10, 0] = parallel_axis_terms(h, mass) / mass
    for k in range(3):
        unit = np.zeros(3)
        unit[k] = 1.0
        out[4:10, 1 + k] = (
            -inertia_terms(2.0 * h[k] * np.eye(3) - np.outer(unit, h) - np.outer(h, unit)) / mass
        )
    return out


def payload_regressor(
    relative_acceleration: FloatArray, omega: FloatArray, epsilon: FloatArray
) -> FloatArray:
    """
    Return the payload wrench regressor ``Y`` ``(N, 6, 10)`` with ``[F; N] = Y pi`` (module doc).

    From ``a - g``, ``omega``, ``eps`` ``(N, 3)`` in gripper axes:

        F = (a - g) m + ([eps]x + [omega]x^2) h,
        N = -[a - g]x h + (L(eps) + [omega]x L(omega)) (I terms),

    ``L(v)`` the 3 x 6 matrix with ``I v = L(v) (I_xx, I_yy, I_zz, I_xy, I_xz, I_yz)``.
    """
    b, w, e = (np.asarray(v, dtype=np.float64) for v in (relative_acceleration, omega, epsilon))
    out = np.zeros(b.shape[:-1] + (6, PARAMETERS))
    w_cross = skew(w)
    out[..., :3, 0] = b
    out[..., :3, 1:4] = skew(e) + w_cross @ w_cross
    out[..., 3:, 1:4] = -skew(b)
    out[..., 3:, 4:10] = _inertia_map(e) + w_cross @ _inertia_map(w)
    return out


def _inertia_map(v: FloatArray) -> FloatArray:
    """Return ``L(v)`` ``(N, 3, 6)``: ``I v`` as a linear map of the 6 inertia terms."""
    out = np.zeros(v.shape[:-1] + (3, 6))
    x, y, z = v[..., 0], v[..., 1], v[..., 2]
    out[..., 0, 0], out[..., 0, 3], out[..., 0, 4] = x, y, z
    out[..., 1, 1], out[..., 1, 3], out[..., 1, 5] = y, x, z
    out[..., 2, 2], out[..., 2, 4], out[..., 2, 5] = z, x, y
    return out


@dataclass(frozen=True)
class EffortRows:
    """
    Effort rows of ``N`` samples: ``tau_meas - model_effort = A pi``.

    ``regressor`` ``A`` ``(N, n, 10)`` and ``model_effort`` (efforts of the arm with no payload)
    ``(N, n)``.
    """

    regressor: FloatArray
    model_effort: FloatArray


def effort_rows(
    robot: Robot, q: npt.ArrayLike, qd: npt.ArrayLike, qdd: npt.ArrayLike
) -> EffortRows:
    """
    Return ``A_k = J_local,k^T Y_k`` and the payload-free efforts (module doc).

    The gripper motion and the efforts from
    :func:`~manip_kinematics.method.outputs.compute_outputs` with a massless payload, the link
    frames from :func:`~manip_kinematics.method.external.chain_frames`
    (:func:`effort_rows_of` of them).
    """
    outputs = compute_outputs(robot, q, qd, qdd, payload=RigidBody.massless())
    frames = chain_frames(robot, np.atleast_2d(np.asarray(q, dtype=np.float64)))
    return effort_rows_of(robot, outputs, frames)


def effort_rows_of(robot: Robot, outputs: Outputs, frames: ChainFrames) -> EffortRows:
    """
    Return :func:`effort_rows` of a batch whose outputs and link frames are computed.

    ``outputs``: :func:`~manip_kinematics.method.outputs.compute_outputs` of the ``N`` samples
    with a massless payload (or the compiled kernel's, ``Kernel(robot,
    RigidBody.massless()).outputs_and_frames``); ``frames`` their link frames ``T_i`` and
    ``T_M``. The payload's motion in gripper axes, ``a - g`` with ``g_local = R_M^T g``, gives
    ``Y_k``; ``J_local`` is :func:`~manip_kinematics.method.external.gripper_jacobian` of the
    frames.
    """
    motion = outputs.gripper
    gravity_local = np.einsum(
        'sji,j->si', motion.pose[:, :3, :3], np.asarray(robot.gravity, dtype=np.float64)
    )
    regressor = payload_regressor(
        motion.acceleration_local - gravity_local, motion.omega_local, motion.epsilon_local
    )
    jacobian = gripper_jacobian(robot, frames, True)
    rows: FloatArray = np.swapaxes(jacobian, 1, 2) @ regressor  # A_k = J_local,k^T Y_k
    return EffortRows(rows, outputs.reactions.effort)
