"""
A simulated arm in contact, for the tests and the benchmark of the momentum observer.

Independent of the package's dynamics: the arm is a Pinocchio model of the description
(:func:`support.reference_pinocchio.build`) integrated by Pinocchio's forward dynamics ``aba``.

- **Motion**: a smooth reference ``q_d(t) = q_0 + sum_h a_h sin(w_h t + phi_h)`` per joint (two
  harmonics), its amplitudes scaled so that ``sum a w <= MAX_SPEED`` and ``sum a w^2 <=
  MAX_ACCELERATION`` on every joint; the arm starts on it, at rest error.
- **Control**: computed torque by Pinocchio's ``rnea``, ``tau = rnea(q, qd, qdd_d + K_p (q_d - q) +
  K_d (qd_d - qd))``, evaluated at every simulation step and held over it (the drive's zero-order
  hold); it knows nothing of the contact, which pushes the arm off its reference a little.
- **Integration**: classical Runge-Kutta 4 at ``sim_rate`` (default 2 kHz) of ``qdd = aba(q, qd,
  tau, f_ext)``, the contact force given to ``aba`` as a spatial force on the last joint (its
  force and its moment about the joint origin, in the joint's frame).
- **Drives** (``drives``, a :class:`support.drive_sim.Drives`; default none): the plant of
  :mod:`support.drive_sim`, with its functions (``Drives.friction``, ``aba_with_armature``,
  ``rnea_with_armature``): ``(M + diag(I_a)) qdd + c + g + f(qd) = tau_m + J_M^T F``, ``f`` the
  Coulomb (``tanh``) and viscous friction, integrated by linearly implicit Euler (the friction's
  slope times the step added to the armature, so the steep ``tanh`` stays stable; ``rk4`` is
  refused with drives). The controller adds the armature to its ``rnea`` and feeds the friction
  forward, so ``tau_m = rnea + I_a qdd_c + f(qd)``, and the drives report ``tau_m + offset``:
  what the drive delivers, friction and armature included, as a current-measuring drive does.
- **Contact**: a force ``F`` (N, base axes) at the gripper centre M, constant over each
  :class:`ContactEvent` (a step at its start and end). The true joint torques are
  ``tau_ext = J_M^T F`` with Pinocchio's frame Jacobian of M.
- **Sensors**, sampled at ``sample_rate`` (default 500 Hz): positions plus Gaussian noise of
  ``position_noise`` rad, efforts (the torque the drives apply) plus ``effort_noise`` N m, and
  **velocities from the simulator plus Gaussian noise** of ``velocity_noise`` rad/s (not finite
  differences of the positions: a drive reports its own velocity estimate; the benchmark varies
  the level, up to that of a finite difference of the noisy positions, ``sqrt(2) position_noise *
  sample_rate``).

Everything is seeded: the same arguments give the same recording.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

from manip_kinematics.model.description import Robot
import numpy as np
import pinocchio as pin
from support.drive_sim import aba_with_armature, Drives, rnea_with_armature
from support.reference_pinocchio import build

FloatArray = np.ndarray

SIM_RATE = 2000.0
"""Runge-Kutta steps per second."""
SAMPLE_RATE = 500.0
"""JointState samples per second."""
POSITION_NOISE = 2e-6
"""Standard deviation of the position noise, rad."""
EFFORT_NOISE = 0.05
"""Standard deviation of the effort noise, N m."""
VELOCITY_NOISE = 1e-3
"""Standard deviation of the velocity noise, rad/s."""
MAX_SPEED = 1.0
"""Bound on every joint's reference speed, rad/s."""
MAX_ACCELERATION = 3.0
"""Bound on every joint's reference acceleration, rad/s^2."""
STIFFNESS = 400.0
"""``K_p`` of the computed-torque controller, 1/s^2."""
DAMPING = 40.0
"""``K_d`` of the computed-torque controller, 1/s (critically damped with ``K_p``)."""

UR5E_HOME = np.array([0.0, -1.3, 1.4, -1.6, -1.57, 0.0])
"""A pose of the UR5e away from singularities, rad: the centre of the reference motion."""


@dataclass(frozen=True)
class ContactEvent:
    """A constant force ``force`` (N, base axes) at M from ``start`` to ``end`` (s)."""

    start: float
    end: float
    force: tuple[float, float, float]


@dataclass(frozen=True)
class Reference:
    """
    A reference ``q_d(t) = q_0 + sum_h a_h sin(w_h t + phi_h)``.

    ``amplitude``, ``frequency``, ``phase``: ``(harmonics, n)``; ``q0``: ``(n,)``.
    """

    q0: FloatArray
    amplitude: FloatArray
    frequency: FloatArray
    phase: FloatArray

    def at(self, t: FloatArray | float) -> tuple[FloatArray, FloatArray, FloatArray]:
        """Return ``q_d``, ``qd_d``, ``qdd_d`` at the times ``t``: ``(len(t), n)``, or ``(n,)``."""
        times = np.asarray(t, dtype=float)
        angle = self.frequency * times[..., None, None] + self.phase  # (..., harmonic, joint)
        q = self.q0 + (self.amplitude * np.sin(angle)).sum(axis=-2)
        qd = (self.amplitude * self.frequency * np.cos(angle)).sum(axis=-2)
        qdd = -(self.amplitude * self.frequency**2 * np.sin(angle)).sum(axis=-2)
        return q, qd, qdd


def reference_motion(
    dof: int, seed: int, centre: FloatArray | None = None, max_speed: float = MAX_SPEED,
    max_acceleration: float = MAX_ACCELERATION,
) -> Reference:
    """Return a seeded two-harmonic reference within ``max_speed`` and ``max_acceleration``."""
    rng = np.random.default_rng(seed)
    frequency = rng.uniform(0.4, 2.0, size=(2, dof))
    amplitude = rng.uniform(0.3, 1.0, size=(2, dof))
    speed = (amplitude * frequency).sum(axis=0)
    acceleration = (amplitude * frequency**2).sum(axis=0)
    scale = np.minimum(max_speed / speed, max_acceleration / acceleration)
    q0 = np.zeros(dof) if centre is None else np.asarray(centre, dtype=float)
    return Reference(q0, amplitude * scale, frequency, rng.uniform(-np.pi, np.pi, size=(2, dof)))


@dataclass(frozen=True)
class Recording:
    """
    What the sensors gave, and the truth.

    ``stamps`` ``(N,)`` int ns; ``q``, ``qd``, ``effort`` ``(N, n)`` as measured (noisy);
    ``true_q``, ``true_qd``, ``true_effort`` without noise; ``force`` ``(N, 3)`` the force applied
    at M (base axes); ``force_local`` ``(N, 3)`` the same in gripper axes; ``external_torque``
    ``(N, n)`` the true ``tau_ext = J_M^T F``.
    """

    stamps: np.ndarray
    q: FloatArray
    qd: FloatArray
    effort: FloatArray
    true_q: FloatArray
    true_qd: FloatArray
    true_effort: FloatArray
    force: FloatArray
    force_local: FloatArray
    external_torque: FloatArray

    @property
    def times(self) -> FloatArray:
        """Sample times, s."""
        return self.stamps / 1e9


NO_FORCE = np.zeros(3)


def _applied_force(events: Sequence[ContactEvent], t: float) -> FloatArray:
    force = np.zeros(3)
    for event in events:
        if event.start <= t < event.end:
            force += np.asarray(event.force, dtype=float)
    return force


def simulate(
    robot: Robot,
    duration: float,
    contacts: Sequence[ContactEvent] = (),
    seed: int = 0,
    centre: FloatArray | None = None,
    sim_rate: float = SIM_RATE,
    sample_rate: float = SAMPLE_RATE,
    position_noise: float = POSITION_NOISE,
    velocity_noise: float = VELOCITY_NOISE,
    effort_noise: float = EFFORT_NOISE,
    integrator: str = 'rk4',
    drives: Drives | None = None,
) -> Recording:
    """
    Simulate ``duration`` s of tracking with the ``contacts`` and return the samples (module doc).

    ``sim_rate`` must be a whole multiple of ``sample_rate``. ``integrator``: ``'rk4'`` (classical
    Runge-Kutta) or ``'euler'`` (semi-implicit Euler, 2.5 times cheaper; the tests take it: the
    observer reads both to within 0.02 N m, its consistency test).

    Example: ``simulate(load_description('ur5e'), 2.0, [ContactEvent(1.0, 1.5, (0, 0, -20))],
    centre=UR5E_HOME)`` has 1000 samples, 250 of them with 20 N pushing down on M.

    ``drives``: friction, armature and offset of the drives (module doc); they need
    ``integrator='euler'`` (linearly implicit).
    """
    if integrator not in ('rk4', 'euler'):
        raise ValueError(f"integrator: expected 'rk4' or 'euler', got {integrator!r}")
    if drives is not None and integrator != 'euler':
        raise ValueError("drives: need integrator='euler' (linearly implicit friction), got "
                         f'{integrator!r}')
    arm = build(robot)
    model, data = arm.model, arm.data
    gripper = model.frames[arm.gripper_frame]
    last_joint = model.njoints - 1
    dof = robot.dof
    ratio = int(round(sim_rate / sample_rate))
    if ratio < 1 or abs(ratio * sample_rate - sim_rate) > 1e-9 * sim_rate:
        raise ValueError(f'sim_rate {sim_rate} must be a whole multiple of sample_rate '
                         f'{sample_rate}')
    h = 1.0 / sim_rate
    half, sixth = 0.5 * h, h / 6.0
    reference = reference_motion(dof, seed, centre)
    rng = np.random.default_rng(seed + 1)
    q, qd, _ = reference.at(0.0)
    samples = int(round(duration * sample_rate))
    true_q, true_qd, true_effort = (np.empty((samples, dof)) for _ in range(3))
    force, force_local, external = np.zeros((samples, 3)), np.zeros((samples, 3)), np.zeros(
        (samples, dof))

    def spatial_forces(q_now: FloatArray, f_base: FloatArray) -> list[pin.Force] | None:
        if not f_base.any():
            return None
        pin.forwardKinematics(model, data, q_now)
        joint_pose = data.oMi[last_joint]
        point = (joint_pose * gripper.placement).translation  # p_M
        f_local = joint_pose.rotation.T @ f_base
        lever = joint_pose.rotation.T @ (point - joint_pose.translation)
        forces = [pin.Force.Zero() for _ in range(model.njoints)]
        forces[last_joint] = pin.Force(f_local, np.cross(lever, f_local))
        return forces

    def acceleration(q_now: FloatArray, qd_now: FloatArray, tau: FloatArray,
                     f_base: FloatArray) -> FloatArray:
        forces = spatial_forces(q_now, f_base)
        if forces is None:
            return pin.aba(model, data, q_now, qd_now, tau)
        return pin.aba(model, data, q_now, qd_now, tau, forces)

    steps = samples * ratio
    times = np.arange(steps) * h
    q_ref, qd_ref, qdd_ref = reference.at(times)
    feedforward = qdd_ref + STIFFNESS * q_ref + DAMPING * qd_ref
    armature = np.zeros(dof) if drives is None else drives.per_joint('armature', dof)
    offset = np.zeros(dof) if drives is None else drives.per_joint('offset', dof)
    for step in range(steps):
        # computed torque: qdd_d + K_p (q_d - q) + K_d (qd_d - qd)
        command = feedforward[step] - STIFFNESS * q - DAMPING * qd
        f_base = _applied_force(contacts, times[step]) if contacts else NO_FORCE
        if drives is not None:
            friction = drives.friction(qd)
            tau = rnea_with_armature(model, data, q, qd, command, armature) + friction
        else:
            tau = pin.rnea(model, data, q, qd, command)
        if step % ratio == 0:
            k = step // ratio
            true_q[k], true_qd[k], true_effort[k], force[k] = q, qd, tau + offset, f_base
            if f_base.any():
                pin.computeJointJacobians(model, data, q)
                pin.updateFramePlacements(model, data)
                jacobian = pin.getFrameJacobian(model, data, arm.gripper_frame,
                                                pin.LOCAL_WORLD_ALIGNED)
                external[k] = jacobian[:3].T @ f_base
                force_local[k] = data.oMf[arm.gripper_frame].rotation.T @ f_base
        if drives is not None:  # linearly implicit friction, (M + I_a + h D) qdd: as drive_sim
            generalized = np.zeros(dof)
            if f_base.any():
                jacobian = pin.computeFrameJacobian(model, data, q, arm.gripper_frame,
                                                    pin.LOCAL_WORLD_ALIGNED)
                generalized = jacobian[:3].T @ f_base
            qd = qd + h * aba_with_armature(model, data, q, qd, tau - friction + generalized,
                                            armature + h * drives.friction_slope(qd))
            q = q + h * qd
            continue
        if integrator == 'euler':  # semi-implicit Euler
            qd = qd + h * acceleration(q, qd, tau, f_base)
            q = q + h * qd
            continue
        # Runge-Kutta 4, tau and the contact force held over the step
        k1v = acceleration(q, qd, tau, f_base)
        k2q = qd + half * k1v
        k2v = acceleration(q + half * qd, k2q, tau, f_base)
        k3q = qd + half * k2v
        k3v = acceleration(q + half * k2q, k3q, tau, f_base)
        k4q = qd + h * k3v
        k4v = acceleration(q + h * k3q, k4q, tau, f_base)
        q = q + sixth * (qd + 2.0 * (k2q + k3q) + k4q)
        qd = qd + sixth * (k1v + 2.0 * (k2v + k3v) + k4v)
    stamps = np.round(np.arange(samples) * (1e9 / sample_rate)).astype(np.int64)
    return Recording(
        stamps,
        true_q + rng.normal(0.0, position_noise, true_q.shape),
        true_qd + rng.normal(0.0, velocity_noise, true_qd.shape),
        true_effort + rng.normal(0.0, effort_noise, true_effort.shape),
        true_q, true_qd, true_effort, force, force_local, external,
    )
