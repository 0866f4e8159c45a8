"""
Derivatives of sampled joint signals: local least-squares polynomial fits (Savitzky-Golay).

Around a time ``t_0`` a signal is approximated by the polynomial of order ``p`` that fits the
``W`` samples ``(t_k, x_k)`` of a window best in the least-squares sense. In local, normalised
time ``tau_k = (t_k - t_0) / h`` (``h`` = the window's time span) the fit is

    x(tau) = c_0 + c_1 tau + ... + c_p tau^p,   c = argmin sum_k |x_k - x(tau_k)|^2 = V^+ X,

with ``V_kj = tau_k^j`` the Vandermonde matrix of the window and ``V^+`` its pseudo-inverse, so

    dx/dt (t_0) = c_1 / h,      d2x/dt2 (t_0) = 2 c_2 / h^2.

Stamps need not be uniform: ``V`` is built from the actual stamps. Only stamp *differences* enter,
and the difference of two nearby float64 numbers is exact, so wall-clock epoch stamps (~1.7e9 s)
lose no precision; normalising by ``h`` keeps ``V`` well conditioned (``|tau| <= 1``) at any rate.
Any polynomial of order ``<= p`` is reproduced exactly (to rounding).

- :class:`CausalSavitzkyGolay` is the live, causal estimator: the window is the last ``W``
  samples and ``t_0`` the newest stamp (the fit is evaluated at the window's end).
- :func:`smooth_derivatives` is the offline, non-causal one for recorded data: the window is
  centred on each sample (shifted inward at the ends), or plain central differences.
- :class:`CausalKalman` is a live, causal alternative that is not a fit over a window: a Kalman
  filter on a polynomial motion model (its docstring), with the same interface as
  :class:`CausalSavitzkyGolay`; docs/estimation.md compares the two.
"""

from __future__ import annotations

import math

from manip_kinematics.arrays import FloatArray
import numpy as np

#: Methods of :func:`smooth_derivatives`.
OFFLINE_METHODS = ('savgol', 'central', 'kalman')
#: Defaults of :func:`smooth_derivatives`'s ``"kalman"``: the settings docs/estimation.md
#: recommends (process noise density in unit^2/s^7 for ``order = 3``, noise in the unit of x).
OFFLINE_PROCESS_NOISE = 10.0
OFFLINE_MEASUREMENT_NOISE = 2e-6
#: Samples of history that a chunk of ``"kalman"`` needs for its estimates to equal those of the
#: whole series: the filter forgets its start as ``exp(-t / tau)``, ``tau`` ~ 0.05-0.1 s for the
#: recommended settings, so 5000 samples (5 s at 1 kHz, 50 s at 100 Hz) forget it below rounding.
KALMAN_HALO = 5000
#: Samples processed at once by the offline fit (bounds its memory to tens of MB).
OFFLINE_CHUNK = 20_000


def derivative_weights(tau: FloatArray, order: int, span: float | FloatArray) -> FloatArray:
    """
    Return the derivative weights ``w`` with ``derivative(t_0) = w @ X``, rows ``(d/dt, d2/dt2)``.

    For local times ``tau`` (normalised by ``span``) and a fit of ``order``; stacked over leading
    axes of ``tau``.
    """
    powers = np.arange(order + 1)
    vandermonde = tau[..., :, None] ** powers  # (..., W, p+1)
    pseudo_inverse = np.linalg.pinv(vandermonde)  # (..., p+1, W): c = V^+ X
    span_arr = np.asarray(span, dtype=np.float64)[..., None]
    first = pseudo_inverse[..., 1, :] / span_arr
    if order >= 2:
        second = 2.0 * pseudo_inverse[..., 2, :] / span_arr**2
    else:
        second = np.zeros_like(first)
    return np.stack([first, second], axis=-2)  # (..., 2, W)


def centred_weights(tau: FloatArray, order: int, span: FloatArray) -> FloatArray:
    """
    Return :func:`derivative_weights` of the windows ``tau`` ``(C, W)``, spans ``span`` ``(C,)``.

    Each distinct window (the bits of its ``tau`` and ``span``) is fitted once and its weights
    are given to every sample that has it, so the result is that of :func:`derivative_weights`
    on all rows, bit for bit. On uniform stamps a recording has few distinct windows (338 in
    200 000 samples at 1 kHz: the local times repeat to the last bit), so the pseudo-inverse runs
    for those only; on jittered stamps every window is distinct and this costs a sort more.

    Example: ``centred_weights(np.tile([-0.5, 0.0, 0.5], (4, 1)), 2, np.ones(4))`` fits once and
    returns ``(4, 2, 3)`` weights, each ``[[-1, 0, 1], [4, -8, 4]]`` to rounding.
    """
    key = np.concatenate([tau, span[:, None]], axis=1).view(np.int64)  # the bits, -0.0 too
    order_of_rows = np.lexsort(key.T[::-1])
    ordered = key[order_of_rows]
    starts = np.concatenate([[True], (ordered[1:] != ordered[:-1]).any(axis=1)])
    if starts.all():  # every window distinct: nothing to share
        return derivative_weights(tau, order, span)
    first = order_of_rows[starts]  # one row of each distinct window
    inverse = np.empty(tau.shape[0], dtype=np.intp)
    inverse[order_of_rows] = np.cumsum(starts) - 1
    distinct: FloatArray = derivative_weights(tau[first], order, span[first])
    return distinct[inverse]


class _EndpointWeights:
    """
    Fast weights for one causal window.

    The fit in ``u = 2 tau + 1`` (``u`` in ``[-1, 1]``, the newest sample at ``u = 1``) by the
    normal equations ``G c = V^T X``, ``G = V^T V``.

    Only two functionals of ``c`` are wanted, the derivatives at ``u = 1``:
    ``dx/dt = (2/h) sum_j j c_j = e_1 . c`` and ``d2x/dt2 = (2/h)^2 sum_j j (j-1) c_j = e_2 . c``.
    So ``(dx/dt, d2x/dt2) = E G^-1 V^T X = (V Y)^T X`` with ``G Y = E^T``: a ``(p+1)``-square
    system with two right-hand sides, solved by Cholesky (``G`` is symmetric positive definite).
    On ``[-1, 1]`` the monomials are well conditioned for the small orders used here, so the
    normal equations lose only a few digits. A non-positive pivot (numerically coincident stamps)
    falls back to the SVD route, which never fails.
    """

    def __init__(self, order: int, window: int) -> None:
        self.order = order
        # E^T
        self._end_derivatives = [(float(j), float(j * (j - 1))) for j in range(order + 1)]
        self._vandermonde = np.ones((window, order + 1))

    def __call__(self, offsets: FloatArray, span: float) -> FloatArray:
        """Return weights ``(2, W)`` for ``offsets`` from the newest stamp (``<= 0``), ``span``."""
        vandermonde = self._vandermonde  # V_kj = u_k^j, (W, p+1), column 0 stays 1
        scale = 2.0 / span
        u = vandermonde[:, 1]
        np.multiply(offsets, scale, out=u)
        u += 1.0  # u = 2 tau + 1
        for j in range(2, self.order + 1):
            np.multiply(vandermonde[:, j - 1], u, out=vandermonde[:, j])
        rhs = [[first * scale, second * scale * scale] for first, second in self._end_derivatives]
        solution = _cholesky_solve((vandermonde.T @ vandermonde).tolist(), rhs)
        if solution is None:
            return derivative_weights(offsets / span, self.order, span)
        weights: FloatArray = (vandermonde @ np.array(solution)).T
        return weights


def _cholesky_solve(
    gram: list[list[float]], rhs: list[list[float]]
) -> list[list[float]] | None:
    """
    Solve ``G Y = B`` for a small symmetric positive definite ``G`` by Cholesky.

    ``G = L L^T``, then ``L Z = B`` forward and ``L^T Y = Z`` back. Plain float loops: at this size
    (3 or 4 unknowns) cheaper than a LAPACK call. ``None`` when a pivot is not positive (``G``
    singular to rounding).
    """
    size = len(gram)
    floor = 1e-12 * gram[0][0]
    if size == 3:
        return _symmetric_3x3_solve(gram, rhs, floor)
    lower = [[0.0] * size for _ in range(size)]
    for i in range(size):
        row = lower[i]
        for j in range(i + 1):
            other = lower[j]
            value = gram[i][j]
            for k in range(j):
                value -= row[k] * other[k]
            if i == j:
                if not value > floor:
                    return None
                row[i] = math.sqrt(value)
            else:
                row[j] = value / other[j]
    solution = [list(b) for b in rhs]
    for i in range(size):  # L Z = B
        row, target = lower[i], solution[i]
        for k in range(i):
            for c, value in enumerate(solution[k]):
                target[c] -= row[k] * value
        pivot = row[i]
        solution[i] = [value / pivot for value in target]
    for i in reversed(range(size)):  # L^T Y = Z
        target = solution[i]
        for k in range(i + 1, size):
            factor = lower[k][i]
            for c, value in enumerate(solution[k]):
                target[c] -= factor * value
        pivot = lower[i][i]
        solution[i] = [value / pivot for value in target]
    return solution


def _symmetric_3x3_solve(
    gram: list[list[float]], rhs: list[list[float]], floor: float
) -> list[list[float]] | None:
    """
    Solve as :func:`_cholesky_solve` in the 3x3 case (the default order-2 fit), by the adjugate.

    ``G^-1 = adj(G) / det G``, ``adj`` from the six distinct cofactors of a symmetric ``G``.
    ``None`` when the smallest leading minor (``det G`` or the 2x2 one) is not positive.
    """
    (a, b, c), (_, d, e), (_, _, f) = gram
    minor = a * d - b * b
    cof_a, cof_b, cof_c = d * f - e * e, c * e - b * f, b * e - c * d
    det = a * cof_a + b * cof_b + c * cof_c
    if not (minor > floor * a and det > floor * minor):
        return None
    cof_d, cof_e = a * f - c * c, b * c - a * e
    inverse = ((cof_a, cof_b, cof_c), (cof_b, cof_d, cof_e), (cof_c, cof_e, minor))
    return [
        [(r0 * x0 + r1 * x1 + r2 * x2) / det for x0, x1, x2 in zip(*rhs)]
        for r0, r1, r2 in inverse
    ]


def checked_sample(t: float, x: FloatArray, dof: int) -> tuple[float, FloatArray]:
    """
    Return ``(t, x)`` as a float and a float64 ``(dof,)`` array, for a causal estimator's update.

    Raises ``ValueError`` when ``x`` has the wrong shape or ``t`` or ``x`` is not finite.
    """
    values = np.asarray(x, dtype=np.float64)
    if values.shape != (dof,):
        raise ValueError(f'x must have shape ({dof},), got {values.shape}')
    t = float(t)
    if not (math.isfinite(t) and np.isfinite(values).all()):
        raise ValueError('t and x must be finite')
    return t, values


class CausalSavitzkyGolay:
    """
    Causal derivative estimator, evaluated at the newest sample.

    The least-squares polynomial of ``order`` over the last ``window`` samples, evaluated at the
    newest sample ``t_0`` (see the module docstring for the formula).

    ``update(t, x)`` returns ``(dx/dt, d2x/dt2)`` at ``t`` once ``window`` samples are held, else
    ``None`` (warming up). Stamp rules, so that no input divides by zero:

    - ``t`` equal to the newest stamp: the newest sample's value is *replaced* by ``x`` (a merge of
      two messages with the same stamp) and the fit recomputed; the window does not advance.
    - ``t`` older than the newest stamp: the estimator resets and starts again from this sample.

    With ``order == 1`` the second derivative is identically zero.

    Example: for ``x(t) = 3 t^2`` sampled at any stamps, a full window with ``order >= 2`` gives
    ``dx/dt = 6 t_0`` and ``d2x/dt2 = 6`` to rounding.
    """

    def __init__(self, dof: int, window: int = 15, order: int = 2) -> None:
        if int(dof) != dof or dof < 1:
            raise ValueError(f'dof must be a positive integer, got {dof!r}')
        if int(order) != order or order < 1:
            raise ValueError(f'order must be an integer >= 1, got {order!r}')
        if int(window) != window or window < order + 1:
            raise ValueError(
                f'window must be an integer >= order + 1 = {order + 1}, got {window!r}'
            )
        self.dof = int(dof)
        self.window = int(window)
        self.order = int(order)
        self._t = np.zeros(self.window)
        self._x = np.zeros((self.window, self.dof))
        self._count = 0
        self._weights = _EndpointWeights(self.order, self.window)
        # the window's stamp offsets (bytes) the cached weights are for
        self._cached_offsets = b''
        self._cached_weights: FloatArray | None = None

    @property
    def warm(self) -> bool:
        """Tell whether the window is full, i.e. :meth:`update` returns estimates."""
        return self._count >= self.window

    @property
    def count(self) -> int:
        """Return the number of samples held, at most ``window``."""
        return min(self._count, self.window)

    def reset(self) -> None:
        """Forget every sample; the next ``window`` updates warm up again."""
        self._count = 0

    def update(self, t: float, x: FloatArray) -> tuple[FloatArray, FloatArray] | None:
        """
        Add the sample ``(t, x)`` and return ``(dx/dt, d2x/dt2)`` at ``t``.

        ``x`` has shape ``(dof,)``; each derivative is ``(dof,)``, or ``None`` while fewer than
        ``window`` samples are held.

        Raises ``ValueError`` when ``t`` or ``x`` is not finite or ``x`` has the wrong shape.
        """
        return self.update_finite(*checked_sample(t, x, self.dof))

    def update_finite(
        self, t: float, values: FloatArray
    ) -> tuple[FloatArray, FloatArray] | None:
        """Run :meth:`update` for a finite float ``t`` and finite ``values`` ``(dof,)``."""
        if self._count and t == self._t[-1]:
            self._x[-1] = values  # same stamp: merge into the newest sample
        else:
            if self._count and t < self._t[-1]:
                self._count = 0  # time went backwards: start again
            self._t[:-1] = self._t[1:]
            self._x[:-1] = self._x[1:]
            self._t[-1] = t
            self._x[-1] = values
            self._count += 1
        if self._count < self.window:
            return None
        return self._estimate()

    def _estimate(self) -> tuple[FloatArray, FloatArray]:
        offsets = self._t - self._t[-1]  # exact differences, newest at 0
        key = offsets.tobytes()
        # uniform stamps reuse them
        if self._cached_weights is None or key != self._cached_offsets:
            span = -float(offsets[0])
            self._cached_offsets = key
            self._cached_weights = self._weights(offsets, span)
        derivatives = self._cached_weights @ self._x
        return derivatives[0], derivatives[1]


def smooth_derivatives(
    t: FloatArray,
    x: FloatArray,
    method: str = 'savgol',
    window: int = 15,
    order: int = 3,
    process_noise: float = OFFLINE_PROCESS_NOISE,
    measurement_noise: float = OFFLINE_MEASUREMENT_NOISE,
) -> tuple[FloatArray, FloatArray]:
    """
    Return offline (non-causal) ``(dx/dt, d2x/dt2)`` of samples ``x``.

    ``x``: shape ``(N, n)`` or ``(N,)``, at strictly increasing stamps ``t`` (shape ``(N,)``);
    outputs have the shape of ``x``.

    - ``"savgol"``: for each sample ``i`` the least-squares polynomial of ``order`` over the
      ``window`` samples centred on ``i`` (shifted inward at the ends, so the window always holds
      ``window`` samples), in local time ``tau = (t - t_i) / h``; ``dx/dt = c_1 / h``,
      ``d2x/dt2 = 2 c_2 / h^2``. ``window`` must be odd, ``order >= 2``, ``window > order`` and
      ``N >= window``. Exact for polynomials of order ``<= order``.
    - ``"central"``: ``numpy.gradient`` with the stamps (second-order central differences on
      nonuniform spacing, one-sided at the ends), applied once for ``dx/dt`` and again for
      ``d2x/dt2``; needs ``N >= 3``. ``window`` and ``order`` are ignored.
    - ``"kalman"``: :class:`CausalKalman` of ``order`` (``>= 2``; the state up to
      ``d^order x/dt^order``) with ``process_noise`` and ``measurement_noise``, run forward: the
      estimates the live node publishes with ``estimator.method: kalman`` (causal, so they lag as
      the node's do), from the ``order + 1``-th sample on; the first ``order`` samples get the
      derivatives of the polynomial through the first ``order + 1`` (where the filter starts).
      Needs ``N >= order + 1``; ``window`` is ignored. Exact for polynomials of order
      ``<= order``.

    Raises ``ValueError`` naming the argument that is wrong.

    Example: ``t = [0, 0.1, 0.3, 0.4, ...]``, ``x = t**2`` gives ``dx/dt = 2 t``, ``d2x/dt2 = 2``.
    """
    stamps = np.asarray(t, dtype=np.float64)
    values = np.asarray(x, dtype=np.float64)
    if stamps.ndim != 1:
        raise ValueError(f't must be 1-D, got shape {stamps.shape}')
    if values.ndim not in (1, 2) or values.shape[0] != stamps.shape[0]:
        raise ValueError(
            f'x must have shape (N,) or (N, n) with N = len(t) = {stamps.shape[0]}, '
            f'got {values.shape}'
        )
    if not np.all(np.isfinite(stamps)):
        raise ValueError(
            f't must be finite; first bad index {int(np.argmin(np.isfinite(stamps)))}'
        )
    if not np.all(np.isfinite(values)):
        bad = int(np.argwhere(~np.isfinite(values))[0][0])
        raise ValueError(f'x must be finite; first bad sample index {bad}')
    steps = np.diff(stamps)
    if np.any(steps <= 0.0):
        k = int(np.argmax(steps <= 0.0))
        raise ValueError(
            f't must be strictly increasing; t[{k + 1}] = {stamps[k + 1]!r} <= t[{k}] = '
            f'{stamps[k]!r}'
        )
    column = values.ndim == 1
    samples = values[:, None] if column else values
    count = stamps.shape[0]
    if method == 'central':
        if count < 3:
            raise ValueError(f"method 'central' needs at least 3 samples, got {count}")
        offsets = stamps - stamps[0]  # keep precision for epoch stamps
        first = np.gradient(samples, offsets, axis=0, edge_order=2)
        second = np.gradient(first, offsets, axis=0, edge_order=2)
    elif method == 'savgol':
        if int(order) != order or order < 2:
            raise ValueError(f"order must be an integer >= 2 for method 'savgol', got {order!r}")
        if int(window) != window or window % 2 == 0 or window <= order:
            raise ValueError(f'window must be an odd integer > order = {order}, got {window!r}')
        if count < window:
            raise ValueError(
                f"method 'savgol' needs at least window = {window} samples, got {count}"
            )
        first, second = _centred_savgol(stamps, samples, int(window), int(order))
    elif method == 'kalman':
        first, second = _forward_kalman(stamps, samples, order, process_noise, measurement_noise)
    else:
        raise ValueError(f'method must be one of {OFFLINE_METHODS}, got {method!r}')
    if column:
        return first[:, 0], second[:, 0]
    return first, second


def _forward_kalman(stamps: FloatArray, samples: FloatArray, order: int, process_noise: float,
                    measurement_noise: float) -> tuple[FloatArray, FloatArray]:
    kalman = CausalKalman(samples.shape[1], order, measurement_noise, process_noise,
                          warmup=int(order) + 1)  # raises, naming what is wrong
    count = stamps.shape[0]
    if count < kalman.order + 1:
        raise ValueError(f"method 'kalman' needs at least order + 1 = {kalman.order + 1} "
                         f'samples, got {count}')
    offsets = stamps - stamps[0]  # keep precision for epoch stamps
    first = np.empty_like(samples)
    second = np.empty_like(samples)
    for k in range(count):
        estimate = kalman.update_finite(float(offsets[k]), samples[k])
        if estimate is not None:
            first[k], second[k] = estimate
    # The first samples: the polynomial through the first order + 1, differentiated there.
    p = kalman.order
    local = offsets[:p + 1] - offsets[p]
    scale = local[0]
    vandermonde = (local[:, None] / scale) ** np.arange(p + 1)
    coefficients = np.linalg.solve(vandermonde, samples[:p + 1])  # x = sum c_j (t / scale)^j
    powers = np.arange(p + 1)
    tau = local[:p, None] / scale
    first[:p] = (powers[1:] * tau ** (powers[1:] - 1)) @ coefficients[1:] / scale
    curvature = powers[2:] * (powers[2:] - 1) * tau ** (powers[2:] - 2)
    second[:p] = curvature @ coefficients[2:] / scale**2
    return first, second


def _centred_savgol(
    stamps: FloatArray, samples: FloatArray, window: int, order: int
) -> tuple[FloatArray, FloatArray]:
    count = stamps.shape[0]
    half = window // 2
    first = np.empty_like(samples)
    second = np.empty_like(samples)
    for begin in range(0, count, OFFLINE_CHUNK):  # bounded memory for long recordings
        centres = np.arange(begin, min(begin + OFFLINE_CHUNK, count))
        starts = np.clip(centres - half, 0, count - window)  # window start of each sample
        index = starts[:, None] + np.arange(window)  # (C, W)
        offsets = stamps[index] - stamps[centres, None]  # exact local times, sample i at 0
        span = stamps[index[:, -1]] - stamps[index[:, 0]]
        weights = centred_weights(offsets / span[:, None], order, span)  # (C, 2, W)
        derivatives = np.einsum('ikw,iwn->ikn', weights, samples[index])
        first[centres], second[centres] = derivatives[:, 0, :], derivatives[:, 1, :]
    return first, second


class CausalKalman:
    """
    Causal derivative estimator by a Kalman filter on a polynomial motion model, per joint.

    The state of each joint is the signal and its first ``order`` derivatives,
    ``d = (x, dx/dt, ..., d^p x/dt^p)`` (``p = order``); the model lets ``d^p x/dt^p`` wander as
    a random walk, ``d/dt (d^p x/dt^p) = w``, ``w`` white of spectral density ``process_noise``
    (``(unit/s^(p+1))^2 s``, e.g. ``rad^2/s^7`` for positions with ``p = 3``: the snap's), and
    measures ``x`` with white noise of standard deviation ``measurement_noise``. Over a step
    ``dt`` (the stamps' difference; any spacing):

        d <- F d,   F_ij = dt^(j-i) / (j-i)!   (j >= i),
        P <- F P F^T + Q,   Q_ij = q dt^(2p+1-i-j) / ((p-i)! (p-j)! (2p+1-i-j)),
        K = P e_0 / (P_00 + sigma^2),   d <- d + K (x_meas - d_0),
        P <- P - K K^T (P_00 + sigma^2).

    The filter starts from the exact polynomial through its first ``p + 1`` samples (``d`` by the
    Taylor-Vandermonde system, ``P = sigma^2 V^-1 V^-T``), so a polynomial of order ``<= p`` is
    reproduced exactly from the start, to rounding. Every joint has the same stamps and noise
    model, so ``P`` and ``K`` are shared and only ``d`` is per joint. The state is kept scaled by
    a step ``h`` (the last of the first ``p + 1`` samples': ``d_j h^j``, in the signal's unit) so
    that ``P`` stays well conditioned at any rate.

    The interface is :class:`CausalSavitzkyGolay`'s: ``update(t, x)`` returns ``(dx/dt,
    d2x/dt2)`` at ``t``, or ``None`` until ``warmup`` samples are held; a stamp equal to the newest
    one replaces the newest measurement (the step is redone from the saved prediction); an older
    stamp restarts. ``order >= 2``.

    Example: ``x(t) = 2 t^3`` at any stamps, ``order = 3``: ``dx/dt = 6 t^2``, ``d2x/dt2 =
    12 t`` at every sample, whatever the noise settings.
    """

    def __init__(self, dof: int, order: int = 3, measurement_noise: float = 1e-5,
                 process_noise: float = 1e4, warmup: int = 15) -> None:
        problems = []
        if int(dof) != dof or dof < 1:
            problems.append(f'dof must be a positive integer, got {dof!r}')
        if int(order) != order or order < 2:
            problems.append(f'order must be an integer >= 2, got {order!r}')
        for name, value in (('measurement_noise', measurement_noise),
                            ('process_noise', process_noise)):
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
                problems.append(f'{name} must be a finite number > 0, got {value!r}')
        if int(warmup) != warmup or warmup < order + 1:
            problems.append(f'warmup must be an integer >= order + 1 = {order + 1}, '
                            f'got {warmup!r}')
        if problems:
            raise ValueError('; '.join(problems))
        self.dof = int(dof)
        self.order = int(order)
        self.measurement_noise = float(measurement_noise)
        self.process_noise = float(process_noise)
        self.warmup = int(warmup)
        self._factorial = np.array([math.factorial(k) for k in range(2 * self.order + 2)],
                                   dtype=np.float64)
        self.reset()

    @property
    def warm(self) -> bool:
        """Tell whether :meth:`update` returns estimates."""
        return self._count >= self.warmup

    def set_process_noise(self, value: float) -> None:
        """
        Use the density ``value`` from the next step on (the state and ``P`` are kept).

        Raises ``ValueError`` naming ``process_noise`` unless ``value`` is a finite number > 0.
        """
        number = not isinstance(value, bool) and isinstance(value, (int, float))
        if not (number and math.isfinite(value) and value > 0):
            raise ValueError(f'process_noise must be a finite number > 0, got {value!r}')
        self.process_noise = float(value)

    @property
    def count(self) -> int:
        """Return the number of samples taken since the last reset, at most ``warmup``."""
        return min(self._count, self.warmup)

    @property
    def covariance(self) -> FloatArray:
        """
        Return the covariance ``P`` of ``(x, dx/dt, ..., d^p x/dt^p)`` at the newest stamp.

        ``(p + 1, p + 1)``, in the signal's unit over ``s^i s^j``; zeros before the first
        ``p + 1`` samples. ``sqrt(P[2, 2])`` is the standard deviation of ``d2x/dt2`` that the
        model predicts.
        """
        powers = self._scale ** np.arange(self.order + 1)
        unscaled: FloatArray = self._covariance / np.outer(powers, powers)
        return unscaled

    def reset(self) -> None:
        """Forget the state; the next ``warmup`` updates warm up again."""
        self._count = 0
        self._t = 0.0
        self._first_t: list[float] = []
        self._first_x: list[FloatArray] = []
        self._started = False
        self._scale = 1.0  # h, the first step
        self._state = np.zeros((self.order + 1, self.dof))  # d_j h^j
        self._covariance = np.zeros((self.order + 1, self.order + 1))
        # the prediction for the newest stamp, before its measurement (None among the first p + 1)
        self._prior: tuple[FloatArray, FloatArray] | None = None
        self._model_key: tuple[float, float, float] | None = None  # (step, h, q) of _model
        self._model: tuple[FloatArray, FloatArray] = (self._covariance, self._covariance)

    def update(self, t: float, x: FloatArray) -> tuple[FloatArray, FloatArray] | None:
        """
        Add the sample ``(t, x)`` and return ``(dx/dt, d2x/dt2)`` at ``t``.

        ``x``: ``(dof,)``. Raises ``ValueError`` when ``t`` or ``x`` is not finite or ``x`` has
        the wrong shape.
        """
        return self.update_finite(*checked_sample(t, x, self.dof))

    def update_finite(
        self, t: float, values: FloatArray
    ) -> tuple[FloatArray, FloatArray] | None:
        """Run :meth:`update` for a finite float ``t`` and finite ``values`` ``(dof,)``."""
        if self._count and t < self._t:
            self.reset()  # time went backwards: start again
        if self._count and t == self._t:  # same stamp: the newest measurement is replaced
            if self._prior is None:  # one of the first p + 1 samples
                self._first_x[-1] = np.array(values)
                if self._started:
                    self._start()
            else:
                self._correct(values)
        else:
            if self._started:
                self._prior = self._predict(t - self._t)
                self._correct(values)
            else:
                self._first_t.append(t)
                self._first_x.append(np.array(values))
                if len(self._first_t) == self.order + 1:
                    self._start()
            self._t = t
            self._count += 1
        if self._count < self.warmup:
            return None
        return self._state[1] / self._scale, self._state[2] / self._scale**2

    def _start(self) -> None:
        """Set the state to the polynomial through the first ``p + 1`` samples."""
        times = np.array(self._first_t) - self._first_t[-1]  # <= 0, newest at 0
        self._scale = float(self._first_t[-1] - self._first_t[-2])
        powers = np.arange(self.order + 1)
        taylor = (times[:, None] / self._scale) ** powers / self._factorial[powers]  # V
        inverse = np.linalg.inv(taylor)
        self._state = np.asarray(inverse @ np.array(self._first_x), dtype=np.float64)
        self._covariance = np.asarray(self.measurement_noise**2 * (inverse @ inverse.T),
                                      dtype=np.float64)
        self._started = True

    def _predict(self, step: float) -> tuple[FloatArray, FloatArray]:
        """Return ``(F d, F P F^T + Q)`` over ``step`` seconds, in the scaled state."""
        key = (step, self._scale, self.process_noise)
        if key != self._model_key:  # F and Q repeat while the step does (a steady rate)
            self._model_key = key
            self._model = self._transition_and_noise(step)
        transition, noise = self._model
        return transition @ self._state, transition @ self._covariance @ transition.T + noise

    def _transition_and_noise(self, step: float) -> tuple[FloatArray, FloatArray]:
        """Return ``F`` and ``Q`` over ``step`` seconds, in the scaled state."""
        p = self.order
        ratio = step / self._scale  # the step in units of h
        index = np.arange(p + 1)
        gap = np.maximum(index[None, :] - index[:, None], 0)  # j - i
        transition = np.triu(ratio ** gap / self._factorial[gap])
        exponent = 2 * p + 1 - index[:, None] - index[None, :]
        below = self._factorial[p - index]
        # Q_ij h^(i+j): the scaled state's d_j h^j
        noise = (self.process_noise * step ** exponent
                 * self._scale ** (index[:, None] + index[None, :])
                 / (below[:, None] * below[None, :] * exponent))
        return transition, noise

    def _correct(self, values: FloatArray) -> None:
        """Correct the prediction for the newest stamp by its measurement ``values``."""
        assert self._prior is not None
        state, covariance = self._prior
        innovation_variance = covariance[0, 0] + self.measurement_noise**2
        gain = covariance[:, 0] / innovation_variance
        self._state = state + np.outer(gain, values - state[0])
        updated = covariance - np.outer(gain, covariance[0])
        self._covariance = 0.5 * (updated + updated.T)
