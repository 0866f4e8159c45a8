"""
The links' base parameters, and a physically consistent fit of them.

Not every one of the ``10 n`` link parameters ``pi`` (:mod:`.link_regressor`) moves the joint
efforts on its own: some columns of ``W`` are zero (a link's mass on the first joint's axis),
others combinations of earlier ones. The **base parameters** are the largest set of independent
combinations (Gautier and Khalil): with the columns of ``W``, stacked over many random samples
and scaled to unit norm, taken in order, a column is *independent* when what is left of it after
projection on the independent ones before it is above ``tolerance`` (Gram-Schmidt, the QR
decomposition of ``W``), else *dependent*: ``W_d = W_b K``. Then

    tau = W pi = W_b beta,        beta = pi_b + K pi_d                         (base_parameters)

and a recording determines at most ``beta`` (``r`` numbers), never ``pi`` itself.

**Physical consistency** (:func:`consistent_fit`): each link's ``pi_i`` must be a body, i.e. its
pseudo-inertia

    J_i = [[S, h], [h^T, m]],   S = tr(I_O)/2 E - I_O   (the second moments of the mass)

positive definite (mass positive, inertia positive definite, the triangle inequality strictly;
Wensing, Kim and Slotine 2017). The fit is a constrained least squares in the log-Cholesky
parameters of ``J_i = U U^T`` (Rucker and Wensing 2022: ``U`` upper triangular with diagonal
``exp(alpha) (exp(d1), exp(d2), exp(d3), 1)``, off-diagonal ``s12 s13 s23 t1 t2 t3`` times
``exp(alpha)``, ten free numbers whose every value is a body): it minimizes

    (x(phi) - x_hat)^T G (x(phi) - x_hat) + lambda ||(pi(phi) - pi_prior) / s||^2

over them and the drive parameters, ``x = (beta, drives)``, ``x_hat`` the unconstrained least
squares solution and ``G`` its normal matrix (so the first term is the recording's residual
sum of squares, up to a constant), by Levenberg-Marquardt. The small ``lambda`` term
(:data:`REGULARIZATION`, per-parameter scales ``s``) picks among the bodies that fit equally
well the one nearest the description's: the combinations the recording does not determine keep
the description's values.
"""

from __future__ import annotations

from dataclasses import dataclass

from manip_kinematics.arrays import FloatArray
from manip_kinematics.method.link_regressor import link_parameter_names, link_regressor
from manip_kinematics.method.payload_regressor import PARAMETERS
from manip_kinematics.model.description import JointType, Robot
import numpy as np
import numpy.typing as npt

__all__ = [
    'BASE_TOLERANCE', 'BaseParameters', 'base_parameters', 'ConsistentFit', 'consistent_fit',
    'from_log_cholesky', 'MAX_ITERATIONS', 'REGULARIZATION', 'STRUCTURE_SAMPLES',
    'to_log_cholesky',
]

BASE_TOLERANCE = 1e-8
"""A unit column whose part independent of the earlier base columns is below this is dependent."""
ZERO_COLUMN = 1e-10
"""A column of ``W`` whose norm is at most this times the largest holds only rounding errors."""
STRUCTURE_SAMPLES = 64
"""Random samples ``(q, qd, qdd)`` whose stacked regressor gives the base parameters."""
REGULARIZATION = 1e-6
"""``lambda`` relative to the mean diagonal of ``G`` (module doc)."""
CONSISTENCY_FLOOR = 1e-9
"""Smallest eigenvalue (kg m^2) given to a prior pseudo-inertia that is only semi-definite
(a point mass) so that its Cholesky factor exists."""
MAX_ITERATIONS = 400
"""Most Levenberg-Marquardt iterations of :func:`consistent_fit`."""
STEP_TOLERANCE = 1e-14
"""Relative decrease of the cost below which the Levenberg-Marquardt iterations stop."""
PHI_BOUND = 30.0
"""Bound of every log-Cholesky parameter: a mass stays above ``exp(-60)`` kg, never rounds to 0."""
DIFFERENCE_STEP = 1e-7
"""Forward-difference step of ``d pi / d phi`` (times ``max(1, |phi|)``)."""


@dataclass(frozen=True)
class BaseParameters:
    """
    The base parameters of a chain (module doc).

    ``independent`` and ``dependent``: indices into ``pi``; ``combination`` ``K`` ``(r, d)``;
    ``names``: the names of ``pi``.
    """

    names: tuple[str, ...]
    independent: npt.NDArray[np.int_]
    dependent: npt.NDArray[np.int_]
    combination: FloatArray
    inseparable_armature: tuple[int, ...] = ()
    """The joints whose armature (``I_a qdd_j`` on joint ``j``) is a combination of the links'
    parameters (the first joint's: the inertia about its axis), so never separable from them."""

    @property
    def count(self) -> int:
        return int(self.independent.size)

    @property
    def matrix(self) -> FloatArray:
        """Return ``B`` ``(r, 10 n)`` with ``beta = B pi``."""
        matrix = np.zeros((self.count, len(self.names)))
        matrix[np.arange(self.count), self.independent] = 1.0
        matrix[:, self.dependent] = self.combination
        return matrix

    def base(self, parameters: FloatArray) -> FloatArray:
        """Return ``beta = pi_b + K pi_d`` of standard parameters ``pi``."""
        beta: FloatArray = self.matrix @ parameters
        return beta

    def columns(self, regressor: FloatArray) -> FloatArray:
        """Return ``W_b``, the independent columns of ``W`` ``(..., 10 n)``."""
        return regressor[..., self.independent]

    def describe(self, k: int, threshold: float = 1e-6) -> str:
        """Describe base parameter ``k`` in words: ``"upper_arm_link.m*cx + 0.425 forearm..."``."""
        terms = [self.names[int(self.independent[k])]]
        for value, index in zip(self.combination[k], self.dependent):
            if abs(value) > threshold:
                terms.append(f"{'-' if value < 0 else '+'} {abs(value):.4g} {self.names[index]}")
        return ' '.join(terms)

    @property
    def unseen(self) -> tuple[str, ...]:
        """Return the parameters that never move an effort (zero columns of ``W``)."""
        used = np.abs(self.combination).max(axis=0) if self.count else np.zeros(
            self.dependent.size)
        return tuple(self.names[i] for i, u in zip(self.dependent, used) if u == 0.0)


def _random_samples(robot: Robot, samples: int, seed: int) -> tuple[FloatArray, ...]:
    rng = np.random.default_rng(seed)
    prismatic = np.array([j.type is JointType.PRISMATIC for j in robot.joints])
    q = np.where(prismatic, rng.uniform(-0.5, 0.5, (samples, robot.dof)),
                 rng.uniform(-np.pi, np.pi, (samples, robot.dof)))
    return q, rng.normal(0.0, 1.0, q.shape), rng.normal(0.0, 1.0, q.shape)


def base_parameters(
    robot: Robot, tolerance: float = BASE_TOLERANCE, samples: int = STRUCTURE_SAMPLES,
    seed: int = 0,
) -> BaseParameters:
    """
    Return the base parameters of ``robot``'s links (module doc).

    >>> from manip_kinematics.model.description import load_description
    >>> base_parameters(load_description('ur5e')).count
    36
    """
    q, qd, qdd = _random_samples(robot, samples, seed)
    links = PARAMETERS * robot.dof
    armature = np.zeros(qdd.shape + (robot.dof,))  # I_a,j qdd_j on joint j, after the links
    armature[:, np.arange(robot.dof), np.arange(robot.dof)] = qdd
    stacked = np.concatenate([link_regressor(robot, q, qd, qdd), armature], axis=-1).reshape(
        -1, links + robot.dof)
    norms = np.linalg.norm(stacked, axis=0)
    norms[norms <= ZERO_COLUMN * norms.max()] = 0.0  # rounding errors only: never in an effort
    stacked[:, norms == 0.0] = 0.0
    unit = stacked / np.where(norms > 0.0, norms, 1.0)
    basis: list[FloatArray] = []
    independent: list[int] = []
    dependent: list[int] = []
    for k in range(unit.shape[1]):
        rest = unit[:, k].copy()
        for _ in range(2):  # Gram-Schmidt twice: orthogonal to rounding
            for b in basis:
                rest -= (b @ rest) * b
        size = float(np.linalg.norm(rest))
        if norms[k] > 0.0 and size > tolerance:
            basis.append(rest / size)
            independent.append(k)
        else:
            dependent.append(k)
    inseparable = tuple(k - links for k in dependent if k >= links)
    independent = [k for k in independent if k < links]
    dependent = [k for k in dependent if k < links]
    kept = stacked[:, independent]
    combination = np.linalg.lstsq(kept, stacked[:, dependent], rcond=None)[0]
    combination[np.abs(combination) < tolerance * max(float(np.abs(combination).max(initial=0)),
                                                      1.0)] = 0.0
    return BaseParameters(link_parameter_names(robot), np.array(independent, dtype=int),
                          np.array(dependent, dtype=int), combination, inseparable)


# --- log-Cholesky parameters ----------------------------------------------------------------


def _pseudo_inertia(parameters: FloatArray) -> FloatArray:
    """Return ``J = [[tr(I)/2 E - I, h], [h^T, m]]`` of one link's ``pi``."""
    m, h = parameters[0], parameters[1:4]
    xx, yy, zz, xy, xz, yz = parameters[4:10]
    inertia = np.array([[xx, xy, xz], [xy, yy, yz], [xz, yz, zz]])
    out = np.zeros((4, 4))
    out[:3, :3] = 0.5 * np.trace(inertia) * np.eye(3) - inertia
    out[:3, 3] = out[3, :3] = h
    out[3, 3] = m
    return out


def from_log_cholesky(phi: FloatArray) -> FloatArray:
    """
    Return the links' ``pi`` from their log-Cholesky parameters (module doc): always bodies.

    ``phi`` ``(..., 10)`` per link, the result ``(..., 10)``.
    """
    phi = np.asarray(phi, dtype=np.float64)
    alpha, d1, d2, d3, s12, s13, s23, t1, t2, t3 = np.moveaxis(phi, -1, 0)
    upper = np.zeros(phi.shape[:-1] + (4, 4))
    upper[..., 0, 0], upper[..., 1, 1], upper[..., 2, 2] = np.exp(d1), np.exp(d2), np.exp(d3)
    upper[..., 3, 3] = 1.0
    upper[..., 0, 1], upper[..., 0, 2], upper[..., 1, 2] = s12, s13, s23
    upper[..., 0, 3], upper[..., 1, 3], upper[..., 2, 3] = t1, t2, t3
    upper *= np.exp(alpha)[..., None, None]
    j = upper @ upper.swapaxes(-1, -2)
    second = j[..., :3, :3]
    trace = np.trace(second, axis1=-2, axis2=-1)
    out = np.empty(phi.shape)
    out[..., 0] = j[..., 3, 3]
    out[..., 1:4] = j[..., :3, 3]
    out[..., 4] = trace - second[..., 0, 0]
    out[..., 5] = trace - second[..., 1, 1]
    out[..., 6] = trace - second[..., 2, 2]
    out[..., 7] = -second[..., 0, 1]
    out[..., 8] = -second[..., 0, 2]
    out[..., 9] = -second[..., 1, 2]
    return out


def to_log_cholesky(parameters: FloatArray) -> FloatArray:
    """
    Return the log-Cholesky parameters of one link's ``pi`` (inverse of :func:`from_log_cholesky`).

    A pseudo-inertia that is only semi-definite (a point mass, a rod) is lifted to
    :data:`CONSISTENCY_FLOOR`; ``ValueError`` if ``pi`` is not a body at all.
    """
    j = _pseudo_inertia(parameters)
    values, vectors = np.linalg.eigh(j)
    if values.min() < -CONSISTENCY_FLOOR * max(float(values.max()), 1.0):
        raise ValueError(f'not a physical body: pseudo-inertia eigenvalue {values.min():.3g}')
    j = (vectors * np.maximum(values, CONSISTENCY_FLOOR)) @ vectors.T
    flip = np.eye(4)[::-1]
    upper = flip @ np.linalg.cholesky(flip @ j @ flip) @ flip  # U U^T = J, U upper triangular
    scale = upper[3, 3]
    u = upper / scale
    return np.array([np.log(scale), np.log(u[0, 0]), np.log(u[1, 1]), np.log(u[2, 2]),
                     u[0, 1], u[0, 2], u[1, 2], u[0, 3], u[1, 3], u[2, 3]])


# --- the consistent fit -----------------------------------------------------------------------


@dataclass(frozen=True)
class ConsistentFit:
    """``parameters``: every link's ``pi`` (a body each); ``extra``: the other unknowns."""

    parameters: FloatArray
    extra: FloatArray
    iterations: int
    cost: float


def parameter_scales(prior: FloatArray) -> FloatArray:
    """Return the scales ``s`` of the prior term: ``m0``, ``0.1 m0``, ``0.01 m0`` (SI units)."""
    scales = np.empty_like(prior)
    for i in range(prior.size // PARAMETERS):
        mass = max(float(prior[PARAMETERS * i]), 0.1)
        scales[PARAMETERS * i:PARAMETERS * (i + 1)] = [mass] + [0.1 * mass] * 3 + [
            0.01 * mass] * 6
    return scales


def consistent_fit(
    base: BaseParameters,
    root: FloatArray,
    solution: FloatArray,
    prior: FloatArray,
    regularization: float = REGULARIZATION,
) -> ConsistentFit:
    """
    Return the bodies (and extra unknowns) nearest the data, every link a body (module doc).

    ``root`` ``S`` ``(k, p)`` with ``S^T S = G`` on the directions the data determine (the others
    are left to the prior term), ``solution`` ``x_hat`` over ``x = (beta, extra)``; ``prior``:
    the description's ``pi``.
    """
    r, links = base.count, prior.size // PARAMETERS
    weight = np.sqrt(regularization * float(np.mean(np.sum(root**2, axis=0)[:r])))
    scales = parameter_scales(prior)
    # r(phi, e) = A pi(phi) + C e - b, the rows of the data and of the prior
    a = np.concatenate([root[:, :r] @ base.matrix, np.diag(weight / scales)])
    c = np.concatenate([root[:, r:], np.zeros((prior.size, solution.size - r))])
    b = np.concatenate([root @ solution, weight * prior / scales])
    phi = np.stack([to_log_cholesky(prior[PARAMETERS * i:PARAMETERS * (i + 1)])
                    for i in range(links)])
    extra = solution[r:].copy()
    with np.errstate(over='ignore', invalid='ignore'):  # a trial step may overflow: refused
        phi, extra, iterations, cost = _levenberg_marquardt(a, c, b, phi, extra)
    return ConsistentFit(from_log_cholesky(phi).reshape(-1), extra, iterations, cost)


def _pi_jacobian(phi: FloatArray, pi: FloatArray) -> FloatArray:
    """
    Return ``d pi / d phi`` ``(10 n, 10 n)``, block diagonal, by forward differences.

    Component ``k`` of every link is moved at once: each link's ``pi`` depends on its own
    ``phi`` only.
    """
    links = phi.shape[0]
    out = np.zeros((links * PARAMETERS, links * PARAMETERS))
    for k in range(PARAMETERS):
        step = DIFFERENCE_STEP * np.maximum(1.0, np.abs(phi[:, k]))
        moved = phi.copy()
        moved[:, k] += step
        change = (from_log_cholesky(moved) - pi) / step[:, None]  # (links, 10)
        for i in range(links):
            out[PARAMETERS * i:PARAMETERS * (i + 1), PARAMETERS * i + k] = change[i]
    return out


def _levenberg_marquardt(
    a: FloatArray, c: FloatArray, b: FloatArray, phi: FloatArray, extra: FloatArray,
) -> tuple[FloatArray, FloatArray, int, float]:
    """
    Minimize ``|A pi(phi) + C e - b|^2`` over ``phi`` ``(n, 10)`` and ``e``.

    Levenberg-Marquardt with the damping ``mu`` of Nielsen (1999): a step is taken when the
    cost falls, and then ``mu`` is multiplied by ``max(1/3, 1 - (2 rho - 1)^3)`` (``rho`` the
    actual over the predicted decrease), else ``mu`` by ``nu`` and ``nu`` doubled. Stops after
    :data:`MAX_ITERATIONS`, or when the relative decrease is below :data:`STEP_TOLERANCE`.
    """
    def residual(phi: FloatArray, extra: FloatArray) -> tuple[FloatArray, FloatArray]:
        pi = from_log_cholesky(phi)
        return a @ pi.reshape(-1) + c @ extra - b, pi

    current, pi = residual(phi, extra)
    cost = float(current @ current)
    jacobian = np.concatenate([a @ _pi_jacobian(phi, pi), c], axis=1)
    damping = 1e-3 * float(np.max(np.sum(jacobian**2, axis=0), initial=1.0))
    growth = 2.0
    iteration = 0
    for iteration in range(1, MAX_ITERATIONS + 1):
        normal = jacobian.T @ jacobian
        gradient = jacobian.T @ current
        step = -np.linalg.solve(normal + damping * np.eye(normal.shape[0]), gradient)
        trial_phi = np.clip(phi + step[:phi.size].reshape(phi.shape), -PHI_BOUND, PHI_BOUND)
        trial_extra = extra + step[phi.size:]
        trial, trial_pi = residual(trial_phi, trial_extra)
        trial_cost = float(trial @ trial)
        predicted = -float(step @ gradient) - 0.5 * float(step @ normal @ step)
        ratio = 0.5 * (cost - trial_cost) / max(predicted, 1e-300)
        if np.isfinite(trial_cost) and trial_cost < cost:
            decrease = (cost - trial_cost) / max(cost, 1e-300)
            phi, extra, current, pi, cost = trial_phi, trial_extra, trial, trial_pi, trial_cost
            jacobian = np.concatenate([a @ _pi_jacobian(phi, pi), c], axis=1)
            damping *= max(1.0 / 3.0, 1.0 - (2.0 * ratio - 1.0) ** 3)
            growth = 2.0
            if decrease < STEP_TOLERANCE:
                break
        else:
            damping *= growth
            growth *= 2.0
            if not np.isfinite(damping) or damping > 1e300:
                break
    return phi, extra, iteration, cost
