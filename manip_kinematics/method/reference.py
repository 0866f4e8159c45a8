"""
The paper's method, readable: a reference implementation, one sample, plain loops over links.

A forward pass by the matrix method (A.V. Loktionov, A.V. Gusakov) gives every link frame and its
time derivatives, the angular velocity from the skew-symmetric matrix ``[w]x = Rd R^T``, and the
velocity and classical acceleration of the gripper centre M. A backward pass of six equations
per link (d'Alembert kinetostatics) gives the reaction on every link and each drive's effort.
Each line stands beside its formula; clarity over speed, in the manner of ModernRobotics'
``InverseDynamics``. docs/method.md walks through it.

The fast paths (:func:`manip_kinematics.method.outputs.compute_outputs`, one sample or a batch)
compute the same quantities with the same conventions and are held to this module in
``test/test_reference.py``, which also holds this module to Pinocchio.

Symbols (README, "What it computes, and the conventions"); ``Td = dT/dt``, ``Tdd = d2T/dt2``:

- ``T_i = [[R_i, O_i], [0, 1]]``: the frame ``O_i x_i y_i z_i`` of link ``i`` in the base frame
  ``O_0 x_0 y_0 z_0``; its origin, the point ``O_i``, lies on the axis of joint ``i``;
- ``T_i = T_{i-1} O_i J_i(q_i)``: the matrix ``O_i`` is joint ``i``'s fixed placement in frame
  ``i-1`` (``Joint.origin``), ``J_i`` its motion about or along the unit axis ``z`` (link axes);
- ``m_i``, ``c_i``, ``I_i``: mass, centre of mass (link frame) and inertia about it (link axes)
  of link ``i``; ``S_i`` the centre of mass in the base frame; ``g`` gravity, base frame;
- ``F_i``, ``M_i``: the force and moment that link ``i-1`` exerts on link ``i``, the moment about
  ``O_i``, base axes (``*_local``: link ``i`` axes).

Units SI (m, s, kg, N, N m, rad).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

from manip_kinematics.arrays import FloatArray
from manip_kinematics.model.description import Joint, JointType, RigidBody, Robot
import numpy as np
import numpy.typing as npt

E = np.eye(3)
"""The 3x3 identity."""


def skew(v: FloatArray) -> FloatArray:
    """``[v]x``, the skew-symmetric matrix of ``v``: ``[v]x u = v x u``."""
    return np.array([[0.0, -v[2], v[1]], [v[2], 0.0, -v[0]], [-v[1], v[0], 0.0]])


def vee(m: FloatArray) -> FloatArray:
    """Return the vector ``v`` of the skew-symmetric part of ``m``: ``[v]x = (m - m^T) / 2``."""
    return 0.5 * np.array([m[2, 1] - m[1, 2], m[0, 2] - m[2, 0], m[1, 0] - m[0, 1]])


def joint_motion(joint: Joint, q: float) -> tuple[FloatArray, FloatArray, FloatArray]:
    """
    Return ``J(q)``, ``dJ/dq`` and ``d2J/dq2`` of one joint, 4x4 each.

    With ``K = [z]x`` for the unit axis ``z``:

    - revolute, a rotation by ``q`` about ``z`` (Rodrigues): ``J = [[Rot, 0], [0, 1]]``,
      ``Rot = E + sin q K + (1 - cos q) K^2``, ``dRot/dq = cos q K + sin q K^2``,
      ``d2Rot/dq2 = -sin q K + cos q K^2``;
    - prismatic, a translation by ``q`` along ``z``: ``J = [[E, q z], [0, 1]]``,
      ``dJ/dq = [[0, z], [0, 0]]``, ``d2J/dq2 = 0``.
    """
    z = joint.axis
    J, dJ, ddJ = np.eye(4), np.zeros((4, 4)), np.zeros((4, 4))
    if joint.type is JointType.REVOLUTE:
        K = skew(z)
        J[:3, :3] = E + np.sin(q) * K + (1.0 - np.cos(q)) * K @ K
        dJ[:3, :3] = np.cos(q) * K + np.sin(q) * K @ K
        ddJ[:3, :3] = -np.sin(q) * K + np.cos(q) * K @ K
    else:
        J[:3, 3] = q * z
        dJ[:3, 3] = z
    return J, dJ, ddJ


@dataclass(frozen=True)
class LinkMotion:
    """
    The motion of link ``i``'s frame in the base frame.

    ``T`` (4x4) and its time derivatives ``Td``, ``Tdd``; the link's angular velocity ``omega``
    and angular acceleration ``epsilon`` (base axes).
    """

    T: FloatArray
    Td: FloatArray
    Tdd: FloatArray
    omega: FloatArray
    epsilon: FloatArray


def forward_pass(
    robot: Robot, q: FloatArray, qd: FloatArray, qdd: FloatArray
) -> tuple[LinkMotion, ...]:
    """
    Compute every link frame by the matrix method, base to gripper.

    From ``T_0 = E`` (the base is fixed):

        T_i   = T_{i-1} O_i J_i,                   Jd_i  = qd_i dJ_i/dq_i,
        Td_i  = Td_{i-1} O_i J_i + T_{i-1} O_i Jd_i,
        Tdd_i = Tdd_{i-1} O_i J_i + 2 Td_{i-1} O_i Jd_i + T_{i-1} O_i Jdd_i,
        Jdd_i = qdd_i dJ_i/dq_i + qd_i^2 d2J_i/dq_i2      (product and chain rules),
        [omega_i]x = Rd_i R_i^T,    [epsilon_i]x = skew(Rdd_i R_i^T)

    (``d/dt (Rd R^T) = Rdd R^T + Rd Rd^T`` and ``Rd Rd^T`` is symmetric).
    """
    T, Td, Tdd = np.eye(4), np.zeros((4, 4)), np.zeros((4, 4))  # T_0 = E, at rest
    links = []
    for joint, q_i, qd_i, qdd_i in zip(robot.joints, q, qd, qdd):
        O_i = joint.origin  # the joint's placement in frame i-1
        J, dJ, ddJ = joint_motion(joint, float(q_i))  # J_i, dJ_i/dq_i, d2J_i/dq_i2
        Jd = qd_i * dJ  # Jd_i = qd_i dJ/dq
        Jdd = qdd_i * dJ + qd_i**2 * ddJ  # Jdd_i = qdd_i dJ/dq + qd_i^2 d2J/dq2
        T, Td, Tdd = (
            T @ O_i @ J,  # T_i = T_{i-1} O_i J_i
            Td @ O_i @ J + T @ O_i @ Jd,  # Td_i = Td_{i-1} O_i J_i + T_{i-1} O_i Jd_i
            Tdd @ O_i @ J + 2.0 * Td @ O_i @ Jd + T @ O_i @ Jdd,  # Tdd_i, product rule twice
        )
        R, Rd, Rdd = T[:3, :3], Td[:3, :3], Tdd[:3, :3]
        omega = vee(Rd @ R.T)  # [omega_i]x = Rd_i R_i^T
        epsilon = vee(Rdd @ R.T)  # [epsilon_i]x = skew(Rdd_i R_i^T)
        links.append(LinkMotion(T, Td, Tdd, omega, epsilon))
    return tuple(links)


def link_bodies(robot: Robot, payload: RigidBody | None = None) -> list[RigidBody]:
    """
    Each link's body in its link frame, the payload lumped into the last link.

    The payload (gripper frame ``G = [[R_G, g], [0, 1]]`` in the last link frame) moves into the
    last link frame, ``c_p = R_G c + g``, ``I_p = R_G I R_G^T``; then the two bodies are one:
    ``m = m_n + m_p``, ``c = (m_n c_n + m_p c_p) / m``,
    ``I = sum_k I_k + m_k (|d_k|^2 E - d_k d_k^T)``, ``d_k = c_k - c`` (parallel axes).
    ``payload`` overrides ``robot.payload``.
    """
    payload = robot.payload if payload is None else payload
    bodies = [joint.link.body for joint in robot.joints]
    if payload.mass == 0.0 and not payload.inertia.any():
        return bodies
    R_G, g = robot.gripper.origin[:3, :3], robot.gripper.origin[:3, 3]
    link = bodies[-1]
    carried = RigidBody(payload.mass, R_G @ payload.com + g, R_G @ payload.inertia @ R_G.T)
    mass = link.mass + carried.mass  # m = m_n + m_p
    com = (link.mass * link.com + carried.mass * carried.com) / mass if mass else np.zeros(3)
    inertia = np.zeros((3, 3))
    for part in (link, carried):
        d = part.com - com  # d_k = c_k - c
        inertia += part.inertia + part.mass * (d @ d * E - np.outer(d, d))  # parallel axes
    bodies[-1] = RigidBody(mass, com, inertia)
    return bodies


def backward_pass(
    robot: Robot, links: Sequence[LinkMotion], payload: RigidBody | None = None
) -> tuple[FloatArray, FloatArray]:
    """
    Solve the six equations of every link, from the gripper back to the base.

    By d'Alembert, with the inertia forces added the chain is in equilibrium:

        a_S,i = Tdd_i [c_i; 1],   S_i = T_i [c_i; 1],   I_S,i = R_i I_i R_i^T,
        F_in,i = -m_i a_S,i,      M_in,i = -(I_S,i eps_i + omega_i x I_S,i omega_i),
        F_i = F_{i+1} - m_i g - F_in,i,
        M_i = M_{i+1} + (O_{i+1} - O_i) x F_{i+1} - (S_i - O_i) x (m_i g + F_in,i) - M_in,i,

    with ``F_{n+1} = M_{n+1} = 0``: link ``i`` is in equilibrium under ``F_i``, ``M_i`` from link
    ``i-1``, ``-F_{i+1}``, ``-M_{i+1}`` from link ``i+1`` at ``O_{i+1}``, its weight and its
    inertia force at ``S_i``, and its inertia moment. The paper writes ``M_in = -I_S eps``; for
    spatial motion the gyroscopic term ``omega x I_S omega`` belongs too. Returns ``F``, ``M``,
    ``(n, 3)`` each, base axes, moments about ``O_i``.
    """
    bodies = link_bodies(robot, payload)
    g = robot.gravity
    force, moment = np.zeros((robot.dof, 3)), np.zeros((robot.dof, 3))
    F_next, M_next, O_next = np.zeros(3), np.zeros(3), np.zeros(3)  # F_{n+1} = M_{n+1} = 0
    for i in reversed(range(robot.dof)):
        link, m, c, I_i = links[i], bodies[i].mass, bodies[i].com, bodies[i].inertia
        R, O_i = link.T[:3, :3], link.T[:3, 3]  # R_i, O_i
        S = R @ c + O_i  # S_i = T_i [c_i; 1]
        a_S = link.Tdd[:3, :3] @ c + link.Tdd[:3, 3]  # a_S,i = Tdd_i [c_i; 1]
        I_S = R @ I_i @ R.T  # I_S,i = R_i I_i R_i^T, about S_i, base axes
        w, eps = link.omega, link.epsilon
        F_in = -m * a_S  # F_in,i = -m_i a_S,i
        M_in = -(I_S @ eps + np.cross(w, I_S @ w))  # M_in,i = -(I_S eps + w x I_S w)
        F = F_next - m * g - F_in  # F_i = F_{i+1} - m_i g - F_in,i
        M = (
            M_next  # M_i = M_{i+1}
            + np.cross(O_next - O_i, F_next)  # + (O_{i+1} - O_i) x F_{i+1}
            - np.cross(S - O_i, m * g + F_in)  # - (S_i - O_i) x (m_i g + F_in,i)
            - M_in  # - M_in,i
        )
        force[i], moment[i] = F, M
        F_next, M_next, O_next = F, M, O_i
    return force, moment


@dataclass(frozen=True)
class ReferenceOutputs:
    """
    Everything the package computes for one sample.

    The fields are named as the fast paths'
    (:class:`~manip_kinematics.method.kinematics.GripperMotion`,
    :class:`~manip_kinematics.method.kinetostatics.Reactions`), without their leading sample axis.
    ``links``: every link's :class:`LinkMotion`. ``pose``: ``T_M`` (4x4). ``velocity``,
    ``acceleration`` (classical ``d2r_M/dt2``) of M; ``omega``, ``epsilon`` of the gripper; base
    axes, ``*_local`` in gripper axes, ``(3,)`` each. ``force``, ``moment``: ``(n, 3)``, on link
    ``i`` by link ``i-1``, about ``O_i``, base axes; ``*_local`` in link ``i`` axes. ``effort``:
    ``(n,)``, ``M_i . z_i`` (revolute, N m) or ``F_i . z_i`` (prismatic, N).
    """

    links: tuple[LinkMotion, ...]
    pose: FloatArray
    velocity: FloatArray
    acceleration: FloatArray
    omega: FloatArray
    epsilon: FloatArray
    velocity_local: FloatArray
    acceleration_local: FloatArray
    omega_local: FloatArray
    epsilon_local: FloatArray
    force: FloatArray
    moment: FloatArray
    force_local: FloatArray
    moment_local: FloatArray
    effort: FloatArray


def _joint_vector(robot: Robot, name: str, value: npt.ArrayLike) -> FloatArray:
    vector = np.asarray(value, dtype=np.float64)
    if vector.shape != (robot.dof,):
        raise ValueError(f'{name}: expected shape ({robot.dof},), got {vector.shape}')
    return vector


def compute(
    robot: Robot,
    q: npt.ArrayLike,
    qd: npt.ArrayLike,
    qdd: npt.ArrayLike,
    payload: RigidBody | None = None,
) -> ReferenceOutputs:
    """
    Compute the gripper motion, joint reactions and efforts of one sample.

    ``q``, ``qd``, ``qdd``: ``(n,)``, rad or m and their rates. The forward, then the backward
    pass:

        T_M = T_n G,   v_M = Td_n [g; 1],   a_M = Tdd_n [g; 1],   omega_M = omega_n,
        x_local = R_M^T x (gripper axes);   F_i, M_i (backward pass), x_local = R_i^T x (link
        axes);   effort_i = M_i . z_i (revolute) or F_i . z_i (prismatic),  z_i = R_i z.

    ``G = [[R_G, g], [0, 1]]`` is the gripper frame in the last link frame; ``payload``
    overrides ``robot.payload``.

    >>> from manip_kinematics.model.description import load_description
    >>> arm = load_description("angular_3dof")
    >>> out = compute(arm, [0.0, np.pi / 2, 0.0], [0.0, 0.0, 0.0], [0.0, 0.0, 0.0])
    >>> print(np.round(out.effort, 3))  # elbow: -g (3 * 0.15 + 1 * 0.33)
    [  0.    -31.185  -7.649]
    """
    q, qd, qdd = (_joint_vector(robot, n, v) for n, v in (('q', q), ('qd', qd), ('qdd', qdd)))
    links = forward_pass(robot, q, qd, qdd)

    G, last = robot.gripper.origin, links[-1]
    pose = last.T @ G  # T_M = T_n G
    velocity = (last.Td @ G)[:3, 3]  # v_M = Td_n [g; 1]
    acceleration = (last.Tdd @ G)[:3, 3]  # a_M = Tdd_n [g; 1] = d2r_M/dt2
    R_M = pose[:3, :3]

    force, moment = backward_pass(robot, links, payload)
    force_local, moment_local = np.zeros_like(force), np.zeros_like(moment)
    effort = np.zeros(robot.dof)
    for i, (joint, link) in enumerate(zip(robot.joints, links)):
        R = link.T[:3, :3]
        force_local[i], moment_local[i] = R.T @ force[i], R.T @ moment[i]  # link i axes
        z = R @ joint.axis  # z_i, joint i's axis in base axes
        effort[i] = moment[i] @ z if joint.type is JointType.REVOLUTE else force[i] @ z

    return ReferenceOutputs(
        links=links,
        pose=pose,
        velocity=velocity,
        acceleration=acceleration,
        omega=last.omega,  # the gripper is fixed in the last link
        epsilon=last.epsilon,
        velocity_local=R_M.T @ velocity,  # x_local = R_M^T x
        acceleration_local=R_M.T @ acceleration,
        omega_local=R_M.T @ last.omega,
        epsilon_local=R_M.T @ last.epsilon,
        force=force,
        moment=moment,
        force_local=force_local,
        moment_local=moment_local,
        effort=effort,
    )
