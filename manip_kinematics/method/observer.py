"""
External joint torques by the generalized momentum observer, and collision detection.

The observer (De Luca and Mattone 2003/2005; Haddadin, De Luca and Albu-Schaeffer 2017) needs
positions, velocities and efforts only, never accelerations. With the terms of
:mod:`~manip_kinematics.method.dynamics` (``M qdd + C qd + g = tau + tau_ext``), the generalized
momentum ``p = M(q) qd`` changes as ``pd = tau + tau_ext + C^T qd - g``, so the residual

    r(t) = K_O ( p(t) - p(0) - int_0^t (tau + C^T qd - g + r) ds )

obeys ``rd = K_O (tau_ext - r)``: each joint's ``r`` is ``tau_ext`` seen through a first-order
filter of gain ``K_O`` (1/s, time constant ``1 / K_O``). ``tau`` is the measured effort after the
drive model's friction and offset have been subtracted: the caller passes it as ``tau_joint``.

**Armature.** A drive's rotor, reflected to its joint, adds ``I_a,j qdd_j`` to the effort
(:mod:`~manip_kinematics.method.drive`): a constant diagonal inertia, so it goes into the
momentum instead of being subtracted with a ``qdd`` the observer does not have,

    p = (M(q) + diag(I_a)) qd,

with ``C^T qd`` and ``g`` unchanged (``d/dt diag(I_a) = 0``). ``armature``: ``I_a`` per joint
(kg m^2, or kg for a prismatic joint), the drive model's (0 without one).

**Discrete form.** Between samples ``k-1`` and ``k`` (``dt = t_k - t_{k-1}``, from the stamps), the
known terms ``beta = tau + C^T qd - g`` are integrated by the trapezoid and the feedback ``r`` by
the backward Euler rule, so that the update is stable for every gain and step:

    beta_k = tau_k + (C^T qd)_k - g_k,
    e_k    = p_k - p_0 - s_{k-1} - dt (beta_{k-1} + beta_k) / 2,
    r_k    = K_O e_k / (1 + K_O dt),
    s_k    = s_{k-1} + dt (beta_{k-1} + beta_k) / 2 + dt r_k.

(``s`` is the integral, per joint; ``K_O`` is diagonal, so each joint's row is its own filter.)

**Restarts.** The integral starts again (``p_0 = p_k``, ``s = 0``, ``r = 0``) on the first sample,
on :meth:`MomentumObserver.reset`, when a stamp goes backwards or jumps by more than
``reset_gap`` (the stream resets), and after a non-finite ``q`` or ``qd`` (``M(q)`` couples every
joint, so every joint restarts). A non-finite effort on joint ``j`` stops that joint only: its
integral is not fed the bad sample, it reports ``r_j = 0`` and ``running_j = False``, and it
restarts at its next finite effort; each such sample is counted per joint.

**Wrench.** ``tau_ext = J^T W_ext`` for a wrench on the gripper (:mod:`~manip_kinematics.method.
external`), so the wrench follows from ``r`` by the same damped least squares as the residual
estimator, whose residual ``tau_meas - tau_model`` is ``-tau_ext``
(:func:`external_wrench_from_torques`).

**Collision detection** (:class:`ContactDetector`): joint ``j`` is in contact from the sample where
``|r_j| > high_j`` until the sample where ``|r_j| < low_j`` (hysteresis, ``low <= high``); the arm
is in contact while any joint is. Thresholds are set by hand or from the residuals of free motion
(:meth:`ContactThresholds.from_free_motion`: ``high = factor * rms(r)``).

Example (one sample at rest, then 2 ms later the same state with 1 N m more effort than gravity
needs on every joint, as if the arm were being held)::

    >>> model = DynamicsModel.build(load_description('ur5e'))
    >>> observer = MomentumObserver(model, ObserverConfig(gain=(50.0,) * 6))
    >>> q = np.array([0.0, -1.2, 1.0, -1.4, -1.6, 0.0]); rest = np.zeros(6)
    >>> g = joint_space_dynamics(model, q, rest).gravity[0]
    >>> observer.push(0, q, rest, g).external_torque  # the first sample starts the integral
    array([0., 0., 0., 0., 0., 0.])
    >>> observer.push(2_000_000, q, rest, g + 1.0).external_torque  # -K dt/2 / (1 + K dt)
    array([-0.04545455, ...])
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
import math

from manip_kinematics.arrays import FloatArray
from manip_kinematics.errors import Problem
from manip_kinematics.method.dynamics import DynamicsModel, momentum_terms
from manip_kinematics.method.external import (
    chain_frames,
    estimate_external_wrench,
    gripper_jacobian,
    WrenchEstimate,
)
from manip_kinematics.timestamps import NS_PER_S
import numpy as np
import numpy.typing as npt

BoolArray = npt.NDArray[np.bool_]

MAX_GAIN = 1e4
"""Largest accepted observer gain ``K_O``, 1/s (a time constant of 0.1 ms, faster than any
JointState stream samples)."""

DEFAULT_GAIN = 50.0
"""Default ``K_O`` of every joint, 1/s (time constant 20 ms)."""

DEFAULT_RESET_GAP = 0.25
"""A gap between stamps longer than this (s) restarts the integral, as the stream's reset."""

BATCH_CHUNK = 2048
""":func:`observe` computes the dynamics this many samples at a time."""

RESTART_CAUSES = ('first_sample', 'reset', 'stamp_backwards', 'gap', 'non_finite_state')
"""Keys of :attr:`MomentumObserver.restarts`, one per cause of a restart of every joint."""

DEFAULT_THRESHOLD_FACTOR = 8.0
"""``high = factor * rms(r)`` of free motion (:meth:`ContactThresholds.from_free_motion`)."""

DEFAULT_RELEASE_RATIO = 0.5
"""``low = ratio * high`` (:meth:`ContactThresholds.from_free_motion`)."""


def _is_number(value: object) -> bool:
    return not isinstance(value, bool) and isinstance(value, (int, float))


@dataclass(frozen=True)
class ObserverConfig:
    """
    Parameters of :class:`MomentumObserver`.

    ``gain``: ``K_O`` per joint, 1/s, each in ``(0, MAX_GAIN]``; ``reset_gap``: s, a longer gap
    between stamps restarts the integral.
    """

    gain: Sequence[float]
    reset_gap: float = DEFAULT_RESET_GAP

    def problems(self, dof: int, prefix: str = 'observer.') -> list[Problem]:
        """Every invalid field, its key path the parameter's name (``observer.gain[2]``)."""
        found = []
        gains = list(self.gain)
        if len(gains) != dof:
            found.append(Problem(f'{prefix}gain', f'must have one value per joint ({dof}), '
                                                  f'got {len(gains)}'))
        for i, value in enumerate(gains):
            if not (_is_number(value) and math.isfinite(value) and 0.0 < value <= MAX_GAIN):
                found.append(Problem(f'{prefix}gain[{i}]', f'must be a number in (0, {MAX_GAIN:g}]'
                                                           f' 1/s, got {value!r}'))
        gap = self.reset_gap
        if not (_is_number(gap) and math.isfinite(gap) and gap > 0.0):
            found.append(Problem(f'{prefix}reset_gap', f'must be a finite number > 0 s, '
                                                       f'got {gap!r}'))
        return found


def armature_problems(armature: npt.ArrayLike | None, dof: int) -> list[Problem]:
    """Every invalid ``I_a`` of an observer's ``armature`` (``armature[1]``), ``[]`` for None."""
    if armature is None:
        return []
    values = np.asarray(armature, dtype=np.float64).reshape(-1)
    if values.shape != (dof,):
        return [Problem('armature', f'must have one value per joint ({dof}), got {values.size}')]
    return [Problem(f'armature[{i}]', f'must be a finite number >= 0, got {value!r}')
            for i, value in enumerate(values.tolist())
            if not (math.isfinite(value) and value >= 0.0)]


def armature_row(armature: npt.ArrayLike | None, dof: int) -> FloatArray:
    """Return ``I_a`` as a read-only ``(dof,)`` float64 row, zeros for ``None`` (checked)."""
    row = (np.zeros(dof) if armature is None
           else np.array(armature, dtype=np.float64).reshape(-1))
    row.flags.writeable = False
    return row


@dataclass(frozen=True)
class ObserverSample:
    """
    The observer's answer for one sample.

    ``stamp`` (ns); ``external_torque``: ``r ~ tau_ext`` ``(n,)``, N m or N, 0 where the joint is
    not running; ``running``: ``(n,)``, the joints whose integral ran up to this sample (False on a
    restart and on a non-finite effort); ``restart``: the cause (:data:`RESTART_CAUSES`) when every
    joint restarted at this sample, else None.
    """

    stamp: int
    external_torque: FloatArray
    running: BoolArray
    restart: str | None


@dataclass
class _ObserverState:
    """The integral of each joint: ``p_0``, ``s``, the last ``beta``; which joints run."""

    last_stamp: int | None = None
    start_momentum: FloatArray = field(default_factory=lambda: np.zeros(0))
    integral: FloatArray = field(default_factory=lambda: np.zeros(0))
    last_known: FloatArray = field(default_factory=lambda: np.zeros(0))
    started: BoolArray = field(default_factory=lambda: np.zeros(0, dtype=bool))


class MomentumObserver:
    """
    The generalized momentum observer of one robot (module doc), fed one sample at a time.

    ``model``: the robot's :class:`~manip_kinematics.method.dynamics.DynamicsModel`; ``config``:
    checked here, ``ValueError`` naming each bad parameter; ``armature``: the drives' ``I_a``
    ``(n,)`` (module doc; ``None``: 0). The observer owns its state; callers read
    :attr:`restarts` and :attr:`stopped` (per joint, samples with a non-finite effort).
    """

    def __init__(self, model: DynamicsModel, config: ObserverConfig,
                 armature: npt.ArrayLike | None = None) -> None:
        problems = config.problems(model.robot.dof)
        problems += armature_problems(armature, model.robot.dof)
        if problems:
            raise ValueError('invalid observer parameters: ' + '; '.join(map(str, problems)))
        self.model = model
        self.config = config
        self._gain = np.array(config.gain, dtype=np.float64)
        self._armature = armature_row(armature, model.robot.dof)
        self._reset_gap_ns = int(round(config.reset_gap * NS_PER_S))
        self._state = _ObserverState()
        self._pending: str = 'first_sample'
        self.restarts: dict[str, int] = dict.fromkeys(RESTART_CAUSES, 0)
        self.stopped = np.zeros(model.robot.dof, dtype=np.int64)

    @property
    def gain(self) -> FloatArray:
        """``K_O`` per joint, 1/s (a copy)."""
        return self._gain.copy()

    @property
    def armature(self) -> FloatArray:
        """``I_a`` per joint, in the momentum (module doc; a copy)."""
        return self._armature.copy()

    def set_gain(self, gain: Sequence[float]) -> None:
        """
        Change ``K_O`` at run time; ``ValueError`` naming ``observer.gain[i]`` if bad.

        The integral keeps running: ``r`` follows the new filter from the next sample.
        """
        config = ObserverConfig(tuple(gain), self.config.reset_gap)
        problems = config.problems(self.model.robot.dof)
        if problems:
            raise ValueError('invalid observer parameters: ' + '; '.join(map(str, problems)))
        self.config = config
        self._gain = np.array(config.gain, dtype=np.float64)

    def reset(self) -> None:
        """Restart the integral of every joint at the next sample (a changed robot, a seek)."""
        self._state = _ObserverState()
        self._pending = 'reset'

    def push(
        self, stamp: int, q: npt.ArrayLike, qd: npt.ArrayLike, tau_joint: npt.ArrayLike
    ) -> ObserverSample:
        """
        Feed one sample and return ``r`` (module doc).

        ``stamp``: int ns; ``q``, ``qd``, ``tau_joint`` ``(n,)``: positions, velocities and the
        measured efforts after any drive model.
        """
        q_row, qd_row, tau = (
            np.asarray(x, dtype=np.float64).reshape(-1) for x in (q, qd, tau_joint)
        )
        state_finite = bool(np.isfinite(q_row).all() and np.isfinite(qd_row).all())
        if state_finite:
            terms = momentum_terms(self.model, q_row, qd_row)
            # p = (M(q) + diag(I_a)) qd
            momentum = terms.momentum[0] + self._armature * qd_row
            known = terms.coriolis_transpose[0] - terms.gravity[0]
        else:
            momentum = known = np.zeros(self.model.robot.dof)
        return self.step(stamp, momentum, known + tau, state_finite)

    def step(
        self, stamp: int, momentum: FloatArray, known: FloatArray, state_finite: bool = True
    ) -> ObserverSample:
        """
        Advance by one sample given its ``p = (M + diag(I_a)) qd`` and ``beta = tau + C^T qd - g``.

        What :meth:`push` does after the dynamics; :func:`observe` computes those for a batch.
        A non-finite ``beta_j`` stops joint ``j`` (module doc); ``state_finite`` False stops all.
        """
        dof = self.model.robot.dof
        st = self._state
        cause: str | None = None
        if not state_finite:
            self._state = _ObserverState()
            self._pending = 'non_finite_state'
            self.stopped += 1
            return ObserverSample(stamp, np.zeros(dof), np.zeros(dof, dtype=bool), None)
        if st.last_stamp is None:
            cause = self._pending
        elif stamp < st.last_stamp:
            cause = 'stamp_backwards'
        elif stamp - st.last_stamp > self._reset_gap_ns:
            cause = 'gap'
        if cause is not None:
            self.restarts[cause] += 1
            st = self._state = _ObserverState(
                None, np.zeros(dof), np.zeros(dof), np.zeros(dof), np.zeros(dof, dtype=bool)
            )
        dt = 0.0 if st.last_stamp is None else (stamp - st.last_stamp) / NS_PER_S
        st.last_stamp = stamp
        finite = np.isfinite(known)
        self.stopped += ~finite
        running = st.started & finite
        # e_k = p_k - p_0 - s_{k-1} - dt (beta_{k-1} + beta_k) / 2
        trapezoid = 0.5 * dt * (st.last_known + np.where(finite, known, 0.0))
        step_integral = np.where(running, trapezoid, 0.0)
        error = momentum - st.start_momentum - st.integral - step_integral
        residual = np.where(running, self._gain * error / (1.0 + self._gain * dt), 0.0)
        st.integral = np.where(running, st.integral + step_integral + dt * residual, 0.0)
        # joints starting now (first finite effort after a restart or a stop): p_0 = p_k
        starting = finite & ~st.started
        st.start_momentum = np.where(starting, momentum, st.start_momentum)
        st.started = finite.copy()
        st.last_known = np.where(finite, known, 0.0)
        return ObserverSample(stamp, residual, running, cause)


@dataclass(frozen=True)
class ObserverTrace:
    """
    :func:`observe` of ``N`` samples.

    ``stamps`` ``(N,)`` int ns; ``external_torque`` ``(N, n)``; ``running`` ``(N, n)``;
    ``restarts``: per sample, the cause when every joint restarted, else None.
    """

    stamps: npt.NDArray[np.int64]
    external_torque: FloatArray
    running: BoolArray
    restarts: tuple[str | None, ...]


def observe(
    observer: MomentumObserver,
    stamps: npt.ArrayLike,
    q: npt.ArrayLike,
    qd: npt.ArrayLike,
    tau_joint: npt.ArrayLike,
) -> ObserverTrace:
    """
    Feed ``N`` samples to ``observer`` (a recording, offline) and return every answer.

    The dynamics of the batch are computed :data:`BATCH_CHUNK` samples at a time, then the
    recursion runs sample by sample (:meth:`MomentumObserver.step`), as :meth:`push` would.
    ``stamps`` ``(N,)`` int ns; ``q``, ``qd``, ``tau_joint`` ``(N, n)``.

    Example: ``observe(MomentumObserver(model, ObserverConfig((50.0,) * 6)), stamps, q, qd,
    effort).external_torque`` is ``(N, 6)``.
    """
    stamp_array = np.asarray(stamps, dtype=np.int64).reshape(-1)
    dof = observer.model.robot.dof
    q_all, qd_all, tau_all = (np.asarray(x, dtype=np.float64) for x in (q, qd, tau_joint))
    samples = stamp_array.shape[0]
    for name, array in (('q', q_all), ('qd', qd_all), ('tau_joint', tau_all)):
        if array.shape != (samples, dof):
            raise ValueError(f'{name}: expected shape ({samples}, {dof}), got {array.shape}')
    state_finite: BoolArray = np.logical_and(np.isfinite(q_all).all(axis=1),
                                             np.isfinite(qd_all).all(axis=1))
    q_safe = np.where(state_finite[:, None], q_all, 0.0)
    qd_safe = np.where(state_finite[:, None], qd_all, 0.0)
    external = np.zeros((samples, dof))
    running = np.zeros((samples, dof), dtype=bool)
    restarts: list[str | None] = []
    for start in range(0, samples, BATCH_CHUNK):
        part = slice(start, start + BATCH_CHUNK)
        terms = momentum_terms(observer.model, q_safe[part], qd_safe[part])
        # p = (M(q) + diag(I_a)) qd
        momentum = terms.momentum + observer.armature * qd_safe[part]
        known = tau_all[part] + terms.coriolis_transpose - terms.gravity
        for k in range(known.shape[0]):
            index = start + k
            answer = observer.step(int(stamp_array[index]), momentum[k], known[k],
                                   bool(state_finite[index]))
            external[index], running[index] = answer.external_torque, answer.running
            restarts.append(answer.restart)
    return ObserverTrace(stamp_array, external, running, tuple(restarts))


def external_wrench_from_torques(
    observer_model: DynamicsModel, q: npt.ArrayLike, external_torque: npt.ArrayLike
) -> WrenchEstimate:
    """
    Return the wrench on the gripper that explains ``tau_ext = J^T W_ext`` (gripper axes).

    The damped least squares of :func:`~manip_kinematics.method.external.estimate_external_wrench`
    with the effort residual ``tau_meas - tau_model = -tau_ext``; ``q``, ``external_torque``:
    ``(n,)`` or ``(N, n)``.
    """
    robot = observer_model.robot
    frames = chain_frames(robot, q)
    jacobian = gripper_jacobian(robot, frames, in_gripper_axes=True)
    torque = np.atleast_2d(np.asarray(external_torque, dtype=np.float64))
    return estimate_external_wrench(jacobian, -torque)


# --- collision detection -----------------------------------------------------------------------


@dataclass(frozen=True)
class ContactThresholds:
    """
    Per-joint thresholds of :class:`ContactDetector`, N m or N.

    ``high``: a joint enters contact when ``|r_j| > high_j``; ``low``: it leaves when
    ``|r_j| < low_j``; ``0 <= low_j <= high_j``, ``high_j > 0``, finite.
    """

    high: tuple[float, ...]
    low: tuple[float, ...]

    def problems(self, dof: int, prefix: str = 'contact.') -> list[Problem]:
        """Every invalid threshold, its key path the parameter's name (``contact.high[1]``)."""
        found = []
        for name, values in (('high', self.high), ('low', self.low)):
            if len(values) != dof:
                found.append(Problem(f'{prefix}{name}', f'must have one value per joint ({dof}),'
                                                        f' got {len(values)}'))
        for i, (high, low) in enumerate(zip(self.high, self.low)):
            if not (_is_number(high) and math.isfinite(high) and high > 0.0):
                found.append(Problem(f'{prefix}high[{i}]', f'must be a finite number > 0, '
                                                           f'got {high!r}'))
            elif not (_is_number(low) and math.isfinite(low) and 0.0 <= low <= high):
                found.append(Problem(f'{prefix}low[{i}]', f'must be a number in [0, high[{i}] = '
                                                          f'{high:g}], got {low!r}'))
        return found

    @staticmethod
    def from_free_motion(
        external_torque: npt.ArrayLike,
        factor: float = DEFAULT_THRESHOLD_FACTOR,
        release_ratio: float = DEFAULT_RELEASE_RATIO,
        floor: float = 0.0,
    ) -> ContactThresholds:
        """
        Set the thresholds from the residuals ``r`` ``(N, n)`` of free motion.

        ``high_j = max(factor * rms(r_j), floor)``, ``low_j = release_ratio * high_j``; samples
        where a joint was not running should be left out by the caller (they are 0).

        Example: residuals of rms 0.1 N m give ``high = 0.8``, ``low = 0.4`` N m.
        """
        residuals = np.asarray(external_torque, dtype=np.float64)
        if residuals.ndim != 2 or residuals.shape[0] == 0:
            raise ValueError(f'external_torque: expected shape (N, n), N >= 1, got '
                             f'{residuals.shape}')
        if not (factor > 0.0 and 0.0 <= release_ratio <= 1.0 and floor >= 0.0):
            raise ValueError(f'expected factor > 0, release_ratio in [0, 1], floor >= 0, got '
                             f'{factor}, {release_ratio}, {floor}')
        rms = np.sqrt(np.mean(residuals**2, axis=0))
        high = np.maximum(factor * rms, floor)
        return ContactThresholds(tuple(map(float, high)), tuple(map(float, release_ratio * high)))


@dataclass(frozen=True)
class ContactSample:
    """
    :class:`ContactDetector`'s answer for one sample.

    ``stamp`` (ns); ``contact``: any joint in contact; ``exceeding`` ``(n,)``: the joints in
    contact (above ``high`` since, not yet below ``low``); ``onset``: contact began here.
    """

    stamp: int
    contact: bool
    exceeding: BoolArray
    onset: bool


class ContactDetector:
    """
    Collision detection on the observer's ``r`` with per-joint hysteresis (module doc).

    ``thresholds`` are checked here (``ValueError`` naming ``contact.high[i]``...);
    :attr:`contacts` counts the onsets.
    """

    def __init__(self, thresholds: ContactThresholds, dof: int) -> None:
        problems = thresholds.problems(dof)
        if problems:
            raise ValueError('invalid contact thresholds: ' + '; '.join(map(str, problems)))
        self.thresholds = thresholds
        self._high = np.array(thresholds.high, dtype=np.float64)
        self._low = np.array(thresholds.low, dtype=np.float64)
        self._on = np.zeros(dof, dtype=bool)
        self.contacts = 0

    def reset(self) -> None:
        """Leave contact on every joint (the observer restarted)."""
        self._on[:] = False

    def push(self, answer: ObserverSample) -> ContactSample:
        """Update each joint's state from one :class:`ObserverSample` and return the result."""
        was = bool(self._on.any())
        magnitude = np.abs(answer.external_torque)
        self._on = answer.running & np.where(self._on, magnitude >= self._low,
                                             magnitude > self._high)
        now = bool(self._on.any())
        onset = now and not was
        self.contacts += int(onset)
        return ContactSample(answer.stamp, now, self._on.copy(), onset)


class CalibratingDetector:
    """
    A :class:`ContactDetector` whose thresholds are given, or set from the first answers.

    With ``thresholds`` ``None``, the answers of the first ``calibration`` seconds (which must
    be free motion) set them (:meth:`ContactThresholds.from_free_motion` with ``factor`` and
    ``release_ratio``, over the samples where every joint runs, none below ``floor``); until
    then :meth:`push` returns ``None``. ``calibration``, ``factor``, ``floor`` and the given
    thresholds are checked here (``ValueError`` naming ``contact.calibration``,
    ``contact.factor``, ``contact.floor``, ``contact.high[i]``).
    """

    def __init__(
        self,
        dof: int,
        thresholds: ContactThresholds | None = None,
        calibration: float = 2.0,
        factor: float = DEFAULT_THRESHOLD_FACTOR,
        release_ratio: float = DEFAULT_RELEASE_RATIO,
        floor: float = 0.0,
    ) -> None:
        problems = []
        if thresholds is None:
            if not (_is_number(calibration) and math.isfinite(calibration) and calibration > 0):
                problems.append(Problem('contact.calibration', f'must be a number > 0 s, got '
                                                               f'{calibration!r}'))
            if not (_is_number(factor) and math.isfinite(factor) and factor > 0):
                problems.append(Problem('contact.factor', f'must be a number > 0, got '
                                                          f'{factor!r}'))
            if not (_is_number(floor) and math.isfinite(floor) and floor >= 0):
                problems.append(Problem('contact.floor', f'must be a number >= 0, got '
                                                         f'{floor!r}'))
        else:
            problems += thresholds.problems(dof)
        if problems:
            raise ValueError('invalid contact thresholds: ' + '; '.join(map(str, problems)))
        self.dof = dof
        self.calibration_ns = int(round(calibration * NS_PER_S))
        self.factor, self.release_ratio, self.floor = factor, release_ratio, floor
        self.detector = None if thresholds is None else ContactDetector(thresholds, dof)
        self._first: int | None = None
        self._seen: list[FloatArray] = []

    @property
    def calibrating(self) -> bool:
        """Whether the thresholds are still being set."""
        return self.detector is None

    def push(self, answer: ObserverSample) -> ContactSample | None:
        """Return the detector's answer, or ``None`` while calibrating."""
        if self.detector is not None:
            return self.detector.push(answer)
        if self._first is None:
            self._first = answer.stamp
        if answer.running.all():
            self._seen.append(answer.external_torque)
        if answer.stamp - self._first >= self.calibration_ns:
            self.finish()
        return None

    def finish(self) -> None:
        """Set the thresholds from what was seen so far (nothing seen: stay calibrating)."""
        if self.detector is None and self._seen:
            thresholds = ContactThresholds.from_free_motion(
                np.array(self._seen), self.factor, self.release_ratio, self.floor
            )
            self.detector = ContactDetector(thresholds, self.dof)
            self._seen = []

    @property
    def contacts(self) -> int:
        """Contact onsets so far."""
        return 0 if self.detector is None else self.detector.contacts


def contact_intervals(
    stamps: npt.ArrayLike, contact: npt.ArrayLike
) -> list[tuple[int, int]]:
    """
    Return the ``(first, last)`` stamps (ns) of each run of samples in contact.

    ``stamps`` ``(N,)``, ``contact`` ``(N,)`` bool. Example: stamps ``0..5`` with contact
    ``[0, 1, 1, 0, 1, 0]`` give ``[(1, 2), (4, 4)]``.
    """
    stamp_array = np.asarray(stamps, dtype=np.int64).reshape(-1)
    flags = np.asarray(contact, dtype=bool).reshape(-1)
    padded = np.zeros(flags.size + 2, dtype=np.int8)
    padded[1:-1] = flags
    edges = np.diff(padded)
    starts, ends = np.flatnonzero(edges == 1), np.flatnonzero(edges == -1) - 1
    return [(int(stamp_array[a]), int(stamp_array[b])) for a, b in zip(starts, ends)]
