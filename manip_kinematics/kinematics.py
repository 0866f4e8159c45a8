"""Kinematics by the matrix method.

Every link ``i`` has a frame; its pose in the base frame is the 4x4 homogeneous matrix

    T_i = T_{i-1} A_i(q_i),   A_i = O_i J_i(q_i),

with ``O_i`` the joint's fixed placement and ``J_i`` its motion: ``J = exp(Lambda q)`` where the
generator ``Lambda`` is ``[[ [z]x, 0 ], [0, 0]]`` for a revolute joint about the unit axis ``z`` and
``[[0, z], [0, 0]]`` for a prismatic one. Because ``Lambda`` commutes with ``J``,

    dJ/dt = qd Lambda J,      d2J/dt2 = (qdd Lambda + qd^2 Lambda^2) J,

and the chain rule gives the derivatives of every frame with no differentiation by hand:

    Td_i  = Td_{i-1} A_i + T_{i-1} Ad_i,
    Tdd_i = Tdd_{i-1} A_i + 2 Td_{i-1} Ad_i + T_{i-1} Add_i.

With ``R`` the rotation block of ``T``, the angular velocity is the skew-symmetric matrix
``[w]x = Rd R^T`` and the angular acceleration ``[e]x = d/dt (Rd R^T) = Rdd R^T + Rd Rd^T``. A point
fixed in link ``i`` at ``rho`` (link coordinates) has base-frame velocity ``Td_i [rho; 1]`` and
*classical* acceleration ``d2r/dt2 = Tdd_i [rho; 1]``.

Every function takes one sample (``q`` of shape ``(n,)``) or ``N`` samples along a leading axis
(shape ``(N, n)``) and loops over joints only, never over samples.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from manip_kinematics.description import JointType, Robot

FloatArray = npt.NDArray[np.float64]


def skew(v: FloatArray) -> FloatArray:
    """``[v]x``, the skew-symmetric matrix with ``[v]x u = v x u``; ``v`` has shape ``(..., 3)``."""
    out = np.zeros(v.shape[:-1] + (3, 3))
    out[..., 0, 1], out[..., 0, 2] = -v[..., 2], v[..., 1]
    out[..., 1, 0], out[..., 1, 2] = v[..., 2], -v[..., 0]
    out[..., 2, 0], out[..., 2, 1] = -v[..., 1], v[..., 0]
    return out


def vee(m: FloatArray) -> FloatArray:
    """The vector of the skew-symmetric part of ``m`` (shape ``(..., 3, 3)``): ``vee([v]x) = v``."""
    return 0.5 * np.stack(
        [m[..., 2, 1] - m[..., 1, 2], m[..., 0, 2] - m[..., 2, 0], m[..., 1, 0] - m[..., 0, 1]], axis=-1
    )


def joint_generator(joint_type: JointType, axis: FloatArray) -> FloatArray:
    """The 4x4 generator ``Lambda`` of a joint's motion, ``J(q) = exp(Lambda q)``."""
    generator = np.zeros((4, 4))
    if joint_type is JointType.REVOLUTE:
        generator[:3, :3] = skew(axis)
    else:
        generator[:3, 3] = axis
    return generator


def joint_motion(joint_type: JointType, axis: FloatArray, q: FloatArray) -> FloatArray:
    """``J(q) = exp(Lambda q)`` for ``q`` of shape ``(N,)``: Rodrigues' rotation
    ``E + sin q [z]x + (1 - cos q) [z]x^2`` for a revolute joint, a translation ``z q`` otherwise."""
    out = np.zeros(q.shape + (4, 4))
    out[..., 3, 3] = 1.0
    if joint_type is JointType.REVOLUTE:
        k = skew(axis)
        out[..., :3, :3] = np.eye(3) + np.sin(q)[..., None, None] * k + (1.0 - np.cos(q))[..., None, None] * (k @ k)
    else:
        out[..., :3, :3] = np.eye(3)
        out[..., :3, 3] = q[..., None] * axis
    return out


def _as_samples(robot: Robot, name: str, value: npt.ArrayLike) -> FloatArray:
    array = np.asarray(value, dtype=float)
    if array.ndim == 1:
        array = array[None, :]
    if array.ndim != 2 or array.shape[1] != robot.dof:
        raise ValueError(f"{name}: expected shape (N, {robot.dof}) or ({robot.dof},), got {np.shape(value)}")
    return array


@dataclass(frozen=True)
class ChainMotion:
    """Poses and their first two time derivatives of every link frame, in the base frame.

    ``T``, ``Td``, ``Tdd`` have shape ``(N, n, 4, 4)``; ``omega`` and ``epsilon`` (rad/s, rad/s^2)
    have shape ``(N, n, 3)``.
    """

    T: FloatArray
    Td: FloatArray
    Tdd: FloatArray
    omega: FloatArray
    epsilon: FloatArray

    @property
    def samples(self) -> int:
        return int(self.T.shape[0])

    def point_velocity(self, link: int, rho: FloatArray) -> FloatArray:
        """``v = Td_link [rho; 1]`` for a point fixed at ``rho`` in the link frame; ``(N, 3)``."""
        return self.Td[:, link, :3, :3] @ rho + self.Td[:, link, :3, 3]

    def point_acceleration(self, link: int, rho: FloatArray) -> FloatArray:
        """Classical ``a = d2r/dt2 = Tdd_link [rho; 1]`` for a point fixed at ``rho``; ``(N, 3)``."""
        return self.Tdd[:, link, :3, :3] @ rho + self.Tdd[:, link, :3, 3]


def chain_motion(robot: Robot, q: npt.ArrayLike, qd: npt.ArrayLike, qdd: npt.ArrayLike) -> ChainMotion:
    """All link frames ``T_i`` and their derivatives by the matrix-method recursion (module doc).

    ``q``, ``qd``, ``qdd``: joint positions (rad or m), velocities and accelerations, shape
    ``(n,)`` or ``(N, n)``.
    """
    q, qd, qdd = (_as_samples(robot, n, v) for n, v in (("q", q), ("qd", qd), ("qdd", qdd)))
    samples, dof = q.shape
    T = np.empty((samples, dof, 4, 4))
    Td = np.empty_like(T)
    Tdd = np.empty_like(T)
    prev = np.broadcast_to(np.eye(4), (samples, 4, 4))
    prev_d = np.zeros((samples, 4, 4))
    prev_dd = np.zeros((samples, 4, 4))
    for i, joint in enumerate(robot.joints):
        generator = joint_generator(joint.type, joint.axis)
        J = joint_motion(joint.type, joint.axis, q[:, i])
        A = joint.origin @ J
        A_gen = A @ generator  # O J Lambda = O Lambda J
        Ad = qd[:, i, None, None] * A_gen
        Add = qdd[:, i, None, None] * A_gen + (qd[:, i] ** 2)[:, None, None] * (A_gen @ generator)
        T[:, i] = prev @ A
        Td[:, i] = prev_d @ A + prev @ Ad
        Tdd[:, i] = prev_dd @ A + 2.0 * (prev_d @ Ad) + prev @ Add
        prev, prev_d, prev_dd = T[:, i], Td[:, i], Tdd[:, i]
    R = T[..., :3, :3]
    Rd = Td[..., :3, :3]
    Rt = np.swapaxes(R, -1, -2)
    omega = vee(Rd @ Rt)
    epsilon = vee(Tdd[..., :3, :3] @ Rt + Rd @ np.swapaxes(Rd, -1, -2))
    return ChainMotion(T, Td, Tdd, omega, epsilon)


def forward_kinematics(robot: Robot, q: npt.ArrayLike) -> FloatArray:
    """The gripper pose ``T_M = T_n G`` in the base frame, shape ``(N, 4, 4)``."""
    q = _as_samples(robot, "q", q)
    pose = np.broadcast_to(np.eye(4), (q.shape[0], 4, 4))
    for i, joint in enumerate(robot.joints):
        pose = pose @ (joint.origin @ joint_motion(joint.type, joint.axis, q[:, i]))
    return pose @ robot.gripper.origin


@dataclass(frozen=True)
class GripperMotion:
    """Motion of the gripper centre M and the gripper body, shape ``(N, 3)`` per vector.

    Base-frame vectors: ``velocity`` (m/s) and classical ``acceleration`` d2r_M/dt2 (m/s^2) of M,
    ``omega`` (rad/s) and ``epsilon`` = d omega/dt (rad/s^2) of the gripper. ``*_local`` are the
    same vectors in gripper-frame axes: ``x_local = R_M^T x``. ``pose`` is ``T_M``, ``(N, 4, 4)``.
    """

    pose: FloatArray
    velocity: FloatArray
    acceleration: FloatArray
    omega: FloatArray
    epsilon: FloatArray
    velocity_local: FloatArray
    acceleration_local: FloatArray
    omega_local: FloatArray
    epsilon_local: FloatArray


def gripper_motion(robot: Robot, chain: ChainMotion) -> GripperMotion:
    """``v_M = Td_n [g; 1]``, ``a_M = Tdd_n [g; 1]`` with ``g`` the position of M in the last link
    frame, ``omega``, ``epsilon`` of the last link; then each rotated into gripper axes by
    ``R_M^T``, ``R_M = R_n R_G``."""
    last = robot.dof - 1
    m_in_last = robot.gripper.origin[:3, 3]
    pose = chain.T[:, last] @ robot.gripper.origin
    velocity = chain.point_velocity(last, m_in_last)
    acceleration = chain.point_acceleration(last, m_in_last)
    omega = chain.omega[:, last]
    epsilon = chain.epsilon[:, last]
    stacked = np.stack([velocity, acceleration, omega, epsilon], axis=1)  # (N, 4, 3)
    local = stacked @ pose[:, :3, :3]  # row vectors: x^T R = (R^T x)^T
    return GripperMotion(
        pose, velocity, acceleration, omega, epsilon, local[:, 0], local[:, 1], local[:, 2], local[:, 3]
    )
