"""
The compiled per-sample kernel (``_kernel.c``) and the switch between it and the numpy core.

One call computes every output of :func:`~manip_kinematics.method.outputs.compute_outputs` for one
sample, by the same equations (kinematics.py, kinetostatics.py):

    T_i = T_{i-1} A_i,  Td_i = Td_{i-1} A_i + T_{i-1} Ad_i,
    Tdd_i = Tdd_{i-1} A_i + 2 Td_{i-1} Ad_i + T_{i-1} Add_i,
    v_M = Td_n [g; 1],  a_M = Tdd_n [g; 1],  [w]x = Rd R^T,  e = vee(Rdd R^T),
    F_i = F_{i+1} + m_i (a_S,i - g),
    M_i = M_{i+1} + (O_{i+1} - O_i) x F_{i+1} + (S_i - O_i) x m_i (a_S,i - g)
          + I_S,i e_i + w_i x I_S,i w_i,
    effort_i = M_i . z_i (revolute) or F_i . z_i (prismatic), in link axes.

The reactions are the paper's backward pass link by link (the numpy core sums a pseudo-inertia
instead), so the two paths share no code below the model: tests hold them to each other.

:class:`Kernel` is built once from the immutable
:class:`~manip_kinematics.model.description.Robot`, a payload and a wrench frame, and owns its work
buffers (as Pinocchio's ``model``/``data``). ``compute(q, qd, qdd, out)`` writes one sample's
outputs into a caller-owned float64 buffer of
:attr:`OutputLayout.size` values, laid out as :class:`OutputLayout` documents. The kernel does
not check that inputs are finite (the numpy core does not either; the stream does).

:class:`CompiledCausalSavitzkyGolay` is
:class:`~manip_kinematics.stream.estimation.CausalSavitzkyGolay` (same stamp rules, same normal
equations in the same order) with its window and weights in C.

:func:`make_computer` picks the compiled kernel or the numpy core behind one signature and says
which it picked and why.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property
import importlib
from importlib.machinery import EXTENSION_SUFFIXES
from pathlib import Path
import sys
from typing import Any, Literal, Protocol

from manip_kinematics.arrays import FloatArray
from manip_kinematics.errors import ManipKinematicsError
from manip_kinematics.method.kinematics import GripperMotion, joint_samples
from manip_kinematics.method.kinetostatics import link_bodies, Reactions
from manip_kinematics.method.outputs import compute_outputs, make_workspace, Outputs, WrenchFrame
from manip_kinematics.model.description import JointType, RigidBody, Robot
from manip_kinematics.stream.estimation import _derivative_weights, CausalSavitzkyGolay
import numpy as np
import numpy.typing as npt

KERNEL_ABI = 3
"""The ``ABI`` the compiled module must report; a build of another version is refused."""


def _built_elsewhere() -> list[str]:
    """
    Return the other ``compiled`` folders of the package on ``sys.path`` with a built kernel.

    Such is a source folder run beside its install (``colcon test`` runs pytest in the source
    folder, and ``colcon build`` puts the extension into ``install/`` only).
    """
    here = Path(__file__).resolve().parent
    found = []
    for entry in sys.path:
        folder = Path(entry or '.') / 'manip_kinematics' / 'compiled'
        try:
            if folder.resolve() == here or not folder.is_dir():
                continue
        except OSError:
            continue
        if any((folder / f'_kernel{suffix}').is_file() for suffix in EXTENSION_SUFFIXES):
            found.append(str(folder))
    return found


def _import_extension() -> Any:
    """
    Import ``manip_kinematics.compiled._kernel``: the package's own build, else one beside it.

    The one beside it is on ``sys.path`` (:func:`_built_elsewhere`); ImportError when there is
    none.
    """
    try:
        return importlib.import_module('manip_kinematics.compiled._kernel')
    except ImportError:
        elsewhere = _built_elsewhere()
        if not elsewhere:
            raise
        package = sys.modules['manip_kinematics.compiled']
        package.__path__ = [*package.__path__, *elsewhere]  # modules stay the source's
        return importlib.import_module('manip_kinematics.compiled._kernel')


_extension: Any = None
BUILD_PROBLEM: str | None = None
"""Why the compiled kernel cannot be used (``None`` when it can)."""
try:
    _extension = _import_extension()
except ImportError as exc:
    BUILD_PROBLEM = f'compiled kernel not built: {exc}'
else:
    if getattr(_extension, 'ABI', None) != KERNEL_ABI:
        BUILD_PROBLEM = (
            f"compiled kernel is stale (ABI {getattr(_extension, 'ABI', None)}, expected "
            f'{KERNEL_ABI}): rebuild it (bash scripts/setup.sh, or colcon build)'
        )
        _extension = None

Prefer = Literal['auto', 'numpy', 'compiled']
PREFER_CHOICES: tuple[str, ...] = ('auto', 'numpy', 'compiled')


class KernelUnavailable(ManipKinematicsError, RuntimeError):
    """The compiled kernel was required but cannot be used; the message says why."""


def kernel_available() -> bool:
    """Return whether the compiled kernel is built and of the expected ABI."""
    return _extension is not None


def extension() -> Any:
    """Return the compiled module (``None`` when it cannot be used), for ``fast_path``."""
    return _extension


GRIPPER_FIELDS = ('pose', 'velocity', 'acceleration', 'omega', 'epsilon',
                  'velocity_local', 'acceleration_local', 'omega_local', 'epsilon_local')
REACTION_FIELDS = ('force', 'moment', 'force_local', 'moment_local', 'effort')


@dataclass(frozen=True)
class OutputLayout:
    """
    Where each output of one sample stands in the flat float64 buffer, for ``dof`` joints.

    ======================  ===================  ============================================
    values                  offset               content
    ======================  ===================  ============================================
    ``pose``                0, 16                ``T_M``, 4x4 row-major
    ``velocity`` ...        16, 3 each           ``v_M, a_M, w, e`` in base axes, then the
    ``epsilon_local``       ... 40               same four in gripper axes (``R_M^T x``)
    ``force``               40, 3 n              ``F_i`` base axes, joint-major ``(n, 3)``
    ``moment``              40 + 3 n, 3 n        ``M_i`` about ``O_i``, base axes
    ``force_local``         40 + 6 n, 3 n        ``R_i^T F_i`` (link ``i`` axes)
    ``moment_local``        40 + 9 n, 3 n        ``R_i^T M_i``
    ``effort``              40 + 12 n, n         ``M_i . z_i`` or ``F_i . z_i``
    ======================  ===================  ============================================

    ``size = 40 + 13 n``. Units SI (m/s, m/s^2, rad/s, rad/s^2, N, N m).
    """

    dof: int

    @property
    def size(self) -> int:
        return 40 + 13 * self.dof

    def slices(self) -> dict[str, tuple[slice, tuple[int, ...]]]:
        """Field name -> (slice of one sample's buffer, shape of that field for one sample)."""
        n = self.dof
        fields: dict[str, tuple[slice, tuple[int, ...]]] = {'pose': (slice(0, 16), (4, 4))}
        for k, name in enumerate(GRIPPER_FIELDS[1:]):
            fields[name] = (slice(16 + 3 * k, 19 + 3 * k), (3,))
        for k, name in enumerate(REACTION_FIELDS[:4]):
            fields[name] = (slice(40 + 3 * n * k, 40 + 3 * n * (k + 1)), (n, 3))
        fields['effort'] = (slice(40 + 12 * n, 40 + 13 * n), (n,))
        return fields

    def wrench_slices(self, wrench_frame: WrenchFrame) -> tuple[slice, slice]:
        """Return the (force, moment) slices in the axes ``wrench_frame`` names."""
        fields = self.slices()
        if wrench_frame is WrenchFrame.LINK:
            return fields['force_local'][0], fields['moment_local'][0]
        return fields['force'][0], fields['moment'][0]

    def new_buffer(self, samples: int | None = None) -> FloatArray:
        """Return a zeroed buffer: one sample ``(size,)``, or ``(samples, size)``."""
        return np.zeros(self.size if samples is None else (samples, self.size))

    @cached_property
    def _cuts(self) -> tuple[tuple[slice, tuple[int, ...]], ...]:
        """Return the slices and shapes of :data:`GRIPPER_FIELDS`, :data:`REACTION_FIELDS`."""
        fields = self.slices()
        return tuple(fields[name] for name in GRIPPER_FIELDS + REACTION_FIELDS)

    def views(self, values: FloatArray) -> Outputs:
        """
        Return :class:`Outputs` whose arrays are views of ``values`` ``(N, size)``.

        They show what is written there later.
        """
        samples = values.shape[0]
        parts = [values[:, cut].reshape((samples, *shape)) for cut, shape in self._cuts]
        assert all(np.shares_memory(part, values) for part in parts), 'a view must not be a copy'
        return Outputs(GripperMotion(*parts[:9]), Reactions(*parts[9:]))

    def unpack(self, values: FloatArray) -> Outputs:
        """
        :class:`Outputs` of ``(size,)`` or ``(N, size)`` values, with a leading sample axis.

        Views of one fresh copy, never of ``values``.
        """
        rows = np.array(values, dtype=np.float64, ndmin=2)
        samples = rows.shape[0]
        parts = [rows[:, cut].reshape((samples, *shape)) for cut, shape in self._cuts]
        return Outputs(GripperMotion(*parts[:9]), Reactions(*parts[9:]))

    def pack(self, outputs: Outputs, out: FloatArray) -> None:
        """Write ``outputs`` (one sample, or N into ``(N, size)``) into ``out`` in this layout."""
        rows = out.reshape(-1, self.size)
        samples = rows.shape[0]
        for name, (cut, _) in self.slices().items():
            source = outputs.gripper if name in GRIPPER_FIELDS else outputs.reactions
            rows[:, cut] = getattr(source, name).reshape(samples, -1)


def _contiguous(value: npt.ArrayLike) -> FloatArray:
    array = np.ascontiguousarray(value, dtype=np.float64)
    return array


class Kernel:
    """
    The compiled kernel for one robot, payload and wrench frame, owning its work buffers.

    ``payload`` overrides ``robot.payload`` (lumped into the last link as the numpy core does,
    :func:`~manip_kinematics.method.kinetostatics.link_bodies`). ``compute(q, qd, qdd, out)``:
    ``q``, ``qd``, ``qdd`` C-contiguous float64 ``(n,)``; ``out`` C-contiguous writable float64 of
    :attr:`layout` ``.size`` values. ``compute_many`` does ``(N, n)`` samples into
    ``(N, size)``. Raises :class:`KernelUnavailable` when the extension is not built.
    """

    def __init__(
        self, robot: Robot, payload: RigidBody | None = None,
        wrench_frame: WrenchFrame = WrenchFrame.LINK,
    ) -> None:
        if _extension is None:
            raise KernelUnavailable(BUILD_PROBLEM)
        self.robot = robot
        self.payload = robot.payload if payload is None else payload
        self.wrench_frame = wrench_frame
        self.layout = OutputLayout(robot.dof)
        bodies = link_bodies(robot, payload)
        kinds = bytes(1 if j.type is JointType.PRISMATIC else 0 for j in robot.joints)
        self._native = _extension.Kernel(
            kinds,
            _contiguous([j.origin for j in robot.joints]),
            _contiguous([j.axis for j in robot.joints]),
            _contiguous([b.mass for b in bodies]),
            _contiguous([b.com for b in bodies]),
            _contiguous([b.inertia for b in bodies]),
            _contiguous(robot.gripper.origin),
            _contiguous(robot.gravity),
        )
        self.compute = self._native.compute
        self.compute_many = self._native.compute_many

    def outputs(self, q: npt.ArrayLike, qd: npt.ArrayLike, qdd: npt.ArrayLike) -> Outputs:
        """
        Return :func:`~manip_kinematics.method.outputs.compute_outputs` by the kernel.

        For ``(n,)`` or ``(N, n)`` samples (fresh arrays with a leading sample axis).
        """
        q, qd, qdd = (_contiguous(x) for x in joint_samples(self.robot, q, qd, qdd))
        out = self.layout.new_buffer(q.shape[0])
        self.compute_many(q, qd, qdd, out)
        return self.layout.unpack(out)


class OutputComputer(Protocol):
    """``computer(q, qd, qdd, out)``: one sample's outputs into ``out`` (:class:`OutputLayout`)."""

    def __call__(self, q: FloatArray, qd: FloatArray, qdd: FloatArray, out: FloatArray) -> None:
        ...


class SampleOutputs(Protocol):
    """``outputs(q, qd, qdd)``: :class:`Outputs` of ``(n,)`` or ``(N, n)`` samples."""

    def __call__(self, q: FloatArray, qd: FloatArray, qdd: FloatArray) -> Outputs:
        ...


class LiveOutputs:
    """
    The kernel's outputs as :class:`Outputs` whose arrays are views of a buffer it reuses.

    Outputs of ``(n,)`` or ``(N, n)`` samples, in one buffer that this object owns: no copy,
    no new arrays per call.
    A result is valid until the next call (the live node uses each one before computing the
    next); its arrays have ``capacity`` rows, of which the first ``N`` are this call's.
    """

    def __init__(self, kernel: Kernel, capacity: int = 8) -> None:
        self._kernel = kernel
        self._reserve(capacity)

    def _reserve(self, capacity: int) -> None:
        layout = self._kernel.layout
        self._buffer = layout.new_buffer(capacity)
        self._capacity = capacity
        self._view = layout.views(self._buffer)

    def __call__(self, q: FloatArray, qd: FloatArray, qdd: FloatArray) -> Outputs:
        q, qd, qdd = (np.ascontiguousarray(x, dtype=np.float64) for x in (q, qd, qdd))
        samples = 1 if q.ndim == 1 else q.shape[0]
        if samples > self._capacity:
            self._reserve(max(samples, 2 * self._capacity))
        self._kernel.compute_many(q, qd, qdd, self._buffer[:samples])
        return self._view


@dataclass(frozen=True)
class Computer:
    """
    What :func:`make_computer` picked.

    ``compute(q, qd, qdd, out)`` of the same signature on both paths, ``path`` (``"compiled"`` or
    ``"numpy"``) and ``reason``, a sentence for the start-up log. ``live(q, qd, qdd)`` returns
    :class:`Outputs` of ``(n,)`` or ``(N, n)`` samples: on the numpy path fresh arrays from
    :func:`compute_outputs`, on the compiled path the views of :class:`LiveOutputs` (valid until
    the next ``live`` call).
    """

    compute: OutputComputer
    path: Literal['compiled', 'numpy']
    reason: str
    layout: OutputLayout
    wrench_frame: WrenchFrame
    live: SampleOutputs
    kernel: Kernel | None = None  # the compiled kernel behind ``compute`` (None: numpy)

    def __call__(self, q: FloatArray, qd: FloatArray, qdd: FloatArray, out: FloatArray) -> None:
        self.compute(q, qd, qdd, out)

    def outputs(self, q: FloatArray, qd: FloatArray, qdd: FloatArray) -> Outputs:
        """One sample's :class:`Outputs` through ``compute``, in fresh arrays."""
        out = self.layout.new_buffer()
        self.compute(q, qd, qdd, out)
        return self.layout.unpack(out)


def numpy_outputs(robot: Robot, payload: RigidBody | None = None) -> SampleOutputs:
    """
    Return ``outputs(q, qd, qdd)``, :func:`compute_outputs` with ``payload``.

    In a workspace of its own (:func:`make_workspace`, made once).
    """
    workspace = make_workspace(robot, payload)

    def outputs(q: FloatArray, qd: FloatArray, qdd: FloatArray) -> Outputs:
        return compute_outputs(workspace, q, qd, qdd)

    return outputs


def numpy_computer(robot: Robot, payload: RigidBody | None = None) -> OutputComputer:
    """
    ``compute(q, qd, qdd, out)`` by the numpy core.

    :func:`compute_outputs` packed into the kernel's layout (one workspace, made once).
    """
    layout = OutputLayout(robot.dof)
    workspace = make_workspace(robot, payload)

    def compute(q: FloatArray, qd: FloatArray, qdd: FloatArray, out: FloatArray) -> None:
        layout.pack(compute_outputs(workspace, q, qd, qdd), out)

    return compute


def make_computer(
    robot: Robot, payload: RigidBody | None = None,
    wrench_frame: WrenchFrame = WrenchFrame.LINK, prefer: str = 'auto',
) -> Computer:
    """
    Return the output computer for ``robot``: the compiled kernel or the numpy core.

    The compiled kernel when ``prefer`` is ``"compiled"`` or ``"auto"`` and it is built, else
    the numpy core.

    ``prefer="compiled"`` with no usable kernel raises :class:`KernelUnavailable` (the message
    says why); ``"auto"`` falls back to numpy and ``reason`` says why; an unknown ``prefer`` is a
    ``ValueError``.
    """
    if prefer not in PREFER_CHOICES:
        raise ValueError(f"prefer: expected one of {', '.join(PREFER_CHOICES)}, got {prefer!r}")
    layout = OutputLayout(robot.dof)
    if prefer == 'numpy' or (_extension is None and prefer == 'auto'):
        reason = 'numpy core requested' if prefer == 'numpy' else str(BUILD_PROBLEM)
        return Computer(numpy_computer(robot, payload), 'numpy', reason, layout, wrench_frame,
                        numpy_outputs(robot, payload))
    if _extension is None:
        raise KernelUnavailable(f'compiled kernel requested, but {BUILD_PROBLEM}')
    kernel = Kernel(robot, payload, wrench_frame)
    reason = 'compiled kernel requested' if prefer == 'compiled' else 'compiled kernel built'
    return Computer(kernel.compute, 'compiled', reason, layout, wrench_frame, LiveOutputs(kernel),
                    kernel)


class CompiledCausalSavitzkyGolay:
    """
    :class:`~manip_kinematics.stream.estimation.CausalSavitzkyGolay` in C.

    The last ``window`` samples, the polynomial of ``order`` fitted by least squares, its
    derivatives at the newest stamp ``t_0`` (in ``u = 2 (t - t_0) / h + 1``: ``G Y = E^T``, ``G =
    V^T V``, weights ``(V Y)^T``, cached while the stamp offsets repeat). Same stamp rules: an
    equal stamp merges into the newest sample, an older one resets. When the normal equations are
    singular to rounding, the weights come from numpy's SVD route, as in the numpy estimator.

    ``update_into(t, x, out)`` writes ``(dx/dt, d2x/dt2)`` into ``out`` (``2 dof`` float64) and
    returns True once warm; ``update(t, x)`` returns them as fresh arrays, or None.
    """

    def __init__(self, dof: int, window: int = 15, order: int = 2) -> None:
        CausalSavitzkyGolay(dof, window, order)  # the same argument checks and messages
        if _extension is None:
            raise KernelUnavailable(BUILD_PROBLEM)
        self.dof, self.window, self.order = int(dof), int(window), int(order)
        self._fit = _extension.CausalFit(self.dof, self.window, self.order)
        self._update = self._fit.update

    @property
    def warm(self) -> bool:
        return int(self._fit.count) >= self.window

    @property
    def count(self) -> int:
        return int(self._fit.count)

    def reset(self) -> None:
        self._fit.reset()

    def update_into(self, t: float, x: FloatArray, out: FloatArray) -> bool:
        """
        Add ``(t, x)``; True with the estimates in ``out`` once warm, else False.

        ``x``: C-contiguous float64 ``(dof,)``. ``ValueError`` when ``t`` or ``x`` is not finite.
        """
        status = self._update(t, x, out)
        if status == 2:  # singular to rounding: the SVD route, as the numpy estimator
            offsets = np.array(self._fit.offsets())
            span = -float(offsets[0])
            weights = _derivative_weights(offsets / span, self.order, span)
            self._fit.set_weights(np.ascontiguousarray(weights))
            self._fit.estimate(out)
        return bool(status)

    def _update_checked(
        self, t: float, values: FloatArray
    ) -> tuple[FloatArray, FloatArray] | None:
        """
        Return :meth:`update` of a finite ``t`` and finite float64 ``values`` ``(dof,)``.

        What :class:`~manip_kinematics.stream.joint_stream.JointStream` calls: fresh arrays, or
        None.
        """
        out = np.empty(2 * self.dof)
        if not self.update_into(t, np.ascontiguousarray(values), out):
            return None
        return out[:self.dof], out[self.dof:]

    def update(self, t: float, x: npt.ArrayLike) -> tuple[FloatArray, FloatArray] | None:
        """As :meth:`CausalSavitzkyGolay.update`: ``(dx/dt, d2x/dt2)``, or None while warming."""
        values = np.ascontiguousarray(x, dtype=np.float64)
        if values.shape != (self.dof,):
            raise ValueError(f'x must have shape ({self.dof},), got {values.shape}')
        out = np.empty(2 * self.dof)
        if not self.update_into(float(t), values, out):
            return None
        return out[:self.dof], out[self.dof:]
