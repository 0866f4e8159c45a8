"""
The paper's two worked arms, re-derived with sympy, and the paper's printed formulas.

* Spherical arm (Fig. 2): ``x = r sin(theta) cos(phi)``, ``y = r sin(theta) sin(phi)``,
  ``z = r cos(theta)``; joints ``q = (phi, theta, r)`` (bundled ``spherical_3dof``).
* Angular arm (Fig. 3): ``x = [l1 sin(theta1) + l2 sin(theta1 + theta2)] cos(phi)``, ``y = [...]
  sin(phi)``, ``z = l + l1 cos(theta1) + l2 cos(theta1 + theta2)``; ``q = (phi, theta1, theta2)``
  (bundled ``angular_3dof`` with l = 0.5, l1 = 0.4, l2 = 0.3 m).

Velocity and acceleration are derived by symbolic time differentiation of x, y, z and compared
with the core at random states. The paper's printed formulas are transcribed as they stand and
compared with the derivation: the correct ones must match, and each misprint is pinned (the
printed expression differs, the corrected one matches). Joint efforts are derived by a sympy
Lagrangian with the masses, centres of mass and inertias of the bundled YAML, on link frames
written here from the paper's figures (not from the core's recursion).

Everything symbolic is derived once per module (fixtures) and evaluated through ``lambdify``.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

from manip_kinematics.method.kinematics import chain_motion, gripper_motion
from manip_kinematics.method.kinetostatics import reactions
from manip_kinematics.model.description import load_description, Robot
import numpy as np
import pytest
from support.random_chains import random_states
import sympy as sp

SYMPY_TOLERANCE = 1e-9
"""Absolute agreement of the core with lambdified sympy expressions (m, m/s, m/s^2, N, N m)."""
MISPRINT_MINIMUM = 1e-3
"""A misprinted formula must miss the derivation by at least this much at some random state."""
STATES = 24
"""Random joint states per comparison."""
SYMBOLIC_CHECK_POINTS = 8
"""Random points at which symbolic identities are also checked numerically."""

# Lengths of the angular arm (config/robots/angular_3dof.yaml); the paper keeps them symbolic.
ANGULAR_L, ANGULAR_L1, ANGULAR_L2 = 0.5, 0.4, 0.3

phi, theta, r = sp.symbols('phi theta r', real=True)
phi_d, theta_d, r_d = sp.symbols('phi_d theta_d r_d', real=True)
phi_dd, theta_dd, r_dd = sp.symbols('phi_dd theta_dd r_dd', real=True)
theta1, theta2 = sp.symbols('theta1 theta2', real=True)
theta1_d, theta2_d = sp.symbols('theta1_d theta2_d', real=True)
theta1_dd, theta2_dd = sp.symbols('theta1_dd theta2_dd', real=True)
l, l1, l2 = sp.symbols('l l1 l2', positive=True)

sin, cos, sqrt = sp.sin, sp.cos, sp.sqrt


def time_derivative(
    expr: sp.Expr, q: Sequence[sp.Symbol], qd: Sequence[sp.Symbol], qdd: Sequence[sp.Symbol]
) -> sp.Expr:
    """``d/dt expr(q, qd) = sum_j (d expr/d q_j) qd_j + (d expr/d qd_j) qdd_j`` (chain rule)."""
    return (sum(sp.diff(expr, a) * b for a, b in zip(q, qd))
            + sum(sp.diff(expr, a) * b for a, b in zip(qd, qdd)))


@dataclass
class Arm:
    """Symbols, the derived position/velocity/acceleration and the printed formulas of one arm."""

    q: tuple[sp.Symbol, ...]
    qd: tuple[sp.Symbol, ...]
    qdd: tuple[sp.Symbol, ...]
    position: sp.Matrix
    velocity: sp.Matrix
    acceleration: sp.Matrix
    printed: dict[str, sp.Expr]
    lengths: dict[sp.Symbol, float]

    @property
    def arguments(self) -> tuple[sp.Symbol, ...]:
        return self.q + self.qd + self.qdd + tuple(self.lengths)

    def numeric(self, expr: sp.Expr | sp.Matrix) -> Callable[..., np.ndarray]:
        """
        Return ``f(q, qd, qdd)`` for ``(N, 3)`` arrays, the arm's lengths substituted.

        The shape is ``(N,)`` for an expression, ``(N, k)`` for a k-vector.
        """
        entries = list(expr) if isinstance(expr, sp.MatrixBase) else [expr]
        f = sp.lambdify(self.arguments, entries, modules='numpy', cse=True)
        lengths = list(self.lengths.values())

        def evaluate(q: np.ndarray, qd: np.ndarray, qdd: np.ndarray) -> np.ndarray:
            values = f(*q.T, *qd.T, *qdd.T, *lengths)
            stacked = np.stack(
                [np.broadcast_to(np.asarray(v, dtype=float), q.shape[:1]) for v in values], axis=1
            )
            return stacked if isinstance(expr, sp.MatrixBase) else stacked[:, 0]

        return evaluate


def _derive(
    q: tuple, qd: tuple, qdd: tuple, position: sp.Matrix, printed: dict, lengths: dict
) -> Arm:
    velocity = position.applyfunc(lambda e: time_derivative(e, q, qd, qdd))
    acceleration = velocity.applyfunc(lambda e: time_derivative(e, q, qd, qdd))
    return Arm(q, qd, qdd, position, velocity, acceleration, printed, lengths)


@pytest.fixture(scope='module')
def spherical() -> Arm:
    st, ct, sf, cf = sin(theta), cos(theta), sin(phi), cos(phi)
    printed = {
        # The paper's spherical-arm formulas, transcribed as printed.
        'V_x': r_d * st * cf + r * theta_d * ct * cf - r * phi_d * st * sf,
        'V_y': r_d * st * sf + r * theta_d * ct * sf + r * phi_d * st * cf,
        'V_z': r_d * ct - r * theta_d * st,
        'V': sqrt(r_d**2 + r**2 * theta_d**2 + r**2 * st**2 * phi_d**2),
        'a_x': (
            r_dd * st * cf
            + 2 * r_d * theta_d * ct * cf
            - 2 * r_d * phi_d * st * sf
            - r * theta_d**2 * st * cf
            + r * theta_dd * ct * cf
            - 2 * r * theta_d * phi_d * ct * sf
            - r * phi_d**2 * st * cf
            - r * phi_dd * st * sf
        ),
        'a_y': (
            r_dd * st * sf
            + 2 * r_d * theta_d * ct * sf
            + 2 * r_d * phi_d * st * cf
            - r * theta_d**2 * st * sf
            + r * theta_dd * ct * sf
            + 2 * r * theta_d * phi_d * ct * cf
            - r * phi_d**2 * st * sf
            - r * phi_dd * st * cf
        ),
        'a_z': r_dd * ct - 2 * r_d * theta_d * st - r * theta_d**2 * st - r * theta_dd * st,
        # |a| is printed as the norm of three components: radial, along theta, along phi.
        'a_radial': r_dd - r * theta_d**2 - r**2 * phi_d**2 * st**2,
        'a_theta': r * theta_dd + 2 * r_d * theta_d - r * phi_d**2 * st * ct,
        'a_phi': r * phi_dd * st + 2 * r_d * phi_d * st + 2 * r * phi_d * theta_d * ct,
    }
    printed['a'] = sqrt(printed['a_radial'] ** 2 + printed['a_theta'] ** 2 + printed['a_phi'] ** 2)
    position = sp.Matrix([r * st * cf, r * st * sf, r * ct])
    return _derive(
        (phi, theta, r), (phi_d, theta_d, r_d), (phi_dd, theta_dd, r_dd), position, printed, {}
    )


@pytest.fixture(scope='module')
def angular() -> Arm:
    s1, c1 = sin(theta1), cos(theta1)
    s12, c12 = sin(theta1 + theta2), cos(theta1 + theta2)
    sf, cf = sin(phi), cos(phi)
    reach = l1 * s1 + l2 * s12  # the bracket [l1 sin(theta1) + l2 sin(theta1 + theta2)]
    reach_rate = l1 * theta1_d * c1 + l2 * (theta1_d + theta2_d) * c12
    reach_accel = (l1 * theta1_dd * c1 - l1 * theta1_d**2 * s1
                   + l2 * (theta1_dd + theta2_dd) * c12 - l2 * (theta1_d + theta2_d) ** 2 * s12)
    printed = {
        # The paper's angular-arm formulas, transcribed as printed.
        'x_d': -reach * phi_d * sf + reach_rate * cf,
        'y_d': reach * phi_d * cf + reach_rate * sf,
        'z_d': -l1 * theta1_d * s1 - l2 * (theta1_d + theta2_d) * s12,
        'v': sqrt(
            l1**2 * theta1_d**2
            + l2**2 * (theta1_d + theta2_d) ** 2
            + 2 * l1 * l2 * theta1_d * (theta1_d + theta2_d) * cos(theta2)
            + reach**2 * phi_d**2
        ),
        'x_dd': (-reach * (phi_dd * sf + phi_d**2 * cf) - 2 * reach_rate * phi_d * sf
                 + reach_accel * cf),
        'y_dd': (reach * (phi_dd * cf - phi_d**2 * sf) + 2 * reach_rate * phi_d * cf
                 + reach_accel * sf),
        'z_dd': (
            -l1 * theta1_dd * s1
            - l1 * theta1_d**2 * c1
            - l2 * (theta1_dd + theta2_dd) * s12
            - l2 * (theta1_d + theta2_d) ** 2 * c12
        ),
    }
    position = sp.Matrix([reach * cf, reach * sf, l + l1 * c1 + l2 * c12])
    lengths = {l: ANGULAR_L, l1: ANGULAR_L1, l2: ANGULAR_L2}
    return _derive((phi, theta1, theta2), (phi_d, theta1_d, theta2_d),
                   (phi_dd, theta1_dd, theta2_dd), position, printed, lengths)


def _is_trig_identity(expr: sp.Expr) -> bool:
    """
    Whether ``expr == 0`` identically.

    Sines and cosines of sums are expanded, then each ``sin(a)``, ``cos(a)`` becomes a symbol
    ``s_a``, ``c_a`` and the polynomial is reduced modulo ``s_a^2 + c_a^2 - 1``: these generators
    have coprime leading terms ``s_a^2`` (lex order), so they are a Groebner basis and the
    remainder is zero exactly when ``expr`` is.
    """
    expanded = sp.expand(sp.expand_trig(expr))
    angles = sorted({f.args[0] for f in expanded.atoms(sp.sin, sp.cos)}, key=str)
    s_syms = [sp.Symbol(f's_{a}') for a in angles]
    c_syms = [sp.Symbol(f'c_{a}') for a in angles]
    polynomial = expanded.subs(
        {**{sin(a): s for a, s in zip(angles, s_syms)},
         **{cos(a): c for a, c in zip(angles, c_syms)}}
    )
    if polynomial == 0:
        return True
    others = sorted(polynomial.free_symbols - set(s_syms) - set(c_syms), key=str)
    _, remainder = sp.reduced(polynomial, [s**2 + c**2 - 1 for s, c in zip(s_syms, c_syms)],
                              *s_syms, *c_syms, *others, order='lex')
    return sp.expand(remainder) == 0


def _identical(arm: Arm, a: sp.Expr, b: sp.Expr) -> bool:
    """
    Check ``a == b`` as functions.

    It is checked symbolically (:func:`_is_trig_identity`) and confirmed at random points.
    """
    symbolic = _is_trig_identity(a - b)
    rng = np.random.default_rng(0)
    f = sp.lambdify(arm.arguments, a - b, modules='numpy')
    values = rng.uniform(-2.0, 2.0, size=(SYMBOLIC_CHECK_POINTS, len(arm.arguments)))
    numeric = max(abs(float(f(*row))) for row in values)
    assert symbolic == (numeric < SYMPY_TOLERANCE), (a - b, numeric)
    return symbolic


def _largest_miss(arm: Arm, a: sp.Expr, b: sp.Expr) -> float:
    rng = np.random.default_rng(1)
    f = sp.lambdify(arm.arguments, a - b, modules='numpy')
    values = rng.uniform(0.2, 2.0, size=(STATES, len(arm.arguments)))
    return max(abs(float(f(*row))) for row in values)


def _states(robot: Robot, seed: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    s = random_states(robot, seed=seed, samples=STATES)
    q = s.q.copy()
    for i, joint in enumerate(robot.joints):
        if joint.type.value == 'prismatic':
            q[:, i] = np.abs(q[:, i]) + 0.2  # the spherical arm's r > 0
    return q, s.qd, s.qdd


# --- spherical arm: derivation vs core --------------------------------------------------------

def _assert_core_matches_derivation(arm: Arm, description: str, seed: int) -> tuple[Any, ...]:
    """
    Check position, velocity and classical acceleration of M from the core against the derivation.

    They must equal the sympy derivation of ``arm`` at random states; returns those states and the
    core's motion.
    """
    robot = load_description(description)
    q, qd, qdd = _states(robot, seed=seed)
    motion = gripper_motion(robot, chain_motion(robot, q, qd, qdd))
    for name, expr, ours in (('position', arm.position, motion.pose[:, :3, 3]),
                             ('velocity', arm.velocity, motion.velocity),
                             ('acceleration', arm.acceleration, motion.acceleration)):
        expected = arm.numeric(expr)(q, qd, qdd)
        assert np.max(np.abs(ours - expected)) < SYMPY_TOLERANCE, name
    return q, qd, qdd, motion


def test_spherical_arm_core_matches_the_symbolic_derivation(spherical: Arm) -> None:
    _assert_core_matches_derivation(spherical, 'spherical_3dof', seed=31)


def test_spherical_arm_gripper_frame_components_are_the_spherical_components(
    spherical: Arm,
) -> None:
    """
    The spherical arm's gripper-frame components are the spherical components.

    The gripper frame of the spherical arm is (e_theta, e_phi, e_r), so the gripper-frame
    vectors are the spherical components: v = (r theta_d, r sin(theta) phi_d, r_d) and a =
    (a_theta, a_phi, a_r) with the corrected radial term.
    """
    robot = load_description('spherical_3dof')
    q, qd, qdd = _states(robot, seed=32)
    motion = gripper_motion(robot, chain_motion(robot, q, qd, qdd))
    p = spherical.printed
    velocity = sp.Matrix([r * theta_d, r * sin(theta) * phi_d, r_d])
    acceleration = sp.Matrix(
        [p['a_theta'], p['a_phi'], r_dd - r * theta_d**2 - r * phi_d**2 * sin(theta) ** 2]
    )
    assert (
        np.max(np.abs(motion.velocity_local - spherical.numeric(velocity)(q, qd, qdd)))
        < SYMPY_TOLERANCE
    )
    assert (
        np.max(np.abs(motion.acceleration_local - spherical.numeric(acceleration)(q, qd, qdd)))
        < SYMPY_TOLERANCE
    )


# --- spherical arm: printed formulas ----------------------------------------------------------


@pytest.mark.parametrize(('printed', 'component'), [('V_x', 0), ('V_y', 1), ('V_z', 2)])
def test_spherical_printed_velocity_components_are_correct(
    spherical: Arm, printed: str, component: int
) -> None:
    assert _identical(spherical, spherical.printed[printed], spherical.velocity[component])


def test_spherical_printed_speed_is_correct(spherical: Arm) -> None:
    v = spherical.velocity
    assert _identical(spherical, spherical.printed['V'] ** 2, v.dot(v))


def test_spherical_printed_a_x_is_correct(spherical: Arm) -> None:
    assert _identical(spherical, spherical.printed['a_x'], spherical.acceleration[0])


def test_spherical_printed_a_y_has_the_wrong_sign_on_phi_dd(spherical: Arm) -> None:
    """Printed ``... - r phi_dd sin(theta) cos(phi)``; the derivation gives ``+``."""
    printed, derived = spherical.printed['a_y'], spherical.acceleration[1]
    misprinted_term = -r * phi_dd * sin(theta) * cos(phi)
    assert not _identical(spherical, printed, derived)
    assert _largest_miss(spherical, printed, derived) > MISPRINT_MINIMUM
    assert _identical(spherical, printed - derived, 2 * misprinted_term)
    assert _identical(spherical, printed - 2 * misprinted_term, derived)


def test_spherical_printed_a_z_has_sin_where_cos_belongs(spherical: Arm) -> None:
    """Printed ``- r theta_d^2 sin(theta)``; the derivation gives ``- r theta_d^2 cos(theta)``."""
    printed, derived = spherical.printed['a_z'], spherical.acceleration[2]
    corrected = printed + r * theta_d**2 * sin(theta) - r * theta_d**2 * cos(theta)
    assert not _identical(spherical, printed, derived)
    assert _largest_miss(spherical, printed, derived) > MISPRINT_MINIMUM
    assert _identical(spherical, corrected, derived)


def test_spherical_printed_theta_and_phi_components_of_a_are_correct(spherical: Arm) -> None:
    """The theta and phi brackets of the printed |a| are the projections on e_theta, e_phi."""
    e_theta = sp.Matrix([cos(theta) * cos(phi), cos(theta) * sin(phi), -sin(theta)])
    e_phi = sp.Matrix([-sin(phi), cos(phi), 0])
    assert _identical(spherical, spherical.printed['a_theta'], spherical.acceleration.dot(e_theta))
    assert _identical(spherical, spherical.printed['a_phi'], spherical.acceleration.dot(e_phi))


def test_spherical_printed_acceleration_magnitude_has_r_squared_in_the_radial_term(
    spherical: Arm,
) -> None:
    """
    The spherical arm's printed acceleration magnitude has ``r^2`` in the radial term.

    Printed radial bracket ``r_dd - r theta_d^2 - r^2 phi_d^2 sin^2(theta)``; the derivation
    gives ``r phi_d^2 sin^2(theta)`` (the printed term is not even an acceleration: m^2/s^2).
    """
    p, a = spherical.printed, spherical.acceleration
    e_r = sp.Matrix([sin(theta) * cos(phi), sin(theta) * sin(phi), cos(theta)])
    derived_radial = a.dot(e_r)
    corrected_radial = (
        p['a_radial'] + r**2 * phi_d**2 * sin(theta) ** 2 - r * phi_d**2 * sin(theta) ** 2
    )
    assert not _identical(spherical, p['a_radial'], derived_radial)
    assert _identical(spherical, corrected_radial, derived_radial)
    assert not _identical(spherical, p['a'] ** 2, a.dot(a))
    assert _largest_miss(spherical, p['a'] ** 2, a.dot(a)) > MISPRINT_MINIMUM
    corrected_squared = corrected_radial**2 + p['a_theta'] ** 2 + p['a_phi'] ** 2
    assert _identical(spherical, corrected_squared, a.dot(a))


def test_spherical_corrected_magnitudes_match_the_core(spherical: Arm) -> None:
    robot = load_description('spherical_3dof')
    q, qd, qdd = _states(robot, seed=33)
    motion = gripper_motion(robot, chain_motion(robot, q, qd, qdd))
    p = spherical.printed
    speed = spherical.numeric(p['V'])(q, qd, qdd)
    corrected = sqrt(
        (r_dd - r * theta_d**2 - r * phi_d**2 * sin(theta) ** 2) ** 2
        + p['a_theta'] ** 2
        + p['a_phi'] ** 2
    )
    magnitude = spherical.numeric(corrected)(q, qd, qdd)
    assert np.max(np.abs(np.linalg.norm(motion.velocity, axis=1) - speed)) < SYMPY_TOLERANCE
    assert (
        np.max(np.abs(np.linalg.norm(motion.acceleration, axis=1) - magnitude)) < SYMPY_TOLERANCE
    )
    as_printed = spherical.numeric(p['a'])(q, qd, qdd)
    assert (
        np.max(np.abs(np.linalg.norm(motion.acceleration, axis=1) - as_printed)) > MISPRINT_MINIMUM
    )


# --- angular arm ------------------------------------------------------------------------------


def test_angular_arm_core_matches_the_symbolic_derivation(angular: Arm) -> None:
    q, qd, qdd, motion = _assert_core_matches_derivation(angular, 'angular_3dof', seed=34)
    speed = angular.numeric(angular.printed['v'])(q, qd, qdd)
    assert np.max(np.abs(np.linalg.norm(motion.velocity, axis=1) - speed)) < SYMPY_TOLERANCE


@pytest.mark.parametrize(
    ('printed', 'order', 'component'),
    [('x_d', 1, 0), ('y_d', 1, 1), ('z_d', 1, 2), ('x_dd', 2, 0), ('y_dd', 2, 1), ('z_dd', 2, 2)],
)
def test_angular_printed_velocity_and_acceleration_components_are_correct(
    angular: Arm, printed: str, order: int, component: int
) -> None:
    derived = (angular.velocity if order == 1 else angular.acceleration)[component]
    assert _identical(angular, angular.printed[printed], derived)


def test_angular_printed_speed_is_correct(angular: Arm) -> None:
    v = angular.velocity
    assert _identical(angular, angular.printed['v'] ** 2, v.dot(v))


# --- efforts by a Lagrangian ------------------------------------------------------------------


def _rz(a: sp.Expr) -> sp.Matrix:
    return sp.Matrix([[cos(a), -sin(a), 0], [sin(a), cos(a), 0], [0, 0, 1]])


def _ry(a: sp.Expr) -> sp.Matrix:
    return sp.Matrix([[cos(a), 0, sin(a)], [0, 1, 0], [-sin(a), 0, cos(a)]])


def _ez(length: sp.Expr) -> sp.Matrix:
    return sp.Matrix([0, 0, length])


@dataclass
class Frame:
    """A body frame of the paper's figure: rotation and origin in the base frame, symbolic."""

    rotation: sp.Matrix
    origin: sp.Matrix


def _lagrange_efforts(
    robot: Robot, frames: list[Frame], gripper: Frame, q: tuple, qd: tuple, qdd: tuple
) -> list[sp.Expr]:
    """
    Return the joint efforts from the Euler-Lagrange equations.

    Joint efforts from the Euler-Lagrange equations ``tau = d/dt dL/dqd - dL/dq`` with
    ``L = 1/2 qd^T M(q) qd - V(q)``, written out as

        tau_k = (M qdd + Md qd)_k - 1/2 qd^T (dM/dq_k) qd + dV/dq_k,

    ``M = sum m J_v^T J_v + J_w^T I J_w`` over the links (``frames``) and the payload
    (``gripper`` frame), ``J_v = d r_S / dq`` (centre of mass), ``J_w`` the columns
    ``vee(R^T dR/dq_j)`` (body angular velocity ``w = R^T Rd``, body axes), ``V = -sum m g . r_S``;
    body data from ``robot`` (the bundled YAML).
    """
    bodies = ([(frame, joint.link.body) for frame, joint in zip(frames, robot.joints)]
              + [(gripper, robot.payload)])
    gravity = sp.Matrix([float(x) for x in robot.gravity])
    mass_matrix, potential = sp.zeros(len(q), len(q)), sp.Integer(0)
    for frame, body in bodies:
        com = frame.origin + frame.rotation * sp.Matrix([float(x) for x in body.com])
        linear = com.jacobian(q)
        columns = []
        for a in q:
            spin = frame.rotation.T * frame.rotation.diff(a)
            columns.append(sp.Matrix([spin[2, 1], spin[0, 2], spin[1, 0]]))
        angular = sp.Matrix.hstack(*columns)
        inertia = sp.Matrix(body.inertia.tolist())
        mass_matrix += body.mass * linear.T * linear + angular.T * inertia * angular
        potential -= body.mass * gravity.dot(com)
    rate, accel = sp.Matrix(qd), sp.Matrix(qdd)
    mass_rate = mass_matrix.applyfunc(lambda e: sum(sp.diff(e, a) * b for a, b in zip(q, qd)))
    momentum_rate = mass_matrix * accel + mass_rate * rate
    return [
        momentum_rate[k] - (rate.T * mass_matrix.diff(a) * rate)[0, 0] / 2 + sp.diff(potential, a)
        for k, a in enumerate(q)
    ]


def _paper_efforts(robot: Robot, q: np.ndarray, qd: np.ndarray, qdd: np.ndarray) -> np.ndarray:
    """
    Return the efforts with the paper's inertia moment ``-I_S eps`` only.

    Efforts with the paper's inertia moment ``-I_S eps`` only: our efforts minus each joint's
    share ``(sum_{k>=i} omega_k x I_k omega_k) . z_i`` of the gyroscopic moments (payload body
    in gripper axes on the last link).
    """
    chain = chain_motion(robot, q, qd, qdd)
    R = chain.T[..., :3, :3]
    bodies = [
        (R[:, i], j.link.body.inertia, chain.omega[:, i]) for i, j in enumerate(robot.joints)
    ]
    bodies.append(
        (R[:, -1] @ robot.gripper.origin[:3, :3], robot.payload.inertia, chain.omega[:, -1])
    )
    gyro = [
        np.cross(w, np.einsum('nij,jk,nlk,nl->ni', rot, inertia, rot, w))
        for rot, inertia, w in bodies
    ]
    gyro[-2] = gyro[-2] + gyro.pop()
    downstream = np.cumsum(np.stack(gyro, axis=1)[:, ::-1], axis=1)[:, ::-1]
    efforts = reactions(robot, chain).effort.copy()
    for i, joint in enumerate(robot.joints):
        if joint.type.value == 'revolute':
            efforts[:, i] -= np.einsum('ni,ni->n', downstream[:, i], R[:, i] @ joint.axis)
    return efforts


def _compare_efforts(
    robot: Robot, efforts: list[sp.Expr], q_syms: tuple, qd_syms: tuple, qdd_syms: tuple, seed: int
) -> None:
    """Our efforts equal the Lagrangian's; the paper's ``-I_S eps`` alone does not."""
    f = sp.lambdify(q_syms + qd_syms + qdd_syms, sp.Matrix(efforts), modules='numpy', cse=True)
    q, qd, qdd = _states(robot, seed)
    ours = reactions(robot, chain_motion(robot, q, qd, qdd)).effort
    expected = np.array(
        [np.asarray(f(*q[k], *qd[k], *qdd[k]), dtype=float).ravel() for k in range(STATES)]
    )
    assert np.max(np.abs(ours - expected)) < SYMPY_TOLERANCE, np.max(np.abs(ours - expected))
    assert np.max(np.abs(expected)) > 1.0  # the comparison is not between two zeros
    assert np.max(np.abs(_paper_efforts(robot, q, qd, qdd) - expected)) > MISPRINT_MINIMUM


def test_angular_arm_efforts_match_a_lagrangian_derivation(angular: Arm) -> None:
    robot = load_description('angular_3dof')
    column = Frame(_rz(phi), sp.zeros(3, 1))
    upper = Frame(_rz(phi) * _ry(theta1), _ez(ANGULAR_L))
    fore = Frame(upper.rotation * _ry(theta2), upper.origin + upper.rotation * _ez(ANGULAR_L1))
    gripper = Frame(fore.rotation, fore.origin + fore.rotation * _ez(ANGULAR_L2))
    # The figure's frames put M where the paper's x, y, z say.
    lengths = {l: ANGULAR_L, l1: ANGULAR_L1, l2: ANGULAR_L2}
    assert all(_is_trig_identity(e) for e in gripper.origin - angular.position.subs(lengths))
    efforts = _lagrange_efforts(
        robot, [column, upper, fore], gripper, angular.q, angular.qd, angular.qdd
    )
    _compare_efforts(robot, efforts, angular.q, angular.qd, angular.qdd, seed=35)


def test_spherical_arm_efforts_match_a_lagrangian_derivation(spherical: Arm) -> None:
    robot = load_description('spherical_3dof')
    turret = Frame(_rz(phi), sp.zeros(3, 1))
    housing = Frame(_rz(phi) * _ry(theta), sp.zeros(3, 1))
    ram = Frame(housing.rotation, housing.rotation * _ez(r))
    assert all(_is_trig_identity(e) for e in ram.origin - spherical.position)
    efforts = _lagrange_efforts(
        robot, [turret, housing, ram], ram, spherical.q, spherical.qd, spherical.qdd
    )
    _compare_efforts(robot, efforts, spherical.q, spherical.qd, spherical.qdd, seed=36)
