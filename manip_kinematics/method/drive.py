"""
The drive of each joint: what it must deliver beyond the rigid body, and what its effort means.

Per joint ``j`` (revolute: N m, rad; prismatic: N, m; the description's
:class:`~manip_kinematics.model.description.JointDrive`):

    f_j(qd)     = Fc_j tanh(qd_j / eps_j) + Fv_j qd_j                  friction
    tau_drive_j = tau_rb_j + f_j(qd) + I_a,j qdd_j + tau_0,j           the drive effort

``tau_rb`` is the paper's rigid-body effort (``M_i . z_i``, :mod:`.kinetostatics`), ``I_a`` the
rotor inertia reflected to the joint (armature, ``G^2 I_rotor``) and ``tau_0`` a constant effort
offset. The Coulomb term is smoothed below ``eps`` (``tanh``: 76 % of ``Fc`` at ``qd = eps``,
96 % at ``2 eps``; default ``eps`` 0.01 rad/s), so that it is continuous at rest, where the real
stiction is anywhere in ``[-Fc, Fc]``. The friction and the drive torque act between the same
two links (the joint's stator on link ``i-1``, its rotor and output on link ``i``), so the
reactions ``F_i``, ``M_i`` are those of the rigid body: only the effort along the axis changes.

What a JointState's ``effort`` is, joint by joint (:class:`~manip_kinematics.model.description.
EffortMeaning`), and the joint torque it gives (:meth:`DriveModel.joint_torque_from_effort`):

    torque                tau_j = e_j
    current               tau_j = sign_j k_t,j G_j (e_j - i0_j)
    gravity_compensated   tau_j = e_j + g_j(q)             (g: the model's gravity torque)
    none                  no torque (NaN)

The measured joint torque is then compared with ``tau_drive``: their difference is what the
environment adds, ``-J^T W_ext``. Every function takes ``(n,)`` or ``(N, n)`` arrays.

>>> from manip_kinematics.model.description import load_description
>>> drives = DriveModel.from_robot(load_description('angular_3dof'))
>>> drives.drive_effort(np.zeros(3), np.zeros(3), np.array([1.0, 2.0, 3.0]))
array([1., 2., 3.])
"""

from __future__ import annotations

from dataclasses import dataclass, replace

from manip_kinematics.arrays import FloatArray
from manip_kinematics.model.description import EffortMeaning, JointDrive, JointType, Robot
import numpy as np
import numpy.typing as npt

__all__ = ['DRIVE_PARAMETERS', 'DriveModel']

DRIVE_PARAMETERS = ('coulomb', 'viscous', 'offset', 'armature')
"""The drive terms linear in the effort, in the order of :meth:`DriveModel.regressor`'s columns."""


def _array(values: list[float]) -> FloatArray:
    array = np.array(values, dtype=np.float64)
    array.flags.writeable = False
    return array


@dataclass(frozen=True)
class DriveModel:
    """
    The drives of a chain as arrays of ``n`` (module doc), immutable.

    ``scale``: ``sign k_t G`` of each joint whose effort is a current (NaN where ``k_t`` is not
    known), 1 elsewhere; ``meaning``: each joint's :class:`EffortMeaning`.
    """

    joint_names: tuple[str, ...]
    prismatic: tuple[bool, ...]
    coulomb: FloatArray
    viscous: FloatArray
    smoothing: FloatArray
    offset: FloatArray
    armature: FloatArray
    meaning: tuple[EffortMeaning, ...]
    scale: FloatArray
    current_offset: FloatArray

    @staticmethod
    def from_robot(robot: Robot) -> DriveModel:
        """Return the drives of ``robot``'s joints, as its description gives them."""
        return DriveModel.from_drives(robot.joint_names, [j.drive for j in robot.joints],
                                      [j.type is JointType.PRISMATIC for j in robot.joints])

    @staticmethod
    def from_drives(names: tuple[str, ...], drives: list[JointDrive],
                    prismatic: list[bool]) -> DriveModel:
        """Return the model of the joints ``names`` with ``drives``."""
        def scale(d: JointDrive) -> float:
            if d.effort_meaning is not EffortMeaning.CURRENT:
                return 1.0
            if d.torque_constant is None:
                return float('nan')
            return d.sign * d.torque_constant * d.gear_ratio

        return DriveModel(
            tuple(names), tuple(prismatic),
            _array([d.coulomb for d in drives]), _array([d.viscous for d in drives]),
            _array([d.coulomb_smoothing for d in drives]), _array([d.offset for d in drives]),
            _array([d.armature for d in drives]), tuple(d.effort_meaning for d in drives),
            _array([scale(d) for d in drives]), _array([d.current_offset for d in drives]),
        )

    @property
    def dof(self) -> int:
        return len(self.joint_names)

    @property
    def rigid(self) -> bool:
        """Whether the drive effort is the rigid-body effort (no friction, armature, offset)."""
        return not any(np.any(a != 0.0) for a in
                       (self.coulomb, self.viscous, self.offset, self.armature))

    @property
    def reads_efforts(self) -> bool:
        """Whether any joint's effort means a torque (not ``none``)."""
        return any(m is not EffortMeaning.NONE for m in self.meaning)

    @property
    def needs_gravity(self) -> bool:
        """Whether a joint's effort is gravity-compensated (the conversion needs ``g(q)``)."""
        return EffortMeaning.GRAVITY_COMPENSATED in self.meaning

    def unknown_scales(self) -> list[str]:
        """Return the joints whose effort is a current of unknown torque constant."""
        return [name for name, s in zip(self.joint_names, self.scale) if not np.isfinite(s)]

    def with_meaning(self, meaning: EffortMeaning | None) -> DriveModel:
        """
        Return the model with every joint's effort meaning ``meaning`` (``None``: unchanged).

        As the node parameter ``effort_meaning`` and the tools' ``--effort-meaning`` override the
        description; a current keeps each joint's ``sign k_t G`` from the description (NaN where
        it gives none: :meth:`unknown_scales`).
        """
        if meaning is None:
            return self
        scale = []
        for m, s in zip(self.meaning, self.scale):
            if meaning is EffortMeaning.CURRENT:
                scale.append(s if m is EffortMeaning.CURRENT else float('nan'))
            else:
                scale.append(1.0)
        return replace(self, meaning=(meaning,) * self.dof, scale=_array(scale))

    def with_values(self, **arrays: npt.ArrayLike) -> DriveModel:
        """Return the model with the arrays named (``coulomb=...``, ``scale=...``) replaced."""
        values: dict[str, object] = {
            k: _array(list(np.asarray(v, dtype=float).reshape(self.dof)))
            for k, v in arrays.items()}
        return replace(self, **values)  # type: ignore[arg-type]

    # --- the drive effort ------------------------------------------------------------------

    def friction(self, qd: npt.ArrayLike) -> FloatArray:
        """Return ``f(qd) = Fc tanh(qd / eps) + Fv qd`` (N m or N)."""
        speed = np.asarray(qd, dtype=np.float64)
        friction: FloatArray = self.coulomb * np.tanh(speed / self.smoothing) + (
            self.viscous * speed)
        return friction

    def drive_effort(self, qd: npt.ArrayLike, qdd: npt.ArrayLike,
                     tau_rb: npt.ArrayLike) -> FloatArray:
        """
        Return what the drive must deliver, ``tau_rb + f(qd) + I_a qdd + tau_0``.

        ``tau_rb``: the rigid-body effort of the same samples (``Reactions.effort``).
        """
        qdd = np.asarray(qdd, dtype=np.float64)
        tau: FloatArray = (np.asarray(tau_rb, dtype=np.float64) + self.friction(qd)
                           + self.armature * qdd + self.offset)
        return tau

    def regressor(self, qd: npt.ArrayLike, qdd: npt.ArrayLike) -> FloatArray:
        """
        Return ``Y`` ``(N, n, 4)``: ``tau_drive - tau_rb = Y [Fc, Fv, tau_0, I_a]`` per joint.

        Columns ``tanh(qd / eps), qd, 1, qdd`` (:data:`DRIVE_PARAMETERS`), ``eps`` held.
        """
        qd = np.atleast_2d(np.asarray(qd, dtype=np.float64))
        qdd = np.atleast_2d(np.asarray(qdd, dtype=np.float64))
        columns: FloatArray = np.stack(
            [np.tanh(qd / self.smoothing), qd, np.ones_like(qd), qdd], axis=-1)
        return columns

    # --- what the effort means -------------------------------------------------------------

    def joint_torque_from_effort(self, effort: npt.ArrayLike,
                                 gravity: npt.ArrayLike | None = None) -> FloatArray:
        """
        Return the joint torque (N m, or N) a reported ``effort`` stands for (module doc).

        ``gravity``: the model's gravity torque ``g(q)`` of the same samples, needed when a
        joint's effort is gravity-compensated. NaN for the joints whose effort means ``none``
        and for currents of unknown torque constant.
        """
        effort = np.asarray(effort, dtype=np.float64)
        tau = np.array(effort, dtype=np.float64)
        for j, meaning in enumerate(self.meaning):
            if meaning is EffortMeaning.CURRENT:
                tau[..., j] = self.scale[j] * (effort[..., j] - self.current_offset[j])
            elif meaning is EffortMeaning.GRAVITY_COMPENSATED:
                if gravity is None:
                    raise ValueError('gravity: the gravity torque is needed for '
                                     f'{self.joint_names[j]} (effort_meaning '
                                     'gravity_compensated)')
                tau[..., j] = effort[..., j] + np.asarray(gravity, dtype=np.float64)[..., j]
            elif meaning is EffortMeaning.NONE:
                tau[..., j] = np.nan
        return tau

    def units(self, j: int) -> tuple[str, str, str]:
        """Return joint ``j``'s units of effort, viscous friction and armature."""
        if self.prismatic[j]:
            return 'N', 'N s/m', 'kg'
        return 'N m', 'N m s/rad', 'kg m^2'
