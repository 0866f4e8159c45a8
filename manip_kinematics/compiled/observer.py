"""
The momentum observer in the compiled kernel (``observer.c``), one sample per call.

:class:`CompiledMomentumObserver` is :class:`~manip_kinematics.method.observer.MomentumObserver`
(the reference it is held to, test/compiled/test_compiled_observer.py): the same terms
``p = (M + diag(I_a)) qd`` (the drives' armature in the momentum), ``C^T qd`` and ``g``
(:func:`~manip_kinematics.method.dynamics.momentum_terms`), here by one
backward pass over the link frames of a :class:`~manip_kinematics.compiled.kernel.Kernel`
instead of the Jacobians' matrices, the same discrete update, restarts and stops:

    beta_k = tau_k + (C^T qd)_k - g_k,
    e_k    = p_k - p_0 - s_{k-1} - dt (beta_{k-1} + beta_k) / 2,
    r_k    = K_O e_k / (1 + K_O dt),
    s_k    = s_{k-1} + dt (beta_{k-1} + beta_k) / 2 + dt r_k.

It also carries the drive model (:meth:`CompiledMomentumObserver.set_drive`: a measured effort to
``tau`` as :class:`~manip_kinematics.stream.external_loads.ExternalLoads` does, less friction
and offset: the armature is the one given at construction, in ``p``) and the contact detector's
hysteresis
(:class:`~manip_kinematics.method.observer.ContactDetector`, :meth:`set_thresholds`,
:meth:`detect`), so that one C call per sample does all of it.

Example (the docstring example of :mod:`~manip_kinematics.method.observer`)::

    >>> observer = CompiledMomentumObserver(load_description('ur5e'), ObserverConfig((50.0,) * 6))
    >>> q = np.array([0.0, -1.2, 1.0, -1.4, -1.6, 0.0]); rest = np.zeros(6)
    >>> g = observer.terms(q, rest).gravity[0]
    >>> observer.push(0, q, rest, g).external_torque
    array([0., 0., 0., 0., 0., 0.])
    >>> observer.push(2_000_000, q, rest, g + 1.0).external_torque
    array([-0.04545455, ...])
"""

from __future__ import annotations

from collections.abc import Sequence

from manip_kinematics.compiled import kernel as compiled
from manip_kinematics.compiled.kernel import Kernel, KernelUnavailable
from manip_kinematics.method.drive import DriveModel
from manip_kinematics.method.dynamics import DynamicsModel, MomentumTerms
from manip_kinematics.method.observer import (
    armature_problems,
    armature_row,
    BoolArray,
    ContactSample,
    ContactThresholds,
    ObserverConfig,
    ObserverSample,
    RESTART_CAUSES,
)
from manip_kinematics.model.description import EffortMeaning, RigidBody, Robot
from manip_kinematics.timestamps import NS_PER_S
import numpy as np
import numpy.typing as npt

MEANING_CODES = {EffortMeaning.TORQUE: 0, EffortMeaning.CURRENT: 1,
                 EffortMeaning.GRAVITY_COMPENSATED: 2, EffortMeaning.NONE: 3}
"""The ``MEANING_*`` of ``observer.c`` for each effort meaning."""


def _row(values: npt.ArrayLike) -> npt.NDArray[np.float64]:
    return np.ascontiguousarray(values, dtype=np.float64).reshape(-1)


class CompiledMomentumObserver:
    """
    :class:`~manip_kinematics.method.observer.MomentumObserver` in C (module doc).

    ``robot``, ``payload`` (lumped into the last link, as the numpy model): the arm; ``config``
    checked as the numpy observer does (``ValueError`` naming ``observer.gain[i]``...);
    ``armature``: the drives' ``I_a`` ``(n,)`` in the momentum (``None``: 0). Raises
    :class:`~manip_kinematics.compiled.kernel.KernelUnavailable` when the extension is not built.
    :attr:`restarts` and :attr:`stopped` count as the numpy observer's do.
    """

    def __init__(self, robot: Robot, config: ObserverConfig,
                 payload: RigidBody | None = None,
                 armature: npt.ArrayLike | None = None) -> None:
        problems = config.problems(robot.dof) + armature_problems(armature, robot.dof)
        if problems:
            raise ValueError('invalid observer parameters: ' + '; '.join(map(str, problems)))
        extension = compiled.extension()
        if extension is None:
            raise KernelUnavailable(compiled.BUILD_PROBLEM)
        self.robot = robot
        self.model = DynamicsModel.build(robot, payload)
        self.config = config
        self.kernel = Kernel(robot, payload)
        self._armature = armature_row(armature, robot.dof)
        self._native = extension.MomentumObserver(
            self.kernel.native, _row(config.gain), _row(self._armature),
            int(round(config.reset_gap * NS_PER_S)), RESTART_CAUSES)
        dof = robot.dof
        self._residual = np.zeros(dof)
        self._running = np.zeros(dof, dtype=bool)
        self._exceeding = np.zeros(dof, dtype=bool)
        self.thresholds: ContactThresholds | None = None

    @property
    def native(self) -> object:
        """Return the compiled ``MomentumObserver`` (what a fast path would call)."""
        return self._native

    @property
    def gain(self) -> npt.NDArray[np.float64]:
        """``K_O`` per joint, 1/s (a copy)."""
        return np.array(self.config.gain, dtype=np.float64)

    @property
    def armature(self) -> npt.NDArray[np.float64]:
        """``I_a`` per joint, in the momentum (a copy)."""
        return self._armature.copy()

    def set_gain(self, gain: Sequence[float]) -> None:
        """Change ``K_O`` at run time; ``ValueError`` naming ``observer.gain[i]`` if bad."""
        config = ObserverConfig(tuple(gain), self.config.reset_gap)
        problems = config.problems(self.robot.dof)
        if problems:
            raise ValueError('invalid observer parameters: ' + '; '.join(map(str, problems)))
        self._native.set_gain(_row(config.gain))
        self.config = config

    def set_drive(self, drives: DriveModel) -> None:
        """
        Turn efforts into ``tau`` by ``drives`` in :meth:`push_effort` (module doc).

        ``drives.armature`` must be the observer's (:attr:`armature`, one source), else
        ``ValueError`` naming ``drives.armature``.
        """
        if drives.dof != self.robot.dof:
            raise ValueError(f'drives: expected {self.robot.dof} joints, got {drives.dof}')
        if not np.array_equal(drives.armature, self._armature):
            raise ValueError(f'drives.armature: {drives.armature.tolist()} is not the '
                             f"observer's armature {self._armature.tolist()}")
        meaning = bytes(MEANING_CODES[m] for m in drives.meaning)
        self._native.set_drive(meaning, *(_row(a) for a in (
            drives.scale, drives.current_offset, drives.coulomb, drives.smoothing,
            drives.viscous, drives.offset)))

    def reset(self) -> None:
        """Restart the integral of every joint at the next sample (a changed robot, a seek)."""
        self._native.reset()

    @property
    def restarts(self) -> dict[str, int]:
        """Restarts of every joint per cause (``RESTART_CAUSES`` of the numpy observer)."""
        return dict(zip(RESTART_CAUSES, self._native.restarts))

    @property
    def stopped(self) -> npt.NDArray[np.int64]:
        """Per joint, the samples with a non-finite effort (or state)."""
        return np.array(self._native.stopped, dtype=np.int64)

    def terms(self, q: npt.ArrayLike, qd: npt.ArrayLike) -> MomentumTerms:
        """Return ``p = (M + diag(I_a)) qd``, ``C^T qd`` and ``g`` of one sample, ``(1, n)``."""
        out = np.zeros((3, self.robot.dof))
        self._native.terms(_row(q), _row(qd), out[0], out[1], out[2])
        return MomentumTerms(out[0:1], out[1:2], out[2:3])

    def push(self, stamp: int, q: npt.ArrayLike, qd: npt.ArrayLike,
             tau_joint: npt.ArrayLike) -> ObserverSample:
        """Feed one sample (``tau_joint`` after the drive model) and return ``r``."""
        cause = self._native.push(int(stamp), _row(q), _row(qd), _row(tau_joint))
        return self._answer(stamp, cause)

    def push_effort(self, stamp: int, q: npt.ArrayLike, qd: npt.ArrayLike,
                    effort: npt.ArrayLike) -> ObserverSample:
        """Feed one sample of measured ``effort`` (:meth:`set_drive`) and return ``r``."""
        cause = self._native.push_effort(int(stamp), _row(q), _row(qd), _row(effort))
        return self._answer(stamp, cause)

    def _answer(self, stamp: int, cause: str | None) -> ObserverSample:
        self._native.answer(self._residual, self._running)
        return ObserverSample(int(stamp), self._residual.copy(), self._running.copy(), cause)

    def set_thresholds(self, thresholds: ContactThresholds) -> None:
        """Detect contact with ``thresholds`` (``ValueError`` naming ``contact.high[i]``...)."""
        problems = thresholds.problems(self.robot.dof)
        if problems:
            raise ValueError('invalid contact thresholds: ' + '; '.join(map(str, problems)))
        self._native.set_thresholds(_row(thresholds.high), _row(thresholds.low))
        self.thresholds = thresholds

    def detect(self, stamp: int) -> ContactSample:
        """Return the detector's answer on the last sample pushed (:meth:`set_thresholds`)."""
        onset = bool(self._native.detect(self._exceeding))
        exceeding: BoolArray = self._exceeding.copy()
        return ContactSample(int(stamp), bool(exceeding.any()), exceeding, onset)

    @property
    def exceeding(self) -> BoolArray:
        """Return, per joint, whether it was in contact at the last :meth:`detect` (a copy)."""
        return np.frombuffer(self._native.exceeding, dtype=np.uint8).astype(bool)

    def clear_contact(self) -> None:
        """Leave contact on every joint (the observer restarted)."""
        self._native.clear_contact()

    @property
    def contacts(self) -> int:
        """Contact onsets so far."""
        return int(self._native.contacts)
