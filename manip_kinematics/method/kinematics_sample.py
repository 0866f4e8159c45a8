"""
Kinematics of one sample, the live node's path: :class:`SampleWork`.

The recursion of :func:`~manip_kinematics.method.kinematics.chain_motion` for one sample, in work
buffers whose views are made once, a plain 2-D ``np.dot`` per joint, and the gripper vectors as one
linear map of ``R_n^T [Rd_n, td_n, Rdd_n, tdd_n]`` and ``(R_n, Rd_n, Rdd_n) R_n^T`` (``[w]x = Rd
R^T`` in base axes, ``R^T Rd`` in link axes). Results are fresh arrays, never views of the buffers.
The formulas are those of :mod:`manip_kinematics.method.kinematics`; the batch path and
:mod:`manip_kinematics.method.reference` hold this one to them in the tests.
"""

from __future__ import annotations

from typing import Self

from manip_kinematics.arrays import FloatArray
from manip_kinematics.method.kinematics import ChainMotion, ChainPlan, GripperMotion, VEE_MAP
from manip_kinematics.model.description import Robot
import numpy as np

_SAMPLE_TRIG_PHASE = np.array([[0.0], [0.5 * np.pi]])
"""``(sin q, cos q) = sin(q + phase)``."""

_VEE_PAIRS = ((2, 1), (0, 2), (1, 0))
"""``vee(m)_j = 0.5 (m[a, b] - m[b, a])`` for ``(a, b) = _VEE_PAIRS[j]``."""


def _gripper_map(origin: FloatArray, offset: FloatArray) -> FloatArray:
    """
    Build the affine map of :meth:`SampleWork.gripper`, ``(100, 40)``.

    It maps the work entries ``[T_n, Td_n, Tdd_n - offset e4^T]`` (48),
    ``R_n^T [Rd_n, td_n, Rdd_n, tdd_n - offset]`` (24), ``(R_n, Rd_n, Rdd_n) R_n^T`` by rows (27)
    and a constant 1, to ``T_M = T_n G`` (16) and ``v, a, omega, eps`` of M in base then gripper
    axes (8 x 3), with ``G = [[R_G, g], [0, 1]]``:

        v = Td_n [g; 1],  a = Tdd_n [g; 1],  [omega]x = Rd_n R_n^T,  eps = vee(Rdd_n R_n^T),
        R_M^T v = R_G^T (R_n^T Rd_n g + R_n^T td_n),
        R_M^T a = R_G^T (R_n^T Rdd_n g + R_n^T tdd_n),
        R_M^T omega = R_G^T vee(R_n^T Rd_n),  R_M^T eps = R_G^T vee(R_n^T Rdd_n).
    """
    out = np.zeros((100, 40))

    def frame(r: int, c: int) -> int:
        return 12 * r + c

    def local(r: int, c: int) -> int:
        return 48 + 8 * r + c

    def base(r: int, k: int, c: int) -> int:
        return 72 + 9 * r + 3 * k + c

    one, rotation, point = 99, origin[:3, :3], origin[:, 3]
    for r in range(4):
        out[frame(r, 0):frame(r, 4), 4 * r:4 * r + 4] += origin  # T_M = T_n G
    for r in range(3):
        out[frame(r, 4):frame(r, 8), 16 + r] += point  # v
        out[frame(r, 8):frame(r, 12), 19 + r] += point  # a
        spread = np.outer(point[:3], rotation[r])  # [j, p]: rotation[r, p] point[j]
        out[local(r, 0):local(r, 3), 28:31] += spread
        out[local(r, 4):local(r, 7), 31:34] += spread
        rows = [frame(j, r) for j in range(3)]
        out[rows, 31:34] += np.outer(offset, rotation[r])  # R_n^T offset
        out[local(r, 3), 28:31] += rotation[r]
        out[local(r, 7), 31:34] += rotation[r]
    out[one, 19:22] += offset
    for j, (a, b) in enumerate(_VEE_PAIRS):
        for sign, (x, y) in ((0.5, (a, b)), (-0.5, (b, a))):
            out[base(x, 1, y), 22 + j] += sign  # omega
            out[base(x, 2, y), 25 + j] += sign  # eps
            out[local(x, y), 34:37] += sign * rotation[j]  # R_G^T vee(R_n^T Rd_n)
            out[local(x, 4 + y), 37:40] += sign * rotation[j]  # R_G^T vee(R_n^T Rdd_n)
    return out


class SampleWork:
    """
    Work buffers of the one-sample path and fixed views into them, for one robot.

    The recursion of :func:`chain_motion` for one sample (:meth:`run`), with every view made here
    once and plain 2-D products:

    - per joint ``t = (1, sin q, cos q)`` and ``u = (1, qd, qdd, q, qd^2)``; every entry of the
      block matrix ``[[A, Ad, Add], [0, A, 2 Ad], [0, 0, A]]`` is linear in ``u (x) t`` (the
      ``q`` term carries a prismatic joint's ``A = O + q O Lambda``), so one batched
      ``(1, 15) @ (15, 144)`` product gives all of them (``step``);
    - ``rows[i] = rows[i-1] @ step[i]`` is ``[T_i, Td_i, Tdd_i]`` (``rows``, ``(n, 4, 12)``),
      one 4x12 @ 12x12 dot per joint, from ``[T_0, Td_0, Tdd_0] = [E, 0, c e4^T]``.

    ``c`` (``base_acceleration``, default zero) is an acceleration given to the base frame; then
    ``Tdd_i + c e4^T`` stands in ``rows`` (``e4^T T_i = e4^T``: only the translation columns
    change, by ``c``). :meth:`gripper` takes ``R_n^T [Rd_n, td_n, Rdd_n, tdd_n]`` and ``(R_n, Rd_n,
    Rdd_n) R_n^T`` (two 3x3 dots) and gets ``T_M`` and every vector of :class:`GripperMotion` as
    one affine map of those and ``rows[n-1]`` (:func:`_gripper_map`).

    The buffers are overwritten call after call: what a caller keeps is copied out (:meth:`chain`)
    or built fresh (:meth:`gripper`). Whoever made the work owns it: one thread at a time, no
    lock (one work per thread). ``plan``: the robot's :class:`ChainPlan`, built when ``None``.
    """

    def __init__(
        self, robot: Robot, plan: ChainPlan | None = None,
        base_acceleration: FloatArray | None = None,
    ) -> None:
        plan = ChainPlan.build(robot) if plan is None else plan
        dof = robot.dof
        offset = np.zeros(3)  # c
        if base_acceleration is not None:
            offset = np.array(base_acceleration, dtype=float)
        self.dof = dof
        self._offset = offset
        # the block matrices against u (x) t: speed rows (1, qd, qdd, qd^2) as in the plan, the
        # q row takes a prismatic joint's s = q term
        step_basis = plan.step_basis.reshape(dof, 4, 3, 144)
        basis = np.zeros((dof, 5, 3, 144))
        basis[:, [0, 1, 2, 4]] = step_basis
        basis[plan.prismatic, 3, 0] = step_basis[plan.prismatic, 0, 1]
        basis[plan.prismatic, :, 1:] = 0.0
        self._basis = basis.reshape(dof, 15, 144)
        self._trig = np.ones((3, dof))  # t, joints along the rows
        self._angles = self._trig[1:3]
        self._speeds = np.ones((5, dof))  # u
        self._speed_rows = self._speeds[1:4]
        self._speed_square = self._speeds[4:5]
        self._terms = np.empty((5, 3, dof))  # u (x) t
        self._outer_operands = (self._speeds[:, None, :], self._trig[None, :, :])
        self._terms_by_joint = self._terms.reshape(15, dof).T[:, None, :]
        self._step = np.empty((dof, 1, 144))
        steps = self._step.reshape(dof, 12, 12)
        # rows, then the gripper stage's products and a constant 1 (the affine map's input)
        self._work = np.empty(48 * dof + 52)
        self._work[-1] = 1.0
        self.rows = self._work[:48 * dof].reshape(dof, 4, 12)
        base_rows = np.zeros((4, 12))  # [T_0, Td_0, Tdd_0] = [E, 0, c e4^T]
        base_rows[:, 0:4] = np.eye(4)
        base_rows[:3, 11] = offset
        previous = [base_rows] + list(self.rows[:-1])
        self._recursion = list(zip(previous, steps, self.rows))
        blocks = self.rows[:, :3].reshape(dof, 3, 3, 4)[..., :3].swapaxes(1, 2)  # (R, Rd, Rdd)
        self.rotation = blocks[:, 0]
        # every link: (Rdd R^T, Rd R^T), for chain()
        self._rate_operands = (blocks[:, 2:0:-1], blocks[:, 0:1].swapaxes(-1, -2))
        self._rates = np.empty((dof, 2, 3, 3))
        self._rates_flat = self._rates.reshape(dof, 2, 9)
        # the gripper stage
        tip = self.rows[-1]
        self._local = self._work[48 * dof:48 * dof + 24].reshape(3, 8)
        self._local_operands = (tip[:3, 0:3].T, tip[:3, 4:12])
        self._base = self._work[48 * dof + 24:48 * dof + 51].reshape(9, 3)
        self._base_operands = (tip[:3].reshape(9, 4)[:, 0:3], tip[:3, 0:3].T)
        self._gripper_input = self._work[48 * (dof - 1):]
        self._gripper_map = _gripper_map(plan.gripper_origin, -offset)
        written = (
            (self._angles, self._trig), (self._speed_rows, self._speeds),
            (self._terms_by_joint, self._terms), (steps, self._step),
            (self._rates_flat, self._rates), (self._local, self._work), (self._base, self._work),
        )
        assert all(np.shares_memory(view, buffer) for view, buffer in written), (
            'a work view must not be a copy'
        )

    def run(self, q: FloatArray, qd: FloatArray, qdd: FloatArray) -> Self:
        """
        Fill ``rows`` with ``[T_i, Td_i, Tdd_i]`` for one sample.

        ``q``, ``qd``, ``qdd``: ``(1, n)``.
        """
        np.add(q, _SAMPLE_TRIG_PHASE, out=self._angles)
        np.sin(self._angles, out=self._angles)  # t = (1, sin q, cos q)
        np.concatenate((qd, qdd, q), out=self._speed_rows)
        np.multiply(qd, qd, out=self._speed_square)  # u = (1, qd, qdd, q, qd^2)
        np.multiply(*self._outer_operands, out=self._terms)
        # step_i = [[A, Ad, Add], [0, A, 2 Ad], [0, 0, A]]
        np.matmul(self._terms_by_joint, self._basis, out=self._step)
        for previous, step, row in self._recursion:
            # [T_i, Td_i, Tdd_i] = [T_{i-1}, Td_{i-1}, Tdd_{i-1}] @ step_i
            np.dot(previous, step, out=row)
        return self

    def chain(self) -> ChainMotion:
        """Return the :class:`ChainMotion` of the last :meth:`run`, in fresh arrays."""
        np.matmul(*self._rate_operands, out=self._rates)  # Rdd R^T, Rd R^T
        rates = (self._rates_flat @ VEE_MAP)[None]  # eps = vee(Rdd R^T), omega = vee(Rd R^T)
        frames = self.rows.copy()[None]
        if self._offset.any():
            frames[..., :3, 11] -= self._offset  # Tdd_i + c e4^T -> Tdd_i
        return ChainMotion(
            frames[..., 0:4], frames[..., 4:8], frames[..., 8:12], rates[:, :, 1], rates[:, :, 0]
        )

    def gripper(self) -> GripperMotion:
        """Return :func:`gripper_motion` of the last :meth:`run`, in fresh arrays (class doc)."""
        np.dot(*self._local_operands, out=self._local)  # R_n^T [Rd_n, td_n, Rdd_n, tdd_n]
        np.dot(*self._base_operands, out=self._base)  # (R_n, Rd_n, Rdd_n) R_n^T
        values = np.dot(self._gripper_input, self._gripper_map)
        vectors = values[16:40].reshape(8, 1, 3)
        return GripperMotion(
            values[0:16].reshape(1, 4, 4), vectors[0], vectors[1], vectors[2], vectors[3],
            vectors[4], vectors[5], vectors[6], vectors[7],
        )
