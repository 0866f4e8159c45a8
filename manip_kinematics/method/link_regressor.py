"""
The links' inertial parameters and the joint-effort regressor linear in them.

Link ``i``'s 10 inertial parameters about its frame origin ``O_i``, in link axes, are

    pi_i = (m, m c_x, m c_y, m c_z, I_xx, I_yy, I_zz, I_xy, I_xz, I_yz)     (PARAMETER_NAMES)

with ``I = I_O = I_C + m (c^T c E - c c^T)`` (``I_C`` about the link's COM ``c``), as the payload's
about M (:mod:`manip_kinematics.method.payload_regressor`). The wrench the joints must exert on
link ``i`` (force, moment about ``O_i``, link axes) is ``[F_i; N_i] = Y(a_i - g, omega_i, eps_i)
pi_i`` with the link origin's acceleration ``a_i`` and the link's ``omega_i``, ``eps_i``, all in
link axes (:func:`~manip_kinematics.method.payload_regressor.payload_regressor`). Joint ``j``
carries that of every link after it, along its axis ``z_j`` through ``O_j``:

    tau_j = sum_{i >= j} J_ij^T Y_i pi_i,     J_ij = [z_j x (p_i - p_j); z_j]   (revolute)
                                              J_ij = [z_j; 0]                   (prismatic)

(``J_ij`` in link ``i`` axes), so ``tau = W(q, qd, qdd) pi`` with ``W`` ``(n, 10 n)``, the
standard regressor of Gautier and Khalil (the Newton-Euler model linear in the inertial
parameters). The payload is not in ``pi``: its efforts are added as
:func:`~manip_kinematics.method.payload_regressor.effort_rows` gives them.

>>> from manip_kinematics.model.description import load_description
>>> robot = load_description('angular_3dof')
>>> link_regressor(robot, np.zeros(3), np.zeros(3), np.zeros(3)).shape
(1, 3, 30)
"""

from __future__ import annotations

from manip_kinematics.arrays import FloatArray
from manip_kinematics.method.kinematics import chain_motion
from manip_kinematics.method.payload_regressor import (
    PARAMETER_NAMES,
    PARAMETERS,
    payload_body,
    payload_parameters,
    payload_regressor,
)
from manip_kinematics.model.description import JointType, RigidBody, Robot
import numpy as np
import numpy.typing as npt

__all__ = ['link_body', 'link_parameter_names', 'link_parameters', 'link_regressor']


def link_parameter_names(robot: Robot) -> tuple[str, ...]:
    """Return the names of ``pi`` (``'upper_arm_link.m*cx'``, ...), 10 per link."""
    return tuple(f'{joint.link.name}.{name}' for joint in robot.joints for name in PARAMETER_NAMES)


def link_parameters(robot: Robot) -> FloatArray:
    """Return ``pi`` ``(10 n)`` of the description's links (module doc)."""
    return np.concatenate([payload_parameters(joint.link.body) for joint in robot.joints])


def link_body(parameters: FloatArray) -> RigidBody:
    """Return the body (mass, COM, inertia about the COM) of one link's ``pi_i`` (``m > 0``)."""
    return payload_body(parameters)


def link_regressor(
    robot: Robot, q: npt.ArrayLike, qd: npt.ArrayLike, qdd: npt.ArrayLike
) -> FloatArray:
    """
    Return ``W`` ``(N, n, 10 n)`` with ``tau_links = W pi`` (module doc).

    The link motion from :func:`~manip_kinematics.method.kinematics.chain_motion` (base axes),
    turned into link axes: ``a_i - g``, ``omega_i``, ``eps_i``; ``z_j`` and the levers
    ``p_i - p_j`` likewise.
    """
    motion = chain_motion(robot, q, qd, qdd)
    rotation = motion.T[..., :3, :3]  # R_i (N, n, 3, 3)
    position = motion.T[..., :3, 3]  # p_i
    gravity = np.asarray(robot.gravity, dtype=np.float64)
    wrench = payload_regressor(
        _to_link(rotation, motion.Tdd[..., :3, 3] - gravity),
        _to_link(rotation, motion.omega),
        _to_link(rotation, motion.epsilon),
    )  # Y_i (N, n, 6, 10)
    axes = np.array([joint.axis for joint in robot.joints], dtype=np.float64)
    z = np.einsum('snab,nb->sna', rotation, axes)  # z_j = R_j a_j, base axes
    n = robot.dof
    out = np.zeros(position.shape[:1] + (n, PARAMETERS * n))
    for i in range(n):
        for j in range(i + 1):
            axis = _to_link(rotation[:, i], z[:, j])  # z_j in link i axes
            if robot.joints[j].type is JointType.PRISMATIC:
                column = np.concatenate([axis, np.zeros_like(axis)], axis=-1)
            else:
                lever = _to_link(rotation[:, i], position[:, i] - position[:, j])
                column = np.concatenate([np.cross(axis, lever), axis], axis=-1)
            out[:, j, PARAMETERS * i:PARAMETERS * (i + 1)] = np.einsum(
                'sa,sap->sp', column, wrench[:, i])  # J_ij^T Y_i
    return out


def _to_link(rotation: FloatArray, vectors: FloatArray) -> FloatArray:
    """Return ``R^T v`` for stacks of rotations ``(..., 3, 3)`` and vectors ``(..., 3)``."""
    turned: FloatArray = np.einsum('...ji,...j->...i', rotation, vectors)
    return turned
