"""
Homogeneous transforms: URDF roll-pitch-yaw, ``[[R, p], [0, 1]]`` and the standard DH transform.

The description's loaders (:mod:`manip_kinematics.model.description`,
:mod:`manip_kinematics.model.urdf`) place joints and the gripper with them; the names are
re-exported by
:mod:`manip_kinematics.model.description`.
"""

from __future__ import annotations

from collections.abc import Sequence
import math

from manip_kinematics.arrays import FloatArray
import numpy as np


def rpy_matrix(rpy: Sequence[float] | FloatArray) -> FloatArray:
    """URDF fixed-axis roll-pitch-yaw: ``R = Rz(yaw) Ry(pitch) Rx(roll)``."""
    r, p, y = rpy
    cr, sr, cp, sp = math.cos(r), math.sin(r), math.cos(p), math.sin(p)
    cy, sy = math.cos(y), math.sin(y)
    return np.array(
        [
            [cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
            [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
            [-sp, cp * sr, cp * cr],
        ]
    )


def transform(
    rotation: FloatArray | None = None, translation: Sequence[float] | FloatArray | None = None
) -> FloatArray:
    """Return the 4x4 homogeneous matrix ``[[R, p], [0, 1]]``."""
    t = np.eye(4)
    if rotation is not None:
        t[:3, :3] = rotation
    if translation is not None:
        t[:3, 3] = translation
    return t


def dh_transform(a: float, alpha: float, d: float, theta: float) -> FloatArray:
    """Return the standard DH transform ``Rz(theta) Tz(d) Tx(a) Rx(alpha)``."""
    ct, st, ca, sa = math.cos(theta), math.sin(theta), math.cos(alpha), math.sin(alpha)
    return np.array(
        [
            [ct, -st * ca, st * sa, a * ct],
            [st, ct * ca, -ct * sa, a * st],
            [0.0, sa, ca, d],
            [0.0, 0.0, 0.0, 1.0],
        ]
    )
