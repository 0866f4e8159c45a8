"""
Kinematics by the matrix method.

Every link ``i`` has a frame; its pose in the base frame is the 4x4 homogeneous matrix

    T_i = T_{i-1} A_i(q_i),   A_i = O_i J_i(q_i),

with ``O_i`` the joint's fixed placement and ``J_i`` its motion: ``J = exp(Lambda q)`` where the
generator ``Lambda`` is ``[[ [z]x, 0 ], [0, 0]]`` for a revolute joint about the unit axis ``z``
and ``[[0, z], [0, 0]]`` for a prismatic one. Because ``Lambda`` commutes with ``J``,

    dJ/dt = qd Lambda J,      d2J/dt2 = (qdd Lambda + qd^2 Lambda^2) J,

and the chain rule gives the derivatives of every frame with no differentiation by hand:

    Td_i  = Td_{i-1} A_i + T_{i-1} Ad_i,
    Tdd_i = Tdd_{i-1} A_i + 2 Td_{i-1} Ad_i + T_{i-1} Add_i.

With ``R`` the rotation block of ``T``, the angular velocity is the skew-symmetric matrix
``[w]x = Rd R^T`` and the angular acceleration ``[e]x = d/dt (Rd R^T) = Rdd R^T + Rd Rd^T``. A
point fixed in link ``i`` at ``rho`` (link coordinates) has base-frame velocity ``Td_i [rho; 1]``
and *classical* acceleration ``d2r/dt2 = Tdd_i [rho; 1]``.

Every function takes one sample (``q`` of shape ``(n,)``) or ``N`` samples along a leading axis
(shape ``(N, n)``) and loops over joints only, never over samples.

How it is evaluated (same formulas, fewer numpy calls):

- Per robot, the constant matrices ``O``, ``O Lambda``, ``O Lambda^2`` of every joint are computed
  once (:class:`ChainPlan`; a caller keeps it, in a
  :class:`~manip_kinematics.method.outputs.Workspace`). For a revolute joint about a unit axis
  ``[z]x^3 = -[z]x``, so with ``s = sin q``, ``c = cos q``

      A = O + s O Lambda + (1 - c) O Lambda^2,  A Lambda = c O Lambda + s O Lambda^2,
      A Lambda^2 = c O Lambda^2 - s O Lambda,

  and for a prismatic joint ``Lambda^2 = 0``: ``A = O + q O Lambda``, ``A Lambda = O Lambda``. Then
  ``Ad = qd A Lambda`` and ``Add = qdd A Lambda + qd^2 A Lambda^2`` for all joints at once.
- The two derivative recursions are one product of block matrices (the product rule, written
  as a matrix): ``[T_i, Td_i, Tdd_i] = [T_{i-1}, Td_{i-1}, Tdd_{i-1}] @ [[A, Ad, Add],
  [0, A, 2 Ad], [0, 0, A]]``: one ``4x12 @ 12x12`` product per joint. ``T``, ``Td``, ``Tdd`` are
  views into that row, stored joint-major ``(n, N, 4, 12)``. For a few samples the block matrices
  come out of one product of the constants with ``(1, qd, qdd, qd^2) (x) (1, s, c)``; for many,
  they are assembled block by block (cheaper per sample).
- ``Rd Rd^T`` is symmetric, so its skew part is zero and ``e = vee(Rdd R^T)``.
- Large batches run in chunks of :data:`CHUNK_SAMPLES` samples to bound the temporaries.
- ``compute_outputs`` on N samples (:func:`batch_motion`) forms ``Rd R^T``, ``Rdd R^T`` for the
  last link only: the gripper needs no other, the reactions none.
- One sample is a batch of one (plain 2-D ``np.dot`` products per joint). The live node's
  one-sample path is the compiled kernel (:mod:`manip_kinematics.compiled.kernel`); this one is
  its no-compiler fallback.

Who owns what (as Pinocchio's ``model`` and ``data``): the ``Robot`` is immutable and shared
freely; the plan and the work buffers belong to the caller that made them, nothing is cached
here. :func:`batch_motion` takes a plan; the other functions take the robot and build what they
need per call (the reference forms, for tests and one-off use). Every result is a fresh array.
"""

from __future__ import annotations

from dataclasses import dataclass

from manip_kinematics.arrays import FloatArray
from manip_kinematics.model.description import JointType, Robot
import numpy as np
import numpy.typing as npt

CHUNK_SAMPLES = 256
"""Batches are processed this many samples at a time (keeps the block matrices in cache)."""

SMALL_BATCH = 16
"""Up to this many samples, cheaper-to-call forms are used (broadcast products, one product
that builds the block matrices); above it, forms that are faster per sample."""


def skew(v: FloatArray) -> FloatArray:
    """Return ``[v]x``, the skew-symmetric matrix with ``[v]x u = v x u``; ``v``: ``(..., 3)``."""
    out = np.zeros(v.shape[:-1] + (3, 3))
    out[..., 0, 1], out[..., 0, 2] = -v[..., 2], v[..., 1]
    out[..., 1, 0], out[..., 1, 2] = v[..., 2], -v[..., 0]
    out[..., 2, 0], out[..., 2, 1] = -v[..., 1], v[..., 0]
    return out


def vee(m: FloatArray) -> FloatArray:
    """
    Return the vector of the skew-symmetric part of ``m`` (shape ``(..., 3, 3)``).

    ``vee([v]x) = v``, ``vee(m) = 0.5 (m_21 - m_12, m_02 - m_20, m_10 - m_01)``.
    """
    return (m.reshape(-1, 9) @ VEE_MAP).reshape(m.shape[:-1])


VEE_MAP = np.zeros((9, 3))
"""``vee`` as a linear map of the row-major flattened 3x3 matrix: ``vee(m) = m.ravel() @
VEE_MAP``."""
VEE_MAP[7, 0], VEE_MAP[5, 0] = 0.5, -0.5
VEE_MAP[2, 1], VEE_MAP[6, 1] = 0.5, -0.5
VEE_MAP[3, 2], VEE_MAP[1, 2] = 0.5, -0.5


def joint_generator(joint_type: JointType, axis: FloatArray) -> FloatArray:
    """Return the 4x4 generator ``Lambda`` of a joint's motion, ``J(q) = exp(Lambda q)``."""
    generator = np.zeros((4, 4))
    if joint_type is JointType.REVOLUTE:
        generator[:3, :3] = skew(axis)
    else:
        generator[:3, 3] = axis
    return generator


@dataclass(frozen=True)
class ChainPlan:
    """
    Constants of one robot's chain, computed once (module doc).

    ``basis``: ``(n, 3, 48)``, per joint the coefficient rows of ``(A, A Lambda, A Lambda^2)``
    (each a flattened 4x4) against the trigonometric vector ``t = (1, s, c)``, with ``s = sin q``,
    ``c = cos q`` for a revolute joint and ``s = q`` (``c`` unused) for a prismatic one.
    ``step_basis``: ``(n, 12, 144)``, the flattened block matrix ``[[A, Ad, Add], [0, A, 2 Ad],
    [0, 0, A]]`` against ``w = (1, qd, qdd, qd^2) (x) t``. ``trig_scale``, ``trig_phase``:
    ``(n, 1, 3)``, ``t = sin(q scale + phase)``. ``prismatic``: ``(n,)``. ``gripper_origin``:
    ``G``, the gripper frame in the last link frame, ``(4, 4)``.
    """

    basis: FloatArray
    step_basis: FloatArray
    prismatic: npt.NDArray[np.bool_]
    any_prismatic: bool
    trig_scale: FloatArray
    trig_phase: FloatArray
    gripper_origin: FloatArray

    @staticmethod
    def build(robot: Robot) -> ChainPlan:
        """Build the plan of ``robot``'s chain (class doc); the caller keeps it."""
        dof = robot.dof
        # joint, trig term (1, s, c), (A, A Lambda, A Lambda^2)
        basis = np.zeros((dof, 3, 3, 16))
        prismatic = np.array(
            [joint.type is JointType.PRISMATIC for joint in robot.joints], dtype=bool
        )
        for i, joint in enumerate(robot.joints):
            generator = joint_generator(joint.type, joint.axis)
            o = np.asarray(joint.origin, dtype=float)
            o_l = (o @ generator).ravel()
            o_l2 = (o @ generator @ generator).ravel()
            if joint.type is JointType.REVOLUTE:
                # A = (O + O L^2) + s O L - c O L^2;  A L = c O L + s O L^2;
                # A L^2 = c O L^2 - s O L
                basis[i, 0, 0] = o.ravel() + o_l2
                basis[i, 1, 0] = o_l
                basis[i, 2, 0] = -o_l2
                basis[i, 2, 1] = o_l
                basis[i, 1, 1] = o_l2
                basis[i, 2, 2] = o_l2
                basis[i, 1, 2] = -o_l
            else:
                # A = O + q O L;  A L = O L;  A L^2 = 0
                basis[i, 0, 0] = o.ravel()
                basis[i, 1, 0] = o_l
                basis[i, 0, 1] = o_l
        # t = sin(q scale + phase): (1, sin q, cos q) for revolute joints, (1, 0, 0) for prismatic
        # ones (whose s = q is filled in afterwards).
        trig_scale = np.where(prismatic[:, None, None], 0.0, np.array([0.0, 1.0, 1.0]))
        trig_phase = np.where(prismatic[:, None, None], np.array([0.5 * np.pi, 0.0, 0.0]),
                              np.array([0.5 * np.pi, 0.0, 0.5 * np.pi]))
        # the block matrix [[A, Ad, Add], [0, A, 2 Ad], [0, 0, A]] against
        # w = (1, qd, qdd, qd^2) (x) t
        step_basis = np.zeros((dof, 4, 3, 12, 12))
        part_a, part_l, part_l2 = (basis[:, :, k].reshape(dof, 3, 4, 4) for k in range(3))
        for block in (slice(0, 4), slice(4, 8), slice(8, 12)):
            step_basis[:, 0, :, block, block] = part_a
        step_basis[:, 1, :, 0:4, 4:8] = part_l
        step_basis[:, 1, :, 4:8, 8:12] = 2.0 * part_l
        step_basis[:, 2, :, 0:4, 8:12] = part_l
        step_basis[:, 3, :, 0:4, 8:12] = part_l2
        return ChainPlan(
            basis.reshape(dof, 3, 48), step_basis.reshape(dof, 12, 144), prismatic,
            bool(prismatic.any()), trig_scale, trig_phase,
            np.asarray(robot.gripper.origin, dtype=float),
        )


_FLOAT64 = np.dtype(np.float64)


def _as_samples(robot: Robot, name: str, value: npt.ArrayLike) -> FloatArray:
    if type(value) is np.ndarray and value.dtype == np.float64 and value.shape == (robot.dof,):
        return value.reshape(1, -1)  # the common single sample, checked cheaply
    array = np.asarray(value, dtype=float)
    if array.ndim == 1:
        array = array[None, :]
    if array.ndim != 2 or array.shape[1] != robot.dof:
        raise ValueError(
            f'{name}: expected shape (N, {robot.dof}) or ({robot.dof},), got {np.shape(value)}'
        )
    return array


def joint_samples(
    robot: Robot, q: npt.ArrayLike, qd: npt.ArrayLike, qdd: npt.ArrayLike
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """
    Return ``q``, ``qd``, ``qdd`` as ``(N, n)`` arrays.

    A single sample is broadcast against a batch; ``ValueError`` naming the argument whose shape or
    sample count is wrong.
    """
    if type(q) is np.ndarray and type(qd) is np.ndarray and type(qdd) is np.ndarray:
        single = (len(robot.joints),)
        if (q.shape == qd.shape == qdd.shape == single
                and q.dtype is qd.dtype is qdd.dtype is _FLOAT64):
            # the common single sample
            return q.reshape(1, -1), qd.reshape(1, -1), qdd.reshape(1, -1)
    q, qd, qdd = (
        _as_samples(robot, 'q', q), _as_samples(robot, 'qd', qd), _as_samples(robot, 'qdd', qdd)
    )
    samples = q.shape[0]
    if qd.shape[0] == samples and qdd.shape[0] == samples:
        return q, qd, qdd
    counts = {'q': samples, 'qd': qd.shape[0], 'qdd': qdd.shape[0]}
    batch = max(counts.values())
    wrong = [name for name, count in counts.items() if count not in (1, batch)]
    if wrong:
        raise ValueError(
            f'{wrong[0]}: {counts[wrong[0]]} samples, but '
            + ', '.join(
                f'{name} has {count}' for name, count in counts.items() if name != wrong[0]
            )
            + ' (each must have N samples, or one to broadcast)'
        )
    q, qd, qdd = np.broadcast_arrays(q, qd, qdd)
    return q, qd, qdd


@dataclass(frozen=True)
class ChainMotion:
    """
    Poses and their first two time derivatives of every link frame, in the base frame.

    ``T``, ``Td``, ``Tdd`` have shape ``(N, n, 4, 4)``; ``omega`` and ``epsilon`` (rad/s, rad/s^2)
    have shape ``(N, n, 3)``.
    """

    T: FloatArray
    Td: FloatArray
    Tdd: FloatArray
    omega: FloatArray
    epsilon: FloatArray

    @property
    def samples(self) -> int:
        return int(self.T.shape[0])

    def point_velocity(self, link: int, rho: FloatArray) -> FloatArray:
        """
        Return the velocity of a point fixed at ``rho`` in the link frame.

        ``v = Td_link [rho; 1]``; ``(N, 3)``.
        """
        return self.Td[:, link, :3, :3] @ rho + self.Td[:, link, :3, 3]

    def point_acceleration(self, link: int, rho: FloatArray) -> FloatArray:
        """
        Return the classical acceleration of a point fixed at ``rho`` in the link frame.

        ``a = d2r/dt2 = Tdd_link [rho; 1]``; ``(N, 3)``.
        """
        return self.Tdd[:, link, :3, :3] @ rho + self.Tdd[:, link, :3, 3]


def _trig_terms(plan: ChainPlan, q: FloatArray) -> FloatArray:
    """
    Return ``t = (1, s, c)`` per joint and sample, joint-major ``(n, N, 3)`` (:class:`ChainPlan`).

    ``t = sin(q k + phase)`` with ``(k, phase) = ((0, pi/2), (1, 0), (1, pi/2))`` for a revolute
    joint; a prismatic joint's ``s`` is ``q`` itself.
    """
    terms: FloatArray = np.sin(q.T[..., None] * plan.trig_scale + plan.trig_phase)
    if plan.any_prismatic:
        terms[plan.prismatic, :, 1] = q.T[plan.prismatic]
    return terms


def _joint_matrices(plan: ChainPlan, q: FloatArray) -> FloatArray:
    """
    Return ``(A, A Lambda, A Lambda^2)`` of every joint, joint-major ``(n, N, 3, 4, 4)``.

    One ``(N, 3) @ (3, 48)`` product per joint.
    """
    return (_trig_terms(plan, q) @ plan.basis).reshape(q.shape[::-1] + (3, 4, 4))


def _jet_rows(plan: ChainPlan, q: FloatArray, qd: FloatArray, qdd: FloatArray, rows: FloatArray,
              step: FloatArray | None) -> None:
    """
    Fill ``rows`` (joint-major ``(n, N, 4, 12)``) with ``[T_i, Td_i, Tdd_i]`` (module doc).

    ``step`` (``(n, >= N, 12, 12)``, zero outside the blocks written here) receives the block
    matrices ``[[A, Ad, Add], [0, A, 2 Ad], [0, 0, A]]``; with ``None`` (or at most
    :data:`SMALL_BATCH` samples) they are built by one product instead.
    """
    dof, samples = rows.shape[:2]
    qd4 = qd.T[:, :, None, None]
    if step is None or samples <= SMALL_BATCH:
        # every block entry is linear in w = (1, qd, qdd, qd^2) (x) t: one product builds them all
        speeds = np.concatenate((np.ones((dof, samples, 1)), qd.T[..., None], qdd.T[..., None],
                                 (qd.T * qd.T)[..., None]), axis=2)
        w = (speeds[..., :, None] * _trig_terms(plan, q)[..., None, :]).reshape(
            dof, samples, 1, 12
        )
        step = (w @ plan.step_basis[:, None]).reshape(dof, samples, 12, 12)
    else:
        step = step[:, :samples]
        joint = _joint_matrices(plan, q)
        A = joint[:, :, 0]
        step[:, :, 0:4, 0:4] = A
        step[:, :, 4:8, 4:8] = A
        step[:, :, 8:12, 8:12] = A
        Ad = np.multiply(qd4, joint[:, :, 1], out=step[:, :, 0:4, 4:8])
        np.add(Ad, Ad, out=step[:, :, 4:8, 8:12])
        Add = np.multiply(qdd.T[:, :, None, None], joint[:, :, 1], out=step[:, :, 0:4, 8:12])
        Add += (qd4 * qd4) * joint[:, :, 2]
    assert step is not None  # mypy < 1.11 (Noble's 1.9) does not narrow it through the branches
    rows[0] = step[0, :, 0:4]  # [E, 0, 0] @ step_0
    if samples == 1:  # plain 2-D products are cheaper to call
        rows, step = rows[:, 0], step[:, 0]
        for i in range(1, dof):
            np.dot(rows[i - 1], step[i], out=rows[i])
    else:
        for i in range(1, dof):
            np.matmul(rows[i - 1], step[i], out=rows[i])


def chain_motion(
    robot: Robot, q: npt.ArrayLike, qd: npt.ArrayLike, qdd: npt.ArrayLike,
    plan: ChainPlan | None = None,
) -> ChainMotion:
    """
    Compute all link frames ``T_i`` and their derivatives by the matrix-method recursion.

    The recursion (module doc): ``T_i = T_{i-1} A_i``, ``Td_i = Td_{i-1} A_i + T_{i-1} Ad_i``,
    ``Tdd_i = Tdd_{i-1} A_i + 2 Td_{i-1} Ad_i + T_{i-1} Add_i``; ``[w]x = Rd R^T``,
    ``[e]x = Rdd R^T + Rd Rd^T``.

    ``q``, ``qd``, ``qdd``: joint positions (rad or m), velocities and accelerations, shape
    ``(n,)`` or ``(N, n)``. ``plan``: the robot's :class:`ChainPlan`, kept by a caller that
    computes sample after sample; built per call when ``None``.
    """
    q, qd, qdd = joint_samples(robot, q, qd, qdd)
    plan = ChainPlan.build(robot) if plan is None else plan
    frames, rates = _chain_frames(plan, q, qd, qdd, slice(None))
    T, Td, Tdd = frames[..., 0:4], frames[..., 4:8], frames[..., 8:12]
    return ChainMotion(T, Td, Tdd, rates[:, :, 0], rates[:, :, 1])


def _chain_frames(
    plan: ChainPlan, q: FloatArray, qd: FloatArray, qdd: FloatArray, rate_links: slice
) -> tuple[FloatArray, FloatArray]:
    """
    Return ``[T_i, Td_i, Tdd_i]`` of every link and ``(omega, epsilon)`` of some.

    ``[T_i, Td_i, Tdd_i]``: ``(N, n, 4, 12)``; ``(omega, epsilon)`` of the links ``rate_links``
    picks: ``(N, k, 2, 3)``; for ``(N, n)`` samples (:func:`chain_motion`).
    """
    samples, dof = q.shape
    rows = np.empty((dof, samples, 4, 12))  # joint-major [T, Td, Tdd]
    rates = np.empty((len(range(dof)[rate_links]), samples, 2, 3, 3))  # Rd R^T, Rdd R^T
    step = np.zeros((dof, min(samples, CHUNK_SAMPLES), 12, 12)) if samples > SMALL_BATCH else None
    for start in range(0, samples, CHUNK_SAMPLES):
        part = slice(start, start + CHUNK_SAMPLES) if samples > CHUNK_SAMPLES else slice(None)
        chunk = rows[:, part]
        _jet_rows(plan, q[part], qd[part], qdd[part], chunk, step)
        # row r, (T, Td, Tdd), column c
        blocks = chunk[rate_links, :, :3].reshape(rates.shape[0], -1, 3, 3, 4)
        rotations = blocks[..., :3].swapaxes(-3, -2)  # (R, Rd, Rdd)
        np.matmul(rotations[:, :, 1:], rotations[:, :, :1].swapaxes(-1, -2), out=rates[:, part])
    return rows.swapaxes(0, 1), vee(rates).swapaxes(0, 1)


def forward_kinematics(robot: Robot, q: npt.ArrayLike) -> FloatArray:
    """
    Return the gripper pose ``T_M = T_n G`` in the base frame.

    ``T_n = A_1 ... A_n``; shape ``(N, 4, 4)``. Builds the robot's :class:`ChainPlan` per call.
    """
    q = _as_samples(robot, 'q', q)
    plan = ChainPlan.build(robot)
    placements = _joint_matrices(plan, q)[:, :, 0]  # A_i, joint-major
    pose = placements[0]
    for i in range(1, robot.dof):
        pose = pose @ placements[i]
    gripper_pose: FloatArray = pose @ robot.gripper.origin
    return gripper_pose


@dataclass(frozen=True)
class GripperMotion:
    """
    Motion of the gripper centre M and the gripper body, shape ``(N, 3)`` per vector.

    Base-frame vectors: ``velocity`` (m/s) and classical ``acceleration`` d2r_M/dt2 (m/s^2) of M,
    ``omega`` (rad/s) and ``epsilon`` = d omega/dt (rad/s^2) of the gripper. ``*_local`` are the
    same vectors in gripper-frame axes: ``x_local = R_M^T x``. ``pose`` is ``T_M``, ``(N, 4, 4)``.
    """

    pose: FloatArray
    velocity: FloatArray
    acceleration: FloatArray
    omega: FloatArray
    epsilon: FloatArray
    velocity_local: FloatArray
    acceleration_local: FloatArray
    omega_local: FloatArray
    epsilon_local: FloatArray


def gripper_motion(robot: Robot, chain: ChainMotion) -> GripperMotion:
    """
    Compute the gripper's motion from the chain's.

    ``v_M = Td_n [g; 1]``, ``a_M = Tdd_n [g; 1]`` with ``g`` the position of M in the last link
    frame, ``omega``, ``epsilon`` of the last link; then each rotated into gripper axes by
    ``R_M^T``, ``R_M = R_n R_G``.
    """
    return _gripper_motion(
        robot.gripper.origin, chain.T[:, -1], chain.Td[:, -1], chain.Tdd[:, -1],
        chain.omega[:, -1:], chain.epsilon[:, -1:],
    )


def _gripper_motion(
    origin: FloatArray, T: FloatArray, Td: FloatArray, Tdd: FloatArray, omega: FloatArray,
    epsilon: FloatArray,
) -> GripperMotion:
    """
    Compute :func:`gripper_motion` from the last link's motion.

    Inputs: the gripper placement ``G`` ``(4, 4)``, ``T_n``, ``Td_n``, ``Tdd_n`` ``(N, 4, 4)`` and
    ``omega_n``, ``eps_n`` ``(N, 1, 3)``.
    """
    pose = T @ origin
    point = np.concatenate((Td[:, :3], Tdd[:, :3]), axis=1) @ origin[:, 3]  # v_M, a_M
    samples = T.shape[0]
    stacked = np.concatenate((point.reshape(samples, 2, 3), omega, epsilon), axis=1)
    local = stacked @ pose[:, :3, :3]  # row vectors: x^T R = (R^T x)^T
    return GripperMotion(
        pose, stacked[:, 0], stacked[:, 1], stacked[:, 2], stacked[:, 3],
        local[:, 0], local[:, 1], local[:, 2], local[:, 3],
    )


def batch_motion(
    plan: ChainPlan, q: FloatArray, qd: FloatArray, qdd: FloatArray
) -> tuple[FloatArray, FloatArray, GripperMotion]:
    """
    Compute what :func:`~manip_kinematics.method.outputs.compute_outputs` needs of a batch.

    For ``(N, n)`` samples (:func:`joint_samples`), by the robot's ``plan``: ``T_i`` and ``Tdd_i``
    of every link, ``(N, n, 4, 4)``, and the gripper motion (the angular rates ``[w]x = Rd R^T``
    of the last link only).
    """
    frames, rates = _chain_frames(plan, q, qd, qdd, slice(-1, None))
    T, Td, Tdd = frames[..., 0:4], frames[..., 4:8], frames[..., 8:12]
    gripper = _gripper_motion(
        plan.gripper_origin, T[:, -1], Td[:, -1], Tdd[:, -1], rates[:, :, 0], rates[:, :, 1]
    )
    return T, Tdd, gripper
