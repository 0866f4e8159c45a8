"""
Payload identification: the payload's 10 inertial parameters from measured efforts.

By linear least squares (static poses that determine mass and COM:
:mod:`manip_kinematics.method.payload_poses`). The parameters ``pi`` about the gripper centre M and
the effort rows they enter linearly are in :mod:`manip_kinematics.method.payload_regressor`: for
samples ``k`` with measured efforts,

    tau_meas,k - tau_model,k (no payload) = A_k pi + noise,     A_k = J_local,k^T Y_k   (n x 10),

linear least squares in ``pi`` (:class:`NormalEquations`, :func:`fit_payload`). At rest
``a = omega = eps = 0``: static poses determine mass and COM, never the inertia. The names of
:mod:`~manip_kinematics.method.payload_regressor` are re-exported here.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
import enum
import math

from manip_kinematics.arrays import FloatArray
from manip_kinematics.method.payload_regressor import (
    body_jacobian,
    INERTIA,
    inertia_terms,
    MASS_COM,
    parallel_axis_terms,
    PARAMETER_NAMES,
    PARAMETERS,
    payload_body,
    payload_parameters,
)
from manip_kinematics.model.description import inertia_problem, RigidBody
import numpy as np
import numpy.typing as npt

__all__ = [
    'describe_parameters', 'Fit', 'fit_payload', 'FIXED_POINT_ITERATIONS', 'INERTIA_TOLERANCE',
    'NormalEquations', 'PayloadFit', 'RANK_TOLERANCE', 'UNSEEN_COMPONENT', 'ZERO_COLUMN',
]

RANK_TOLERANCE = 1e-7
"""A direction of the column-equilibrated regressor with singular value at most this times the
largest one is not determined by the recording."""
ZERO_COLUMN = 1e-10
"""A regressor column whose norm is at most this times the largest column's is zero (it holds
only rounding errors; equilibration would blow it up)."""
UNSEEN_COMPONENT = 1e-6
"""A quantity whose derivative along an undetermined unit direction exceeds this depends on it."""
INERTIA_TOLERANCE = 1e-3
"""``Fit.AUTO`` keeps the fitted inertia only if every term's standard error (about the COM) is at
most this, kg m^2."""
FIXED_POINT_ITERATIONS = 50
"""Most iterations of the mass-and-COM fit's parallel-axis term (it converges in a few)."""


class Fit(enum.Enum):
    """Which parameters are fitted."""

    ALL = 'all'
    """All 10: needs motion that accelerates and turns the gripper."""
    MASS_COM = 'mass-com'
    """Mass and COM, with the inertia about the COM held at the prior's: for recordings at rest,
    or when that inertia is known (motion with a wrong held inertia biases mass and COM)."""
    AUTO = 'auto'
    """All 10; the fitted inertia is kept only if every term comes out to
    :data:`INERTIA_TOLERANCE` and physical, else the prior's inertia about the COM is written
    with the mass and COM of the 10-parameter fit."""


class NormalEquations:
    """
    Per-joint normal equations of ``tau_meas - tau_model = A pi``.

    Added chunk by chunk so a recording of any length takes bounded memory:
    ``G_j = sum_k A_kj^T A_kj`` (10 x 10), ``c_j = sum_k A_kj^T r_kj``, ``s_j = sum_k r_kj^2`` for
    each joint ``j`` (``A_kj`` is row ``j`` of ``A_k``, ``r`` the effort residual).
    """

    def __init__(self, dof: int) -> None:
        self.gram = np.zeros((dof, PARAMETERS, PARAMETERS))
        self.moment = np.zeros((dof, PARAMETERS))
        self.square = np.zeros(dof)
        self.samples = 0

    def add(self, regressor: FloatArray, residual: FloatArray) -> None:
        """
        Add samples.

        ``regressor`` ``(N, n, 10)``, ``residual`` ``tau_meas - tau_model`` ``(N, n)``.
        """
        if (
            regressor.shape[1:] != self.gram.shape[:1] + (PARAMETERS,)
            or residual.shape != regressor.shape[:2]
        ):
            raise ValueError(
                f'expected regressor (N, {self.gram.shape[0]}, {PARAMETERS}) and residual (N, n), '
                f'got {regressor.shape} and {residual.shape}'
            )
        self.gram += np.einsum('snp,snq->npq', regressor, regressor)
        self.moment += np.einsum('snp,sn->np', regressor, residual)
        self.square += np.einsum('sn,sn->n', residual, residual)
        self.samples += int(regressor.shape[0])

    def residual_squares(self, parameters: FloatArray) -> FloatArray:
        """``sum_k (r_kj - A_kj pi)^2`` per joint: ``s_j - 2 pi^T c_j + pi^T G_j pi`` (>= 0)."""
        value = (
            self.square
            - 2.0 * self.moment @ parameters
            + np.einsum('p,npq,q->n', parameters, self.gram, parameters)
        )
        squares: FloatArray = np.maximum(value, 0.0)
        return squares


@dataclass(frozen=True)
class PayloadFit:
    """
    The result of :func:`fit_payload`.

    ``parameters`` ``pi`` (10, about M) with ``covariance`` (10 x 10, zero for parameters not
    fitted, on the determined directions only); ``fitted``: the names fitted; ``undetermined``:
    the parameter combinations the recording does not determine (they keep the prior's values),
    in words, and ``null_basis`` (10 x k, orthonormal) the same directions;
    ``singular_values``: of the column-equilibrated (and joint-weighted) regressor of the fitted
    columns, descending, and ``condition`` their ratio over the determined ones. ``payload``: the
    body (None when the mass is not positive), with standard errors ``mass_se`` (kg), ``com_se``
    (m, 3) and ``inertia_se`` (kg m^2, about the COM, ``(I_xx, I_yy, I_zz, I_xy, I_xz, I_yz)``;
    None when kept); ``inf`` for a quantity that depends on an undetermined direction.
    ``joint_noise``: RMS of the fit residual per joint; ``problems``: why the payload is not
    physical; ``notes``: what the fit decided.
    """

    fit: Fit
    parameters: FloatArray
    covariance: FloatArray
    fitted: tuple[str, ...]
    undetermined: tuple[str, ...]
    singular_values: FloatArray
    condition: float
    payload: RigidBody | None
    mass_se: float
    com_se: FloatArray
    inertia_se: FloatArray | None
    joint_noise: FloatArray
    samples: int
    null_basis: FloatArray
    problems: tuple[str, ...] = ()
    notes: tuple[str, ...] = field(default=())

    @property
    def standard_errors(self) -> FloatArray:
        """Return the standard errors of ``pi`` (``inf`` along undetermined directions)."""
        errors: FloatArray = np.sqrt(np.maximum(np.diag(self.covariance), 0.0))
        errors[_touches(np.eye(PARAMETERS), self.null_basis)] = math.inf
        return errors


def _touches(jacobian: FloatArray, null_basis: FloatArray) -> npt.NDArray[np.bool_]:
    """Tell which rows of ``jacobian`` (a map of ``pi``) change along an undetermined direction."""
    if null_basis.shape[1] == 0:
        return np.zeros(jacobian.shape[0], dtype=bool)
    return np.asarray(np.abs(jacobian @ null_basis).max(axis=1) > UNSEEN_COMPONENT, dtype=bool)


@dataclass(frozen=True)
class _Solution:
    parameters: FloatArray
    covariance: FloatArray
    undetermined: tuple[str, ...]
    singular_values: FloatArray
    condition: float
    joint_noise: FloatArray
    null_basis: FloatArray


def describe_parameters(
    direction: FloatArray, columns: Sequence[int] | npt.NDArray[np.int_], threshold: float = 0.05
) -> str:
    """
    Describe a parameter direction in words: ``"0.71 m*cx + 0.71 m*cy"``.

    The largest component is made positive.
    """
    vector = np.asarray(direction, dtype=np.float64) / np.linalg.norm(direction)
    if vector[np.argmax(np.abs(vector))] < 0.0:
        vector = -vector
    terms = [(v, PARAMETER_NAMES[c]) for v, c in zip(vector, columns) if abs(v) >= threshold]
    if len(terms) == 1:
        return terms[0][1]
    text = ' '.join(f"{'-' if v < 0 else '+'} {abs(v):.2f} {name}" for v, name in terms)
    return text[2:] if text.startswith('+ ') else text


def _solve(
    equations: NormalEquations,
    columns: Sequence[int],
    prior: FloatArray,
    weights: FloatArray,
    rank_tolerance: float,
) -> _Solution:
    """
    Solve weighted least squares over ``columns``, the other parameters held at ``prior``.

    Directions that the data do not determine keep ``prior`` (module doc of :func:`fit_payload`).
    """
    cols = np.asarray(columns)
    fixed = np.setdiff1d(np.arange(PARAMETERS), cols)
    gram = np.einsum('n,npq->pq', weights, equations.gram)
    moment = np.einsum('n,np->p', weights, equations.moment)
    g = gram[np.ix_(cols, cols)]
    rhs = moment[cols] - gram[np.ix_(cols, fixed)] @ prior[fixed] - g @ prior[cols]
    diagonal = np.diag(g).copy()
    diagonal[diagonal <= ZERO_COLUMN**2 * max(float(diagonal.max()), 0.0)] = (
        0.0  # rounding-level columns
    )
    scale = np.where(diagonal > 0.0, 1.0 / np.sqrt(np.where(diagonal > 0.0, diagonal, 1.0)), 0.0)
    eigenvalues, vectors = np.linalg.eigh(scale[:, None] * g * scale[None, :])
    order = np.argsort(eigenvalues)[::-1]
    eigenvalues, vectors = np.maximum(eigenvalues[order], 0.0), vectors[:, order]
    singular = np.sqrt(eigenvalues)
    determined = singular > rank_tolerance * max(float(singular[0]), float(np.finfo(float).tiny))
    zero_columns = diagonal <= 0.0
    kept = vectors[:, determined] * scale[:, None]  # D V_d
    inverse = (kept / eigenvalues[determined]) @ kept.T  # D V_d L_d^-1 V_d^T D
    parameters = prior.copy()
    parameters[cols] += inverse @ rhs
    to_parameters = np.where(zero_columns, 1.0, scale)  # G (D' v) = 0 for a null v of D G D
    null = to_parameters[:, None] * vectors[:, ~determined]
    undetermined = [describe_parameters(null[:, k], cols) for k in range(null.shape[1])]
    null_basis = np.zeros((PARAMETERS, null.shape[1]))
    if null.shape[1]:
        null_basis[cols] = np.linalg.qr(null)[0]
    squares = equations.residual_squares(parameters)
    dof_left = max(equations.samples * equations.gram.shape[0] - int(determined.sum()), 1)
    scale_squared = float(weights @ squares) / dof_left
    covariance = np.zeros((PARAMETERS, PARAMETERS))
    covariance[np.ix_(cols, cols)] = scale_squared * inverse
    condition = float(singular[0] / singular[determined][-1]) if determined.any() else math.inf
    noise = np.sqrt(squares / max(equations.samples, 1))
    return _Solution(
        parameters, covariance, tuple(undetermined), singular, condition, noise, null_basis
    )


def _weights(noise: FloatArray) -> FloatArray:
    """``1 / sigma_j^2`` from per-joint residual RMS, floored; equal weights for exact data."""
    top = float(noise.max()) if noise.size else 0.0
    if not top > 0.0:
        return np.ones_like(noise)
    floor = 1e-6 * top
    return 1.0 / np.maximum(noise, floor) ** 2


def _weighted_solve(
    equations: NormalEquations, columns: Sequence[int], prior: FloatArray, rank_tolerance: float
) -> _Solution:
    """
    Solve feasible weighted least squares.

    An equal-weight fit gives each joint's noise ``sigma_j``, the second fit weighs joint ``j`` by
    ``1 / sigma_j^2``.
    """
    first = _solve(equations, columns, prior, np.ones(equations.gram.shape[0]), rank_tolerance)
    return _solve(equations, columns, prior, _weights(first.joint_noise), rank_tolerance)


def _mass_com_solve(
    equations: NormalEquations, prior: RigidBody, rank_tolerance: float
) -> tuple[_Solution, int]:
    """
    Fit mass and COM with the inertia about the COM held at ``prior.inertia``.

    The inertia about M, ``I_C + (h^T h E - h h^T) / m``, depends on the fitted ``(m, h)``, so the
    fit is repeated with that term from the previous one until it no longer changes (a fixed
    point).
    """
    start = payload_parameters(prior)
    held = inertia_terms(np.asarray(prior.inertia, dtype=np.float64))
    current = start.copy()
    solution = _weighted_solve(equations, range(4), current, rank_tolerance)
    for iteration in range(1, FIXED_POINT_ITERATIONS + 1):
        mass, h = float(solution.parameters[0]), solution.parameters[1:4]
        if not mass > 0.0:
            return solution, iteration
        updated = start.copy()
        updated[INERTIA] = held + parallel_axis_terms(h, mass)
        if np.allclose(updated[INERTIA], current[INERTIA], rtol=1e-13, atol=1e-15):
            return solution, iteration
        current = updated
        solution = _weighted_solve(equations, range(4), current, rank_tolerance)
        current = current.copy()
        current[MASS_COM] = solution.parameters[MASS_COM]
    return solution, FIXED_POINT_ITERATIONS


def fit_payload(
    equations: NormalEquations,
    fit: Fit = Fit.AUTO,
    prior: RigidBody | None = None,
    rank_tolerance: float = RANK_TOLERANCE,
    inertia_tolerance: float = INERTIA_TOLERANCE,
) -> PayloadFit:
    """
    Fit the payload from accumulated normal equations (module doc).

    Weighted linear least squares (each joint weighed by its residual noise, estimated by a first
    equal-weight fit). The fitted columns are equilibrated ``D = diag(G)^-1/2`` and
    eigen-decomposed, ``D G D = V L V^T``; a direction with ``sqrt(l_k) <= rank_tolerance
    sqrt(l_max)`` is not determined and keeps the value of ``prior`` (the description's payload;
    massless when None), the rest is ``pi = pi_prior + D V_d L_d^-1 V_d^T D (rhs - G pi_prior)``,
    with covariance ``s^2 D V_d L_d^-1 V_d^T D``, ``s^2 = sum_j w_j RSS_j / (N n - rank)``. The
    body's standard errors follow by the delta method (:func:`body_jacobian`).
    """
    prior = RigidBody.massless() if prior is None else prior
    notes: list[str] = []
    if fit is Fit.MASS_COM:
        solution, iterations = _mass_com_solve(equations, prior, rank_tolerance)
        notes.append(
            f'inertia about the COM kept from the prior ({iterations} parallel-axis iteration(s))'
        )
        return _result(
            Fit.MASS_COM, solution, tuple(PARAMETER_NAMES[:4]), equations, notes, prior.inertia
        )
    full = _weighted_solve(equations, range(PARAMETERS), payload_parameters(prior), rank_tolerance)
    result = _result(Fit.ALL, full, PARAMETER_NAMES, equations, notes)
    if fit is Fit.ALL:
        return result
    reason = None
    if any(any(name in text for name in PARAMETER_NAMES[4:]) for text in full.undetermined):
        reason = 'the recording does not determine the inertia'
    elif result.inertia_se is not None and float(result.inertia_se.max()) > inertia_tolerance:
        reason = (
            f'inertia standard error up to {float(result.inertia_se.max()):.3g} kg m^2 > '
            f'{inertia_tolerance:g}'
        )
    elif result.problems:
        reason = 'the fitted inertia is not physical'
    if reason is None:
        return PayloadFit(
            **{**result.__dict__, 'fit': Fit.AUTO, 'notes': ('all 10 parameters fitted',)}
        )
    notes = [
        f'inertia about the COM kept from the prior: {reason}; mass and COM from the fit of all '
        '10 parameters (the inertia a nuisance, so motion does not bias them)'
    ]
    return _result(Fit.AUTO, full, PARAMETER_NAMES, equations, notes, prior.inertia)


def _result(
    fit: Fit,
    solution: _Solution,
    fitted: tuple[str, ...],
    equations: NormalEquations,
    notes: list[str],
    kept_inertia: FloatArray | None = None,
) -> PayloadFit:
    """
    Return the fit as a body with standard errors.

    ``kept_inertia``: the inertia about the COM to write instead of the fitted one (exactly, not
    through the parallel-axis round trip).
    """
    parameters, covariance = solution.parameters, solution.covariance
    problems: list[str] = []
    payload: RigidBody | None = None
    mass_se, com_se, inertia_se = math.nan, np.full(3, math.nan), None
    if parameters[0] > 0.0:
        payload = payload_body(parameters)
        if kept_inertia is not None:
            payload = RigidBody(payload.mass, payload.com, kept_inertia)
        jacobian = body_jacobian(parameters)
        body_covariance = jacobian @ covariance @ jacobian.T
        errors = np.sqrt(np.maximum(np.diag(body_covariance), 0.0))
        errors[_touches(jacobian, solution.null_basis)] = math.inf
        mass_se, com_se = float(errors[0]), errors[1:4]
        if kept_inertia is None:
            inertia_se = errors[4:10]
        problem = inertia_problem(np.asarray(payload.inertia))
        if problem is not None:
            problems.append(f'inertia about the COM {problem}')
    else:
        problems.append(f'mass {parameters[0]:.6g} kg is not positive')
    # fmt: off
    return PayloadFit(
        fit, parameters, covariance, fitted, solution.undetermined, solution.singular_values,
        solution.condition, payload, mass_se, com_se, inertia_se, solution.joint_noise,
        equations.samples, solution.null_basis, tuple(problems), tuple(notes),
    )
    # fmt: on
