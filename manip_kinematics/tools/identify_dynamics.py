"""
``identify_dynamics``: each joint's drive (friction, offset, armature, torque constant) from a bag.

    identify_dynamics BAG -o OUT.yaml --description D [--links | --payload] [--topic T]
                      [--effort-meaning M] [--held-out F] [--differentiator savgol|central]
                      [--window N] [--order P] [--max-samples N] [--quiet] [--force]

(the options shared with ``identify_payload``: :mod:`~manip_kinematics.tools.identify_options`)

The recording is of excitation motion with measured efforts. The samples are read and
differentiated as ``identify_payload`` and ``process_bag`` do (the live node's rules; measured
velocities where finite). The rigid-body efforts ``tau_rb`` of the description (its links and
payload, :func:`~manip_kinematics.method.outputs.compute_outputs`) are held, and the drive model
(:mod:`manip_kinematics.method.drive`) is linear in its parameters, joint by joint:

    torque (N m):   e_j - tau_rb,j = Fc tanh(qd_j/eps) + Fv qd_j + tau_0 + I_a qdd_j
    current (A):    e_j = (tau_rb,j + Fc tanh(qd_j/eps) + Fv qd_j + tau_0 + I_a qdd_j) / c_j,
                    c_j = sign_j k_t,j G_j

so each joint is a linear least-squares fit of 4 parameters (torque) or 5 (current: ``beta =
(1/c, Fc/c, Fv/c, tau_0/c, I_a/c)``, the error in the measured current; then ``c = 1/beta_0``,
the others ``beta_k / beta_0``, their standard errors by the delta method). ``eps`` is held at
the description's ``coulomb_smoothing``; a current offset ``i0`` is not separable from
``tau_0`` and is folded into it (``tau_0 + c i0``). The torque constant is determined only
where the rigid body loads the joint: a joint whose ``tau_rb`` is small next to the noise (a
last wrist joint without a tool) gets a relative standard error of ``c`` above
:data:`SCALE_RELATIVE_ERROR`, and then none of its parameters is determined (they are all
divided by ``c``). The first ``1 - held_out`` of the samples are fitted; the rest predict, and
the report gives the prediction error there (N m; for currents times ``|c|``).

For each joint the report gives every parameter with its standard error (``sigma^2 (X^T
X)^-1``, ``sigma^2`` the residual variance), the condition number of the columns scaled to unit
RMS, and the parameters the recording **cannot determine** (a scaled singular value below
:data:`~manip_kinematics.method.link_identification.UNDETERMINED` of the largest: a joint
that does not move, never reverses, or never
accelerates), or whose standard error is above :data:`MAX_STANDARD_ERROR`. Those are not
written: the description's values stay and the report names them.
A negative friction or armature is written as 0 and said so.

With ``--links`` the links' inertial parameters are identified too, with the drives in one
least-squares system (torques only): the base parameters of the links
(:mod:`manip_kinematics.method.base_parameters`, the payload held at the description's), each
with its standard error, the condition number, the base parameters the recording does not
determine (kept from the description) and the held-out error; then the physically consistent
bodies nearest that fit (a constrained least squares in log-Cholesky parameters:
:func:`~manip_kinematics.method.base_parameters.consistent_fit`), written into OUT's links. The
first joint's armature is never separable from the links' inertia about its axis: it is held at
the description's and the links take it.

With ``--payload`` the payload's 10 inertial parameters ``pi`` (about M, gripper axes:
:mod:`manip_kinematics.method.payload_regressor`) are identified with the drives, in one
weighted fit over every joint (:class:`_PayloadSystem`): the measured effort is ``e_j = b_j
(tau_0,j + A_j pi + Y_d,j d_j)``, ``tau_0`` the rigid-body effort without a payload, ``A = J^T
Y`` the payload's effort rows, ``b_j = 1`` for torques and ``1 / c_j`` for currents (the error
in the measured current). For torques that is linear; for currents bilinear in ``b_j`` and
``pi``, fitted by Gauss-Newton on the summed normal equations of ``[tau_0, A, Y_d]``, started
from the payload fitted on the joints whose own fit found their constant. The payload loads the
last wrist, so its constant is determined too when the payload's COM is off that axis. Each
joint is weighed by ``1 / sigma_j^2`` from a first equal-weight fit. A parameter of an
undetermined direction or with a standard error above :data:`MAX_PAYLOAD_ERROR` is held at the
description's (an inertia term holds all six: the description's inertia about the COM, with the
fitted mass and COM; when only its standard errors hold it, the mass and COM written are those
of the 10-parameter fit, as ``identify_payload --fit auto``), and the report says so; a
fitted inertia that is no body is not written either. ``--payload`` with ``--links`` is
refused: the payload is fixed to the last link, and to the efforts the two are one rigid body.
OUT's ``payload:`` block is the payload identified.

OUT is D with each joint's ``drive:`` block (and with ``--links`` each ``link:``) replaced by
what was identified, and the report as comments: a description the node (``description:=OUT``)
and every tool (``--description OUT``) accept.
"""

from __future__ import annotations

import argparse
from collections import deque
from collections.abc import Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path
import sys
from typing import Any

from manip_kinematics.arrays import FloatArray
from manip_kinematics.compiled.kernel import make_computer
from manip_kinematics.errors import Problem
from manip_kinematics.method.base_parameters import (
    base_parameters,
    BaseParameters,
    MAX_ITERATIONS,
    to_log_cholesky,
)
from manip_kinematics.method.drive import DRIVE_PARAMETERS, DriveModel
from manip_kinematics.method.link_identification import (
    equilibrated_inverse,
    LinkEquations,
    solve_links,
    UNDETERMINED,
)
from manip_kinematics.method.link_regressor import link_body, link_parameters, link_regressor
from manip_kinematics.method.outputs import compute_outputs
from manip_kinematics.method.payload_regressor import (
    body_jacobian,
    EffortRows,
    INERTIA,
    inertia_terms,
    parallel_axis_terms,
    PARAMETER_NAMES,
    PARAMETERS as PAYLOAD_PARAMETERS,
    payload_body,
    payload_parameters,
)
from manip_kinematics.model.bounded_input import DESCRIPTION_BYTES, load_yaml, read_bounded
from manip_kinematics.model.description import (
    bundled_descriptions,
    DRIVE_KEYS,
    EffortMeaning,
    inertia_problem,
    JointDrive,
    load_description,
    load_description_text,
    RigidBody,
    Robot,
)
from manip_kinematics.model.transforms import dh_transform
from manip_kinematics.tools.bag.common import absolute_topic, BagError, ReadStats
from manip_kinematics.tools.bag.reader import JointStateBag
from manip_kinematics.tools.common import option_problem, Progress, run_tool, ToolError
from manip_kinematics.tools.external_estimate import effort_meaning_option
from manip_kinematics.tools.identify_options import (
    add_identify_arguments,
    differentiator_option,
    kernel_problems,
    protected_inputs,
)
from manip_kinematics.tools.identify_payload import (
    check_output_file,
    PayloadRows,
    write_file_atomic,
)
from manip_kinematics.tools.process_bag import (
    DEFAULT_METHOD,
    DEFAULT_ORDER,
    DEFAULT_TOPIC,
    DEFAULT_WINDOW,
    differentiate_chunks,
    Differentiator,
)
import numpy as np
import numpy.typing as npt
import yaml

DEFAULT_CHUNK = 5_000
"""Samples per processing chunk."""
DEFAULT_MAX_SAMPLES = 2_000_000
"""Most messages read (about 1 hour at 500 Hz)."""
DEFAULT_HELD_OUT = 0.25
"""Share of the recording, at its end, kept out of the fit to measure the prediction error."""
MAX_STANDARD_ERROR = {'coulomb': 0.1, 'viscous': 0.1, 'offset': 0.1, 'armature': 0.01}
"""A parameter with a larger standard error is not determined (N m or N, N m s/rad or N s/m,
kg m^2 or kg): a column that only noise excites (a joint held still: its accelerations are
differentiated encoder noise) is well conditioned but carries no information."""
SCALE_RELATIVE_ERROR = 0.05
"""A torque constant with a larger relative standard error is not determined."""
PARTICIPATION = 0.3
"""A parameter takes part in an undetermined direction when its share of it is above this."""
INERTIA_KEYS = ('ixx', 'iyy', 'izz', 'ixy', 'ixz', 'iyz')
TORQUE_PARAMETERS = ('coulomb', 'viscous', 'offset', 'armature')
CURRENT_PARAMETERS = ('scale', 'coulomb', 'viscous', 'offset', 'armature')


@dataclass
class _Joint:
    """The normal equations of one joint, and its held-out rows."""

    parameters: tuple[str, ...]
    xtx: FloatArray
    xty: FloatArray
    yty: float = 0.0
    count: int = 0
    held_x: list[FloatArray] = field(default_factory=list)
    held_y: list[FloatArray] = field(default_factory=list)

    @staticmethod
    def empty(parameters: tuple[str, ...]) -> _Joint:
        p = len(parameters)
        return _Joint(parameters, np.zeros((p, p)), np.zeros(p))

    def add(self, x: FloatArray, y: FloatArray) -> None:
        self.xtx += x.T @ x
        self.xty += x.T @ y
        self.yty += float(y @ y)
        self.count += int(y.shape[0])


@dataclass(frozen=True)
class JointFit:
    """
    One joint's identified drive.

    ``values`` and ``errors`` (standard errors) by parameter name (``scale``: ``sign k_t G``,
    N m/A), ``undetermined`` the names the recording cannot determine, ``clipped`` those fitted
    negative and written as 0; ``condition`` of the scaled columns; ``rms_fit`` and
    ``rms_held_out`` the effort error (N m or N) on the fitted and the held-out samples.
    """

    name: str
    values: dict[str, float]
    errors: dict[str, float]
    undetermined: tuple[str, ...]
    clipped: tuple[str, ...]
    condition: float
    rms_fit: float
    rms_held_out: float
    samples: int
    held_out: int


@dataclass(frozen=True)
class LinksFit:
    """
    The links' base parameters (``--links``; :mod:`manip_kinematics.method.link_identification`).

    ``estimate`` and ``errors`` (standard errors, ``inf`` where undetermined) of the base
    parameters ``beta`` by unconstrained least squares, ``consistent`` the ``beta`` of the
    physically consistent ``bodies`` (one per link: mass, COM, inertia about the COM, link
    axes); ``undetermined``: the base parameters the recording does not determine (kept from the
    description), in words; ``rms_held_out`` per joint (N m or N) of the consistent fit.
    """

    base: BaseParameters
    estimate: FloatArray
    errors: FloatArray
    consistent: FloatArray
    bodies: tuple[RigidBody, ...]
    undetermined: tuple[str, ...]
    condition: float
    rms_held_out: FloatArray
    iterations: int


@dataclass(frozen=True)
class DynamicsIdentification:
    """Every joint's fit (and the links' with ``--links``) and how it was made."""

    joints: tuple[JointFit, ...]
    meaning: EffortMeaning
    stats: ReadStats
    settings: dict[str, Any]
    links: LinksFit | None = None
    payload: PayloadIdentification | None = None


def _columns(drives: DriveModel, j: int, effort: FloatArray, qd: FloatArray,
             qdd: FloatArray, tau_rb: FloatArray, current: bool) -> tuple[FloatArray, FloatArray]:
    """Return joint ``j``'s regressor ``X`` and target ``y`` (module doc)."""
    y_drive = drives.regressor(qd, qdd)[:, j, :]  # tanh, qd, 1, qdd
    if current:
        return np.column_stack([tau_rb[:, j], y_drive]), effort[:, j]
    return y_drive, effort[:, j] - tau_rb[:, j]


def _solve(joint: _Joint) -> tuple[FloatArray, FloatArray, list[int], float, float]:
    """
    Return the fit of one joint's normal equations.

    ``(theta, covariance, undetermined indices, condition, rms residual)``: least squares in
    columns scaled to unit RMS, the undetermined directions left out (minimum norm).
    """
    n = max(joint.count, 1)
    rms = np.sqrt(np.maximum(np.diag(joint.xtx) / n, 0.0))
    usable = rms > 0.0
    scale = np.where(usable, rms, 1.0)
    a = joint.xtx / np.outer(scale, scale) / n
    b = joint.xty / scale / n
    values, vectors = np.linalg.eigh(a)
    singular = np.sqrt(np.maximum(values, 0.0))
    largest = float(singular.max()) if singular.size else 0.0
    kept = singular > UNDETERMINED * largest
    undetermined = set(np.flatnonzero(~usable).tolist())
    for k in np.flatnonzero(~kept):
        undetermined.update(np.flatnonzero(vectors[:, k] ** 2 > PARTICIPATION).tolist())
    inverse = (vectors[:, kept] / values[kept]) @ vectors[:, kept].T
    theta_scaled = inverse @ b
    theta = theta_scaled / scale
    rss = max(joint.yty - 2 * float(theta @ joint.xty) + float(theta @ joint.xtx @ theta), 0.0)
    dof = max(joint.count - int(kept.sum()), 1)
    sigma2 = rss / dof
    covariance = sigma2 * inverse / n / np.outer(scale, scale)
    condition = float(largest / singular[kept].min()) if kept.any() else float('inf')
    return theta, covariance, sorted(undetermined), condition, float(np.sqrt(rss / n))


def _torque_units(beta: FloatArray, covariance: FloatArray,
                  undetermined: list[int]) -> tuple[FloatArray, FloatArray, list[int]]:
    """
    Return a current fit's ``(c, Fc, Fv, tau_0, I_a)``, their standard errors, undetermined.

    From ``beta = (1/c, Fc/c, ...)``: ``c = 1/beta_0``, ``theta_k = beta_k / beta_0``; by the
    delta method ``var(theta_k) = (var_k - 2 theta_k cov_k0 + theta_k^2 var_0) / beta_0^2`` and
    ``se(c) = se(beta_0) / beta_0^2``.
    """
    b0 = float(beta[0])
    if b0 == 0.0 or 0 in undetermined:
        return np.full(beta.shape, np.nan), np.full(beta.shape, np.inf), list(range(beta.size))
    theta = beta / b0
    theta[0] = 1.0 / b0
    errors = np.empty_like(beta)
    errors[0] = np.sqrt(max(covariance[0, 0], 0.0)) / b0 ** 2
    for k in range(1, beta.size):
        variance = (covariance[k, k] - 2 * theta[k] * covariance[k, 0]
                    + theta[k] ** 2 * covariance[0, 0]) / b0 ** 2
        errors[k] = np.sqrt(max(variance, 0.0))
    if errors[0] > SCALE_RELATIVE_ERROR * abs(theta[0]):
        return theta, np.full(beta.shape, np.inf), list(range(beta.size))
    return theta, errors, undetermined


@dataclass
class _LinkSystem:
    """The links' and drives' normal equations (``--links``) and the held-out rows."""

    equations: LinkEquations
    prior: FloatArray
    held_x: list[FloatArray] = field(default_factory=list)
    held_y: list[FloatArray] = field(default_factory=list)

    @staticmethod
    def of(robot: Robot) -> _LinkSystem:
        """Return the empty system; a description link that is no body is refused."""
        prior = link_parameters(robot)
        problems = []
        for k, joint in enumerate(robot.joints):
            try:
                to_log_cholesky(prior[10 * k:10 * (k + 1)])
            except ValueError as exc:
                problems.append(f'joints[{k}].link ({joint.link.name}): {exc}')
        if problems:
            raise ToolError("--links starts from the description's links, which must be "
                            'physical bodies: ' + '; '.join(problems))
        return _LinkSystem(LinkEquations(base_parameters(robot), robot.dof), prior)

    def add(self, robot: Robot, drives: DriveModel, q: FloatArray, qd: FloatArray,
            qdd: FloatArray, measured: FloatArray, tau_rb: FloatArray,
            fitted: npt.NDArray[np.bool_]) -> None:
        """Add a chunk: the payload's effort ``tau_P = tau_rb - W pi_prior`` held."""
        regressor = link_regressor(robot, q, qd, qdd)
        target = measured - (tau_rb - regressor @ self.prior)
        rows = self.equations.rows(regressor, drives.regressor(qd, qdd))
        self.equations.add(rows[fitted], target[fitted])
        if (~fitted).any():
            self.held_x.append(rows[~fitted])
            self.held_y.append(target[~fitted])

    def solve(self, drives: DriveModel,
              fits: list[JointFit]) -> tuple[LinksFit, list[JointFit]]:
        """Return the links' fit and each joint's drive fit from the joint system."""
        prior_drives = np.column_stack([getattr(drives, k) for k in DRIVE_PARAMETERS])
        solution = solve_links(self.equations, self.prior, prior_drives)
        base = self.equations.base
        r = base.count
        held = np.zeros(drives.dof)
        held_count = 0
        if self.held_x:
            x, y = np.concatenate(self.held_x), np.concatenate(self.held_y)
            held = np.sqrt(np.mean((x @ solution.consistent_x - y) ** 2, axis=0))
            held_count = int(y.shape[0])
        joints = []
        for j, fit in enumerate(fits):
            columns = range(r + len(DRIVE_PARAMETERS) * j, r + len(DRIVE_PARAMETERS) * (j + 1))
            errors = {k: float(solution.errors[c]) for k, c in zip(DRIVE_PARAMETERS, columns)}
            values = dict(zip(DRIVE_PARAMETERS, (float(v) for v in solution.drives[j])))
            undetermined = tuple(
                k for k, c in zip(DRIVE_PARAMETERS, columns)
                if c in solution.undetermined
                or (k in MAX_STANDARD_ERROR and errors[k] > MAX_STANDARD_ERROR[k]))
            clipped = tuple(k for k in ('coulomb', 'viscous', 'armature')
                            if values[k] < 0.0 and k not in undetermined)
            joints.append(JointFit(fit.name, values, errors, undetermined, clipped,
                                   solution.condition, float(solution.joint_noise[j]),
                                   float(held[j]), self.equations.samples, held_count))
        links = solution.consistent.reshape(drives.dof, -1)
        undetermined_base = tuple(base.describe(k) for k in solution.undetermined if k < r)
        return LinksFit(base, solution.solution[:r], solution.errors[:r],
                        solution.consistent_x[:r], tuple(link_body(p) for p in links),
                        undetermined_base, solution.condition, held,
                        solution.iterations), joints


# --- the payload in the joint system (--payload) ------------------------------------------------

MAX_PAYLOAD_ERROR = (0.02, 0.002, 0.002, 0.002) + (1e-3,) * 6
"""Largest standard error of a determined payload parameter: mass (kg), ``m c`` (kg m), inertia
about M (kg m^2, as ``identify_payload --fit auto`` keeps an inertia)."""
MAX_ROUNDS = 10
"""Most rounds of holding undetermined parameters and fitting the rest again."""
GAUSS_NEWTON_ITERATIONS = 50
"""Most Gauss-Newton steps of the payload fit (a torque fit takes one, a current fit a few)."""
LINE_SEARCH_HALVINGS = 30
"""Most halvings of a Gauss-Newton step that does not lower the weighted residual."""
GAUSS_NEWTON_TOLERANCE = 1e-10
"""A step below this (relative) ends the Gauss-Newton iterations."""


@dataclass(frozen=True)
class PayloadIdentification:
    """
    The payload identified with the drives (``--payload``).

    ``parameters`` ``pi`` (about M, gripper axes: :mod:`~manip_kinematics.method.
    payload_regressor`) with ``errors`` (standard errors, ``inf`` where held); ``body`` the
    payload written (None: the fitted mass is not positive, the description's kept) with
    ``mass_se`` (kg), ``com_se`` (m) and ``inertia_se`` (about the COM) by the delta method;
    ``undetermined``: the names of ``pi`` the recording does not determine (held at the
    description's); ``inertia_kept``: the inertia about the COM is the description's (the
    recording cannot see it, or its fit is no physical body: ``problem``).
    """

    parameters: FloatArray
    errors: FloatArray
    body: RigidBody | None
    mass_se: float
    com_se: FloatArray
    inertia_se: FloatArray
    undetermined: tuple[str, ...]
    inertia_kept: bool
    condition: float
    problem: str | None = None


@dataclass(frozen=True)
class _Step:
    """
    A least-squares step over the free parameters (:func:`_equilibrated_solve`).

    ``inverse`` of the normal matrix on the determined directions; ``singular`` (descending),
    ``kept`` and ``vectors`` of the equilibrated matrix; ``unusable``: zero columns.
    """

    delta: FloatArray
    inverse: FloatArray
    singular: FloatArray
    kept: npt.NDArray[np.bool_]
    vectors: FloatArray
    unusable: npt.NDArray[np.bool_]


def _equilibrated_solve(hessian: FloatArray, rhs: FloatArray,
                        free: npt.NDArray[np.bool_]) -> _Step:
    """
    Solve ``H delta = g`` over the ``free`` parameters.

    Columns equilibrated (``D = diag(H)^-1/2``), ``D H D = V L V^T``, directions with a scaled
    singular value below :data:`~manip_kinematics.method.link_identification.UNDETERMINED`
    of the largest left out (minimum norm).
    """
    h = hessian[np.ix_(free, free)]
    fit = equilibrated_inverse(h)
    return _Step(fit.inverse @ rhs[free], fit.inverse, fit.singular, fit.kept, fit.vectors,
                 ~(np.diag(h) > 0.0))


@dataclass
class _PayloadSystem:
    """
    The payload's 10 parameters beside every joint's drive parameters: one weighted fit.

    Per joint ``j``, with ``tau_0`` the rigid-body effort without a payload, ``A = J_local^T Y``
    the payload's effort rows (:func:`~manip_kinematics.method.payload_regressor.effort_rows`)
    and ``Y_d`` the drive columns, the measured effort is

        e_j = b_j (tau_0,j + A_j pi + Y_d,j d_j) = X_j z_j,   X_j = [tau_0,j, A_j, Y_d,j],
        z_j = (b_j, b_j pi, b_j d_j)

    with ``b_j = 1`` for torques (linear) and ``b_j = 1 / c_j`` for currents (the error in the
    measured current; bilinear in ``b_j`` and ``pi``). The normal equations of ``X_j`` are
    summed per joint, and ``theta = (pi, (b_j, b_j d_j) per joint)`` fitted on them by
    Gauss-Newton (:meth:`solve`).
    """

    dof: int
    current: bool
    prior: FloatArray
    gram: FloatArray
    moment: FloatArray
    square: FloatArray
    samples: int = 0
    held_x: list[FloatArray] = field(default_factory=list)
    held_y: list[FloatArray] = field(default_factory=list)

    @staticmethod
    def of(robot: Robot, current: bool) -> _PayloadSystem:
        size = 1 + PAYLOAD_PARAMETERS + len(TORQUE_PARAMETERS)
        return _PayloadSystem(robot.dof, current, payload_parameters(robot.payload),
                              np.zeros((robot.dof, size, size)), np.zeros((robot.dof, size)),
                              np.zeros(robot.dof))

    def add(self, rows: EffortRows, drives: DriveModel, qd: FloatArray, qdd: FloatArray,
            measured: FloatArray, fitted: npt.NDArray[np.bool_]) -> None:
        """Add a chunk of effort rows ``rows`` (class doc)."""
        x = np.concatenate([rows.model_effort[..., None], rows.regressor,
                            drives.regressor(qd, qdd)], axis=-1)
        self.gram += np.einsum('snp,snq->npq', x[fitted], x[fitted])
        self.moment += np.einsum('snp,sn->np', x[fitted], measured[fitted])
        self.square += np.einsum('sn,sn->n', measured[fitted], measured[fitted])
        self.samples += int(fitted.sum())
        if (~fitted).any():
            self.held_x.append(x[~fitted])
            self.held_y.append(measured[~fitted])

    def _z(self, theta: FloatArray) -> FloatArray:
        """Return every joint's ``z_j = (b_j, b_j pi, b_j d_j)`` ``(n, 15)``."""
        pi = theta[:PAYLOAD_PARAMETERS]
        joints = theta[PAYLOAD_PARAMETERS:].reshape(self.dof, -1)
        b = joints[:, 0]
        z: FloatArray = np.concatenate([b[:, None], b[:, None] * pi[None, :], joints[:, 1:]],
                                       axis=1)
        return z

    def _jacobian(self, theta: FloatArray) -> FloatArray:
        """Return ``d z_j / d theta`` ``(n, 15, 10 + 5 n)``."""
        pi = theta[:PAYLOAD_PARAMETERS]
        b = theta[PAYLOAD_PARAMETERS:].reshape(self.dof, -1)[:, 0]
        width = 1 + len(TORQUE_PARAMETERS)
        out = np.zeros((self.dof, self.gram.shape[1], theta.size))
        for j in range(self.dof):
            column = PAYLOAD_PARAMETERS + width * j
            out[j, 1:1 + PAYLOAD_PARAMETERS, :PAYLOAD_PARAMETERS] = b[j] * np.eye(
                PAYLOAD_PARAMETERS)
            out[j, 0, column] = 1.0
            out[j, 1:1 + PAYLOAD_PARAMETERS, column] = pi
            out[j, 1 + PAYLOAD_PARAMETERS:, column + 1:column + width] = np.eye(width - 1)
        return out

    def residual_squares(self, theta: FloatArray) -> FloatArray:
        """Return ``sum_k (e_kj - X_kj z_j)^2`` per joint."""
        z = self._z(theta)
        value = (self.square - 2.0 * np.einsum('np,np->n', self.moment, z)
                 + np.einsum('np,npq,nq->n', z, self.gram, z))
        squares: FloatArray = np.maximum(value, 0.0)
        return squares

    def _held_inertia(self, theta: FloatArray) -> FloatArray:
        """Return ``I_M`` of the prior's inertia about its COM with ``theta``'s ``m`` and ``h``."""
        mass, h = float(theta[0]), theta[1:4]
        if not mass > 0.0:
            return self.prior[INERTIA]
        prior_c = payload_body(self.prior).inertia if self.prior[0] > 0.0 else np.zeros((3, 3))
        terms: FloatArray = inertia_terms(prior_c) + parallel_axis_terms(h, mass)
        return terms

    def _gauss_newton(self, theta: FloatArray, weights: FloatArray,
                      free: npt.NDArray[np.bool_]) -> tuple[FloatArray, _Step]:
        """Return ``theta`` after Gauss-Newton steps on the ``free`` parameters, the last step."""
        theta = theta.copy()
        step = None
        for _ in range(GAUSS_NEWTON_ITERATIONS):
            if not free[INERTIA].all():
                theta[INERTIA] = self._held_inertia(theta)
            jacobian = self._jacobian(theta)
            z = self._z(theta)
            gradient = self.moment - np.einsum('npq,nq->np', self.gram, z)
            hessian = np.einsum('n,npa,npq,nqb->ab', weights, jacobian, self.gram, jacobian)
            rhs = np.einsum('n,npa,np->a', weights, jacobian, gradient)
            step = _equilibrated_solve(hessian, rhs, free)
            cost = float(weights @ self.residual_squares(theta))
            for _ in range(LINE_SEARCH_HALVINGS):  # a bilinear fit: halve a step that does worse
                trial = theta.copy()
                trial[free] += step.delta
                if float(weights @ self.residual_squares(trial)) <= cost:
                    break
                step = replace(step, delta=step.delta / 2.0)
            theta[free] += step.delta
            if np.all(np.abs(step.delta) <= GAUSS_NEWTON_TOLERANCE * (1.0 + np.abs(theta[free]))):
                break
        assert step is not None
        return theta, step

    def _joints_given_payload(self, theta: FloatArray) -> FloatArray:
        """
        Return ``theta`` with every joint's ``u = (b, b d)`` fitted on its payload ``pi``.

        ``z_j = M u``, ``M = [[1, 0], [pi, 0], [0, E]]``: ``u = (M^T G M)^-1 M^T m`` (linear).
        """
        theta = theta.copy()
        width = 1 + len(TORQUE_PARAMETERS)
        lift = np.zeros((self.gram.shape[1], width))
        lift[0, 0] = 1.0
        lift[1:1 + PAYLOAD_PARAMETERS, 0] = theta[:PAYLOAD_PARAMETERS]
        lift[1 + PAYLOAD_PARAMETERS:, 1:] = np.eye(width - 1)
        for j in range(self.dof):
            k0 = PAYLOAD_PARAMETERS + width * j
            normal = lift.T @ self.gram[j] @ lift
            theta[k0:k0 + width] = np.linalg.lstsq(normal, lift.T @ self.moment[j],
                                                   rcond=None)[0]
        return theta

    def solve(self, drives: DriveModel, names: Sequence[str],
              fits: Sequence[JointFit]) -> tuple[PayloadIdentification, list[JointFit]]:
        """
        Fit ``theta`` by weighted least squares (class doc), the payload and every drive.

        Each joint weighed by ``1 / sigma_j^2`` (``sigma_j`` its residual, in its measured unit)
        from a first equal-weight fit; a parameter of an undetermined direction or with a
        standard error above its bound is held (the payload's at the description's, an inertia
        term holding all six at the description's inertia about the COM; a torque constant at
        the description's, or none: that joint then carries no torque) and the rest fitted
        again. Started from the description's payload and each joint's own drive fit ``fits``.
        """
        width = 1 + len(TORQUE_PARAMETERS)
        start = np.zeros((self.dof, width))
        prior_b = np.zeros(self.dof)
        for j, fit in enumerate(fits):
            c = fit.values.get('scale', 1.0)
            prior_c = float(drives.scale[j]) if self.current else 1.0
            prior_b[j] = 1.0 / prior_c if np.isfinite(prior_c) and prior_c != 0.0 else 0.0
            b = 1.0 / c if np.isfinite(c) and c != 0.0 else (prior_b[j] or 1.0)
            start[j, 0] = b
            start[j, 1:] = b * np.array([fit.values[k] if np.isfinite(fit.values[k]) else 0.0
                                         for k in TORQUE_PARAMETERS])
        theta = np.concatenate([self.prior, start.reshape(-1)])
        free = np.ones(theta.size, dtype=bool)
        b_index = PAYLOAD_PARAMETERS + width * np.arange(self.dof)
        if not self.current:
            free[b_index] = False  # b_j = 1
        held = theta.copy()
        full: tuple[FloatArray, FloatArray] | None = None
        if self.current:
            # the payload first from the joints whose own fit found their constant, then each
            # joint's (b, b d) on it (linear), then all together
            known = np.array(['scale' not in fit.undetermined for fit in fits])
            if known.any() and not known.all():
                theta, _ = self._gauss_newton(theta, known.astype(float), free)
            theta = self._joints_given_payload(theta)
        theta, _ = self._gauss_newton(theta, np.ones(self.dof), free)
        noise = np.sqrt(self.residual_squares(theta) / max(self.samples, 1))
        top = float(noise.max())
        weights = 1.0 / np.maximum(noise, 1e-6 * top) ** 2 if top > 0.0 else np.ones(self.dof)
        for _ in range(MAX_ROUNDS):
            theta, step = self._gauss_newton(theta, weights, free)
            index = np.flatnonzero(free)
            out = set(index[step.unusable].tolist())
            for k in np.flatnonzero(~step.kept):
                out.update(index[step.vectors[:, k] ** 2 > PARTICIPATION].tolist())
            dof_left = max(self.samples * self.dof - int(step.kept.sum()), 1)
            sigma2 = float(weights @ self.residual_squares(theta)) / dof_left
            covariance = np.zeros((theta.size, theta.size))
            covariance[np.ix_(free, free)] = sigma2 * step.inverse
            values, errors = self._physical(theta, covariance)
            bound = np.concatenate([np.array(MAX_PAYLOAD_ERROR), np.tile(
                [np.inf] + [MAX_STANDARD_ERROR[k] for k in TORQUE_PARAMETERS], self.dof)])
            bound[b_index] = SCALE_RELATIVE_ERROR * np.abs(values[b_index])
            out.update(np.flatnonzero(free & (errors > bound)).tolist())
            if out & set(range(INERTIA.start, INERTIA.stop)):
                out.update(range(INERTIA.start, INERTIA.stop))  # the inertia held whole
            if not out:
                break
            if free[INERTIA].all() and not out & set(range(INERTIA.start)) and (
                    out & set(range(INERTIA.start, INERTIA.stop))):
                # as identify_payload --fit auto: the mass and COM of the 10-parameter fit
                full = (theta[:INERTIA.start].copy(),
                        covariance[:INERTIA.start, :INERTIA.start].copy())
            free[sorted(out)] = False
            theta[~free] = held[~free]
            for j in range(self.dof):
                if not free[b_index[j]]:
                    # a torque constant held: the description's (none: b = 0, no torque rows)
                    theta[b_index[j]] = prior_b[j]
                    scaled = slice(b_index[j] + 1, b_index[j] + width)
                    theta[scaled] = prior_b[j] * held[scaled] / (held[b_index[j]] or 1.0)
        values, errors = self._physical(theta, covariance)
        errors[~free] = np.inf
        condition = (float(step.singular[0] / step.singular[step.kept][-1])
                     if step.kept.any() else float('inf'))
        if full is not None and free[:INERTIA.start].all():
            mass_com = full
        else:
            mass_com = (theta[:INERTIA.start], covariance[:INERTIA.start, :INERTIA.start])
        payload = self._payload(theta, errors, covariance, free, condition, mass_com)
        held_rms = np.zeros(self.dof)
        held_count = 0
        to_torque = np.abs(values[b_index]) if self.current else np.ones(self.dof)
        if self.held_x:
            x, y = np.concatenate(self.held_x), np.concatenate(self.held_y)
            held_rms = np.sqrt(np.mean((np.einsum('snp,np->sn', x, self._z(theta)) - y) ** 2,
                                       axis=0)) * to_torque
            held_count = int(y.shape[0])
        noise = np.sqrt(self.residual_squares(theta) / max(self.samples, 1)) * to_torque
        keys = CURRENT_PARAMETERS if self.current else TORQUE_PARAMETERS
        out_fits = []
        for j, name in enumerate(names):
            block = b_index[j] + (np.arange(width) if self.current else np.arange(1, width))
            joint_values = {k: float(values[c]) for k, c in zip(keys, block)}
            joint_errors = {k: float(errors[c]) for k, c in zip(keys, block)}
            undetermined = tuple(k for k, c in zip(keys, block) if not free[c])
            if self.current and 'scale' in undetermined:  # nothing is determined without c
                undetermined = keys
                joint_errors = {k: float('inf') for k in keys}
            clipped = tuple(k for k in ('coulomb', 'viscous', 'armature')
                            if joint_values[k] < 0.0 and k not in undetermined)
            out_fits.append(JointFit(name, joint_values, joint_errors, undetermined, clipped,
                                     condition, float(noise[j]), float(held_rms[j]),
                                     self.samples, held_count))
        return payload, out_fits

    def _physical(self, theta: FloatArray,
                  covariance: FloatArray) -> tuple[FloatArray, FloatArray]:
        """
        Return ``theta`` with each joint's ``(b, b d)`` as ``(c, d)``, their standard errors.

        ``c = 1 / b``, ``d = (b d) / b``; by the delta method ``se(c) = se(b) / b^2`` and
        ``var(d_k) = (var(bd_k) - 2 d_k cov(bd_k, b) + d_k^2 var(b)) / b^2``.
        """
        values = theta.copy()
        variance = np.maximum(np.diag(covariance), 0.0).copy()
        width = 1 + len(TORQUE_PARAMETERS)
        for j in range(self.dof):
            k0 = PAYLOAD_PARAMETERS + width * j
            b = float(theta[k0])
            if b == 0.0:
                values[k0:k0 + width] = np.nan
                variance[k0:k0 + width] = np.inf
                continue
            d = theta[k0 + 1:k0 + width] / b
            values[k0], values[k0 + 1:k0 + width] = 1.0 / b, d
            var_b = covariance[k0, k0]
            variance[k0] = var_b / b ** 4
            for i, c in enumerate(range(k0 + 1, k0 + width)):
                variance[c] = max((covariance[c, c] - 2 * d[i] * covariance[c, k0]
                                   + d[i] ** 2 * var_b) / b ** 2, 0.0)
        return values, np.sqrt(variance)

    def _payload(self, solution: FloatArray, errors: FloatArray, covariance: FloatArray,
                 free: npt.NDArray[np.bool_], condition: float,
                 mass_com: tuple[FloatArray, FloatArray]) -> PayloadIdentification:
        """
        Return the payload of the solution, its standard errors (delta method).

        ``mass_com``: ``(m, m c)`` and their covariance, of the 10-parameter fit when the
        inertia was held only for its standard errors (as ``identify_payload --fit auto``).
        """
        pi = solution[:PAYLOAD_PARAMETERS].copy()
        covariance = covariance.copy()
        pi[:INERTIA.start] = mass_com[0]
        covariance[:INERTIA.start, :INERTIA.start] = mass_com[1]
        covariance[:INERTIA.start, INERTIA.start:] = 0.0
        covariance[INERTIA.start:, :INERTIA.start] = 0.0
        errors = errors[:PAYLOAD_PARAMETERS].copy()
        errors[:INERTIA.start] = np.where(
            np.isfinite(errors[:INERTIA.start]),
            np.sqrt(np.maximum(np.diag(mass_com[1]), 0.0)), np.inf)
        undetermined = tuple(n for n, f in zip(PARAMETER_NAMES, free) if not f)
        inertia_kept = not free[INERTIA].all()
        nothing = np.full(3, np.inf)
        if not pi[0] > 0.0:
            return PayloadIdentification(pi, errors, None, float('inf'),
                                         nothing, np.full(6, np.inf), undetermined, inertia_kept,
                                         condition, f'fitted mass {pi[0]:.4g} kg is not positive')
        body = payload_body(pi)
        jacobian = body_jacobian(pi)
        sub = covariance[:PAYLOAD_PARAMETERS, :PAYLOAD_PARAMETERS]
        body_se = np.sqrt(np.maximum(np.diag(jacobian @ sub @ jacobian.T), 0.0))
        depends = np.abs(jacobian[:, ~free[:PAYLOAD_PARAMETERS]]).sum(axis=1) > 0.0
        body_se = np.where(depends & ~free[:PAYLOAD_PARAMETERS], np.inf, body_se)
        body_se[1:4] = np.where(~free[0] | ~free[1:4], np.inf, body_se[1:4])
        problem = None
        if not inertia_kept:
            problem = inertia_problem(body.inertia)
            inertia_kept = problem is not None  # a fitted inertia that is no body
        if inertia_kept:  # the description's inertia about the COM, exactly
            prior_c = (payload_body(self.prior).inertia if self.prior[0] > 0.0
                       else np.zeros((3, 3)))
            body = RigidBody(body.mass, body.com, prior_c)
            body_se[4:] = np.inf
        return PayloadIdentification(pi, errors, body, float(body_se[0]),
                                     body_se[1:4], body_se[4:], undetermined, inertia_kept,
                                     condition, problem)


def identify_dynamics(
    bag: Path | str,
    *,
    description: str,
    topic: str = DEFAULT_TOPIC,
    effort_meaning: EffortMeaning | None = None,
    held_out: float = DEFAULT_HELD_OUT,
    differentiator: Differentiator = Differentiator(DEFAULT_METHOD, DEFAULT_WINDOW, DEFAULT_ORDER),
    chunk: int = DEFAULT_CHUNK,
    max_samples: int = DEFAULT_MAX_SAMPLES,
    progress: bool = True,
    links: bool = False,
    payload: bool = False,
    kernel: str = 'auto',
) -> DynamicsIdentification:
    """
    Read the bag, fit every joint's drive, predict the held-out part (module doc).

    ``links``: the links' base parameters too, with the drives (``--links``, module doc).
    ``payload``: the payload's 10 inertial parameters too, with the drives (``--payload``).
    ``kernel``: the batch path of the rigid-body efforts ``tau_rb``: ``auto`` (the compiled
    kernel's ``compute_many`` when it is built, else numpy's
    :func:`~manip_kinematics.method.outputs.compute_outputs`), ``compiled`` or ``numpy`` (the
    tests hold the two identifications equal); with ``payload`` the payload's effort rows on the
    same path (:class:`~manip_kinematics.tools.identify_payload.PayloadRows`);
    ``settings['batch path']`` says which ran.

    >>> result = identify_dynamics('excitation_bag', description='ur5e')  # doctest: +SKIP
    >>> [j.values['coulomb'] for j in result.joints]  # doctest: +SKIP
    [2.01, 1.98, 2.02, 1.99, 2.0, 2.01]
    """
    problems = differentiator.problems()
    if chunk < 1:
        problems.append(Problem('chunk', f'must be >= 1, got {chunk}'))
    if not 0.0 < held_out < 1.0:
        problems.append(Problem('held_out', f'must be in (0, 1), got {held_out}'))
    problems += kernel_problems(kernel)
    if problems:
        raise ToolError('; '.join(map(option_problem, problems)))
    robot = load_description(description)
    drives = DriveModel.from_robot(robot).with_meaning(effort_meaning)
    meanings = set(drives.meaning)
    if len(meanings) != 1 or meanings & {EffortMeaning.NONE, EffortMeaning.GRAVITY_COMPENSATED}:
        raise ToolError('identify_dynamics needs every effort to be a torque or every one a '
                        f"current (--effort-meaning); got {', '.join(m.value for m in meanings)}")
    meaning = meanings.pop()
    current = meaning is EffortMeaning.CURRENT
    if links and current:
        raise ToolError('--links needs the efforts as torques (the torque constants and the '
                        'links are not linear together): identify the torque constants first, '
                        'then --links with --description of that output')
    if links and payload:
        raise ToolError('--payload and --links cannot be combined: the payload is fixed to the '
                        'last link, so to the efforts the two are one rigid body and the '
                        "payload is not separable from the last link's parameters; identify "
                        'the links with --links (no payload on), then the payload with '
                        '--payload and --description of that output')
    names = CURRENT_PARAMETERS if current else TORQUE_PARAMETERS
    computer = make_computer(robot, prefer=kernel)
    batch = computer.kernel  # the compiled kernel's batch path, or None: numpy's
    joints = [_Joint.empty(names) for _ in range(robot.dof)]
    system = _LinkSystem.of(robot) if links else None
    payload_system = _PayloadSystem.of(robot, current) if payload else None
    payload_rows = PayloadRows.of(robot, kernel) if payload else None  # on the path of tau_rb
    bag = Path(bag)
    with JointStateBag(bag, topic, robot.joint_names, description, efforts=True) as source:
        if source.message_count > max_samples:
            raise ToolError(f'topic {source.topic} has {source.message_count} messages, more '
                            f'than --max-samples {max_samples}; raise --max-samples')
        boundary = int(round(source.message_count * (1.0 - held_out)))
        bar = Progress('identify_dynamics', source.message_count, progress)
        efforts: deque[FloatArray] = deque()
        pending = np.zeros((0, robot.dof))
        first_ns: list[int] = []
        seen = 0
        try:
            for part in differentiate_chunks(source.effort_chunks(chunk, efforts), differentiator,
                                             first_ns):
                count = len(part.samples)
                while pending.shape[0] < count:
                    pending = np.concatenate([pending, efforts.popleft()])
                measured, pending = pending[:count], pending[count:]
                q = part.samples.position
                tau_rb = (batch.outputs(q, part.qd, part.qdd) if batch is not None else
                          compute_outputs(robot, q, part.qd, part.qdd)).reactions.effort
                if not (np.isfinite(tau_rb).all() and np.isfinite(measured).all()):
                    raise ToolError(f'non-finite values near t = {part.t[0]:.6f} s')
                fitted = np.arange(seen, seen + count) < boundary
                if system is not None:
                    system.add(robot, drives, part.samples.position, part.qd, part.qdd,
                               measured, tau_rb, fitted)
                if payload_system is not None and payload_rows is not None:
                    payload_system.add(payload_rows(q, part.qd, part.qdd), drives, part.qd,
                                       part.qdd, measured, fitted)
                for j, joint in enumerate(joints):
                    x, y = _columns(drives, j, measured, part.qd, part.qdd, tau_rb, current)
                    joint.add(x[fitted], y[fitted])
                    if (~fitted).any():
                        joint.held_x.append(x[~fitted])
                        joint.held_y.append(y[~fitted])
                seen += count
                bar.advance(count)
        finally:
            bar.close()
        stats = source.stats
    if joints[0].count < 2 * len(names):
        raise BagError(f'topic {absolute_topic(topic)} in bag {str(bag)!r} has '
                       f'{joints[0].count} usable samples before the held-out part; too few '
                       f'to fit {len(names)} parameters per joint ({dict(stats.skipped)})')
    fits = []
    for name, joint in zip(robot.joint_names, joints):
        beta, covariance, undetermined, condition, rms = _solve(joint)
        held = 0.0
        count = 0
        if joint.held_x:
            x, y = np.concatenate(joint.held_x), np.concatenate(joint.held_y)
            held, count = float(np.sqrt(np.mean((x @ beta - y) ** 2))), int(y.shape[0])
        if current:
            theta, errors, undetermined = _torque_units(beta, covariance, undetermined)
            to_torque = float('nan') if 0 in undetermined else abs(float(theta[0]))
            rms, held = rms * to_torque, held * to_torque
        else:
            theta, errors = beta, np.sqrt(np.maximum(np.diag(covariance), 0.0))
        undetermined = sorted(set(undetermined) | {
            k for k, name in enumerate(names)
            if name in MAX_STANDARD_ERROR and errors[k] > MAX_STANDARD_ERROR[name]})
        errors = np.where(np.isin(np.arange(theta.size), undetermined), np.inf, errors)
        values = dict(zip(names, (float(v) for v in theta)))
        clipped = tuple(k for k in ('coulomb', 'viscous', 'armature')
                        if values[k] < 0.0 and names.index(k) not in undetermined)
        fits.append(JointFit(name, values, dict(zip(names, (float(e) for e in errors))),
                             tuple(names[i] for i in undetermined), clipped, condition, rms,
                             held, joint.count, count))
    links_fit = None
    if system is not None:
        links_fit, fits = system.solve(drives, fits)
    payload_fit = None
    if payload_system is not None:
        payload_fit, fits = payload_system.solve(drives, robot.joint_names, fits)
    settings = {'bag': str(bag), 'topic': absolute_topic(topic), 'description': description,
                'differentiator': differentiator.method,
                'velocity source': stats.velocity_source, 'held out': held_out,
                'batch path': computer.path,
                'batch path of': 'tau_rb, payload rows' if payload else 'tau_rb',
                'coulomb smoothing': ', '.join(f'{v:g}' for v in sorted(set(drives.smoothing)))}
    return DynamicsIdentification(tuple(fits), meaning, stats, settings, links_fit,
                                  payload_fit)


# --- output -------------------------------------------------------------------------------------


def identified_drive(fit: JointFit, drive: JointDrive, meaning: EffortMeaning) -> JointDrive:
    """
    Return ``drive`` with what ``fit`` determined (undetermined terms kept).

    A current whose torque constant neither the fit nor ``drive`` gives is written as effort
    meaning ``none``: it cannot become a torque.
    """
    values: dict[str, Any] = {}
    for key in ('coulomb', 'viscous', 'offset', 'armature'):
        if key not in fit.undetermined:
            values[key] = 0.0 if key in fit.clipped else fit.values[key]
    if meaning is EffortMeaning.CURRENT:
        values['effort_meaning'] = meaning
        values['current_offset'] = 0.0  # folded into the offset (module doc)
        if 'scale' not in fit.undetermined:
            scale = fit.values['scale']
            values['sign'] = 1.0 if scale >= 0.0 else -1.0
            values['torque_constant'] = abs(scale) / drive.gear_ratio
        elif drive.torque_constant is None:  # no torque constant at all: not a torque
            values['effort_meaning'] = EffortMeaning.NONE
    base = {k: getattr(drive, k) for k in JointDrive.__dataclass_fields__}
    base.update(values)
    return JointDrive(**base)


def report_lines(result: DynamicsIdentification) -> list[str]:
    """Return the report, one line each (printed, and the comments of OUT)."""
    s = result.settings
    lines = [f"identify_dynamics: {s['bag']} ({s['topic']}, description {s['description']}); "
             f"efforts: {result.meaning.value}; velocities: {s['velocity source']}; "
             f"coulomb smoothing {s['coulomb smoothing']} (held); held out: the last "
             f"{s['held out']:.0%}; batch path ({s['batch path of']}): {s['batch path']}"]
    skipped = {k: v for k, v in result.stats.skipped.items() if v}
    if skipped:
        lines.append(f'skipped: {skipped}')
    for fit in result.joints:
        terms = ', '.join(
            f'{k} {fit.values[k]:.5g} +- {fit.errors[k]:.2g}' for k in fit.values
            if k not in fit.undetermined)
        lines.append(f'{fit.name}: {terms}; condition {fit.condition:.3g}; rms error fit '
                     f'{fit.rms_fit:.3g}, held out {fit.rms_held_out:.3g} '
                     f'({fit.samples} + {fit.held_out} samples)')
        if fit.undetermined:
            lines.append(f'  {fit.name}: NOT DETERMINED by this recording (kept from the '
                         f"description): {', '.join(fit.undetermined)}")
        if 'scale' in fit.undetermined:
            lines.append(f'  {fit.name}: the torque constant needs a rigid-body load on the '
                         'joint (a tool, more acceleration); without one in the description '
                         'its effort meaning is written as none')
        if fit.clipped:
            lines.append(f"  {fit.name}: fitted negative, written as 0: {', '.join(fit.clipped)}")
    if result.links is not None:
        lines.extend(_links_lines(result.links))
    if result.payload is not None:
        lines.extend(_payload_lines(result.payload))
    return lines


def _payload_lines(payload: PayloadIdentification) -> list[str]:
    """Return the report of the payload (``--payload``)."""
    lines = [f'payload (with the drives, one weighted fit; condition {payload.condition:.3g}): '
             + ', '.join(f'{n} {v:.5g} +- {e:.2g}' for n, v, e in zip(
                 PARAMETER_NAMES, payload.parameters, payload.errors) if np.isfinite(e))]
    body = payload.body
    if body is None:
        lines.append(f"  payload: {payload.problem}; NOT WRITTEN (the description's kept)")
        return lines
    lines.append(f'  payload: mass {body.mass:.5g} +- {payload.mass_se:.2g} kg, com ['
                 + ', '.join(f'{v:.5g}' for v in body.com) + '] +- ['
                 + ', '.join(f'{v:.2g}' for v in payload.com_se) + '] m')
    if payload.undetermined:
        lines.append("  payload: NOT DETERMINED by this recording (the description's kept): "
                     + ', '.join(payload.undetermined))
    if payload.problem is not None:
        lines.append(f'  payload: the fitted inertia is no body ({payload.problem}); the '
                     "description's inertia about the COM is written")
    elif payload.inertia_kept:
        lines.append('  payload: the recording cannot see the inertia (too little rotation and '
                     "angular acceleration of the gripper); the description's inertia about "
                     'the COM is written')
    else:
        terms = inertia_terms(body.inertia)
        lines.append('  payload: inertia about the COM ' + ', '.join(
            f'{k} {v:.4g} +- {e:.2g}' for k, v, e in zip(
                INERTIA_KEYS, terms, payload.inertia_se))
            + ' kg m^2')
    return lines


def _links_lines(links: LinksFit) -> list[str]:
    """Return the report of the links' base parameters."""
    base = links.base
    lines = [f'links: {base.count} base parameters of {len(base.names)} (the others only in '
             f'these combinations); condition {links.condition:.3g} (with the drives); '
             f'physically consistent fit (log-Cholesky least squares, '
             f'{links.iterations} iterations'
             + (', stopped at the limit' if links.iterations >= MAX_ITERATIONS else '')
             + '); rms error held out '
             + ', '.join(f'{v:.3g}' for v in links.rms_held_out)]
    if base.unseen:
        lines.append(f"  never in any effort: {', '.join(base.unseen)}")
    for k in range(base.count):
        lines.append(f'  beta_{k} = {base.describe(k)}: {links.estimate[k]:.5g} +- '
                     f'{links.errors[k]:.2g} (consistent {links.consistent[k]:.5g})')
    if links.undetermined:
        lines.append("  NOT DETERMINED by this recording (the description's kept): "
                     + '; '.join(links.undetermined))
    for k, body in enumerate(links.bodies):
        lines.append(f'  link {base.names[10 * k].split(".")[0]}: mass {body.mass:.5g} kg, '
                     f"com [{', '.join(f'{v:.4g}' for v in body.com)}] m")
    return lines


def description_yaml(description: str, result: DynamicsIdentification) -> str:
    """Return the description ``description`` with the identified drives, the report on top."""
    path = bundled_descriptions().get(description, Path(description).expanduser())
    tree = load_yaml(read_bounded(path, DESCRIPTION_BYTES, 'description file'), str(path))
    robot = load_description(description)
    for joint, data, fit in zip(robot.joints, tree['joints'], result.joints):
        drive = identified_drive(fit, joint.drive, result.meaning)
        # every key written, so that no robot-level drive: block fills one in
        block: dict[str, Any] = {key: float(getattr(drive, key)) for key in DRIVE_KEYS
                                 if getattr(drive, key) is not None}
        block['sign'] = int(drive.sign)
        block['effort_meaning'] = drive.effort_meaning.value
        data['drive'] = block
    if result.links is not None:
        for data, body in zip(tree['joints'], result.links.bodies):
            link = data.setdefault('link', {})
            # a dh joint's link data are in the DH frame, link frame * Tx(a) Rx(alpha)
            dh = data.get('dh') or {}
            trailing = dh_transform(float(dh.get('a', 0.0)), float(dh.get('alpha', 0.0)),
                                    0.0, 0.0) if 'dh' in data else np.eye(4)
            rotation = trailing[:3, :3]
            link['mass'] = float(body.mass)
            link['com'] = [float(v) for v in rotation.T @ (body.com - trailing[:3, 3])]
            inertia = rotation.T @ np.asarray(body.inertia, dtype=np.float64) @ rotation
            link['inertia'] = {key: float(inertia[a, b]) for key, (a, b) in zip(
                ('ixx', 'iyy', 'izz', 'ixy', 'ixz', 'iyz'),
                ((0, 0), (1, 1), (2, 2), (0, 1), (0, 2), (1, 2)))}
    if result.payload is not None and result.payload.body is not None:
        body = result.payload.body
        tree['payload'] = {
            'mass': float(body.mass), 'com': [float(v) for v in body.com],
            'inertia': {k: float(v) for k, v in zip(INERTIA_KEYS, inertia_terms(body.inertia))}}
    text: str = '\n'.join(f'# {line}' for line in report_lines(result)) + '\n'
    text += str(yaml.safe_dump(tree, sort_keys=False, width=99))
    load_description_text(text, 'the identified description')  # it must load as it is
    return text


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog='identify_dynamics',
        description="Identify each joint's drive (Coulomb and viscous friction, effort offset, "
                    'armature and, for currents, the torque constant) from a rosbag2 of '
                    'sensor_msgs/JointState with efforts, by linear least squares on the '
                    "description's rigid-body efforts (with --links, the links' base "
                    'parameters too). Writes the description with the identified drive: '
                    'blocks (docs/drives.md).')
    add_identify_arguments(parser, 'description YAML file', DEFAULT_MAX_SAMPLES)
    parser.add_argument('--held-out', type=float, default=DEFAULT_HELD_OUT,
                        help='share of the recording, at its end, used only to measure the '
                             f'prediction error (default {DEFAULT_HELD_OUT})')
    parser.add_argument('--links', action='store_true',
                        help="also the links' inertial parameters, as base parameters, "
                             'physically consistent (written into the links of OUT)')
    parser.add_argument('--payload', action='store_true',
                        help="also the payload's mass, COM and (when the motion shows it) "
                             'inertia, in the same fit (written into the payload of OUT); '
                             'not with --links')
    return parser


def _main(argv: Sequence[str] | None) -> int:
    args = build_parser().parse_args(argv)
    check_output_file(args.output, args.force, protected_inputs(args))
    result = identify_dynamics(
        args.bag, description=args.description, topic=args.topic,
        effort_meaning=effort_meaning_option(args.effort_meaning), held_out=args.held_out,
        differentiator=differentiator_option(args), max_samples=args.max_samples,
        progress=not args.quiet, links=args.links, payload=args.payload,
        kernel=args.kernel)
    text = description_yaml(args.description, result)
    if not args.quiet:
        print('\n'.join(report_lines(result)))
    write_file_atomic(args.output, text)
    if not args.quiet:
        print(f'identify_dynamics: wrote {args.output}', file=sys.stderr)
    return 0


def main(argv: Sequence[str] | None = None) -> int:
    return run_tool('identify_dynamics', _main, argv)


if __name__ == '__main__':
    sys.exit(main())
