"""
Causal and offline derivative estimators against closed forms.

Savitzky-Golay against closed forms and numpy.polyfit; the Kalman filter against closed forms
and, on data drawn from its own model (discretised independently by Van Loan's method), against
the covariance it reports.
"""

from __future__ import annotations

from manip_kinematics.stream import estimation
from manip_kinematics.stream.estimation import CausalSavitzkyGolay, smooth_derivatives
from manip_kinematics.stream.joint_stream import JointStream, StreamConfig
import numpy as np
import pytest

EPOCH = 1.7e9  # s, wall-clock stamps
RATE = 1000.0  # Hz
JITTER = 0.3  # fraction of the nominal period, uniform +-
EXACT = 1e-8  # absolute tolerance for "exact to rounding" (values of order 1..10)
POLYFIT = 1e-7  # absolute tolerance against numpy.polyfit, first derivative (values ~1e3)
# POLYFIT_SECOND: the same for the second derivative (values ~1e5-1e6 on ms windows of noise)
POLYFIT_SECOND = 1e-4


def jittered_stamps(count: int, rng: np.random.Generator, start: float = EPOCH) -> np.ndarray:
    """Nonuniform, increasing stamps at ~RATE starting at ``start``."""
    steps = (1.0 + rng.uniform(-JITTER, JITTER, count)) / RATE
    return start + np.cumsum(steps)


def test_causal_estimate_is_exact_for_constant_acceleration_with_epoch_stamps() -> None:
    rng = np.random.default_rng(0)
    stamps = jittered_stamps(60, rng)
    local = stamps - EPOCH  # exact: the stamps as float64 are the true sample times
    acceleration = np.array([2.0, -3.5])
    velocity0 = np.array([0.4, 1.1])
    estimator = CausalSavitzkyGolay(dof=2, window=15, order=2)
    checked = 0
    for t, tl in zip(stamps, local):
        x = 0.3 + velocity0 * tl + 0.5 * acceleration * tl**2
        result = estimator.update(t, x)
        if result is None:
            continue
        np.testing.assert_allclose(result[0], velocity0 + acceleration * tl, rtol=0, atol=EXACT)
        np.testing.assert_allclose(result[1], acceleration, rtol=0, atol=EXACT)
        checked += 1
    assert checked == len(stamps) - 15 + 1


def test_causal_estimate_returns_none_until_window_is_full() -> None:
    estimator = CausalSavitzkyGolay(dof=1, window=5, order=2)
    results = [estimator.update(0.01 * k, np.array([float(k)])) for k in range(6)]
    assert [r is None for r in results] == [True, True, True, True, False, False]
    assert estimator.warm


def test_causal_estimate_matches_polyfit_evaluated_at_newest_sample() -> None:
    rng = np.random.default_rng(1)
    window, order = 9, 3
    stamps = jittered_stamps(window, rng, start=0.0)
    values = rng.normal(size=(window, 2))
    estimator = CausalSavitzkyGolay(dof=2, window=window, order=order)
    for t, x in zip(stamps, values):
        result = estimator.update(t, x)
    assert result is not None
    local = stamps - stamps[-1]
    for j in range(2):
        poly = np.polynomial.Polynomial.fit(local, values[:, j], order)
        assert result[0][j] == pytest.approx(poly.deriv(1)(0.0), abs=POLYFIT)
        assert result[1][j] == pytest.approx(poly.deriv(2)(0.0), abs=POLYFIT_SECOND)


def test_duplicate_stamp_replaces_newest_sample_instead_of_dividing_by_zero() -> None:
    rng = np.random.default_rng(2)
    window, order = 7, 2
    stamps = jittered_stamps(window, rng, start=5.0)
    values = rng.normal(size=(window, 1))
    replaced = values.copy()
    replaced[-1] = 0.25
    merged = CausalSavitzkyGolay(1, window, order)
    for t, x in zip(stamps, values):
        merged.update(t, x)
    result = merged.update(stamps[-1], replaced[-1])  # same stamp, new value
    assert result is not None and np.all(np.isfinite(result[0])) and np.all(np.isfinite(result[1]))
    poly = np.polynomial.Polynomial.fit(stamps - stamps[-1], replaced[:, 0], order)
    assert result[0][0] == pytest.approx(poly.deriv(1)(0.0), abs=POLYFIT)
    assert result[1][0] == pytest.approx(poly.deriv(2)(0.0), abs=POLYFIT_SECOND)


def test_backwards_stamp_restarts_warm_up() -> None:
    estimator = CausalSavitzkyGolay(dof=1, window=4, order=2)
    for k in range(5):
        estimator.update(1.0 + 0.01 * k, np.array([float(k)]))
    assert estimator.warm
    assert estimator.update(0.5, np.array([0.0])) is None
    assert estimator.count == 1


def test_reset_requires_a_new_warm_up() -> None:
    estimator = CausalSavitzkyGolay(dof=1, window=3, order=1)
    for k in range(3):
        estimator.update(0.1 * k, np.array([1.0]))
    estimator.reset()
    assert not estimator.warm
    assert estimator.update(1.0, np.array([1.0])) is None


def test_order_one_gives_zero_second_derivative_and_exact_slope() -> None:
    estimator = CausalSavitzkyGolay(dof=1, window=4, order=1)
    for k in range(4):
        result = estimator.update(0.1 * k, np.array([2.0 + 3.0 * 0.1 * k]))
    assert result is not None
    assert result[0][0] == pytest.approx(3.0, abs=EXACT)
    assert result[1][0] == 0.0


@pytest.mark.parametrize(
    ('kwargs', 'match'),
    [({'dof': 0}, 'dof'), ({'dof': 1, 'order': 0}, 'order'),
     ({'dof': 1, 'window': 3, 'order': 3}, 'window')],
)
def test_causal_estimator_rejects_bad_parameters(kwargs: dict, match: str) -> None:
    with pytest.raises(ValueError, match=match):
        CausalSavitzkyGolay(**kwargs)


@pytest.mark.parametrize(
    ('t', 'x', 'match'),
    [(np.nan, [1.0], 'finite'), (0.0, [np.inf], 'finite'), (0.0, [1.0, 2.0], 'shape')],
)
def test_causal_update_rejects_bad_samples(t: float, x: list, match: str) -> None:
    with pytest.raises(ValueError, match=match):
        CausalSavitzkyGolay(dof=1).update(t, np.array(x))


@pytest.mark.parametrize('size', [2, 3, 4, 5, 6])
def test_small_normal_equation_solver_matches_numpy(size: int) -> None:
    rng = np.random.default_rng(size)
    factor = rng.normal(size=(size + 3, size))
    gram, rhs = factor.T @ factor, rng.normal(size=(size, 2))
    solution = estimation._cholesky_solve(gram.tolist(), rhs.tolist())
    assert solution is not None
    np.testing.assert_allclose(
        np.array(solution), np.linalg.solve(gram, rhs), rtol=1e-10, atol=1e-12
    )


@pytest.mark.parametrize('size', [3, 4])
def test_small_normal_equation_solver_refuses_a_singular_matrix(size: int) -> None:
    factor = np.ones((size + 2, size))  # rank one
    assert (
        estimation._cholesky_solve((factor.T @ factor).tolist(), np.ones((size, 2)).tolist())
        is None
    )


@pytest.mark.parametrize('order', [1, 2, 3, 4, 5])
def test_causal_weights_match_the_pseudo_inverse_route_for_every_order(order: int) -> None:
    rng = np.random.default_rng(order)
    window = order + 6
    offsets = jittered_stamps(window, rng, start=0.0)
    offsets -= offsets[-1]
    span = -offsets[0]
    fast = estimation._EndpointWeights(order, window)(offsets, span)
    reference = estimation.derivative_weights(offsets / span, order, span)
    for row in range(2):
        scale = max(np.abs(reference[row]).max(), 1.0)
        np.testing.assert_allclose(fast[row], reference[row], rtol=0, atol=1e-9 * scale)


def test_causal_weights_fall_back_to_the_pseudo_inverse_when_stamps_coincide() -> None:
    # two distinct times: order 2 is underdetermined
    offsets = np.array([-1.0, -1.0, -1.0, -1.0, 0.0])
    weights = estimation._EndpointWeights(2, 5)(offsets, 1.0)
    np.testing.assert_array_equal(weights, estimation.derivative_weights(offsets, 2, 1.0))
    assert np.all(np.isfinite(weights))


# -- offline -------------------------------------------------------------------------------------


@pytest.mark.parametrize('chunk', [20_000, 7], ids=['one_chunk', 'many_chunks'])
def test_offline_savgol_is_exact_for_cubics_everywhere_including_the_ends(
    chunk: int, monkeypatch
) -> None:
    monkeypatch.setattr(estimation, 'OFFLINE_CHUNK', chunk)
    rng = np.random.default_rng(3)
    stamps = jittered_stamps(200, rng)
    local = stamps - EPOCH
    # rows: powers 0..3
    coefficients = np.array([[0.1, -0.2], [1.0, 0.5], [-2.0, 0.3], [4.0, -1.5]])
    x = sum(coefficients[p] * local[:, None] ** p for p in range(4))
    dx = sum(p * coefficients[p] * local[:, None] ** (p - 1) for p in range(1, 4))
    ddx = sum(p * (p - 1) * coefficients[p] * local[:, None] ** (p - 2) for p in range(2, 4))
    first, second = smooth_derivatives(stamps, x, method='savgol', window=15, order=3)
    assert first.shape == second.shape == x.shape
    np.testing.assert_allclose(first, dx, rtol=0, atol=EXACT)
    np.testing.assert_allclose(second, ddx, rtol=0, atol=EXACT * 10)


def _uniform_windows(samples: int, window: int) -> tuple[np.ndarray, np.ndarray]:
    """``(tau, span)`` of the centred windows of a 1 kHz recording, as process_bag forms them."""
    stamps = np.arange(samples, dtype=np.int64) * 1_000_000 / 1e9  # s from the first sample
    half = window // 2
    centres = np.arange(samples)
    index = np.clip(centres - half, 0, samples - window)[:, None] + np.arange(window)
    span = stamps[index[:, -1]] - stamps[index[:, 0]]
    return (stamps[index] - stamps[centres, None]) / span[:, None], span


def test_shared_centred_weights_are_those_of_every_window_bit_for_bit() -> None:
    tau, span = _uniform_windows(50_000, 15)
    distinct = np.unique(np.column_stack([tau, span]), axis=0).shape[0]
    assert distinct < 1000  # the windows repeat: the sharing has something to share
    jittered = jittered_stamps(2000, np.random.default_rng(9), start=0.0)
    index = np.clip(np.arange(2000) - 7, 0, 2000 - 15)[:, None] + np.arange(15)
    jitter_span = jittered[index[:, -1]] - jittered[index[:, 0]]
    jitter_tau = (jittered[index] - jittered[np.arange(2000), None]) / jitter_span[:, None]
    mixed_tau, mixed_span = np.concatenate([tau[:3000], jitter_tau]), np.concatenate(
        [span[:3000], jitter_span])
    for order in (2, 3, 4):
        for windows, spans in ((tau, span), (jitter_tau, jitter_span), (mixed_tau, mixed_span)):
            shared = estimation.centred_weights(windows, order, spans)
            every = estimation.derivative_weights(windows, order, spans)
            np.testing.assert_array_equal(shared.view(np.int64), every.view(np.int64))


def test_offline_savgol_on_uniform_stamps_equals_the_fit_of_every_window(monkeypatch) -> None:
    t = np.arange(60_000) * 1e-3
    x = np.column_stack([np.sin(3.0 * t), np.cos(0.7 * t) + 0.1 * t**2])
    shared = smooth_derivatives(t, x, window=15, order=3)
    monkeypatch.setattr(estimation, 'centred_weights', estimation.derivative_weights)
    every = smooth_derivatives(t, x, window=15, order=3)
    for ours, theirs in zip(shared, every):
        np.testing.assert_array_equal(ours, theirs)


def test_offline_savgol_on_a_long_uniform_recording_is_exact_for_cubics() -> None:
    t = np.arange(120_000) * 1e-3  # 2 min at 1 kHz: the shared windows of every chunk
    x = 0.4 - 0.3 * t + 0.02 * t**2 - 1e-4 * t**3
    dx = -0.3 + 0.04 * t - 3e-4 * t**2
    ddx = 0.04 - 6e-4 * t
    first, second = smooth_derivatives(t, x, window=15, order=3)
    np.testing.assert_allclose(first, dx, rtol=0, atol=EXACT)
    np.testing.assert_allclose(second, ddx, rtol=0, atol=EXACT * 100)


def test_offline_savgol_matches_centred_polyfit() -> None:
    rng = np.random.default_rng(4)
    window, order = 7, 3
    stamps = jittered_stamps(30, rng, start=0.0)
    x = rng.normal(size=30)
    first, second = smooth_derivatives(stamps, x, window=window, order=order)
    assert first.shape == (30,)
    for i in (0, 2, 3, 15, 27, 29):
        start = min(max(i - window // 2, 0), 30 - window)
        rows = slice(start, start + window)
        poly = np.polynomial.Polynomial.fit(stamps[rows] - stamps[i], x[rows], order)
        assert first[i] == pytest.approx(poly.deriv(1)(0.0), abs=POLYFIT)
        assert second[i] == pytest.approx(poly.deriv(2)(0.0), abs=POLYFIT_SECOND)


def test_offline_central_differences_are_exact_for_quadratics_on_nonuniform_stamps() -> None:
    rng = np.random.default_rng(5)
    stamps = jittered_stamps(50, rng)
    local = stamps - EPOCH
    x = np.stack([1.0 + 2.0 * local - 3.0 * local**2, 0.5 * local**2], axis=1)
    first, second = smooth_derivatives(stamps, x, method='central')
    np.testing.assert_allclose(
        first, np.stack([2.0 - 6.0 * local, local], axis=1), rtol=0, atol=EXACT
    )
    np.testing.assert_allclose(second, np.broadcast_to([-6.0, 1.0], x.shape), rtol=0, atol=EXACT)


@pytest.mark.parametrize(
    ('t', 'x', 'kwargs', 'match'),
    [
        (np.array([0.0, 0.1, 0.1, 0.2]), np.zeros(4), {'method': 'central'},
         'strictly increasing'),
        (np.array([0.0, 0.2, 0.1, 0.3]), np.zeros(4), {'method': 'central'},
         'strictly increasing'),
        (np.array([0.0, np.nan, 0.2]), np.zeros(3), {'method': 'central'}, 't must be finite'),
        (np.arange(5.0), np.array([0.0, 1.0, np.nan, 0.0, 0.0]), {'method': 'central'},
         'x must be finite'),
        (np.arange(5.0), np.zeros((4, 2)), {}, 'x must have shape'),
        (np.arange(5.0)[:, None], np.zeros(5), {}, 't must be 1-D'),
        (np.arange(20.0), np.zeros(20), {'window': 8}, 'odd'),
        (np.arange(20.0), np.zeros(20), {'order': 1}, 'order'),
        (np.arange(5.0), np.zeros(5), {'window': 7}, 'at least window'),
        (np.arange(2.0), np.zeros(2), {'method': 'central'}, 'at least 3'),
        (np.arange(20.0), np.zeros(20), {'method': 'spline'}, 'method'),
        (np.arange(20.0), np.zeros(20), {'method': 'kalman', 'process_noise': 0.0},
         'process_noise must be a finite number > 0, got 0.0'),
        (np.arange(20.0), np.zeros(20), {'method': 'kalman', 'measurement_noise': -1.0},
         'measurement_noise must be a finite number > 0'),
        (np.arange(20.0), np.zeros(20), {'method': 'kalman', 'order': 1}, 'order'),
        (np.arange(3.0), np.zeros(3), {'method': 'kalman'}, 'at least order . 1 = 4 samples'),
    ],
)
def test_offline_derivatives_reject_bad_input_with_a_clear_message(t, x, kwargs, match) -> None:
    with pytest.raises(ValueError, match=match):
        smooth_derivatives(t, x, **kwargs)


# --- CausalKalman --------------------------------------------------------------------------------

KALMAN_EXACT = 1e-6
"""Absolute tolerance for "exact to rounding" of CausalKalman on polynomials (values up to ~1e2;
the start solves a Taylor-Vandermonde system over millisecond steps)."""
VARIANCE_SLACK = 0.1
"""Relative slack on a variance estimated over :data:`REALISATIONS` independent joints (its own
relative error is about ``sqrt(2 / REALISATIONS)`` = 2.2 %)."""
REALISATIONS = 4000


@pytest.mark.parametrize('order', [2, 3, 4])
def test_kalman_is_exact_for_polynomials_of_its_order_at_jittered_epoch_stamps(order) -> None:
    rng = np.random.default_rng(30 + order)
    stamps = jittered_stamps(200, rng)
    coefficients = rng.normal(0.0, 1.0, (order + 1, 2))  # x = sum c_k tl^k, two joints
    estimator = estimation.CausalKalman(2, order, measurement_noise=1e-3, process_noise=1e6,
                                        warmup=order + 1)
    checked = 0
    for t in stamps:
        tl = t - EPOCH
        x = sum(coefficients[k] * tl**k for k in range(order + 1))
        result = estimator.update(t, x)
        if result is None:
            continue
        first = sum(k * coefficients[k] * tl ** (k - 1) for k in range(1, order + 1))
        second = sum(k * (k - 1) * coefficients[k] * tl ** (k - 2) for k in range(2, order + 1))
        np.testing.assert_allclose(result[0], first, rtol=0, atol=KALMAN_EXACT)
        np.testing.assert_allclose(result[1], second, rtol=0, atol=KALMAN_EXACT)
        checked += 1
    assert checked == 200 - order


def _van_loan(order: int, step: float, density: float) -> tuple[np.ndarray, np.ndarray]:
    """
    Return ``(Phi, Q)`` of the continuous model by Van Loan's method (not the filter's formula).

    ``A`` shifts each derivative into the one below, white noise of ``density`` drives the last:
    ``expm([[-A, G q G^T], [0, A^T]] dt) = [[., Phi^-1 Q], [0, Phi^T]]``; the block matrix is
    nilpotent, so its exponential is a finite Taylor sum.
    """
    size = order + 1
    shift = np.diag(np.ones(order), 1)
    block = np.zeros((2 * size, 2 * size))
    block[:size, :size] = -shift
    block[order, size + order] = density
    block[size:, size:] = shift.T
    block *= step
    exponential, term = np.eye(2 * size), np.eye(2 * size)
    for k in range(1, 2 * size + 1):
        term = term @ block / k
        exponential = exponential + term
    phi = exponential[size:, size:].T
    return phi, phi @ exponential[:size, size:]


def test_kalman_errors_have_the_covariance_it_reports_on_data_from_its_model() -> None:
    order, step, density, noise = 3, 2e-3, 50.0, 2e-5
    phi, q = _van_loan(order, step, density)
    factor = np.linalg.cholesky(q)
    rng = np.random.default_rng(40)
    truth = rng.normal(0.0, 1.0, (order + 1, REALISATIONS))  # each joint one realisation
    estimator = estimation.CausalKalman(REALISATIONS, order, noise, density, warmup=order + 1)
    for k in range(600):  # long enough for the covariance to settle
        if k:
            truth = phi @ truth + factor @ rng.normal(0.0, 1.0, (order + 1, REALISATIONS))
        result = estimator.update(k * step, truth[0] + rng.normal(0.0, noise, REALISATIONS))
    assert result is not None
    covariance = estimator.covariance
    for derivative, estimate in ((1, result[0]), (2, result[1])):
        variance = np.mean((estimate - truth[derivative]) ** 2)
        assert abs(variance / covariance[derivative, derivative] - 1.0) < VARIANCE_SLACK


def test_kalman_same_stamp_replaces_the_newest_measurement() -> None:
    rng = np.random.default_rng(41)
    stamps = jittered_stamps(40, rng)
    values = rng.normal(0.0, 1.0, (40, 3))
    plain = estimation.CausalKalman(3, 3, 1e-3, 1e2, warmup=4)
    merged = estimation.CausalKalman(3, 3, 1e-3, 1e2, warmup=4)
    for k, (t, x) in enumerate(zip(stamps, values)):
        expected = plain.update(t, x)
        merged.update(t, x + 5.0)  # a first message, then the same stamp's final values
        got = merged.update(t, x)
        if expected is None:
            assert got is None
        else:
            np.testing.assert_allclose(got[0], expected[0], rtol=1e-12, atol=1e-12)
            np.testing.assert_allclose(got[1], expected[1], rtol=1e-12, atol=1e-12)


def test_kalman_backwards_stamp_and_reset_restart_the_warm_up() -> None:
    estimator = estimation.CausalKalman(1, 2, 1e-3, 1e2, warmup=5)
    for k in range(5):
        result = estimator.update(EPOCH + k * 1e-3, [float(k)])
    assert result is not None and estimator.warm and estimator.count == 5
    assert estimator.update(EPOCH, [0.0]) is None and estimator.count == 1
    estimator.reset()
    assert estimator.count == 0 and not estimator.warm


@pytest.mark.parametrize(('kwargs', 'match'), [
    ({'order': 1}, 'order must be an integer >= 2'),
    ({'measurement_noise': 0.0}, 'measurement_noise must be a finite number > 0'),
    ({'process_noise': float('nan')}, 'process_noise must be a finite number > 0'),
    ({'warmup': 3}, r'warmup must be an integer >= order \+ 1 = 4'),
    ({'dof': 0}, 'dof must be a positive integer'),
])
def test_kalman_rejects_bad_parameters_by_name(kwargs: dict, match: str) -> None:
    arguments = {'dof': 2, 'order': 3, 'measurement_noise': 1e-5, 'process_noise': 1e3,
                 'warmup': 15} | kwargs
    with pytest.raises(ValueError, match=match):
        estimation.CausalKalman(**arguments)


def test_kalman_update_rejects_bad_samples() -> None:
    estimator = estimation.CausalKalman(2)
    with pytest.raises(ValueError, match=r'x must have shape \(2,\)'):
        estimator.update(EPOCH, [1.0])
    with pytest.raises(ValueError, match='t and x must be finite'):
        estimator.update(float('inf'), [1.0, 2.0])


def test_kalman_serves_a_joint_stream_as_its_fit_and_is_exact_for_cubic_positions() -> None:
    def kalman(dof: int, window: int, order: int) -> estimation.CausalKalman:
        return estimation.CausalKalman(dof, order, 1e-6, 1e3, warmup=window)

    stream = JointStream(['a', 'b'], StreamConfig(window=8, order=2), fit=kalman)
    rng = np.random.default_rng(42)
    stamps = np.round((jittered_stamps(60, rng) - EPOCH) * 1e9).astype(np.int64) + 10**18
    samples = 0
    for stamp in stamps.tolist():
        tl = (stamp - int(stamps[0])) * 1e-9
        q = [0.2 + tl - 0.5 * tl**3, -0.1 + 2.0 * tl**2]
        sample = stream.push(stamp, stamp, ['a', 'b'], q, [], [])
        if sample is None:
            continue
        samples += 1
        np.testing.assert_allclose(sample.qd, [1.0 - 1.5 * tl**2, 4.0 * tl], atol=KALMAN_EXACT)
        np.testing.assert_allclose(sample.qdd, [-3.0 * tl, 4.0], atol=KALMAN_EXACT)
    assert samples == 60 - 7


def test_offline_kalman_is_exact_for_cubics_from_the_first_sample_at_jittered_epoch_stamps(
) -> None:
    rng = np.random.default_rng(8)
    stamps = jittered_stamps(80, rng)
    local = stamps - EPOCH
    x = np.stack([0.3 - local + 2.0 * local**3, 1.5 * local**2 - 4.0 * local**3], axis=1)
    first, second = smooth_derivatives(stamps, x, method='kalman', order=3)
    np.testing.assert_allclose(
        first, np.stack([-1.0 + 6.0 * local**2, 3.0 * local - 12.0 * local**2], axis=1),
        rtol=0, atol=KALMAN_EXACT)
    np.testing.assert_allclose(
        second, np.stack([12.0 * local, 3.0 - 24.0 * local], axis=1), rtol=0, atol=KALMAN_EXACT)


def test_set_process_noise_refuses_a_value_that_is_not_positive_by_name() -> None:
    kalman = estimation.CausalKalman(2, 3, 1e-6, 10.0)
    for bad in (0.0, -1.0, float('nan'), float('inf'), True):
        with pytest.raises(ValueError, match=r'process_noise must be a finite number > 0'):
            kalman.set_process_noise(bad)
    assert kalman.process_noise == 10.0
    kalman.set_process_noise(100)
    assert kalman.process_noise == 100.0
