"""
Robot description: the immutable model of a serial chain, and its YAML loader.

The model uses URDF semantics. Joint ``i`` has a fixed placement ``origin`` (the joint frame in
the frame of link ``i-1`` at ``q = 0``) followed by its motion about or along ``axis`` (unit vector
in the joint frame). The frame of link ``i`` is the joint frame after that motion, with its origin
on the joint axis; link masses, centres of mass and inertias are given in it. The gripper frame is
fixed in the last link frame; its origin is the gripper centre M.

Each value is checked by :mod:`manip_kinematics.model.schema` (types, finite magnitudes within
limits, known keys), every problem collected with its key path into one :class:`DescriptionError`.

A joint may instead be placed by a standard Denavit-Hartenberg row ``{a, alpha, d, theta}``
(``T = Rz(theta + q) Tz(d + q) Tx(a) Rx(alpha)``, the paper's frames: z_{i-1} on the joint axis,
x_i the common perpendicular). The loader rewrites DH rows into URDF semantics; the link's centre
of mass and inertia are then read in the DH frame ``i`` and moved to the link frame. Nothing
downstream knows which form was used.

A joint's drive (:class:`JointDrive`: friction, armature, effort offset, and what the
JointState's ``effort`` of that joint means) is read from the description's ``drive:`` block
(every joint) and each joint's own ``drive:`` block (its overrides); docs/drives.md.

Units are SI (m, kg, kg m^2, rad), per REP 103; a prismatic joint's drive is in N, N s/m, kg
and m/s.
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
import difflib
import enum
from pathlib import Path
from typing import Any

from manip_kinematics.arrays import FloatArray
from manip_kinematics.errors import DescriptionError, Problem
from manip_kinematics.model.bounded_input import (
    DESCRIPTION_BYTES,
    InputError,
    load_yaml,
    quote,
    read_bounded,
)
from manip_kinematics.model.schema import (
    MAX_ABS_ANGLE,
    MAX_ABS_GRAVITY,
    MAX_ABS_INERTIA,
    MAX_ABS_LENGTH,
    MAX_MASS,
    Problems,
)
from manip_kinematics.model.transforms import dh_transform, rpy_matrix, transform
import numpy as np

STANDARD_GRAVITY: tuple[float, float, float] = (0.0, 0.0, -9.80665)
"""Default gravity in the base frame, m/s^2 (z up, REP 103)."""

INERTIA_TOLERANCE = 1e-12
"""Slack, in kg m^2, allowed in the positive semi-definite and triangle-inequality checks."""


SUGGESTIONS = 3
"""Names a "did you mean" offers at most (:func:`did_you_mean`)."""
SUGGESTION_CUTOFF = 0.6
"""Similarity ratio (``difflib.SequenceMatcher``) a known name needs to be suggested."""


def did_you_mean(name: str, known: Iterable[str]) -> str:
    """
    Return a "did you mean" hint for a misspelt ``name``: the closest of ``known``, or ``''``.

    The closest names by ``difflib.get_close_matches`` (at most :data:`SUGGESTIONS`, ratio at
    least :data:`SUGGESTION_CUTOFF`), best first, as ``' (did you mean 'a' or 'b'?)'``.

    >>> did_you_mean('wrist_3_lnk', ['wrist_3_link', 'wrist_2_link', 'base'])
    " (did you mean 'wrist_3_link' or 'wrist_2_link'?)"
    >>> did_you_mean('gripper', ['base', 'tool0'])
    ''
    """
    close = difflib.get_close_matches(name, list(known), n=SUGGESTIONS, cutoff=SUGGESTION_CUTOFF)
    if not close:
        return ''
    return f" (did you mean {' or '.join(repr(c) for c in close)}?)"


DEFAULT_COULOMB_SMOOTHING = 0.01
"""Speed (rad/s, or m/s) below which the Coulomb friction is smoothed: ``Fc tanh(qd / eps)``."""


class JointType(enum.Enum):
    """How a joint moves the next link: ``revolute`` rotates, ``prismatic`` translates."""

    REVOLUTE = 'revolute'
    PRISMATIC = 'prismatic'


def _frozen(value: Any, shape: tuple[int, ...]) -> FloatArray:
    """Return a read-only float64 copy: the model is immutable, its arrays do not change."""
    array = np.array(value, dtype=np.float64)
    if array.shape != shape:
        raise ValueError(f'expected shape {shape}, got {array.shape}')
    array.flags.writeable = False
    return array


@dataclass(frozen=True)
class RigidBody:
    """
    A rigid body's mass, centre of mass and inertia.

    Mass ``m`` (kg), centre of mass ``com`` (m) and inertia ``inertia`` (kg m^2, 3x3, about the
    centre of mass), both in the axes of the frame the body is fixed in.
    """

    mass: float
    com: FloatArray
    inertia: FloatArray

    def __post_init__(self) -> None:
        object.__setattr__(self, 'mass', float(self.mass))
        object.__setattr__(self, 'com', _frozen(self.com, (3,)))
        object.__setattr__(self, 'inertia', _frozen(self.inertia, (3, 3)))

    @staticmethod
    def massless() -> RigidBody:
        return RigidBody(0.0, np.zeros(3), np.zeros((3, 3)))


@dataclass(frozen=True)
class Link:
    """A link: its frame name and its rigid body, given in the link frame."""

    name: str
    body: RigidBody


class EffortMeaning(enum.Enum):
    """
    What a JointState's ``effort`` of a joint is (docs/drives.md has the drivers' table).

    ``torque``: the torque (N m) or force (N) the drive applies at the joint;
    ``current``: a motor current (A), ``tau = sign k_t G (i - i0)``;
    ``gravity_compensated``: the joint torque minus the model's gravity torque (zero at rest);
    ``none``: not a torque at all (mock hardware, an unfilled interface): ignored.
    """

    TORQUE = 'torque'
    CURRENT = 'current'
    GRAVITY_COMPENSATED = 'gravity_compensated'
    NONE = 'none'


@dataclass(frozen=True)
class JointDrive:
    """
    The drive of one joint, as the description gives it (the equations: method/drive.py).

    Revolute (prismatic) units: ``coulomb`` ``Fc`` N m (N), ``viscous`` ``Fv`` N m s/rad
    (N s/m), ``coulomb_smoothing`` ``eps`` rad/s (m/s), ``offset`` N m (N), ``armature`` (the
    rotor inertia reflected to the joint, ``G^2 I_rotor``) kg m^2 (kg). For
    ``effort_meaning`` current: ``torque_constant`` ``k_t`` (N m/A, motor side; ``None``: not
    known), ``gear_ratio`` ``G``, ``sign`` (+1 or -1) and ``current_offset`` ``i0`` (A).
    """

    coulomb: float = 0.0
    viscous: float = 0.0
    coulomb_smoothing: float = DEFAULT_COULOMB_SMOOTHING
    offset: float = 0.0
    armature: float = 0.0
    effort_meaning: EffortMeaning = EffortMeaning.TORQUE
    torque_constant: float | None = None
    gear_ratio: float = 1.0
    sign: float = 1.0
    current_offset: float = 0.0


@dataclass(frozen=True)
class Joint:
    """
    Joint ``i`` of the chain.

    ``origin`` is the 4x4 placement of the joint frame in the link ``i-1`` frame at ``q = 0``;
    ``axis`` is the unit joint axis in the joint frame; ``link`` is the link it moves;
    ``drive`` its drive (friction, armature, what its effort means).
    """

    name: str
    type: JointType  # noqa: A003 (the field is the URDF joint type, public API)
    origin: FloatArray
    axis: FloatArray
    link: Link
    drive: JointDrive = field(default_factory=JointDrive)

    def __post_init__(self) -> None:
        object.__setattr__(self, 'origin', _frozen(self.origin, (4, 4)))
        object.__setattr__(self, 'axis', _frozen(self.axis, (3,)))


@dataclass(frozen=True)
class Gripper:
    """The gripper frame: ``origin``, its 4x4 placement in the last link frame; its origin is M."""

    name: str
    origin: FloatArray

    def __post_init__(self) -> None:
        object.__setattr__(self, 'origin', _frozen(self.origin, (4, 4)))


@dataclass(frozen=True)
class Robot:
    """An immutable serial chain, base to gripper, with gravity in the base frame."""

    name: str
    base_frame: str
    gravity: FloatArray
    joints: tuple[Joint, ...]
    gripper: Gripper
    payload: RigidBody = field(default_factory=RigidBody.massless)

    def __post_init__(self) -> None:
        object.__setattr__(self, 'gravity', _frozen(self.gravity, (3,)))
        object.__setattr__(self, 'joints', tuple(self.joints))

    @property
    def dof(self) -> int:
        return len(self.joints)

    @property
    def joint_names(self) -> tuple[str, ...]:
        return tuple(j.name for j in self.joints)

    @property
    def link_names(self) -> tuple[str, ...]:
        return tuple(j.link.name for j in self.joints)


# --- inertia (transforms: manip_kinematics.model.transforms)
# -----------------------------------------


def inertia_matrix(
    ixx: float, iyy: float, izz: float, ixy: float = 0.0, ixz: float = 0.0, iyz: float = 0.0
) -> FloatArray:
    """Return the symmetric 3x3 inertia tensor from its six URDF terms."""
    return np.array([[ixx, ixy, ixz], [ixy, iyy, iyz], [ixz, iyz, izz]], dtype=float)


def inertia_problem(inertia: FloatArray, tolerance: float = INERTIA_TOLERANCE) -> str | None:
    """
    Why ``inertia`` is not a physical inertia tensor about a centre of mass, or None.

    A physical tensor is symmetric positive semi-definite and its principal moments satisfy the
    triangle inequality ``I1 + I2 >= I3`` for every ordering.
    """
    if not np.all(np.isfinite(inertia)):
        return 'not finite'
    if not np.allclose(inertia, inertia.T, rtol=0.0, atol=tolerance):
        return 'not symmetric'
    moments = np.linalg.eigvalsh(inertia)
    shown = np.array2string(moments, precision=6)
    if moments[0] < -tolerance:
        return f'not positive semi-definite (principal moments {shown})'
    if moments[0] + moments[1] < moments[2] - tolerance:
        return f'principal moments break the triangle inequality ({shown})'
    return None


def combine_bodies(a: RigidBody, b: RigidBody) -> RigidBody:
    """
    Combine two bodies fixed in the same frame into one.

    Masses add, the centre of mass is the weighted mean, and each inertia moves to the common
    centre by the parallel-axis theorem ``I = I_S + m (|d|^2 E - d d^T)``.
    """
    mass = a.mass + b.mass
    if mass == 0.0:
        return RigidBody.massless()
    com = (a.mass * a.com + b.mass * b.com) / mass
    inertia = np.zeros((3, 3))
    for body in (a, b):
        d = body.com - com
        inertia += body.inertia + body.mass * (d @ d * np.eye(3) - np.outer(d, d))
    return RigidBody(mass, com, inertia)


# --- loading ----------------------------------------------------------------------------------


_DESCRIPTION_KEYS = ('name', 'base_frame', 'gravity', 'joints', 'gripper', 'payload', 'drive')
_JOINT_KEYS = ('name', 'type', 'origin', 'dh', 'axis', 'link', 'drive')
#: The keys of a ``drive:`` block, with (revolute unit, prismatic unit, smallest value); ``None``
#: as the smallest value: any sign.
DRIVE_KEYS: dict[str, tuple[str, str, float | None]] = {
    'coulomb': ('N m', 'N', 0.0),
    'viscous': ('N m s/rad', 'N s/m', 0.0),
    'coulomb_smoothing': ('rad/s', 'm/s', 0.0),
    'offset': ('N m', 'N', None),
    'armature': ('kg m^2', 'kg', 0.0),
    'torque_constant': ('N m/A', 'N m/A', 0.0),
    'gear_ratio': ('', '', 0.0),
    'current_offset': ('A', 'A', None),
}
_DRIVE_KEYS = (*DRIVE_KEYS, 'effort_meaning', 'sign')
MAX_ABS_DRIVE = 1e6
"""Largest |value| of a drive term (N m, N m s/rad, kg m^2, A, ...)."""
_LINK_KEYS = ('name', 'mass', 'com', 'inertia')
_BODY_KEYS = ('mass', 'com', 'inertia')
_ORIGIN_KEYS = ('xyz', 'rpy')
_DH_KEYS = ('a', 'alpha', 'd', 'theta')
_DH_LIMITS = {
    'a': (MAX_ABS_LENGTH, 'm'),
    'alpha': (MAX_ABS_ANGLE, 'rad'),
    'd': (MAX_ABS_LENGTH, 'm'),
    'theta': (MAX_ABS_ANGLE, 'rad'),
}
_INERTIA_KEYS = ('ixx', 'iyy', 'izz', 'ixy', 'ixz', 'iyz')


def _origin(problems: Problems, value: Any, path: str) -> FloatArray:
    if value is None:
        return np.eye(4)
    origin = problems.mapping(value, path, _ORIGIN_KEYS)
    if origin is None:
        return np.eye(4)
    xyz = problems.vector(
        origin.get('xyz', [0.0, 0.0, 0.0]), f'{path}.xyz', limit=MAX_ABS_LENGTH, unit='m'
    )
    rpy = problems.vector(
        origin.get('rpy', [0.0, 0.0, 0.0]), f'{path}.rpy', limit=MAX_ABS_ANGLE, unit='rad'
    )
    if xyz is None or rpy is None:
        return np.eye(4)
    return transform(rpy_matrix(rpy), xyz)


def parse_body(
    value: Any, path: str, keys: Sequence[str] = _BODY_KEYS, problems: Problems | None = None
) -> RigidBody:
    """
    Read ``{mass, com, inertia: {ixx, ...}}``; missing terms are 0, as in URDF.

    Without ``problems`` it raises :class:`DescriptionError` listing every bad key.
    """
    own = problems is None
    problems = problems or Problems()
    body = problems.mapping(value, path, keys)
    result = RigidBody.massless()
    if body is not None:
        mass = problems.number(body.get('mass', 0.0), f'{path}.mass', limit=MAX_MASS, unit='kg')
        if mass is not None and mass < 0.0:
            problems.add(f'{path}.mass', f'negative mass {mass}')
        com = problems.vector(
            body.get('com', [0.0, 0.0, 0.0]), f'{path}.com', limit=MAX_ABS_LENGTH, unit='m'
        )
        terms = problems.mapping(body.get('inertia', {}), f'{path}.inertia', _INERTIA_KEYS)
        inertia = None
        if terms is not None:
            values = {
                k: problems.number(
                    terms.get(k, 0.0), f'{path}.inertia.{k}', limit=MAX_ABS_INERTIA, unit='kg m^2'
                )
                for k in _INERTIA_KEYS
            }
            if all(v is not None for v in values.values()):
                inertia = inertia_matrix(**values)  # type: ignore[arg-type]
                reason = inertia_problem(inertia)
                if reason is not None:
                    problems.add(f'{path}.inertia', reason)
        if mass is not None and com is not None and inertia is not None:
            result = RigidBody(max(mass, 0.0), com, inertia)
    if own and problems.items:
        raise DescriptionError(problems.found(), omitted=problems.more)
    return result


def _drive_values(
    problems: Problems, value: Any, path: str, prismatic: bool | None
) -> dict[str, Any]:
    """
    Read one ``drive:`` block into :class:`JointDrive` keyword arguments (given keys only).

    ``prismatic``: the joint's kind, for the units in the messages (``None``: the robot's block,
    for every joint).
    """
    block = problems.mapping(value, path, _DRIVE_KEYS)
    if block is None:
        return {}
    out: dict[str, Any] = {}
    for key, (revolute_unit, prismatic_unit, smallest) in DRIVE_KEYS.items():
        if key not in block:
            continue
        unit = (prismatic_unit if prismatic else revolute_unit) if prismatic is not None else (
            revolute_unit if revolute_unit == prismatic_unit
            else f'{revolute_unit} (revolute) or {prismatic_unit} (prismatic)')
        number = problems.number(block[key], f'{path}.{key}', MAX_ABS_DRIVE, unit)
        if number is None:
            continue
        if smallest is not None and number < smallest:
            joint = {None: 'every', True: 'a prismatic', False: 'a revolute'}[prismatic]
            problems.add(f'{path}.{key}', f'{number:g} is negative ({key} of {joint} joint, '
                         f'in {unit})' if unit else f'{number:g} is negative')
            continue
        if key in ('coulomb_smoothing', 'torque_constant', 'gear_ratio') and number == 0.0:
            problems.add(f'{path}.{key}', f'must be > 0 {unit}'.rstrip())
            continue
        out[key] = number
    if 'sign' in block:
        sign = block['sign']
        if isinstance(sign, bool) or sign not in (1, -1):
            problems.add(f'{path}.sign', f'expected 1 or -1, got {quote(sign)}')
        else:
            out['sign'] = float(sign)
    if 'effort_meaning' in block:
        try:
            out['effort_meaning'] = EffortMeaning(block['effort_meaning'])
        except ValueError:
            problems.add(f'{path}.effort_meaning', f"unknown {quote(block['effort_meaning'])} "
                         f"(expected one of: {', '.join(m.value for m in EffortMeaning)})")
    return out


def _joint_drive(
    problems: Problems, robot_values: dict[str, Any], joint_block: Any, path: str,
    prismatic: bool,
) -> JointDrive:
    """Return the drive of joint ``path``: the robot's ``drive:`` values, then the joint's."""
    values = dict(robot_values)
    if joint_block is not None:
        values.update(_drive_values(problems, joint_block, f'{path}.drive', prismatic))
    drive = JointDrive(**values)
    if drive.effort_meaning is EffortMeaning.CURRENT and drive.torque_constant is None:
        problems.add(f'{path}.drive.torque_constant', 'effort_meaning current needs the motor '
                     'torque constant (N m/A) and gear_ratio (in drive: or the joint drive:); '
                     'identify_dynamics estimates k_t G')
    return drive


def robot_from_dict(data: Any, source: str = '<description>') -> Robot:
    """
    Build and validate a :class:`Robot` from the YAML mapping.

    Every problem is reported at once in one :class:`DescriptionError`, each with its key path.
    """
    problems = Problems()
    top = problems.mapping(data, 'description', _DESCRIPTION_KEYS)
    if top is None:
        raise DescriptionError(problems.found(), source, problems.more)
    name = problems.name(top.get('name'), 'name')
    base_frame = problems.name(top.get('base_frame', 'base'), 'base_frame')
    gravity = problems.vector(
        top.get('gravity', list(STANDARD_GRAVITY)), 'gravity', limit=MAX_ABS_GRAVITY, unit='m/s^2'
    )

    raw_joints = top.get('joints')
    if not isinstance(raw_joints, list) or not raw_joints:
        problems.add('joints', f'expected a non-empty list of joints, got {quote(raw_joints)}')
        raw_joints = []

    robot_drive = (_drive_values(problems, top['drive'], 'drive', None)
                   if top.get('drive') is not None else {})
    joints: list[Joint] = []
    pending = np.eye(4)  # DH: Tx(a) Rx(alpha) of the previous row, carried to the next placement
    for i, raw in enumerate(raw_joints):
        path = f'joints[{i}]'
        joint = problems.mapping(raw, path, _JOINT_KEYS)
        if joint is None:
            continue
        jname = problems.name(joint.get('name'), f'{path}.name')
        jtype_text = joint.get('type')
        try:
            jtype = JointType(jtype_text)
        except ValueError:
            problems.add(
                f'{path}.type',
                f'unknown joint type {quote(jtype_text)} (expected revolute or prismatic)',
            )
            jtype = JointType.REVOLUTE

        trailing = np.eye(4)
        if 'dh' in joint:
            if 'origin' in joint or 'axis' in joint:
                problems.add(path, 'give either dh or origin/axis, not both')
            dh = problems.mapping(joint['dh'], f'{path}.dh', _DH_KEYS)
            values = {
                k: problems.number((dh or {}).get(k, 0.0), f'{path}.dh.{k}', *_DH_LIMITS[k])
                for k in _DH_KEYS
            }
            a, alpha, d, theta = (values[k] or 0.0 for k in _DH_KEYS)
            origin = pending @ dh_transform(0.0, 0.0, d, theta)
            axis = np.array([0.0, 0.0, 1.0])
            trailing = dh_transform(a, alpha, 0.0, 0.0)
        else:
            origin = pending @ _origin(problems, joint.get('origin'), f'{path}.origin')
            raw_axis = problems.vector(joint.get('axis', [1.0, 0.0, 0.0]), f'{path}.axis')
            axis = np.array([1.0, 0.0, 0.0])
            if raw_axis is not None:
                scale = float(np.abs(raw_axis).max())  # first, so that no square overflows
                if (
                    scale * float(np.linalg.norm(raw_axis / scale if scale > 0.0 else raw_axis))
                    < 1e-12
                ):
                    problems.add(f'{path}.axis', 'zero axis')
                else:
                    axis = (raw_axis / scale) / float(np.linalg.norm(raw_axis / scale))

        raw_link = joint.get('link')
        lpath = f'{path}.link'
        link_map = problems.mapping(raw_link, lpath, _LINK_KEYS)
        lname = problems.name((link_map or {}).get('name'), f'{lpath}.name')
        link_data = {k: v for k, v in (link_map or {}).items() if k != 'name'}
        body = parse_body(link_data, lpath, problems=problems)
        if not np.array_equal(trailing, np.eye(4)):
            # Link data are given in the DH frame i = link frame * Tx(a) Rx(alpha).
            rot = trailing[:3, :3]
            body = RigidBody(
                body.mass, rot @ body.com + trailing[:3, 3], rot @ body.inertia @ rot.T
            )
        drive = _joint_drive(problems, robot_drive, joint.get('drive'), path,
                             jtype is JointType.PRISMATIC)
        joints.append(Joint(jname, jtype, origin, axis, Link(lname, body), drive))
        pending = trailing

    raw_gripper = top.get('gripper', {'name': 'gripper'})
    gripper_map = problems.mapping(raw_gripper, 'gripper', ('name', 'origin'))
    gripper_name = problems.name((gripper_map or {}).get('name', 'gripper'), 'gripper.name')
    gripper_origin = pending @ _origin(
        problems, (gripper_map or {}).get('origin'), 'gripper.origin'
    )

    payload = RigidBody.massless()
    if top.get('payload') is not None:
        payload = parse_body(top['payload'], 'payload', problems=problems)

    seen: dict[str, str] = {}
    frames = [('base_frame', base_frame), ('gripper.name', gripper_name)]
    for i, j in enumerate(joints):
        frames.append((f'joints[{i}].link.name', j.link.name))
    first_joint: dict[str, int] = {}
    for i, j in enumerate(joints):
        if first_joint.setdefault(j.name, i) != i:
            problems.add(f'joints[{i}].name', f'duplicate joint name {quote(j.name)}')
    at_last_link = np.allclose(gripper_origin, np.eye(4), rtol=0.0, atol=1e-15)
    if joints and gripper_name == joints[-1].link.name and at_last_link:
        # the gripper frame is the last link frame itself
        frames.remove(('gripper.name', gripper_name))
    for path, frame in frames:
        if frame in seen:
            problems.add(path, f'duplicate frame name {quote(frame)} (also {seen[frame]})')
        else:
            seen[frame] = path

    if problems.items:
        raise DescriptionError(problems.found(), source, problems.more)
    assert gravity is not None
    gripper = Gripper(gripper_name, gripper_origin)
    return Robot(name, base_frame, gravity, tuple(joints), gripper, payload)


def bundled_config_dir() -> Path:
    """Return the installed ``share/manip_kinematics/config``, else the source's ``config/``."""
    candidates: list[Path] = []
    try:
        from ament_index_python.packages import get_package_share_directory

        candidates.append(Path(get_package_share_directory('manip_kinematics')) / 'config')
    except Exception:  # not installed in an ament prefix (source checkout, pip install)
        pass
    import sys

    candidates.append(Path(sys.prefix) / 'share' / 'manip_kinematics' / 'config')
    candidates.append(Path(__file__).resolve().parents[2] / 'config')
    for candidate in candidates:
        if (candidate / 'robots').is_dir():
            return candidate
    return candidates[-1]


def bundled_descriptions() -> dict[str, Path]:
    """Names of the bundled descriptions, mapped to their files."""
    robots = bundled_config_dir() / 'robots'
    return {p.stem: p for p in sorted(robots.glob('*.yaml'))}


def load_description(name_or_path: str) -> Robot:
    """
    Load a description from a YAML file path, or by the name of a bundled one.

    The file is read as bytes (UTF-8, or UTF-16/32 with a byte order mark, as YAML allows) and
    parsed by :func:`~manip_kinematics.model.bounded_input.load_yaml` within its size and node
    limits.

    >>> load_description("angular_3dof").joint_names
    ('phi', 'theta1', 'theta2')
    """
    bundled = bundled_descriptions()
    path = bundled.get(name_or_path, Path(name_or_path).expanduser())
    if not path.is_file():
        missing = Problem(
            'description', f'no file {str(path)!r} and no bundled description of that name '
            f"(bundled: {', '.join(bundled) or 'none found'})"
            + did_you_mean(name_or_path, bundled)
        )
        raise DescriptionError([missing], name_or_path, located=False)
    try:
        data = read_bounded(path, DESCRIPTION_BYTES, 'description file')
    except InputError as exc:  # the message names the file
        raise DescriptionError([str(exc)], str(path), located=False) from None
    try:
        tree = load_yaml(data, '')
    except InputError as exc:
        raise DescriptionError([str(exc)], str(path)) from None
    return robot_from_dict(tree, str(path))


def load_description_text(text: str | bytes, source: str = '<string>') -> Robot:
    """
    Load a description from YAML text.

    Plain data only, within the limits of :func:`~manip_kinematics.model.bounded_input.load_yaml`
    and
    :data:`~manip_kinematics.model.bounded_input.DESCRIPTION_BYTES`.
    """
    try:
        if len(text) > DESCRIPTION_BYTES.value():
            raise InputError(DESCRIPTION_BYTES.refusal('description text', len(text)))
        data = load_yaml(text, '')
    except InputError as exc:
        raise DescriptionError([str(exc)], source) from None
    return robot_from_dict(data, source)
