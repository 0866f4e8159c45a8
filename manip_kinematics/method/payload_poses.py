"""
Static poses that determine a payload's mass and centre of mass well.

:mod:`manip_kinematics.method.payload_regressor` holds the parameters and the regressor,
:mod:`manip_kinematics.method.identification` the least squares.

At rest ``a = omega = eps = 0``, so the payload wrench regressor reduces to
``Y = [[-g, 0], [0, [g]x]]`` in ``(m, h = m c)`` with ``g`` gravity in gripper axes, and a pose
``q`` adds the rows ``A(q) = J_local(q)^T Y(q)`` (n x 4). A set of poses determines mass and COM
well when the smallest singular value of the stacked ``[A(q_1); ...; A(q_K)]`` is large
(:func:`propose_static_poses`); ``m c`` is scaled by :data:`LENGTH_SCALE` so that both columns
are in kg.
"""

from __future__ import annotations

from dataclasses import dataclass
import math

from manip_kinematics.arrays import FloatArray
from manip_kinematics.method.external import chain_frames, gripper_jacobian
from manip_kinematics.method.identification import describe_parameters, RANK_TOLERANCE
from manip_kinematics.method.payload_regressor import MASS_COM, payload_regressor
from manip_kinematics.model.description import Robot
import numpy as np
import numpy.typing as npt

LENGTH_SCALE = 0.1
"""Length (m) that makes ``m c`` comparable with ``m`` in the pose criterion (``m c / L``, kg)."""


def static_regressor(robot: Robot, q: npt.ArrayLike) -> FloatArray:
    """
    Return the static regressor ``A`` of poses at rest, mass and COM columns only.

    ``A = J_local^T [[-g, 0], [0, [g]x]]``, ``(N, n, 4)``, with ``g`` in gripper axes (module
    doc).
    """
    q = np.atleast_2d(np.asarray(q, dtype=np.float64))
    frames = chain_frames(robot, q)
    gravity_local = np.einsum(
        'sji,j->si', frames.gripper[:, :3, :3], np.asarray(robot.gravity, dtype=np.float64)
    )
    rest = np.zeros_like(gravity_local)
    regressor = payload_regressor(-gravity_local, rest, rest)[..., MASS_COM]
    rows: FloatArray = np.einsum('sjn,sjp->snp', gripper_jacobian(robot, frames, True), regressor)
    return rows


@dataclass(frozen=True)
class PoseSet:
    """
    Poses ``(K, n)`` chosen by :func:`propose_static_poses` and how well they fix the payload.

    With the singular values of their stacked static regressor in ``(m, m c / L)`` (N m/kg or
    N/kg), its structural ``rank`` (of the 4 mass-and-COM directions, over all candidates), the
    combinations no candidate determines, and ``chosen_rank``: the rank of the chosen poses' own
    regressor, its singular values above ``rank_tolerance`` times the largest
    (:data:`~manip_kinematics.method.identification.RANK_TOLERANCE`).
    """

    poses: FloatArray
    singular_values: FloatArray
    rank: int
    undetermined: tuple[str, ...]
    rank_tolerance: float = RANK_TOLERANCE

    @property
    def chosen_rank(self) -> int:
        """Return the rank of the chosen poses' stacked regressor (against ``rank_tolerance``)."""
        largest = float(self.singular_values[0]) if self.singular_values.size else 0.0
        return int((self.singular_values > self.rank_tolerance * largest).sum()) if largest else 0

    @property
    def determines_all_it_can(self) -> bool:
        """Whether the chosen poses determine every direction some pose of the arm can."""
        return self.chosen_rank >= self.rank

    @property
    def min_singular_value(self) -> float:
        """Return the smallest of the ``rank`` determined singular values (the choice's goal)."""
        return float(self.singular_values[self.rank - 1]) if self.rank else 0.0

    @property
    def condition(self) -> float:
        """Return the largest over the smallest of the ``rank`` singular values."""
        return (
            float(self.singular_values[0] / self.singular_values[self.rank - 1])
            if self.rank
            else math.inf
        )


def _scaled_static(robot: Robot, q: FloatArray, length_scale: float) -> FloatArray:
    rows = static_regressor(robot, q)
    rows[..., 1:4] *= length_scale  # columns of m c / L
    return rows


def propose_static_poses(
    robot: Robot,
    count: int,
    lower: FloatArray,
    upper: FloatArray,
    seed: int = 0,
    candidates: int = 2000,
    length_scale: float = LENGTH_SCALE,
) -> PoseSet:
    """
    Propose ``count`` static poses within ``[lower, upper]`` that determine mass and COM well.

    From ``candidates`` uniform random poses, a greedy choice maximising the smallest determined
    singular value ``s_r`` of the stacked static regressor ``[A_1; ...; A_K]`` in
    ``(m, m c / L)`` (log det of the nonzero part while fewer than ``r`` directions are seen),
    then one pass of single swaps that raise ``s_r``. ``r`` is the rank over all candidates: the
    directions no pose can see (e.g. a COM offset along a horizontal joint axis that every pose
    keeps horizontal) are named in ``undetermined``.
    """
    if count < 1 or candidates < count:
        raise ValueError(
            f'need 1 <= count <= candidates, got count {count}, candidates {candidates}'
        )
    lower, upper = np.asarray(lower, dtype=np.float64), np.asarray(upper, dtype=np.float64)
    rng = np.random.default_rng(seed)
    pool = lower + rng.uniform(size=(candidates, robot.dof)) * (upper - lower)
    rows = _scaled_static(robot, pool, length_scale)  # (C, n, 4)
    grams = np.einsum('cnp,cnq->cpq', rows, rows)
    total = grams.sum(axis=0)
    eigenvalues, vectors = np.linalg.eigh(total)
    rank = int((eigenvalues > RANK_TOLERANCE**2 * eigenvalues.max()).sum())
    seen = vectors[:, eigenvalues > RANK_TOLERANCE**2 * eigenvalues.max()]  # (4, r)
    undetermined = tuple(
        describe_parameters(
            vectors[:, k] * [1.0, 1.0 / length_scale, 1.0 / length_scale, 1.0 / length_scale],
            range(4),
        )
        for k in np.flatnonzero(eigenvalues <= RANK_TOLERANCE**2 * eigenvalues.max())
    )
    reduced = (
        seen.T @ grams @ seen
    )  # (C, r, r): each candidate's information on the seen directions

    def score(gram: FloatArray) -> tuple[float, float]:
        values = np.linalg.eigvalsh(gram)
        return float(values[..., 0]), float(np.sum(np.log(np.maximum(values, 1e-300))))

    chosen: list[int] = []
    current = np.zeros((rank, rank))
    for _ in range(count):
        trial = current + reduced
        values = np.linalg.eigvalsh(trial)  # (C, r)
        smallest = values[:, 0]
        regular = np.sum(np.log(values + 1e-9 * max(float(values.max()), 1e-300)), axis=1)
        key = np.where(smallest > 1e-12 * max(float(values.max()), 1e-300), smallest, -np.inf)
        if np.all(np.isinf(key)):
            key = regular
        key[chosen] = -np.inf
        best = int(np.argmax(key))
        chosen.append(best)
        current = current + reduced[best]
    for slot in range(count):
        without = current - reduced[chosen[slot]]
        trial = np.linalg.eigvalsh(without + reduced)[:, 0]
        trial[chosen] = -np.inf
        best = int(np.argmax(trial))
        if trial[best] > score(current)[0]:
            chosen[slot] = best
            current = without + reduced[best]
    poses = pool[chosen]
    stacked = _scaled_static(robot, poses, length_scale).reshape(-1, 4)
    singular = np.asarray(np.linalg.svd(stacked, compute_uv=False), dtype=np.float64)
    return PoseSet(poses, singular, rank, undetermined)


def order_poses(poses: FloatArray, start: int = 0) -> FloatArray:
    """
    Return the poses in nearest-neighbour order from ``poses[start]``.

    The largest joint move is the distance; the order keeps the moves between poses short.
    """
    remaining = list(range(len(poses)))
    order = [remaining.pop(start)]
    while remaining:
        last = poses[order[-1]]
        distances = [float(np.max(np.abs(poses[k] - last))) for k in remaining]
        order.append(remaining.pop(int(np.argmin(distances))))
    return poses[order]
