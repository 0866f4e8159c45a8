"""
The load quantities of a motion, sample by sample, and their streaming reductions.

:class:`LoadSeries` holds them for a chunk of samples; :class:`PeakTracker` keeps their exact
peaks (first occurrence of the maximum over every sample) and :class:`Envelope` a min/max envelope
of at most :data:`PLOT_POINTS` blocks per curve for the plots, which keeps every peak visible.
Both take the chunks of a long recording one by one, so memory stays bounded.

Quantities, per sample (``N`` samples, ``n`` joints):

- gripper speed ``|v_M|`` (m/s) and acceleration magnitude ``|a_M|`` (m/s^2, classical
  ``d2 r_M / dt2``);
- for each joint ``i``: ``|F_i|`` (N) and ``|M_i|`` (N m), the magnitudes of the reaction wrench
  on link ``i`` by link ``i-1`` (moment about the joint origin ``O_i``; magnitudes do not depend
  on the axes), and the drive effort (N m for revolute, N for prismatic joints, signed).

The peak effort is the largest ``|effort|``; :class:`Peak` gives it with its sign.
"""

from __future__ import annotations

from dataclasses import dataclass
import math

from manip_kinematics.arrays import FloatArray
from manip_kinematics.method.outputs import Outputs
import numpy as np
import numpy.typing as npt

IntArray = npt.NDArray[np.int64]

#: Most envelope blocks per plotted curve (2 points each).
PLOT_POINTS = 2000


@dataclass(frozen=True)
class LoadSeries:
    """
    The reported quantities of ``N`` samples (module doc).

    ``t``: s from the first sample of the whole motion; ``time_ns``: absolute stamps.
    """

    t: FloatArray
    time_ns: IntArray
    speed: FloatArray  # (N,)
    acceleration: FloatArray  # (N,)
    force: FloatArray  # (N, n) |F_i|
    moment: FloatArray  # (N, n) |M_i|
    effort: FloatArray  # (N, n)

    def columns(self) -> FloatArray:
        """``[speed, acceleration, |F|..., |M|..., effort...]``, ``(N, 2 + 3n)``."""
        return np.column_stack(
            [self.speed, self.acceleration, self.force, self.moment, self.effort]
        )


def load_series(outputs: Outputs, t: FloatArray, time_ns: IntArray) -> LoadSeries:
    """``|v_M|``, ``|a_M|``, ``|F_i|``, ``|M_i|`` and efforts of ``outputs`` (module doc)."""
    r = outputs.reactions
    return series_of_vectors(
        t,
        time_ns,
        outputs.gripper.velocity,
        outputs.gripper.acceleration,
        r.force,
        r.moment,
        r.effort,
    )


def series_of_vectors(
    t: FloatArray,
    time_ns: IntArray,
    velocity: FloatArray,
    acceleration: FloatArray,
    force: FloatArray,
    moment: FloatArray,
    effort: FloatArray,
) -> LoadSeries:
    """
    :class:`LoadSeries` from the vectors ``v_M``, ``a_M`` ``(N, 3)``, ``F_i``.

    ``M_i`` ``(N, n, 3)`` (any axes) and the efforts ``(N, n)``.
    """
    return LoadSeries(
        np.asarray(t, dtype=np.float64),
        np.asarray(time_ns, dtype=np.int64),
        np.linalg.norm(velocity, axis=-1),
        np.linalg.norm(acceleration, axis=-1),
        np.linalg.norm(force, axis=-1),
        np.linalg.norm(moment, axis=-1),
        np.asarray(effort, dtype=np.float64),
    )


@dataclass
class Peak:
    """
    The largest ``|value|`` of a quantity: ``value`` carries its sign.

    ``time_s`` is from the start of the motion, ``stamp_ns`` the absolute stamp; ``sample`` its
    index.
    """

    value: float = 0.0
    unit: str = ''
    time_s: float = math.nan
    stamp_ns: int = 0
    sample: int = -1

    @property
    def magnitude(self) -> float:
        return abs(self.value)


class PeakTracker:
    """Running peaks of every column of :meth:`LoadSeries.columns` (first occurrence wins)."""

    def __init__(self, columns: int) -> None:
        self.best = np.full(columns, -np.inf)
        self.value = np.zeros(columns)
        self.time_s = np.full(columns, np.nan)
        self.stamp_ns = np.zeros(columns, dtype=np.int64)
        self.sample = np.full(columns, -1, dtype=np.int64)
        self.seen = 0

    def update(self, series: LoadSeries) -> None:
        values = series.columns()
        if values.shape[0] == 0:
            return
        index = np.argmax(np.abs(values), axis=0)
        columns = np.arange(values.shape[1])
        candidate = np.abs(values[index, columns])
        better = candidate > self.best
        self.best[better] = candidate[better]
        self.value[better] = values[index, columns][better]
        self.time_s[better] = series.t[index][better]
        self.stamp_ns[better] = series.time_ns[index][better]
        self.sample[better] = self.seen + index[better]
        self.seen += values.shape[0]

    def peak(self, column: int, unit: str) -> Peak:
        return Peak(float(self.value[column]), unit, float(self.time_s[column]),
                    int(self.stamp_ns[column]), int(self.sample[column]))


class Envelope:
    """
    Min/max envelope of the columns for plotting.

    Blocks of ``block`` consecutive samples become two points each (the minimum and the maximum, at
    their own times).
    """

    def __init__(self, expected_samples: int, columns: int, max_points: int = PLOT_POINTS) -> None:
        self.block = max(1, math.ceil(max(expected_samples, 1) / max_points))
        self.columns = columns
        self._pending_t = np.empty(0)
        self._pending_v = np.empty((0, columns))
        self._t: list[FloatArray] = []
        self._v: list[FloatArray] = []

    def add(self, t: FloatArray, values: FloatArray) -> None:
        if self.block == 1:
            self._t.append(np.repeat(t[:, None], self.columns, axis=1))
            self._v.append(values.copy())
            return
        t = np.concatenate([self._pending_t, t])
        values = np.concatenate([self._pending_v, values])
        full = (t.shape[0] // self.block) * self.block
        self._reduce(t[:full], values[:full], self.block)
        self._pending_t, self._pending_v = t[full:], values[full:]

    def _reduce(self, t: FloatArray, values: FloatArray, block: int) -> None:
        if t.shape[0] == 0:
            return
        blocks = t.shape[0] // block
        v = values.reshape(blocks, block, self.columns)
        tt = t.reshape(blocks, block)
        lo, hi = np.argmin(v, axis=1), np.argmax(v, axis=1)  # (blocks, columns)
        first, second = np.minimum(lo, hi), np.maximum(lo, hi)
        rows = np.arange(blocks)[:, None]
        cols = np.arange(self.columns)[None, :]
        times = np.stack([tt[rows, first], tt[rows, second]], axis=1).reshape(
            2 * blocks, self.columns
        )
        vals = np.stack([v[rows, first, cols], v[rows, second, cols]], axis=1).reshape(
            2 * blocks, self.columns
        )
        self._t.append(times)
        self._v.append(vals)

    def curves(self) -> tuple[FloatArray, FloatArray]:
        """Return ``(times, values)``, each ``(points, columns)``."""
        if self._pending_t.shape[0]:  # the last, partial block
            self._reduce(self._pending_t, self._pending_v, self._pending_t.shape[0])
            self._pending_t, self._pending_v = np.empty(0), np.empty((0, self.columns))
        if not self._t:
            return np.empty((0, self.columns)), np.empty((0, self.columns))
        return np.concatenate(self._t), np.concatenate(self._v)
