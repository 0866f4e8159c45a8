"""
Excitation trajectories: a finite Fourier series per joint, at rest at its start and end.

Joint ``j`` follows, with ``w = 2 pi / T`` (``T`` the period) and ``H`` harmonics (Swevers,
Ganseman, Tukel, de Schutter and van Brussel 1997),

    q_j(t)   = c_j + s_j sum_k ( a_jk sin(k w t) - b_jk cos(k w t) ) / (k w)
    qd_j(t)  =       s_j sum_k ( a_jk cos(k w t) + b_jk sin(k w t) )
    qdd_j(t) =       s_j sum_k k w ( -a_jk sin(k w t) + b_jk cos(k w t) )

It is periodic, so a whole number of periods ends where it starts. At rest at ``t = 0`` (and
so at every period's end) means ``qd_j(0) = sum_k a_jk = 0`` and ``qdd_j(0) = w sum_k k b_jk =
0``: the free coefficients are ``a_jk, b_jk`` for ``k >= 2`` and ``a_j1 = -sum_{k>=2} a_jk``,
``b_j1 = -sum_{k>=2} k b_jk`` (:func:`coefficients`).

Any shape is brought within the joint limits (:class:`JointLimits`) by its scale ``s_j`` and
centre ``c_j`` (:func:`fit_to_limits`): the largest ``s_j`` with ``max |qd_j| <= v_j``, ``max
|qdd_j| <= a_j`` and ``max q_j - min q_j <= upper_j - lower_j``, the centre midway, on a grid
finer than the highest harmonic. So the optimiser (:func:`optimise`) searches the free
coefficients without constraints, for the smallest condition number of the column-equilibrated
identification regressor over one period (:func:`condition_number`; a whole number of periods
has the same).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, replace
import math

from manip_kinematics.arrays import FloatArray
import numpy as np
import numpy.typing as npt

__all__ = [
    'coefficients', 'condition_number', 'ExcitationProblem', 'FourierExcitation', 'fit_to_limits',
    'GRID_PER_HARMONIC', 'JointLimits', 'optimise', 'Optimised', 'Regressor',
]

GRID_PER_HARMONIC = 40
"""Samples per period of the highest harmonic on the grid where limits and condition are taken."""
LIMIT_SAFETY = 0.995
"""Share of each limit the scaled trajectory uses on the grid (room for the samples between)."""


@dataclass(frozen=True)
class JointLimits:
    """
    Per-joint limits, arrays of ``n``.

    Position ``lower``/``upper`` (rad or m; ``-inf``/``inf`` for a continuous joint),
    ``velocity`` and ``acceleration`` (positive).
    """

    lower: FloatArray
    upper: FloatArray
    velocity: FloatArray
    acceleration: FloatArray

    @property
    def bounded(self) -> npt.NDArray[np.bool_]:
        """Tell the joints with position limits."""
        return np.asarray(np.isfinite(self.lower) & np.isfinite(self.upper), dtype=bool)

    @property
    def middle(self) -> FloatArray:
        """Return the middle of each position range (0 for a joint without one)."""
        middle: FloatArray = np.where(self.bounded, 0.5 * (np.where(self.bounded, self.lower, 0.0)
                                                           + np.where(self.bounded, self.upper,
                                                                      0.0)), 0.0)
        return middle


@dataclass(frozen=True)
class FourierExcitation:
    """
    A trajectory of the module doc: ``a``, ``b`` ``(n, H)`` (at rest), ``scale``, ``centre`` (n).

    >>> rest = FourierExcitation(10.0, coefficients(np.ones((1, 2)), np.ones((1, 2)))[0],
    ...                          coefficients(np.ones((1, 2)), np.ones((1, 2)))[1],
    ...                          np.ones(1), np.zeros(1))
    >>> [float(abs(v[0, 0])) < 1e-12 for v in rest.evaluate(np.zeros(1))[1:]]
    [True, True]
    """

    period: float
    a: FloatArray
    b: FloatArray
    scale: FloatArray
    centre: FloatArray

    @property
    def harmonics(self) -> int:
        return int(self.a.shape[1])

    def shape(self, t: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray]:
        """Return the unscaled, uncentred ``q, qd, qdd`` ``(N, n)`` at times ``t``."""
        w = 2.0 * math.pi / self.period
        k = np.arange(1, self.harmonics + 1, dtype=np.float64)
        angle = w * k[None, :] * np.asarray(t, dtype=np.float64)[:, None]  # (N, H)
        s, c = np.sin(angle), np.cos(angle)
        q: FloatArray = s @ (self.a / (k * w)).T - c @ (self.b / (k * w)).T
        qd: FloatArray = c @ self.a.T + s @ self.b.T
        qdd: FloatArray = -s @ (self.a * k * w).T + c @ (self.b * k * w).T
        return q, qd, qdd

    def evaluate(self, t: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray]:
        """Return ``q, qd, qdd`` ``(N, n)`` at times ``t`` (module doc)."""
        q, qd, qdd = self.shape(t)
        return self.centre + self.scale * q, self.scale * qd, self.scale * qdd

    def grid(self) -> FloatArray:
        """Return one period's grid, :data:`GRID_PER_HARMONIC` samples per highest harmonic."""
        count = GRID_PER_HARMONIC * self.harmonics
        grid: FloatArray = np.arange(count, dtype=np.float64) * (self.period / count)
        return grid


def coefficients(free_a: FloatArray, free_b: FloatArray) -> tuple[FloatArray, FloatArray]:
    """
    Return ``a``, ``b`` ``(n, H)`` at rest from the free ``k >= 2`` ones ``(n, H - 1)``.

    ``a_1 = -sum_{k>=2} a_k``, ``b_1 = -sum_{k>=2} k b_k`` (module doc).
    """
    k = np.arange(2, free_a.shape[1] + 2, dtype=np.float64)
    a = np.concatenate([-free_a.sum(axis=1, keepdims=True), free_a], axis=1)
    b = np.concatenate([-(free_b * k).sum(axis=1, keepdims=True), free_b], axis=1)
    return a, b


def fit_to_limits(trajectory: FourierExcitation, limits: JointLimits,
                  safety: float = LIMIT_SAFETY) -> FourierExcitation:
    """
    Return ``trajectory`` with the largest scale and the centre that keep it within ``limits``.

    On :meth:`FourierExcitation.grid`, each limit used to ``safety`` of it (module doc).
    """
    q, qd, qdd = trajectory.shape(trajectory.grid())
    span = q.max(axis=0) - q.min(axis=0)
    tiny = np.finfo(np.float64).tiny
    range_ = limits.upper - limits.lower
    scale = safety * np.minimum.reduce([
        limits.velocity / np.maximum(np.abs(qd).max(axis=0), tiny),
        limits.acceleration / np.maximum(np.abs(qdd).max(axis=0), tiny),
        np.where(limits.bounded, np.where(limits.bounded, range_, 0.0) / np.maximum(span, tiny),
                 np.inf),
    ])
    centre = limits.middle - scale * 0.5 * (q.max(axis=0) + q.min(axis=0))
    return replace(trajectory, scale=scale, centre=centre)


def condition_number(rows: FloatArray) -> float:
    """
    Return the condition number of ``rows`` ``(N, n, p)`` stacked, columns scaled to unit norm.

    From the eigenvalues of the scaled normal matrix (the squared singular values: fine below
    a condition number of about 1e7); a zero column, or a rank-deficient stack, gives ``inf``.
    """
    stacked = rows.reshape(-1, rows.shape[-1])
    gram = stacked.T @ stacked
    diagonal = np.diag(gram)
    if not (diagonal > 0.0).all():
        return math.inf
    scale = 1.0 / np.sqrt(diagonal)
    values = np.linalg.eigvalsh(scale[:, None] * gram * scale[None, :])  # singular values^2
    return float(math.sqrt(values[-1] / values[0])) if values[0] > 0.0 else math.inf


Regressor = Callable[[FloatArray, FloatArray, FloatArray], FloatArray]
"""``(q, qd, qdd) (N, n) -> rows (N, n, p)``: the identification regressor of the samples."""


@dataclass(frozen=True)
class ExcitationProblem:
    """What :func:`optimise` searches: the period, harmonics, limits and the regressor."""

    dof: int
    period: float
    harmonics: int
    limits: JointLimits
    regressor: Regressor

    def trajectory(self, free_a: FloatArray, free_b: FloatArray) -> FourierExcitation:
        """Return the trajectory of the free coefficients, fitted to the limits."""
        a, b = coefficients(free_a, free_b)
        start = FourierExcitation(self.period, a, b, np.ones(self.dof), np.zeros(self.dof))
        return fit_to_limits(start, self.limits)

    def condition(self, trajectory: FourierExcitation) -> float:
        """Return the condition number of the regressor over one period's grid."""
        q, qd, qdd = trajectory.evaluate(trajectory.grid())
        return condition_number(self.regressor(q, qd, qdd))


@dataclass(frozen=True)
class Optimised:
    """The best trajectory found, its condition number, and the evaluations made."""

    trajectory: FourierExcitation
    condition: float
    evaluations: int


def optimise(problem: ExcitationProblem, evaluations: int, seed: int = 0,
             starts: int = 8) -> Optimised:
    """
    Search the free coefficients for the smallest condition number (module doc).

    ``starts`` random starts (coefficients ``N(0, 1/k)``), then the best one is improved by
    random steps, each kept when it lowers the condition number and the step size adapted
    (grown by 1.5 on success, shrunk by 0.8 otherwise): a derivative-free search, about
    ``evaluations`` evaluations in all.
    """
    rng = np.random.default_rng(seed)
    shape = (problem.dof, problem.harmonics - 1)
    k = np.arange(2, problem.harmonics + 1, dtype=np.float64)

    def draw() -> tuple[FloatArray, FloatArray]:
        return rng.normal(0.0, 1.0, shape) / k, rng.normal(0.0, 1.0, shape) / k

    best_free = draw()
    best = problem.trajectory(*best_free)
    best_condition = problem.condition(best)
    used = 1
    for _ in range(max(starts, 1) - 1):
        free = draw()
        candidate = problem.trajectory(*free)
        value = problem.condition(candidate)
        used += 1
        if value < best_condition:
            best_free, best, best_condition = free, candidate, value
    step = 0.3
    while used < evaluations:
        fa, fb = best_free
        free = (fa + step * rng.normal(0.0, 1.0, shape) / k * np.abs(fa).max(initial=1.0),
                fb + step * rng.normal(0.0, 1.0, shape) / k * np.abs(fb).max(initial=1.0))
        candidate = problem.trajectory(*free)
        value = problem.condition(candidate)
        used += 1
        if value < best_condition:
            best_free, best, best_condition = free, candidate, value
            step = min(step * 1.5, 1.0)
        else:
            step = max(step * 0.8, 1e-3)
    return Optimised(best, best_condition, used)
