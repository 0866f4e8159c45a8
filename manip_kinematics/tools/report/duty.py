"""
Drive duty of a recording, per joint: what reducer life and bearing sizing are computed from.

Streamed chunk by chunk (:class:`DutyTracker`), like the peaks. The series is read as a
zero-order hold, as a drive logs it: sample ``k`` holds over ``dt_k = t_{k+1} - t_k`` (the last
sample holds for no time), and with ``T = sum dt_k``:

    rms effort          = sqrt(sum e_k^2 dt_k / T)
    cubic-mean effort   = (sum |e_k|^3 dt_k / T)^(1/3)
    speed-weighted cubic mean = (sum |qd_k| |e_k|^3 dt_k / sum |qd_k| dt_k)^(1/3)
                          (the reducer catalogues' average load: load cycles weighted by the
                          revolutions they take)
    mean |speed|        = sum |qd_k| dt_k / T
    time above          = sum of dt_k where |e_k| > fraction * limit   (URDF <limit effort>)

and the peaks over every sample: ``|effort|``, and from the reaction ``F_i``, ``M_i`` on link
``i`` (link axes, moment about the joint origin ``O_i``) with ``a_i`` the unit joint axis:

    axial force     = |F_i . a_i|
    radial force    = |F_i - (F_i . a_i) a_i|
    tilting moment  = |M_i - (M_i . a_i) a_i|

(what sizes the joint's bearing; the moment about the axis is the drive's effort).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import asdict, dataclass
import math
from pathlib import Path
from typing import Any

from manip_kinematics.arrays import FloatArray
from manip_kinematics.errors import DescriptionError, Problem
from manip_kinematics.model.description import Robot
from manip_kinematics.model.urdf import read_urdf_file
from manip_kinematics.model.urdf_tree import parse_xml
import numpy as np

#: Default fraction of the effort limit that ``time above`` counts.
DEFAULT_LIMIT_FRACTION = 0.8


@dataclass(frozen=True)
class JointDuty:
    """The duty of one joint over a recording (module doc); ``effort_limit`` NaN: none known."""

    joint: str
    peak_effort: float
    rms_effort: float
    cubic_mean_effort: float
    speed_weighted_cubic_mean_effort: float
    mean_abs_speed: float
    effort_limit: float
    limit_fraction: float
    time_above_limit_s: float
    peak_axial_force: float
    peak_radial_force: float
    peak_tilting_moment: float

    def to_dict(self) -> dict[str, Any]:
        return {k: (None if isinstance(v, float) and math.isnan(v) else v)
                for k, v in asdict(self).items()}


def effort_limits_from_urdf(path: Path | str, joint_names: Sequence[str]) -> dict[str, float]:
    """
    Return ``<limit effort>`` of the named joints of a URDF file (joints without one omitted).

    Read within the URDF limits of the model loader (size, elements, no DTD); a value that is
    not a positive finite number is a :class:`DescriptionError` naming the joint.
    """
    root = parse_xml(read_urdf_file(path))
    wanted = set(joint_names)
    limits: dict[str, float] = {}
    for joint in root.findall('joint'):
        name = joint.attrib.get('name', '')
        limit = joint.find('limit')
        if name not in wanted or limit is None or 'effort' not in limit.attrib:
            continue
        text = limit.attrib['effort']
        try:
            value = float(text)
        except ValueError:
            value = math.nan
        if not (math.isfinite(value) and value > 0):
            raise DescriptionError([Problem(f'joint {name}.limit.effort',
                                            f'must be a positive number, got {text!r}')],
                                   str(path))
        limits[name] = value
    return limits


class DutyTracker:
    """Streams chunks of a recording into the per-joint duty (module doc)."""

    def __init__(self, robot: Robot, effort_limits: Mapping[str, float] | None = None,
                 limit_fraction: float = DEFAULT_LIMIT_FRACTION) -> None:
        n = robot.dof
        self.names = robot.joint_names
        self.axes = np.array([j.axis for j in robot.joints])  # (n, 3), link axes
        limits = effort_limits or {}
        self.limits = np.array([limits.get(name, math.nan) for name in self.names])
        self.fraction = limit_fraction
        self.time = 0.0
        self.sq = np.zeros(n)
        self.cube = np.zeros(n)
        self.speed_cube = np.zeros(n)
        self.speed = np.zeros(n)
        self.above = np.zeros(n)
        self.peaks = np.zeros((4, n))  # |effort|, axial, radial, tilting
        self._pending: tuple[float, FloatArray, FloatArray] | None = None

    def add(self, t: FloatArray, effort: FloatArray, qd: FloatArray, force_local: FloatArray,
            moment_local: FloatArray) -> None:
        """Add ``N`` samples: times (s), efforts and speeds ``(N, n)``, reactions ``(N, n, 3)``."""
        if len(t) == 0:
            return
        axial = np.einsum('knj,nj->kn', force_local, self.axes)
        radial = np.linalg.norm(force_local - axial[:, :, None] * self.axes, axis=-1)
        about = np.einsum('knj,nj->kn', moment_local, self.axes)
        tilting = np.linalg.norm(moment_local - about[:, :, None] * self.axes, axis=-1)
        chunk = np.stack([np.abs(effort), np.abs(axial), radial, tilting])
        self.peaks = np.maximum(self.peaks, chunk.max(axis=1))
        times = np.asarray(t, dtype=np.float64)
        e, v = np.abs(effort), np.abs(qd)
        if self._pending is not None:  # the previous chunk's last sample holds until t[0]
            t0, e0, v0 = self._pending
            times = np.concatenate([[t0], times])
            e, v = np.vstack([e0, e]), np.vstack([v0, v])
        self._pending = (float(times[-1]), e[-1], v[-1])
        dt = np.diff(times)[:, None]
        e, v = e[:-1], v[:-1]
        self.time += float(dt.sum())
        self.sq += (e**2 * dt).sum(axis=0)
        self.cube += (e**3 * dt).sum(axis=0)
        self.speed_cube += (v * e**3 * dt).sum(axis=0)
        self.speed += (v * dt).sum(axis=0)
        over = e > self.fraction * self.limits  # False where the limit is NaN
        self.above += (over * dt).sum(axis=0)

    def result(self) -> list[JointDuty]:
        total = self.time

        def mean(value: float) -> float:
            return float(value / total) if total > 0 else math.nan

        out = []
        for i, name in enumerate(self.names):
            weighted = (self.speed_cube[i] / self.speed[i]) if self.speed[i] > 0 else math.nan
            out.append(JointDuty(
                joint=name,
                peak_effort=float(self.peaks[0, i]),
                rms_effort=math.sqrt(mean(self.sq[i])),
                cubic_mean_effort=float(np.cbrt(mean(self.cube[i]))),
                speed_weighted_cubic_mean_effort=float(np.cbrt(weighted)),
                mean_abs_speed=float(mean(self.speed[i])),
                effort_limit=float(self.limits[i]),
                limit_fraction=self.fraction,
                time_above_limit_s=(float(self.above[i]) if math.isfinite(self.limits[i])
                                    else math.nan),
                peak_axial_force=float(self.peaks[1, i]),
                peak_radial_force=float(self.peaks[2, i]),
                peak_tilting_moment=float(self.peaks[3, i]),
            ))
        return out
