"""
The compiled per-sample kernel (``_kernel``) and the switch between it and the numpy core.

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
instead), so the two paths share no code below the model: tests hold them to each other and to
:mod:`manip_kinematics.method.reference`.

The C sources sit beside this module, one file per algorithm (``kernel.h`` lists them):
``chain.c``, ``reactions.c``, ``savgol.c``, ``observer.c`` (the momentum observer, whose Python
face is :mod:`~manip_kinematics.compiled.observer`), ``wrench.c`` (the external wrench fit,
:meth:`Kernel.external_wrench`), ``fast_path.c``, ``module.c``, and
``layout.h``, the one statement of the output offsets, which :class:`OutputLayout` reads.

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
from enum import IntEnum
from functools import cached_property
import importlib
from importlib.machinery import EXTENSION_SUFFIXES
from pathlib import Path
import re
import sys
from typing import Any, Literal, Protocol

from manip_kinematics.arrays import FloatArray
from manip_kinematics.errors import ManipKinematicsError
from manip_kinematics.method.external import (
    ChainFrames,
    MAX_DAMPING,
    SINGULAR_THRESHOLD,
    WrenchEstimate,
)
from manip_kinematics.method.kinematics import GripperMotion, joint_samples
from manip_kinematics.method.kinetostatics import link_bodies, Reactions
from manip_kinematics.method.outputs import compute_outputs, make_workspace, Outputs, WrenchFrame
from manip_kinematics.model.description import JointType, RigidBody, Robot
from manip_kinematics.stream.estimation import CausalSavitzkyGolay, derivative_weights
import numpy as np
import numpy.typing as npt

KERNEL_ABI = 8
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

LAYOUT_HEADER = Path(__file__).with_name('layout.h')
"""The C header that states the output offsets once (the compiled module exports its rows)."""

LayoutRow = tuple[str, int, int, int, int]
"""``(name, at, at_per_joint, length, length_per_joint)``: a field of ``dof`` joints starts at
``at + at_per_joint dof`` and holds ``length + length_per_joint dof`` values."""

_HEADER_ROW = re.compile(r'^\s*X\((\w+),\s*(\d+),\s*(\d+),\s*(\d+),\s*(\d+)\)', re.MULTILINE)


def read_layout_header(path: Path = LAYOUT_HEADER) -> tuple[LayoutRow, ...]:
    """
    Return the rows of ``LAYOUT_FIELDS`` in the C header ``path`` (the module exports the same).

    ``ValueError`` naming the file when it holds no such rows.
    """
    rows = tuple((name, int(a), int(b), int(c), int(d))
                 for name, a, b, c, d in _HEADER_ROW.findall(path.read_text(encoding='utf-8')))
    if not rows:
        raise ValueError(f'{path}: no LAYOUT_FIELDS rows')
    return rows


def layout_rows() -> tuple[LayoutRow, ...]:
    """Return the output layout's rows: the module's ``OUTPUT_FIELDS``, else the header's."""
    if _extension is not None:
        return tuple((str(name), int(a), int(b), int(c), int(d))
                     for name, a, b, c, d in _extension.OUTPUT_FIELDS)
    return read_layout_header()


_LAYOUT_ROWS = layout_rows()
if {row[0] for row in _LAYOUT_ROWS} != set(GRIPPER_FIELDS + REACTION_FIELDS):
    raise ImportError(f'{LAYOUT_HEADER.name}: the fields are not those of Outputs: '
                      f'{[row[0] for row in _LAYOUT_ROWS]}')


def _field_shape(name: str, length: int, length_per_joint: int, dof: int) -> tuple[int, ...]:
    """Return the shape of one sample's field: per joint ``(n, k)`` or ``(n,)``, else fixed."""
    if length_per_joint:
        return (dof, length_per_joint) if length_per_joint > 1 else (dof,)
    return (4, 4) if name == 'pose' else (length,)


@dataclass(frozen=True)
class OutputLayout:
    """
    Where each output of one sample stands in the flat float64 buffer, for ``dof`` joints.

    The offsets are those of ``layout.h`` (:func:`layout_rows`): the gripper block first
    (``pose`` ``T_M`` 4x4 row-major; ``velocity``, ``acceleration``, ``omega``, ``epsilon`` in base
    axes, then the same four in gripper axes, ``R_M^T x``), then the reactions joint-major
    (``force`` ``F_i`` and ``moment`` ``M_i`` about ``O_i`` in base axes, ``(n, 3)`` each, the
    same in link ``i`` axes, ``R_i^T x``, and ``effort`` ``M_i . z_i`` or ``F_i . z_i``,
    ``(n,)``). Units SI (m/s, m/s^2, rad/s, rad/s^2, N, N m).

    Example::

        >>> OutputLayout(6).slices()['effort']
        (slice(112, 118, None), (6,))
    """

    dof: int

    @cached_property
    def size(self) -> int:
        """Return the values per sample: the end of the last field."""
        return max(int(cut.stop) for cut, _ in self.slices().values())

    def slices(self) -> dict[str, tuple[slice, tuple[int, ...]]]:
        """Field name -> (slice of one sample's buffer, shape of that field for one sample)."""
        n = self.dof
        fields: dict[str, tuple[slice, tuple[int, ...]]] = {}
        for name, at, at_per_joint, length, length_per_joint in _LAYOUT_ROWS:
            start = at + at_per_joint * n
            fields[name] = (slice(start, start + length + length_per_joint * n),
                            _field_shape(name, length, length_per_joint, n))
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


def max_joints() -> int | None:
    """Return the most joints the compiled kernel takes (``None``: it is not built)."""
    return None if _extension is None else int(_extension.MAX_JOINTS)


def _kernel_problem(robot: Robot) -> str | None:
    """Return why the compiled kernel cannot compute ``robot`` (``None``: it can)."""
    if _extension is None:
        return str(BUILD_PROBLEM)
    limit = int(_extension.MAX_JOINTS)
    if robot.dof > limit:
        return f'the compiled kernel takes at most {limit} joints, {robot.name} has {robot.dof}'
    return None


def _refuse_second_init(instance: object) -> None:
    """``TypeError`` when ``instance`` was initialised before (its native object is in use)."""
    if '_native' in vars(instance):
        raise TypeError(f'{type(instance).__name__} is initialised once: make a new one')


class Kernel:
    """
    The compiled kernel for one robot, payload and wrench frame, owning its work buffers.

    ``payload`` overrides ``robot.payload`` (lumped into the last link as the numpy core does,
    :func:`~manip_kinematics.method.kinetostatics.link_bodies`). ``compute(q, qd, qdd, out)``:
    ``q``, ``qd``, ``qdd`` C-contiguous float64 ``(n,)``; ``out`` C-contiguous writable float64 of
    :attr:`layout` ``.size`` values. ``compute_many`` does ``(N, n)`` samples into
    ``(N, size)``. Raises :class:`KernelUnavailable` when the extension is not built or the robot
    has more joints than it takes (:func:`max_joints`). Initialised once: ``__init__`` again is a
    ``TypeError`` (a fast path holds the buffers sized by the first).

    Example::

        >>> kernel = Kernel(load_description('ur5e'))
        >>> out = kernel.layout.new_buffer()
        >>> kernel.compute(np.zeros(6), np.zeros(6), np.zeros(6), out)
        >>> kernel.layout.unpack(out).reactions.effort.shape
        (1, 6)
    """

    def __init__(
        self, robot: Robot, payload: RigidBody | None = None,
        wrench_frame: WrenchFrame = WrenchFrame.LINK,
    ) -> None:
        _refuse_second_init(self)
        problem = _kernel_problem(robot)
        if problem is not None:
            raise KernelUnavailable(problem)
        assert _extension is not None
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

    @property
    def native(self) -> Any:
        """Return the compiled ``Kernel`` object (what ``StreamFastPath`` computes with)."""
        return self._native

    def outputs(self, q: npt.ArrayLike, qd: npt.ArrayLike, qdd: npt.ArrayLike) -> Outputs:
        """
        Return :func:`~manip_kinematics.method.outputs.compute_outputs` by the kernel.

        For ``(n,)`` or ``(N, n)`` samples (fresh arrays with a leading sample axis).
        """
        q, qd, qdd = (_contiguous(x) for x in joint_samples(self.robot, q, qd, qdd))
        out = self.layout.new_buffer(q.shape[0])
        self.compute_many(q, qd, qdd, out)
        return self.layout.unpack(out)

    def external_wrench(
        self, q: npt.ArrayLike, effort_residual: npt.ArrayLike,
        singular_threshold: float = SINGULAR_THRESHOLD, max_damping: float = MAX_DAMPING,
    ) -> WrenchEstimate:
        """
        Return :func:`~manip_kinematics.method.external.estimate_external_wrench` of one sample.

        On the gripper Jacobian at ``q`` in gripper axes (``wrench.c``: one-sided Jacobi SVD of
        ``J^T``, the same damping rule), arrays with a leading sample axis of 1. The wrench and
        what it leaves unexplained agree with numpy's to rounding; ``directions`` may differ from
        LAPACK's by signs and by a rotation within equal singular values.

        Example: ``Kernel(load_description('ur5e')).external_wrench(q, -tau_ext).wrench``
        is ``(1, 6)``, the force (N) and moment (N m) at the gripper in gripper axes.
        """
        dof = self.robot.dof
        residual = _contiguous(effort_residual).reshape(-1)
        out = np.zeros(wrench_out_size(dof))
        self._native.external_wrench(_contiguous(q).reshape(-1), residual, out,
                                     float(singular_threshold), float(max_damping))
        return wrench_estimate(out, residual)

    @property
    def has_batch_wrench_fit(self) -> bool:
        """Whether the build has :meth:`external_wrenches`' one-call batch (a newer build)."""
        return hasattr(self._native, 'external_wrench_many')

    def external_wrenches(
        self, q: npt.ArrayLike, effort_residual: npt.ArrayLike,
        singular_threshold: float = SINGULAR_THRESHOLD, max_damping: float = MAX_DAMPING,
    ) -> WrenchEstimate:
        """
        Return :func:`~manip_kinematics.method.external.estimate_external_wrench` of ``N`` samples.

        ``q`` and ``effort_residual`` ``(N, n)``; :meth:`external_wrench` of each sample, in one
        call (``wrench.c`` row by row, the link frames from the kernel's chain at each ``q``).
        The wrench, what it leaves unexplained, the singular values, condition, damping and
        noise gain agree with numpy's to rounding; ``directions`` may differ from LAPACK's by
        signs and by a rotation within equal singular values.

        Example: ``Kernel(load_description('ur5e')).external_wrenches(q, -tau_ext).wrench``
        is ``(N, 6)``, the force (N) and moment (N m) at the gripper in gripper axes.
        """
        dof = self.robot.dof
        q = _contiguous(q)
        residual = _contiguous(effort_residual)
        if q.ndim != 2 or q.shape[1] != dof or residual.shape != q.shape:
            raise ValueError(f'expected q and effort_residual (N, {dof}), got {q.shape} and '
                             f'{residual.shape}')
        samples = q.shape[0]
        out = np.zeros((samples, 6 + dof + 6 + 36 + 2))
        if self.has_batch_wrench_fit:
            self._native.external_wrench_many(q, residual, out, float(singular_threshold),
                                              float(max_damping))
        else:  # a build from before the batch entry: one call a sample
            for k in range(samples):
                self._native.external_wrench(q[k], residual[k], out[k],
                                             float(singular_threshold), float(max_damping))
        singular = out[:, 6 + dof:12 + dof]
        damping = out[:, 49 + dof]
        kept = singular[:, :min(dof, 6)]
        denominator = kept**2 + damping[:, None]  # the gain s / (s^2 + lambda^2) per direction
        gain = kept / np.where(denominator > 0.0, denominator, 1.0)
        return WrenchEstimate(out[:, :6], residual.copy(), out[:, 6:6 + dof], singular,
                              out[:, 12 + dof:48 + dof].reshape(samples, 6, 6), out[:, 48 + dof],
                              damping, gain.max(axis=1))

    def outputs_and_frames(
        self, q: npt.ArrayLike, qd: npt.ArrayLike, qdd: npt.ArrayLike
    ) -> tuple[Outputs, ChainFrames]:
        """
        Return :meth:`outputs` and the link frames ``T_i`` the same pass computed.

        The frames as :func:`~manip_kinematics.method.external.chain_frames` returns them
        (``link`` ``(N, n, 4, 4)``, ``gripper`` ``T_M``), for the external wrench estimate and
        the tool wrench without a second pass along the chain.

        Example: ``outputs, frames = kernel.outputs_and_frames(q, qd, qdd)``;
        ``frames.gripper`` is ``outputs.gripper.pose``.
        """
        q, qd, qdd = (_contiguous(x) for x in joint_samples(self.robot, q, qd, qdd))
        samples, dof = q.shape
        out = self.layout.new_buffer(samples)
        rows = np.empty((samples, dof, 3, 4))
        self.compute_many(q, qd, qdd, out, rows)
        link = np.empty((samples, dof, 4, 4))
        link[..., :3, :] = rows
        link[..., 3, :] = (0.0, 0.0, 0.0, 1.0)
        outputs = self.layout.views(out)  # of ``out``, made here and owned by the result
        return outputs, ChainFrames(link, outputs.gripper.pose)


def wrench_out_size(dof: int) -> int:
    """Return the doubles ``wrench.c``'s fit writes for ``dof`` joints (``WRENCH_OUT_SIZE``)."""
    return 6 + dof + 6 + 36 + 2


def wrench_estimate(out: FloatArray, residual: FloatArray) -> WrenchEstimate:
    """
    Return the :class:`~manip_kinematics.method.external.WrenchEstimate` of one ``wrench.c`` fit.

    ``out``: what the fit wrote (:func:`wrench_out_size`); ``residual`` ``(n,)``: what it fitted.
    Arrays with a leading sample axis of 1, copies.
    """
    dof = residual.shape[-1]
    out = np.array(out[:wrench_out_size(dof)], dtype=np.float64)
    singular = out[6 + dof:12 + dof]
    damping = out[49 + dof]
    kept = singular[:min(dof, 6)]
    denominator = kept**2 + damping  # the gain s / (s^2 + lambda^2) of each direction
    gain = kept / np.where(denominator > 0.0, denominator, 1.0)
    return WrenchEstimate(out[None, :6], np.array(residual, dtype=np.float64)[None],
                          out[None, 6:6 + dof], singular[None],
                          out[None, 12 + dof:48 + dof].reshape(1, 6, 6), out[None, 48 + dof],
                          out[None, 49 + dof], gain.max()[None])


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

    The compiled kernel when ``prefer`` is ``"compiled"`` or ``"auto"`` and it is built and takes
    the robot (at most :func:`max_joints` joints), else the numpy core.

    ``prefer="compiled"`` with no usable kernel raises :class:`KernelUnavailable` (the message
    says why); ``"auto"`` falls back to numpy and ``reason`` says why; an unknown ``prefer`` is a
    ``ValueError``.
    """
    if prefer not in PREFER_CHOICES:
        raise ValueError(f"prefer: expected one of {', '.join(PREFER_CHOICES)}, got {prefer!r}")
    layout = OutputLayout(robot.dof)
    problem = _kernel_problem(robot)
    if prefer == 'numpy' or (problem is not None and prefer == 'auto'):
        reason = 'numpy core requested' if prefer == 'numpy' else str(problem)
        return Computer(numpy_computer(robot, payload), 'numpy', reason, layout, wrench_frame,
                        numpy_outputs(robot, payload))
    if problem is not None:
        raise KernelUnavailable(f'compiled kernel requested, but {problem}')
    kernel = Kernel(robot, payload, wrench_frame)
    reason = 'compiled kernel requested' if prefer == 'compiled' else 'compiled kernel built'
    return Computer(kernel.compute, 'compiled', reason, layout, wrench_frame, LiveOutputs(kernel),
                    kernel)


class FitStatus(IntEnum):
    """What the compiled fit's ``update`` returns."""

    WARMING = 0  # the window is not full: no estimate
    ESTIMATED = 1  # the estimates are in ``out``
    WEIGHTS_NEEDED = 2  # the normal equations are singular to rounding: weights by the SVD route


class CompiledCausalSavitzkyGolay:
    """
    :class:`~manip_kinematics.stream.estimation.CausalSavitzkyGolay` in C.

    The last ``window`` samples, the polynomial of ``order`` fitted by least squares, its
    derivatives at the newest stamp ``t_0`` (in ``u = 2 (t - t_0) / h + 1``: ``G Y = E^T``, ``G =
    V^T V``, weights ``(V Y)^T``, cached while the stamp offsets repeat). Same stamp rules: an
    equal stamp merges into the newest sample, an older one resets. When the normal equations are
    singular to rounding, the weights come from numpy's SVD route, as in the numpy estimator.

    ``update_into(t, x, out)`` writes ``(dx/dt, d2x/dt2)`` into ``out`` (``2 dof`` float64) and
    returns True once warm; ``update(t, x)`` returns them as fresh arrays, or None. Initialised
    once: ``__init__`` again is a ``TypeError`` (a fast path holds the window sized by the
    first).

    Example::

        >>> fit = CompiledCausalSavitzkyGolay(1, window=5, order=2)
        >>> [fit.update(0.01 * k, np.array([(0.01 * k) ** 2])) for k in range(5)][-1]
        (array([0.08]), array([2.]))
    """

    def __init__(self, dof: int, window: int = 15, order: int = 2) -> None:
        _refuse_second_init(self)
        CausalSavitzkyGolay(dof, window, order)  # the same argument checks and messages
        if _extension is None:
            raise KernelUnavailable(BUILD_PROBLEM)
        self.dof, self.window, self.order = int(dof), int(window), int(order)
        self._native = _extension.CausalFit(self.dof, self.window, self.order,
                                            statuses=tuple(FitStatus))
        self._update = self._native.update

    @property
    def native(self) -> Any:
        """Return the compiled ``CausalFit`` object (what ``StreamFastPath`` updates in place)."""
        return self._native

    @property
    def warm(self) -> bool:
        return int(self._native.count) >= self.window

    @property
    def count(self) -> int:
        return int(self._native.count)

    def reset(self) -> None:
        self._native.reset()

    def update_into(self, t: float, x: FloatArray, out: FloatArray) -> bool:
        """
        Add ``(t, x)``; True with the estimates in ``out`` once warm, else False.

        ``x``: C-contiguous float64 ``(dof,)``. ``ValueError`` when ``t`` or ``x`` is not finite.
        """
        status = self._update(t, x, out)
        if status is FitStatus.WEIGHTS_NEEDED:  # the SVD route, as the numpy estimator
            offsets = np.array(self._native.offsets())
            span = -float(offsets[0])
            weights = derivative_weights(offsets / span, self.order, span)
            self._native.set_weights(np.ascontiguousarray(weights))
            self._native.estimate(out)
        return bool(status)

    def update_finite(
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
