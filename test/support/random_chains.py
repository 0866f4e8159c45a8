"""
Seeded random serial chains for tests and benchmarks.

A chain is drawn as a YAML-style description mapping (the schema of ``config/robots/*.yaml``) and
built with :func:`manip_kinematics.model.description.robot_from_dict`, so every random robot is
also a valid description. Each joint gets a random type (revolute or prismatic), a random placement
(``xyz``, ``rpy``) and a random unit axis; each link gets a random mass, centre of mass and a
physically consistent inertia; the gripper gets a random offset and the chain a random payload.

Physically consistent inertia: draw the second moments of the mass distribution about its
principal axes, ``s = (s_x, s_y, s_z) >= 0``; the principal moments are then

    I_1 = s_y + s_z,   I_2 = s_x + s_z,   I_3 = s_x + s_y,

which are non-negative and satisfy the triangle inequality ``I_a + I_b >= I_c`` by construction;
the tensor is ``R diag(I) R^T`` for a random rotation ``R``.

Tests import it as ``from random_chains import random_chain``; a benchmark script adds ``test/``
to ``sys.path`` first.

>>> robot = random_chain(3, dof=4)
>>> robot.dof
4
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from manip_kinematics.model.description import Robot, robot_from_dict
import numpy as np
import numpy.typing as npt

FloatArray = npt.NDArray[np.float64]

PLACEMENT_REACH = 0.4
"""Each placement coordinate is drawn in ``[-PLACEMENT_REACH, PLACEMENT_REACH]`` m."""

MASS_RANGE = (0.2, 5.0)
"""Link masses are drawn uniformly in this range, kg."""

PAYLOAD_MASS_RANGE = (0.1, 2.0)
"""Payload masses are drawn uniformly in this range, kg."""

BODY_RADIUS = 0.15
"""Scale of a body's mass distribution (second moments up to ``m * BODY_RADIUS^2``), m."""

SEVEN_JOINT_SEED = 7007
"""The fixed seed of :func:`seven_joint_chain`."""


def random_rotation(rng: np.random.Generator) -> FloatArray:
    """Return a uniformly random rotation matrix (QR of a Gaussian matrix, sign-fixed, det +1)."""
    q, r = np.linalg.qr(rng.normal(size=(3, 3)))
    q = q @ np.diag(np.sign(np.diag(r)))
    if np.linalg.det(q) < 0.0:
        q[:, 0] = -q[:, 0]
    return q


def random_unit(rng: np.random.Generator) -> FloatArray:
    """Return a uniformly random unit vector."""
    v = rng.normal(size=3)
    return v / np.linalg.norm(v)


def random_inertia(
    rng: np.random.Generator, mass: float, radius: float = BODY_RADIUS
) -> FloatArray:
    """Return a physically consistent inertia about the centre of mass (module doc), kg m^2."""
    second_moments = mass * (radius * rng.uniform(0.05, 1.0, size=3)) ** 2
    sx, sy, sz = second_moments
    principal = np.diag([sy + sz, sx + sz, sx + sy])
    rotation = random_rotation(rng)
    inertia = rotation @ principal @ rotation.T
    return 0.5 * (inertia + inertia.T)


def _inertia_terms(inertia: FloatArray) -> dict[str, float]:
    return {
        'ixx': float(inertia[0, 0]), 'iyy': float(inertia[1, 1]), 'izz': float(inertia[2, 2]),
        'ixy': float(inertia[0, 1]), 'ixz': float(inertia[0, 2]), 'iyz': float(inertia[1, 2]),
    }


def _origin(rng: np.random.Generator, reach: float) -> dict[str, list[float]]:
    return {
        'xyz': [float(x) for x in rng.uniform(-reach, reach, size=3)],
        'rpy': [float(x) for x in rng.uniform(-np.pi, np.pi, size=3)],
    }


def _body(rng: np.random.Generator, mass_range: tuple[float, float]) -> dict[str, Any]:
    mass = float(rng.uniform(*mass_range))
    return {
        'mass': mass,
        'com': [float(x) for x in rng.uniform(-0.2, 0.2, size=3)],
        'inertia': _inertia_terms(random_inertia(rng, mass)),
    }


def random_chain_dict(
    seed: int,
    dof: int = 6,
    prismatic_fraction: float = 0.35,
    mixed: bool = True,
    payload: bool = True,
    gravity: tuple[float, float, float] | None = None,
) -> dict[str, Any]:
    """
    Return the description mapping of a random chain (module doc); same ``seed``, same chain.

    ``prismatic_fraction`` is the probability of each joint being prismatic; with ``mixed`` (and
    ``dof >= 2``) a chain drawn all of one type gets one random joint switched to the other type.
    ``gravity`` defaults to a random direction of magnitude 9.80665 m/s^2.
    """
    if dof < 1:
        raise ValueError(f'dof: expected at least 1 joint, got {dof}')
    rng = np.random.default_rng(seed)
    prismatic = rng.uniform(size=dof) < prismatic_fraction
    if mixed and dof >= 2 and (prismatic.all() or not prismatic.any()):
        k = rng.integers(dof)
        prismatic[k] = not prismatic[k]
    joints = []
    for i in range(dof):
        joints.append(
            {
                'name': f'j{i}',
                'type': 'prismatic' if prismatic[i] else 'revolute',
                'origin': _origin(rng, PLACEMENT_REACH),
                'axis': [float(x) for x in random_unit(rng)],
                'link': {'name': f'link{i}', **_body(rng, MASS_RANGE)},
            }
        )
    if gravity is None:
        gravity_vector = [float(x) for x in 9.80665 * random_unit(rng)]
    else:
        gravity_vector = [float(x) for x in gravity]
    data: dict[str, Any] = {
        'name': f'random_{seed}',
        'base_frame': 'base',
        'gravity': gravity_vector,
        'joints': joints,
        'gripper': {'name': 'gripper', 'origin': _origin(rng, PLACEMENT_REACH)},
    }
    if payload:
        data['payload'] = _body(rng, PAYLOAD_MASS_RANGE)
    return data


def random_chain(seed: int, dof: int = 6, **options: Any) -> Robot:
    """Return a random :class:`Robot`, built from :func:`random_chain_dict` by the loader."""
    return robot_from_dict(random_chain_dict(seed, dof, **options), f'random_chain(seed={seed})')


def seven_joint_chain() -> Robot:
    """
    Return a fixed 7-joint random chain (seed :data:`SEVEN_JOINT_SEED`).

    It has prismatic joints, a gripper offset and a payload: a shared stand-in for a redundant arm
    in tests and benchmarks.
    """
    return random_chain(SEVEN_JOINT_SEED, dof=7)


@dataclass(frozen=True)
class JointSamples:
    """``N`` joint states of one chain: ``q``, ``qd``, ``qdd`` each of shape ``(N, n)``."""

    q: FloatArray
    qd: FloatArray
    qdd: FloatArray


def random_states(
    robot: Robot, seed: int, samples: int = 1, speed: float = 2.0, accel: float = 5.0
) -> JointSamples:
    """
    Return random joint states ``q``, ``qd``, ``qdd``.

    ``q`` in ``[-pi, pi]`` (revolute, rad) or ``[-0.5, 0.5]`` (prismatic, m),
    ``qd`` in ``[-speed, speed]``, ``qdd`` in ``[-accel, accel]``.
    """
    rng = np.random.default_rng(seed)
    reach = np.array([np.pi if j.type.value == 'revolute' else 0.5 for j in robot.joints])
    q = rng.uniform(-1.0, 1.0, size=(samples, robot.dof)) * reach
    qd = rng.uniform(-speed, speed, size=(samples, robot.dof))
    qdd = rng.uniform(-accel, accel, size=(samples, robot.dof))
    return JointSamples(q, qd, qdd)


@dataclass(frozen=True)
class SineTrajectory:
    """
    A smooth joint trajectory with its exact time derivatives.

    ``q(t) = q0 + amplitude sin(frequency t + phase)`` per joint.
    """

    q0: FloatArray
    amplitude: FloatArray
    frequency: FloatArray
    phase: FloatArray

    def q(self, t: FloatArray) -> FloatArray:
        """Return the joint positions at ``t``, shape ``(len(t), n)``."""
        return self.q0 + self.amplitude * np.sin(np.outer(t, self.frequency) + self.phase)

    def qd(self, t: FloatArray) -> FloatArray:
        """``dq/dt = amplitude frequency cos(frequency t + phase)``."""
        return self.amplitude * self.frequency * np.cos(np.outer(t, self.frequency) + self.phase)

    def qdd(self, t: FloatArray) -> FloatArray:
        """``d2q/dt2 = -amplitude frequency^2 sin(frequency t + phase)``."""
        return (
            -self.amplitude * self.frequency**2 * np.sin(np.outer(t, self.frequency) + self.phase)
        )


def random_trajectory(robot: Robot, seed: int, max_frequency: float = 1.5) -> SineTrajectory:
    """Return a random :class:`SineTrajectory` for ``robot`` (amplitudes up to 1 rad or 0.3 m)."""
    rng = np.random.default_rng(seed)
    revolute = np.array([j.type.value == 'revolute' for j in robot.joints])
    scale = np.where(revolute, 1.0, 0.3)
    return SineTrajectory(
        q0=rng.uniform(-1.0, 1.0, robot.dof) * scale,
        amplitude=rng.uniform(0.2, 1.0, robot.dof) * scale,
        frequency=rng.uniform(0.3, max_frequency, robot.dof),
        phase=rng.uniform(-np.pi, np.pi, robot.dof),
    )
