"""
An arm simulated by forward dynamics, with drives as real ones report them (issue 21).

Independent of the package's dynamics: the rigid-body model is Pinocchio's (rebuilt from the
description by :func:`support.reference_pinocchio.build`), the drive physics (friction,
armature, offset, currents) is written here from its equations, not imported.

The plant, per joint ``j`` (revolute: N m, rad; prismatic: N, m):

    (M(q) + diag(I_a)) qdd + c(q, qd) + g(q) + f(qd) = tau_m + J_M(q)^T W_ext
    f_j(qd_j) = Fc_j tanh(qd_j / eps) + Fv_j qd_j

``tau_m`` is the motor torque (joint side), ``W_ext = [F; M]`` a wrench on the gripper (force at
M, moment about M, base axes). ``aba_with_armature`` (``crba`` plus ``I_a`` on the diagonal) gives
``qdd``; the integration is semi-implicit Euler at ``sim_rate_hz`` (default 2 kHz), the friction
taken linearly implicit (``(M + dt D) qdd = tau_m - f(qd) + J^T W_ext - c - g``, ``D =
diag(df/dqd)``: ``aba`` with ``dt D`` added to the armature) so that a steep ``tanh`` near zero
speed stays stable. The friction acting over a step is thus ``f(qd) + dt D qdd``, the
linearization of ``f`` at the step's end velocity (:attr:`Recording.friction`). A computed-torque
controller (``tau_m = rnea(q, qd, qdd_r + Kp e + Kd de) + s f(qd)``, armature included,
``s = friction_feedforward``) follows a reference trajectory; an external wrench is left to its
PD, so the motion is the plant's, not the reference's.

What a drive reports, sampled at ``rate_hz`` (default 500 Hz):

- ``torque``: ``tau_m + offset`` (plus noise);
- ``current``: ``sign (tau_m + offset) / (k_t G) + i0`` (A), the inverse of the package's
  ``tau = sign k_t G (i - i0)``;
- ``gravity_compensated``: ``tau_m + offset - g(q)`` (Pinocchio's generalized gravity);
- ``zeros``: ``0.0`` for every joint (ros2_control's mock_components, UR's mock hardware).

Positions get white noise ``position_noise`` (rad), efforts ``effort_noise`` (N m, before the
conversion to current); velocities are the simulated ones unless ``velocity`` is False.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

from manip_kinematics.model.description import load_description, Robot
import numpy as np
import pinocchio as pin
from support.reference_pinocchio import build

NS = 1_000_000_000
START_NS = 1_700_000_000 * NS
REPORTS = ('torque', 'current', 'gravity_compensated', 'zeros')


@dataclass(frozen=True)
class Drives:
    """Per-joint drive physics of the plant (arrays of n; scalars broadcast)."""

    coulomb: np.ndarray | float = 0.0
    viscous: np.ndarray | float = 0.0
    armature: np.ndarray | float = 0.0
    offset: np.ndarray | float = 0.0
    eps: float = 0.01
    """Speed (rad/s) of the plant's Coulomb ``tanh`` smoothing."""
    torque_constant: np.ndarray | float = 0.1
    gear_ratio: np.ndarray | float = 100.0
    sign: np.ndarray | float = 1.0
    current_offset: np.ndarray | float = 0.0

    def per_joint(self, name: str, n: int) -> np.ndarray:
        return np.broadcast_to(np.asarray(getattr(self, name), dtype=float), (n,)).copy()

    def friction(self, qd: np.ndarray) -> np.ndarray:
        """Return ``f(qd) = Fc tanh(qd / eps) + Fv qd``, ``qd`` ``(n,)`` or ``(N, n)``."""
        coulomb, viscous = np.asarray(self.coulomb, float), np.asarray(self.viscous, float)
        return coulomb * np.tanh(qd / self.eps) + viscous * qd

    def friction_slope(self, qd: np.ndarray) -> np.ndarray:
        """Return ``df/dqd``, ``qd`` ``(n,)`` or ``(N, n)``."""
        coulomb, viscous = np.asarray(self.coulomb, float), np.asarray(self.viscous, float)
        return coulomb / self.eps / np.cosh(qd / self.eps) ** 2 + viscous


@dataclass
class Recording:
    """A JointState-like series: stamps (int ns), q, qd, effort as reported, and the truth."""

    stamps_ns: np.ndarray
    q: np.ndarray
    qd: np.ndarray | None
    effort: np.ndarray
    true_q: np.ndarray
    true_qd: np.ndarray
    true_qdd: np.ndarray
    motor_torque: np.ndarray
    """``tau_m`` (before the offset and the noise)."""
    rigid_body: np.ndarray
    """``rnea`` of the rigid model (no armature, no friction, no wrench) at the true state."""
    friction: np.ndarray
    """The friction the plant applied: ``tau_m + J^T W_ext - rigid_body - I_a qdd``."""
    external_torque: np.ndarray
    """``J^T W_ext`` at each sample."""
    wrench: np.ndarray
    """``W_ext`` at each sample, base axes, force at M."""
    info: dict[str, object] = field(default_factory=dict)


Reference = Callable[[np.ndarray], tuple[np.ndarray, np.ndarray, np.ndarray]]
"""``t (N,) -> q_r, qd_r, qdd_r (N, n)``: the trajectory the controller follows."""


def rnea_with_armature(model: pin.Model, data: pin.Data, q: np.ndarray, v: np.ndarray,
                       a: np.ndarray, armature: np.ndarray, fext: list | None = None
                       ) -> np.ndarray:
    """
    Return ``rnea(q, v, a) + I_a a``: the rotor inertia reflected to each joint, added here.

    Written out rather than through ``model.armature``, which Pinocchio 2.7 (the noble leg's)
    does not apply in ``rnea`` and ``aba`` and 3.x and 4.x do.
    """
    tau = pin.rnea(model, data, q, v, a) if fext is None else pin.rnea(model, data, q, v, a, fext)
    return np.asarray(tau) + np.asarray(armature) * np.asarray(a)


def aba_with_armature(model: pin.Model, data: pin.Data, q: np.ndarray, v: np.ndarray,
                      tau: np.ndarray, armature: np.ndarray) -> np.ndarray:
    """Return ``qdd`` of ``(M(q) + diag(I_a)) qdd = tau - h(q, v)``, ``M`` by ``crba``."""
    mass = pin.crba(model, data, q)
    mass = np.triu(mass) + np.triu(mass, 1).T  # crba fills the upper triangle
    bias = pin.nonLinearEffects(model, data, q, v)
    return np.linalg.solve(mass + np.diag(np.broadcast_to(armature, v.shape)), tau - bias)


def fourier_reference(
    robot: Robot, seed: int, amplitude: float = 0.7, base_hz: float = 0.1, harmonics: int = 5
) -> Reference:
    """Return a finite Fourier series per joint about a random pose (exciting, smooth)."""
    rng = np.random.default_rng(seed)
    n = robot.dof
    centre = rng.uniform(-0.8, 0.8, n)
    if n >= 2:
        centre[1] = rng.uniform(-2.0, -1.0)  # shoulder lift: the arm raised
    w0 = 2.0 * np.pi * base_hz
    k = np.arange(1, harmonics + 1)[:, None]  # (H, 1)
    a = rng.normal(0.0, 1.0, (harmonics, n)) / k
    b = rng.normal(0.0, 1.0, (harmonics, n)) / k
    scale = amplitude / np.maximum(np.abs(a).sum(0) + np.abs(b).sum(0), 1e-9)
    a, b = a * scale, b * scale

    def reference(t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        angle = w0 * k[None, :, :] * t[:, None, None]  # (N, H, 1)
        s, c = np.sin(angle), np.cos(angle)
        q = centre + (a * s + b * c).sum(1)
        qd = (w0 * k * (a * c - b * s)).sum(1)
        qdd = (-(w0 * k) ** 2 * (a * s + b * c)).sum(1)
        return q, qd, qdd

    return reference


def rest_reference(q0: np.ndarray) -> Reference:
    """Return a reference that holds the pose ``q0``."""
    def reference(t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        zeros = np.zeros((t.shape[0], q0.shape[0]))
        return q0 + zeros, zeros, zeros.copy()
    return reference


def simulate(
    robot: Robot | str,
    reference: Reference,
    seconds: float,
    drives: Drives = Drives(),
    *,
    report: str = 'torque',
    wrench: np.ndarray | Callable[[float], np.ndarray] | None = None,
    position_noise: float = 0.0,
    effort_noise: float = 0.0,
    velocity: bool = True,
    rate_hz: float = 500.0,
    sim_rate_hz: float = 2000.0,
    gains: tuple[float, float] = (400.0, 40.0),
    friction_feedforward: float = 1.0,
    seed: int = 0,
) -> Recording:
    """
    Simulate ``seconds`` of ``robot`` following ``reference``; return what the drives report.

    ``wrench``: ``W_ext`` ``[F; M]`` (base axes, force at M, moment about M), constant or a
    function of time. ``report``: one of :data:`REPORTS`.
    """
    if isinstance(robot, str):
        robot = load_description(robot)
    if report not in REPORTS:
        raise ValueError(f'report: unknown {report!r}')
    steps_per_sample = round(sim_rate_hz / rate_hz)
    if steps_per_sample < 1 or abs(steps_per_sample * rate_hz - sim_rate_hz) > 1e-6:
        raise ValueError('sim_rate_hz must be a multiple of rate_hz')
    dt = 1.0 / sim_rate_hz
    n = robot.dof
    rigid, plant = build(robot), build(robot)
    model, data = plant.model, plant.data
    rmodel, rdata = rigid.model, rigid.data
    kp, kd = gains
    count = int(round(seconds * rate_hz)) + 1
    t_sim = np.arange((count - 1) * steps_per_sample + 1) * dt
    q_r, qd_r, qdd_r = reference(t_sim)
    q, v = q_r[0].copy(), qd_r[0].copy()
    out = {name: np.zeros((count, n)) for name in ('q', 'qd', 'qdd', 'tau', 'rigid', 'ext')}
    wrenches = np.zeros((count, 6))
    armature = drives.per_joint('armature', n)

    def wrench_at(t: float) -> np.ndarray:
        if wrench is None:
            return np.zeros(6)
        if callable(wrench):
            return np.asarray(wrench(t), dtype=float)
        return np.asarray(wrench, dtype=float)

    for step in range(t_sim.shape[0]):
        e, de = q_r[step] - q, qd_r[step] - v
        friction = drives.friction(v)
        tau = rnea_with_armature(model, data, q, v, qdd_r[step] + kp * e + kd * de, armature) + (
            friction_feedforward * friction)
        w = wrench_at(float(t_sim[step]))
        tau_ext = np.zeros(n)
        if np.any(w != 0.0):
            pin.computeJointJacobians(model, data, q)
            pin.updateFramePlacements(model, data)
            jacobian = pin.getFrameJacobian(model, data, plant.gripper_frame,
                                            pin.LOCAL_WORLD_ALIGNED)
            tau_ext = jacobian.T @ w
        # linearly implicit friction: (M + dt D) qdd = tau_net - c - g, D the friction's slope:
        # aba with dt D added to the armature
        qdd = aba_with_armature(model, data, q, v, tau - friction + tau_ext,
                                armature + dt * drives.friction_slope(v))
        if step % steps_per_sample == 0:
            k = step // steps_per_sample
            out['q'][k], out['qd'][k], out['qdd'][k], out['tau'][k] = q, v, qdd, tau
            out['rigid'][k] = pin.rnea(rmodel, rdata, q, v, qdd)
            out['ext'][k], wrenches[k] = tau_ext, w
        v = v + dt * qdd
        q = q + dt * v
    rng = np.random.default_rng(seed)
    offset = drives.per_joint('offset', n)
    noise = rng.normal(0.0, effort_noise, (count, n)) if effort_noise > 0.0 else 0.0
    drive_torque = out['tau'] + offset + noise
    if report == 'torque':
        effort = drive_torque
    elif report == 'current':
        effort = (drives.per_joint('sign', n) * drive_torque
                  / (drives.per_joint('torque_constant', n) * drives.per_joint('gear_ratio', n))
                  + drives.per_joint('current_offset', n))
    elif report == 'gravity_compensated':
        gravity = np.array([pin.computeGeneralizedGravity(rmodel, rdata, x) for x in out['q']])
        effort = drive_torque - gravity
    else:
        effort = np.zeros((count, n))
    jitter = rng.normal(0.0, position_noise, (count, n)) if position_noise > 0.0 else 0.0
    stamps = START_NS + np.round(np.arange(count) / rate_hz * NS).astype(np.int64)
    return Recording(
        stamps, out['q'] + jitter, out['qd'].copy() if velocity else None, effort, out['q'],
        out['qd'], out['qdd'], out['tau'], out['rigid'],
        out['tau'] + out['ext'] - out['rigid'] - armature * out['qdd'], out['ext'], wrenches,
        {'report': report, 'rate_hz': rate_hz, 'sim_rate_hz': sim_rate_hz},
    )
