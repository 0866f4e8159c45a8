"""
The links' base parameters and the drives, identified together from measured joint torques.

For samples ``k`` and joints ``j``, with the payload held at the description's (its effort
``tau_P`` subtracted) and the drive model linear in its parameters
(:meth:`~manip_kinematics.method.drive.DriveModel.regressor`, ``Y_d``):

    tau_meas,kj - tau_P,kj = W_b,kj beta + Y_d,kj d_j + noise                  (x = (beta, d))

``W_b`` the base columns of the link regressor (:mod:`.base_parameters`). The normal equations
are summed per joint (:class:`LinkEquations`: bounded memory for any recording length); the
solve (:func:`solve_links`) weighs joint ``j`` by ``1 / sigma_j^2`` (``sigma_j`` from a first
equal-weight fit), equilibrates the columns (``D = diag(G)^-1/2``) and eigen-decomposes
``D G D = V L V^T``: a direction with ``sqrt(l) <= UNDETERMINED sqrt(l_max)`` is not determined by
the recording, and a parameter whose share of such a direction is above ``PARTICIPATION`` is
named undetermined. ``x_hat = D V_d L_d^-1 V_d^T D c`` with covariance ``s^2 D V_d L_d^-1 V_d^T
D``; the condition number is ``sqrt(l_max / l_min)`` over the determined directions. The
physically consistent bodies follow by :func:`~.base_parameters.consistent_fit`.
"""

from __future__ import annotations

from dataclasses import dataclass

from manip_kinematics.arrays import FloatArray
from manip_kinematics.method.base_parameters import BaseParameters, consistent_fit
from manip_kinematics.method.drive import DRIVE_PARAMETERS
import numpy as np
import numpy.typing as npt

__all__ = ['equilibrated_inverse', 'EquilibratedInverse', 'LinkEquations', 'LinkSolution',
           'PARTICIPATION', 'solve_links', 'UNDETERMINED']

UNDETERMINED = 1e-3
"""A scaled singular value below this times the largest marks its direction undetermined."""
PARTICIPATION = 0.3
"""A parameter takes part in an undetermined direction when its share of it is above this."""
DRIVE_COLUMNS = len(DRIVE_PARAMETERS)
MAX_BASE_ERROR = {'m': 0.1, 'h': 0.02, 'I': 0.02}
"""Largest standard error of a determined base parameter by the kind of its leading term: mass
(kg), first moment ``m c`` (kg m), inertia (kg m^2)."""
MAX_DRIVE_ERROR = {'coulomb': 0.1, 'viscous': 0.1, 'offset': 0.1, 'armature': 0.01}
"""Largest standard error of a determined drive parameter (as ``identify_dynamics``' own)."""
MAX_ROUNDS = 10
"""Most rounds of holding undetermined parameters and fitting the rest again."""
HELD_WEIGHT = 1.0
"""Weight of a held base parameter's row in the consistent fit, relative to the largest column
norm of the determined ones (as well held as the best determined one is measured)."""


class LinkEquations:
    """Per-joint normal equations of ``tau_meas - tau_P = X x`` (module doc)."""

    def __init__(self, base: BaseParameters, dof: int) -> None:
        self.base = base
        self.dof = dof
        size = base.count + DRIVE_COLUMNS * dof
        self.gram = np.zeros((dof, size, size))
        self.moment = np.zeros((dof, size))
        self.square = np.zeros(dof)
        self.samples = 0

    def rows(self, link_rows: FloatArray, drive_rows: FloatArray) -> FloatArray:
        """
        Return ``X`` ``(N, n, r + 4 n)`` from ``W`` ``(N, n, 10 n)`` and ``Y_d`` ``(N, n, 4)``.

        Joint ``j``'s row has the base columns, then its own 4 drive columns at ``r + 4 j``.
        """
        r = self.base.count
        out = np.zeros(link_rows.shape[:2] + (r + DRIVE_COLUMNS * self.dof,))
        out[..., :r] = self.base.columns(link_rows)
        for j in range(self.dof):
            out[:, j, r + DRIVE_COLUMNS * j:r + DRIVE_COLUMNS * (j + 1)] = drive_rows[:, j]
        return out

    def add(self, rows: FloatArray, target: FloatArray) -> None:
        """Add samples: ``rows`` ``X`` ``(N, n, p)``, ``target`` ``tau_meas - tau_P`` (N, n)."""
        self.gram += np.einsum('snp,snq->npq', rows, rows)
        self.moment += np.einsum('snp,sn->np', rows, target)
        self.square += np.einsum('sn,sn->n', target, target)
        self.samples += int(rows.shape[0])

    def residual_squares(self, x: FloatArray) -> FloatArray:
        """Return ``sum_k (y_kj - X_kj x)^2`` per joint."""
        value = (self.square - 2.0 * self.moment @ x
                 + np.einsum('p,npq,q->n', x, self.gram, x))
        squares: FloatArray = np.maximum(value, 0.0)
        return squares


@dataclass(frozen=True)
class LinkSolution:
    """
    The fit of :class:`LinkEquations` (module doc).

    ``solution`` ``x_hat`` with ``errors`` (standard errors; ``inf`` where undetermined) and
    ``undetermined`` (indices into ``x``); ``consistent``: every link's ``pi`` (a body each) and
    ``drives`` ``(n, 4)`` of the consistent fit, ``consistent_x`` its ``x``; ``condition``;
    ``joint_noise``: the RMS residual per joint of the consistent fit (N m or N).
    """

    solution: FloatArray
    errors: FloatArray
    undetermined: tuple[int, ...]
    condition: float
    consistent: FloatArray
    drives: FloatArray
    consistent_x: FloatArray
    joint_noise: FloatArray
    iterations: int


def _weighted(equations: LinkEquations, weights: FloatArray, free: npt.NDArray[np.bool_],
              held: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray,
                                         npt.NDArray[np.bool_], FloatArray, FloatArray]:
    """
    Solve over the ``free`` columns of ``x``, the others at ``held`` (module doc).

    Returns ``(x_hat, inverse, singular, kept, vectors, scale)``, the last five over ``free``.
    """
    gram = np.einsum('n,npq->pq', weights, equations.gram)
    moment = np.einsum('n,np->p', weights, equations.moment)
    g = gram[np.ix_(free, free)]
    rhs = moment[free] - gram[np.ix_(free, ~free)] @ held[~free]
    fit = equilibrated_inverse(g)
    solution = held.copy()
    solution[free] = fit.inverse @ rhs
    return solution, fit.inverse, fit.singular, fit.kept, fit.vectors, fit.scale


@dataclass(frozen=True)
class EquilibratedInverse:
    """
    The minimum-norm inverse of a symmetric positive semidefinite ``H``, columns equilibrated.

    ``D = diag(H)^-1/2`` (0 where the diagonal is not positive), ``D H D = V L V^T``, singular
    values ``sqrt(L)`` in descending order; the directions whose singular value is below
    :data:`UNDETERMINED` of the largest are left out (``kept`` false), and ``inverse =
    D V_d L_d^-1 V_d^T D``.
    """

    inverse: FloatArray
    singular: FloatArray
    kept: npt.NDArray[np.bool_]
    vectors: FloatArray
    scale: FloatArray


def equilibrated_inverse(matrix: FloatArray) -> EquilibratedInverse:
    """Return :class:`EquilibratedInverse` of the symmetric positive semidefinite ``matrix``."""
    diagonal = np.diag(matrix).copy()
    usable = diagonal > 0.0
    scale = np.where(usable, 1.0 / np.sqrt(np.where(usable, diagonal, 1.0)), 0.0)
    values, vectors = np.linalg.eigh(scale[:, None] * matrix * scale[None, :])
    order = np.argsort(values)[::-1]
    values, vectors = np.maximum(values[order], 0.0), vectors[:, order]
    singular = np.sqrt(values)
    kept = np.asarray(
        singular > UNDETERMINED * max(float(singular[0]), float(np.finfo(float).tiny)),
        dtype=bool)
    kept_vectors = vectors[:, kept] * scale[:, None]  # D V_d
    inverse = (kept_vectors / values[kept]) @ kept_vectors.T
    return EquilibratedInverse(inverse, singular, kept, vectors, scale)


def _bound(names: tuple[str, ...], base: BaseParameters, dof: int) -> FloatArray:
    """Return the largest standard error of each ``x`` that counts as determined."""
    bounds = [MAX_BASE_ERROR[names[k].split('.')[-1][0] if '*' not in names[k] else 'h']
              for k in base.independent]
    drive = [MAX_DRIVE_ERROR[k] for k in DRIVE_PARAMETERS] * dof
    return np.array(bounds + drive)


def solve_links(equations: LinkEquations, prior: FloatArray,
                prior_drives: FloatArray) -> LinkSolution:
    """
    Fit ``x`` by weighted least squares, then the consistent bodies (module doc).

    ``prior``: the description's ``pi`` (10 n), ``prior_drives`` ``(n, 4)``. A parameter of an
    undetermined direction, or with a standard error above :data:`MAX_BASE_ERROR` (links) or
    :data:`MAX_DRIVE_ERROR` (drives), is held at the prior's value and the rest fitted again,
    until none is left; the armature of a joint in ``inseparable_armature`` is held from the
    start.
    """
    base = equations.base
    r, dof = base.count, equations.dof
    held = np.concatenate([base.base(prior), prior_drives.reshape(-1)])
    free = np.ones(held.size, dtype=bool)
    armature = DRIVE_PARAMETERS.index('armature')
    for j in base.inseparable_armature:
        free[r + DRIVE_COLUMNS * j + armature] = False
    bound = _bound(base.names, base, dof)
    weights = np.ones(dof)
    for _ in range(MAX_ROUNDS):
        solution = _weighted(equations, weights, free, held)[0]
        noise = np.sqrt(equations.residual_squares(solution) / max(equations.samples, 1))
        top = float(noise.max())
        weights = (np.ones_like(noise) if not top > 0.0
                   else 1.0 / np.maximum(noise, 1e-6 * top) ** 2)
        solution, inverse, singular, kept, vectors, scale = _weighted(
            equations, weights, free, held)
        index = np.flatnonzero(free)
        out = set(index[scale == 0.0].tolist())
        for k in np.flatnonzero(~kept):
            out.update(index[vectors[:, k] ** 2 > PARTICIPATION].tolist())
        rank = int(kept.sum())
        dof_left = max(equations.samples * dof - rank, 1)
        sigma2 = float(weights @ equations.residual_squares(solution)) / dof_left
        errors = np.full(held.size, np.inf)
        errors[free] = np.sqrt(np.maximum(np.diag(sigma2 * inverse), 0.0))
        out.update(np.flatnonzero(free & (errors > bound)).tolist())
        if not out:
            break
        free[sorted(out)] = False
    errors[~free] = np.inf
    solution[~free] = held[~free]
    condition = float(singular[0] / singular[kept][-1]) if kept.any() else float('inf')
    # S^T S = G on the determined directions: D G D = V L V^T, G = D^-1 V L V^T D^-1
    unscale = np.where(scale > 0.0, 1.0 / np.where(scale > 0.0, scale, 1.0), 0.0)
    root = np.zeros((int(kept.sum()), held.size))
    root[:, free] = singular[kept][:, None] * (vectors[:, kept].T * unscale[None, :])
    # a held base parameter keeps the prior's value: a stiff row (x_k - held_k) each
    stiff = HELD_WEIGHT * float(np.sqrt(np.sum(root[:, :r] ** 2, axis=0)).max(initial=1.0))
    pinned = np.flatnonzero(~free[:r])
    rows = np.zeros((pinned.size, held.size))
    rows[np.arange(pinned.size), pinned] = stiff
    root = np.concatenate([root, rows])
    fit = consistent_fit(base, root, solution, prior)
    x = np.concatenate([base.base(fit.parameters), fit.extra])
    joint_noise = np.sqrt(equations.residual_squares(x) / max(equations.samples, 1))
    return LinkSolution(solution, errors, tuple(np.flatnonzero(~free).tolist()), condition,
                        fit.parameters, fit.extra.reshape(dof, DRIVE_COLUMNS), x, joint_noise,
                        fit.iterations)
