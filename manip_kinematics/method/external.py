"""
Loads from outside the arm.

The gripper Jacobian, an external wrench at the gripper centre M in the kinetostatic backward
pass, and the external wrench estimated from measured efforts.

Conventions (every function here):

- ``W_ext = [F; M]`` is the wrench that the **environment exerts on the gripper**: the force ``F``
  (N) acts at M, the moment ``M`` (N m) is taken **about M**. A 6-vector is always force first.
- :class:`WrenchConvention` names the other common reading: ``BY_GRIPPER``, the wrench the gripper
  exerts on the environment, is ``-W_ext`` (a force plate or fixture under the work piece, or a
  driver reporting "the force the robot applies"). A wrist force/torque sensor between the flange
  and the tool measures the wrench passing through it. The wrench **the tool applies to the
  sensor** equals ``W_ext`` (``ON_GRIPPER``) once the sensor's reading of the tool's own weight and
  inertia is removed (tared/compensated; the tool's mass belongs in ``payload``); the wrench the
  sensor applies to the tool is ``-W_ext`` (``BY_GRIPPER``).
- A wrench ``(F_O, M_O)`` given in the axes of a frame ``O`` (the base, a link of the chain, or the
  gripper) with its moment about O's origin ``p_O`` moves to M as

      F = R_O F_O,      M_M = R_O M_O + (p_O - p_M) x F                  (base axes).

The gripper Jacobian by the matrix method: with the link frames ``T_i`` of the chain (the origin
``p_i`` of link frame ``i`` lies on joint ``i``'s axis, the unit axis is ``z_i = R_i a_i`` in base
axes), column ``i`` of ``J`` (6 x n, ``[v_M; omega] = J qd``) is

    revolute:  [z_i x (p_M - p_i); z_i],        prismatic:  [z_i; 0].

In gripper axes ``J_local = diag(R_M^T, R_M^T) J``. By virtual work a wrench on the gripper loads
the drives by ``J^T W``; since the drive's effort (the component of the reaction on link ``i`` by
link ``i-1`` along ``z_i``, the sign of a measured ``effort`` and of Pinocchio's ``rnea``) balances
it,

    tau = tau_model - J^T W_ext,

and the reaction wrench on link ``i`` by link ``i-1`` (moment about ``O_i = p_i``) changes by
minus ``W_ext`` transported to ``O_i``:

    F_i <- F_i - F_ext,      M_i <- M_i - (M_ext + (p_M - p_i) x F_ext).

The external wrench estimated from measured efforts solves ``J^T W = -(tau_meas - tau_model)`` in
the least-squares sense (:func:`estimate_external_wrench`).

Every function takes ``N`` samples along a leading axis and loops over joints only.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
import enum

from manip_kinematics.arrays import FloatArray
from manip_kinematics.method.kinematics import skew
from manip_kinematics.method.kinetostatics import Reactions
from manip_kinematics.model.description import JointType, Robot
import numpy as np
import numpy.typing as npt

EFFORT_NOISE = 0.05
"""Effort noise per joint, N m (issue 21's drives: white, 0.05 N m rms), that the default
damping is chosen for."""

WRENCH_NOISE = 2.0
"""Largest wrench noise, N (N m for a moment direction), rms, that the default damping allows in
any direction from :data:`EFFORT_NOISE` (issue 21's free-motion target: 2 N rms, 8 N peak)."""

SINGULAR_THRESHOLD = EFFORT_NOISE / WRENCH_NOISE
"""Smallest singular value of ``J`` (SI units, m for the force rows of a revolute column) below
which :func:`estimate_external_wrench` damps: 0.025. With ``max_damping >= singular_threshold``
no direction's gain exceeds ``1 / singular_threshold`` (:attr:`WrenchEstimate.noise_gain`), so
effort noise ``sigma`` gives at most ``sigma / singular_threshold`` of wrench noise in any
direction: 2 N from 0.05 N m. For drives of another noise level pass
``singular_threshold = sigma / WRENCH_NOISE``. Measured in ``bench/external_conditioning.py`` and
docs/drives.md ("The free-motion peak"); it was 0.01 (free-motion peak 9.4 N) before."""

MAX_DAMPING = SINGULAR_THRESHOLD
"""Damping factor ``lambda_max`` reached when ``J`` is exactly singular: the smallest that keeps
every gain at most ``1 / singular_threshold`` (below the threshold the gain is then
``s / singular_threshold^2``), so the damping biases a real contact least. It was 0.1."""

UNOBSERVABLE_TOLERANCE = 1e-9
"""A wrench direction whose singular value of ``J^T`` is at most this is reported as unseen."""

DIRECTION_LABELS = ('Fx', 'Fy', 'Fz', 'Mx', 'My', 'Mz')
"""Names of the 6 wrench components (gripper axes in :func:`describe_direction`)."""


class WrenchConvention(enum.Enum):
    """Which wrench the numbers of an input wrench are (module doc)."""

    ON_GRIPPER = 'on_gripper'
    """The environment's wrench on the gripper, ``W_ext`` (a wrist sensor's tool-on-sensor)."""
    BY_GRIPPER = 'by_gripper'
    """The gripper's wrench on the environment, ``-W_ext`` (a fixture's or force plate's)."""


@dataclass(frozen=True)
class ChainFrames:
    """
    Link poses and the gripper pose in the base frame.

    ``link`` ``(N, n, 4, 4)`` (``T_i``), ``gripper`` ``(N, 4, 4)`` (``T_M = T_n G``).
    """

    link: FloatArray
    gripper: FloatArray

    @property
    def samples(self) -> int:
        return int(self.gripper.shape[0])


def _samples(robot: Robot, q: npt.ArrayLike) -> FloatArray:
    array = np.asarray(q, dtype=np.float64)
    if array.ndim == 1:
        array = array[None, :]
    if array.ndim != 2 or array.shape[1] != robot.dof:
        raise ValueError(
            f'q: expected shape (N, {robot.dof}) or ({robot.dof},), got {np.shape(q)}'
        )
    return array


def chain_frames(robot: Robot, q: npt.ArrayLike) -> ChainFrames:
    """
    Compute the link frames and the gripper frame by the matrix method.

    ``T_i = T_{i-1} O_i J_i(q_i)``, with the joint motion
    ``J_i = [[E + sin q [a]x + (1 - cos q) [a]x^2, 0], [0, 1]]`` (revolute, Rodrigues) or
    ``[[E, q a], [0, 1]]`` (prismatic) for the unit axis ``a``; ``T_M = T_n G``.

    ``q``: ``(n,)`` or ``(N, n)``. The joint motions of all joints are formed at once, then the
    product runs along the chain.
    """
    q = _samples(robot, q)
    axes, prismatic = _axes(robot), _prismatic(robot)
    k = skew(axes)  # (n, 3, 3)
    turn = np.where(prismatic, 0.0, q)
    s, c = np.sin(turn)[..., None, None], np.cos(turn)[..., None, None]
    motion = np.zeros(q.shape + (4, 4))
    motion[..., :3, :3] = np.eye(3) + s * k + (1.0 - c) * (k @ k)  # E for a prismatic joint
    motion[..., :3, 3] = np.where(prismatic, q, 0.0)[..., None] * axes
    motion[..., 3, 3] = 1.0
    origins = np.array([joint.origin for joint in robot.joints], dtype=np.float64)
    placements = origins @ motion  # A_i = O_i J_i(q_i), (N, n, 4, 4)
    link: FloatArray = np.empty(placements.shape, dtype=np.float64)
    link[:, 0] = placements[:, 0]
    for i in range(1, robot.dof):
        np.matmul(link[:, i - 1], placements[:, i], out=link[:, i])
    return ChainFrames(link, link[:, -1] @ np.asarray(robot.gripper.origin, dtype=np.float64))


def _axes(robot: Robot) -> FloatArray:
    return np.array([joint.axis for joint in robot.joints], dtype=np.float64)


def _prismatic(robot: Robot) -> npt.NDArray[np.bool_]:
    return np.array([joint.type is JointType.PRISMATIC for joint in robot.joints], dtype=bool)


def _cross(a: FloatArray, b: FloatArray) -> FloatArray:
    """
    Return ``a x b`` along the last axis (broadcast).

    Written out: cheaper than ``np.cross`` on the few vectors of one sample.
    """
    a0, a1, a2 = a[..., 0], a[..., 1], a[..., 2]
    b0, b1, b2 = b[..., 0], b[..., 1], b[..., 2]
    out = np.empty(np.broadcast_shapes(a.shape, b.shape))
    out[..., 0] = a1 * b2 - a2 * b1
    out[..., 1] = a2 * b0 - a0 * b2
    out[..., 2] = a0 * b1 - a1 * b0
    return out


def _rotate(rotation: FloatArray, vectors: FloatArray) -> FloatArray:
    """Return ``R v`` for stacks of rotations ``(..., 3, 3)`` and vectors ``(..., 3)``."""
    rotated: FloatArray = (rotation @ vectors[..., None])[..., 0]
    return rotated


def _rotate_back(rotation: FloatArray, vectors: FloatArray) -> FloatArray:
    """Return ``R^T v`` for stacks of rotations ``(..., 3, 3)`` and vectors ``(..., 3)``."""
    rotated: FloatArray = (vectors[..., None, :] @ rotation)[..., 0, :]
    return rotated


def joint_axes(robot: Robot, frames: ChainFrames) -> FloatArray:
    """
    Return ``z_i = R_i a_i``, each joint's unit axis in base axes, ``(N, n, 3)``.

    A rotation about ``a_i`` leaves ``a_i`` fixed, so ``R_i a_i`` is also the axis of the joint
    frame before its motion.
    """
    return _rotate(frames.link[..., :3, :3], _axes(robot))


def gripper_jacobian(
    robot: Robot, frames: ChainFrames, in_gripper_axes: bool = False
) -> FloatArray:
    """
    Return the gripper Jacobian at M, ``(N, 6, n)`` with ``[v_M; omega] = J qd``.

    From the module doc: column ``i`` is ``[z_i x (p_M - p_i); z_i]`` for a revolute joint,
    ``[z_i; 0]`` for a prismatic one, in base axes; ``in_gripper_axes``: ``diag(R_M^T, R_M^T) J``.

    Example: a one-joint arm turning about z with M at ``(0.4, 0, 0)`` has ``J = [0, 0.4, 0,
    0, 0, 1]^T`` at ``q = 0``.
    """
    z = joint_axes(robot, frames)  # (N, n, 3)
    lever = frames.gripper[:, None, :3, 3] - frames.link[..., :3, 3]  # p_M - p_i
    prismatic = _prismatic(robot)[:, None]
    if in_gripper_axes:  # rotate z and the lever first: R^T (z x l) = (R^T z) x (R^T l)
        rotation = frames.gripper[:, None, :3, :3]
        z, lever = _rotate_back(rotation, z), _rotate_back(rotation, lever)
    columns = np.empty(z.shape[:2] + (6,))
    columns[..., :3] = np.where(prismatic, z, _cross(z, lever))
    columns[..., 3:] = np.where(prismatic, 0.0, z)
    return np.ascontiguousarray(columns.swapaxes(1, 2))


# --- wrenches at M ------------------------------------------------------------------------------


def frame_names(robot: Robot) -> tuple[str, ...]:
    """Return the frames a wrench may be given in: the base frame, the links, the gripper."""
    return (robot.base_frame,) + robot.link_names + (robot.gripper.name,)


def frame_pose(robot: Robot, frames: ChainFrames, name: str) -> FloatArray:
    """
    Return the pose ``(N, 4, 4)`` of the frame called ``name`` in the base frame.

    ``name``: one of :func:`frame_names`; ``ValueError`` naming the known frames otherwise.
    """
    if name == robot.gripper.name:
        return frames.gripper
    if name in robot.link_names:
        return frames.link[:, robot.link_names.index(name)]
    if name == robot.base_frame:
        return np.broadcast_to(np.eye(4), (frames.samples, 4, 4))
    raise ValueError(
        f'unknown frame {name!r}: a wrench must be given in one of '
        + ', '.join(map(repr, frame_names(robot)))
    )


def wrench_at_gripper(
    robot: Robot,
    frames: ChainFrames,
    wrench: npt.ArrayLike,
    frame: str,
    convention: WrenchConvention = WrenchConvention.ON_GRIPPER,
    in_gripper_axes: bool = False,
) -> FloatArray:
    """
    Return ``W_ext`` at M, ``(N, 6)``, from a wrench given in the axes of ``frame``.

    ``wrench``: ``[F_O; M_O]`` (``(6,)`` or ``(N, 6)``) with the moment about the origin of
    ``frame`` (module doc): ``F = R_O F_O``, ``M_M = R_O M_O + (p_O - p_M) x F``, negated for
    ``BY_GRIPPER``. Base axes, or gripper axes (``R_M^T F``, ``R_M^T M_M``) with
    ``in_gripper_axes``.
    """
    values = np.asarray(wrench, dtype=np.float64)
    if values.shape not in ((6,), (frames.samples, 6)):
        raise ValueError(
            f'wrench: expected shape (6,) or ({frames.samples}, 6), got {values.shape}'
        )
    values = np.broadcast_to(values, (frames.samples, 6))
    pose = frame_pose(robot, frames, frame)
    rotated = _rotate(pose[:, None, :3, :3], values.reshape(-1, 2, 3))  # R_O F_O, R_O M_O
    lever = pose[:, :3, 3] - frames.gripper[:, :3, 3]  # p_O - p_M
    rotated[:, 1] += _cross(lever, rotated[:, 0])
    out = rotated.reshape(-1, 6)
    if convention is WrenchConvention.BY_GRIPPER:
        out = -out
    return to_gripper_axes(frames, out) if in_gripper_axes else out


def to_gripper_axes(frames: ChainFrames, wrench: FloatArray) -> FloatArray:
    """Turn a wrench at M from base axes to gripper axes: ``[R_M^T F; R_M^T M]``, ``(N, 6)``."""
    return _rotate_back(frames.gripper[:, None, :3, :3], wrench.reshape(-1, 2, 3)).reshape(-1, 6)


def to_base_axes(frames: ChainFrames, wrench: FloatArray) -> FloatArray:
    """Turn a wrench at M from gripper axes to base axes: ``[R_M F; R_M M]``, ``(N, 6)``."""
    return _rotate(frames.gripper[:, None, :3, :3], wrench.reshape(-1, 2, 3)).reshape(-1, 6)


def with_external_wrench(
    robot: Robot, reactions: Reactions, frames: ChainFrames, wrench: FloatArray
) -> Reactions:
    """
    Return the reactions and efforts with ``W_ext`` acting on the gripper.

    ``W_ext``: ``(N, 6)``, base axes, moment about M; by superposition (the backward pass is
    linear in the loads; module doc):

        F_i' = F_i - F_ext,    M_i' = M_i - (M_ext + (p_M - p_i) x F_ext)      (base axes),

    rotated to link axes by ``R_i^T``; ``effort_i' = M_i' . z_i`` (revolute) or ``F_i' . z_i``
    (prismatic), which is ``effort_i - (J^T W_ext)_i``.
    """
    external = np.asarray(wrench, dtype=np.float64)
    if external.shape != (frames.samples, 6):
        raise ValueError(f'wrench: expected shape ({frames.samples}, 6), got {external.shape}')
    f_ext, m_ext = external[:, None, :3], external[:, None, 3:]
    lever = frames.gripper[:, None, :3, 3] - frames.link[..., :3, 3]  # p_M - p_i
    force = reactions.force - f_ext
    moment = reactions.moment - (m_ext + _cross(lever, f_ext))
    local = _rotate_back(frames.link[:, :, None, :3, :3], np.stack((force, moment), axis=2))
    force_local, moment_local = local[:, :, 0], local[:, :, 1]
    axes = _axes(robot)
    effort = np.where(
        _prismatic(robot), (force_local * axes).sum(axis=-1), (moment_local * axes).sum(axis=-1)
    )
    return Reactions(force, moment, force_local, moment_local, effort)


# --- the external wrench from measured efforts ---------------------------------------------------


@dataclass(frozen=True)
class WrenchEstimate:
    """
    Result of :func:`estimate_external_wrench` for ``N`` samples.

    ``wrench``: ``W_ext`` ``(N, 6)`` in gripper axes, force at M, moment about M.
    ``effort_residual``: ``tau_meas - tau_model`` ``(N, n)``, per joint.
    ``unexplained``: ``tau_meas - tau_model + J^T W``, ``(N, n)``: what no wrench on the gripper
    explains (friction, model errors, loads on other links), zero when ``n <= 6`` and undamped.
    ``singular_values``: ``(N, 6)`` of ``J^T`` (gripper axes), descending, zero-padded for n < 6.
    ``directions``: ``(N, 6, 6)``, row ``k`` the unit wrench direction (gripper axes) of singular
    value ``k``. ``condition``: ``sigma_max / sigma_min`` over the ``min(n, 6)`` singular values
    (inf when one is zero). ``damping``: ``lambda^2`` used, ``(N,)``. ``noise_gain``: ``(N,)``,
    the largest gain ``max_k s_k / (s_k^2 + lambda^2)`` of the map from ``r`` to ``W`` (N of
    force per N m of effort along the worst direction): white effort noise of ``sigma`` per joint
    puts ``noise_gain * sigma`` of noise on the wrench in that direction.
    """

    wrench: FloatArray
    effort_residual: FloatArray
    unexplained: FloatArray
    singular_values: FloatArray
    directions: FloatArray
    condition: FloatArray
    damping: FloatArray
    noise_gain: FloatArray

    def unobservable(
        self, sample: int = 0, tolerance: float = UNOBSERVABLE_TOLERANCE
    ) -> FloatArray:
        """
        Return the wrench directions that the efforts of ``sample`` cannot see.

        Gripper axes, rows of unit 6-vectors: the null space of ``J^T``, singular values
        ``<= tolerance``. With fewer than 6 joints there are at least ``6 - n``.
        """
        unseen = self.singular_values[sample] <= tolerance
        return np.array(self.directions[sample][unseen])


def estimate_external_wrench(
    jacobian_local: FloatArray,
    effort_residual: FloatArray,
    singular_threshold: float = SINGULAR_THRESHOLD,
    max_damping: float = MAX_DAMPING,
) -> WrenchEstimate:
    """
    Estimate the wrench on the gripper that best explains ``r = tau_meas - tau_model``.

    The damped least-squares solution of ``J^T W = -r`` (module doc:
    ``tau = tau_model - J^T W_ext``).

    ``jacobian_local``: ``(N, 6, n)``, :func:`gripper_jacobian` in gripper axes, so ``W`` comes in
    gripper axes; ``effort_residual``: ``(N, n)``.

    With the SVD ``J^T = U S V^T`` (``min(n, 6)`` singular values ``s_k``),

        W = -V diag(s_k / (s_k^2 + lambda^2)) U^T r,

    which is ``-(J J^T + lambda^2 E_6)^-1 J r`` for ``n >= 6`` (least squares; the exact solution
    for n = 6) and ``-J (J^T J + lambda^2 E_n)^-1 r`` for ``n < 6`` (the minimum-norm wrench; the
    ``6 - n`` directions of the null space of ``J^T`` get no component, :meth:`unobservable`).
    Damping only near a singularity: ``lambda^2 = 0`` while ``s_min >= singular_threshold``, else
    ``lambda^2 = max_damping^2 (1 - (s_min / singular_threshold)^2)``. The defaults are chosen
    from the effort noise (:data:`SINGULAR_THRESHOLD`): with ``max_damping >= singular_threshold``
    the gain ``s_k / (s_k^2 + lambda^2)`` of every direction is at most
    ``1 / singular_threshold``, which bounds the wrench noise that effort noise causes; the price
    is a bias on a real wrench's component along a direction with ``s_k < singular_threshold``
    (it is scaled by ``s_k^2 / (s_k^2 + lambda^2)``).

    Example: at this ur5e pose no singular value is below the threshold (the smallest is 0.22),
    so the residual of 10 N along the gripper's z gives it back undamped::

        robot = load_description('ur5e')
        frames = chain_frames(robot, [0.0, -1.2, 1.6, -1.9, 1.2, 0.0])
        jacobian = gripper_jacobian(robot, frames, in_gripper_axes=True)
        fit = estimate_external_wrench(jacobian, -(jacobian[0].T @ [0, 0, 10, 0, 0, 0])[None])
        fit.wrench.round(9), fit.damping, fit.noise_gain.round(2)
        # (array([[0., 0., 10., 0., 0., 0.]]), array([0.]), array([4.48]))
    """
    jacobian_local = np.asarray(jacobian_local, dtype=np.float64)
    residual = np.asarray(effort_residual, dtype=np.float64)
    samples, rows, dof = jacobian_local.shape
    if rows != 6 or residual.shape != (samples, dof):
        raise ValueError(
            'expected jacobian_local (N, 6, n) and effort_residual (N, n), got '
            f'{jacobian_local.shape} and {residual.shape}'
        )
    transpose = jacobian_local.swapaxes(1, 2)  # J^T, (N, n, 6)
    u, s, vt = np.linalg.svd(transpose, full_matrices=True)  # u (N, n, n), s (N, k), vt (N, 6, 6)
    rank = s.shape[1]
    s_min, s_max = s[:, -1], s[:, 0]
    shortfall = np.clip(s_min / singular_threshold, 0.0, 1.0)
    damping = np.where(s_min >= singular_threshold, 0.0, max_damping**2 * (1.0 - shortfall**2))
    denominator = s**2 + damping[:, None]
    gain = s / np.where(denominator > 0.0, denominator, 1.0)  # s = 0 where the denominator is
    projected = (residual[:, None, :] @ u[:, :, :rank])[:, 0]  # U^T r
    wrench = -((gain * projected)[:, None, :] @ vt[:, :rank])[:, 0]
    unexplained = residual + (transpose @ wrench[:, :, None])[:, :, 0]
    padded = np.zeros((samples, 6))
    padded[:, :rank] = s
    condition = np.where(s_min > 0.0, s_max / np.where(s_min > 0.0, s_min, 1.0), np.inf)
    noise_gain = gain.max(axis=1)
    return WrenchEstimate(wrench, residual, unexplained, padded, vt, condition, damping,
                          noise_gain)


def describe_direction(direction: Sequence[float] | FloatArray, threshold: float = 0.05) -> str:
    """
    Describe a unit wrench direction in words.

    Its components of magnitude ``>= threshold`` (gripper axes), sign fixed so that the largest is
    positive: ``[0, 0, 0, 0.6, 0.8, 0]`` -> ``"0.60 Mx + 0.80 My"``.
    """
    vector = np.asarray(direction, dtype=np.float64)
    if vector[np.argmax(np.abs(vector))] < 0.0:
        vector = -vector
    terms = [
        (value, label) for value, label in zip(vector, DIRECTION_LABELS) if abs(value) >= threshold
    ]
    text = ' '.join(
        f"{'-' if value < 0 else '+'} {abs(value):.2f} {label}" for value, label in terms
    )
    return text[2:] if text.startswith('+ ') else text
