"""
The offline Savitzky-Golay weights, read off the estimator and checked a second way.

``smooth_derivatives`` is linear in the samples, so feeding it the identity matrix (sample ``k``
of column ``k`` is 1, all others 0) returns its weights: ``first[i, k]`` is the weight of sample
``k`` in ``dx/dt`` at sample ``i``. Those weights are compared with

- the published convolution coefficients of Savitzky and Golay (Anal. Chem. 36, 1964, tables of
  the centred windows; the same integers in every textbook table), and
- exact rational least squares in sympy, ``w = e_j^T j! (V^T V)^-1 V^T`` with ``V_kj =
  (t_k - t_i)^j``, for every window position (interior, shifted at each end) and for
  non-uniform stamps,

together with the window membership: the weights vanish outside the ``window`` samples centred
on ``i`` (shifted inward at the ends). No number comes from the package's own fit.
"""

from __future__ import annotations

from fractions import Fraction

from manip_kinematics.stream.estimation import smooth_derivatives
import numpy as np
import pytest
import sympy

STEP = Fraction(1, 100)
"""Uniform stamp spacing (s), exact."""
WEIGHT_TOLERANCE = 1e-9
"""Relative agreement of a weight with the exact one, against the largest weight of the row."""


def estimator_weights(
    stamps: list[Fraction], window: int, order: int
) -> tuple[np.ndarray, np.ndarray]:
    """``(first, second)`` weight matrices ``(N, N)`` of smooth_derivatives, by impulses."""
    t = np.array([float(s) for s in stamps])
    identity = np.eye(len(stamps))
    return smooth_derivatives(t, identity, method='savgol', window=window, order=order)


def exact_weights(
    stamps: list[Fraction], rows: range, centre: int, order: int
) -> tuple[list, list]:
    """Exact least-squares derivative weights at ``stamps[centre]`` from the samples ``rows``."""
    tau = [sympy.Rational(stamps[k] - stamps[centre]) for k in rows]
    V = sympy.Matrix([[x**j for j in range(order + 1)] for x in tau])
    coefficients = (V.T * V).inv() * V.T  # c = (V^T V)^-1 V^T x
    return list(coefficients.row(1)), [2 * w for w in coefficients.row(2)]


def window_rows(i: int, count: int, window: int) -> range:
    """
    Return the samples of the window for sample ``i``.

    They are centred, shifted inward at the ends (written here from the documented rule).
    """
    start = i - window // 2
    start = max(0, min(start, count - window))
    return range(start, start + window)


def assert_row(got: np.ndarray, rows: range, exact: list, label: str) -> None:
    want = np.zeros_like(got)
    want[list(rows)] = [float(w) for w in exact]
    scale = np.max(np.abs(want))
    assert np.max(np.abs(got - want)) <= WEIGHT_TOLERANCE * scale, (label, got, want)


# Savitzky & Golay's centred coefficients (convolution integers / normalisation), for x at
# uniform spacing h: first derivative times 1/h, second times 1/h^2.
PUBLISHED = [
    # window, order, first-derivative integers, normaliser, second-derivative integers, normaliser
    (5, 2, [-2, -1, 0, 1, 2], 10, [2, -1, -2, -1, 2], 7),
    (7, 2, [-3, -2, -1, 0, 1, 2, 3], 28, [5, 0, -3, -4, -3, 0, 5], 42),
    (7, 3, [22, -67, -58, 0, 58, 67, -22], 252, [5, 0, -3, -4, -3, 0, 5], 42),
    (9, 3, [86, -142, -193, -126, 0, 126, 193, 142, -86], 1188,
     [28, 7, -8, -17, -20, -17, -8, 7, 28], 462),
]


@pytest.mark.parametrize(
    ('window', 'order', 'first', 'first_norm', 'second', 'second_norm'), PUBLISHED
)
def test_interior_weights_are_savitzky_golay_s_published_coefficients(
    window, order, first, first_norm, second, second_norm
) -> None:
    count = window + 6
    stamps = [k * STEP for k in range(count)]
    got_first, got_second = estimator_weights(stamps, window, order)
    for i in range(window // 2, count - window // 2):  # every interior sample
        rows = window_rows(i, count, window)
        assert rows.start == i - window // 2
        assert_row(
            got_first[i], rows, [Fraction(c, first_norm) / STEP for c in first], f'first at {i}'
        )
        assert_row(
            got_second[i],
            rows,
            [Fraction(c, second_norm) / STEP**2 for c in second],
            f'second at {i}',
        )


@pytest.mark.parametrize(('window', 'order'), [(5, 2), (7, 3), (9, 4)])
def test_weights_at_every_window_position_equal_exact_least_squares(
    window: int, order: int
) -> None:
    """Uniform stamps: the edge samples use the first/last window with the point off-centre."""
    count = window + 3
    stamps = [k * STEP for k in range(count)]
    got_first, got_second = estimator_weights(stamps, window, order)
    for i in range(count):
        rows = window_rows(i, count, window)
        first, second = exact_weights(stamps, rows, i, order)
        assert_row(got_first[i], rows, first, f'first at {i}')
        assert_row(got_second[i], rows, second, f'second at {i}')


def test_weights_on_non_uniform_stamps_equal_exact_least_squares() -> None:
    rng = np.random.default_rng(1616)
    window, order, count = 7, 3, 14
    jitter = rng.integers(-40, 41, size=count)  # up to +-40 % of the step, exact rationals
    stamps = [k * STEP + Fraction(int(j), 100) * STEP for k, j in enumerate(jitter)]
    assert all(b > a for a, b in zip(stamps, stamps[1:]))
    got_first, got_second = estimator_weights(stamps, window, order)
    for i in range(count):
        rows = window_rows(i, count, window)
        first, second = exact_weights(stamps, rows, i, order)
        assert_row(got_first[i], rows, first, f'first at {i}')
        assert_row(got_second[i], rows, second, f'second at {i}')


def test_weights_reproduce_the_derivatives_of_a_polynomial_and_sum_to_zero() -> None:
    """
    The weights reproduce the derivatives of a polynomial and sum to zero.

    Sanity of the impulse read-out itself: weights applied to samples of a cubic give its
    exact derivatives, and derivative weights of a constant sum to zero.
    """
    count, window, order = 15, 7, 3
    stamps = [k * STEP for k in range(count)]
    t = np.array([float(s) for s in stamps])
    got_first, got_second = estimator_weights(stamps, window, order)
    x = 0.3 - 1.2 * t + 4.0 * t**2 - 7.0 * t**3
    np.testing.assert_allclose(got_first @ x, -1.2 + 8.0 * t - 21.0 * t**2, rtol=0, atol=1e-9)
    np.testing.assert_allclose(got_second @ x, 8.0 - 42.0 * t, rtol=0, atol=1e-6)
    np.testing.assert_allclose(got_first.sum(axis=1), 0.0, rtol=0, atol=1e-9)
