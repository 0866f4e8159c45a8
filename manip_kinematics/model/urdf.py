"""
URDF robot descriptions mapped onto the same :class:`Robot` the YAML loader produces.

``base_link`` and ``tip_link`` select the serial chain: the path of joints from ``base_link`` down
to ``tip_link``. Its moving joints become the model's joints, in order from the base:

- ``revolute`` and ``continuous`` become revolute, ``prismatic`` stays prismatic;
- ``fixed`` joints are merged. For consecutive placements ``T_a, T_b`` the next moving joint's
  origin is ``T_a T_b T_joint``; a child body rigidly fixed in its parent at ``T = [R, p]`` moves
  into the parent frame as ``com' = R com + p``, ``I' = R I R^T`` and is combined by the
  parallel-axis theorem (:func:`~manip_kinematics.model.description.combine_bodies`);
- the tip link's frame, times the fixed ``tip_offset``, is the gripper frame (origin M). It is
  named after the tip link only when the offset is zero (it is then that link's frame); with an
  offset it is a frame of its own, ``gripper_frame`` or by default ``<tip_link>_gripper``, and a
  name that another link of the URDF has is refused;
- links hanging off the chain on fixed joints move with their parent and are lumped into it;
  links hanging off the chain on moving joints (fingers) follow ``off_chain_links``: ``error``
  (default, names them), ``ignore`` (drop them and their subtree) or ``lump`` (fix them rigidly
  at ``q = 0`` of those joints);
- everything at or above ``base_link``, and off-chain branches of the links fixed to it, is
  ground and plays no part;
- ``floating`` and ``planar`` joints, and ``mimic`` joints (coupled joints the model cannot
  hold), are refused on the chain with an error that names them.

A link's ``<inertial>`` gives ``com = origin.xyz`` and the inertia in link axes
``I_link = R(origin.rpy) I R(origin.rpy)^T``. A used link without ``<inertial>`` is massless;
one :class:`UrdfWarning` (``warnings.warn``) per conversion names all such links; the node logs
it through its logger (``ros/robot_source.py``), ``urdf_to_yaml`` prints it on stderr. A
``base_link`` or ``tip_link`` that is no link gets a "did you mean" (or, for a joint's name, that
joint's child link). A moving joint's ``<dynamics friction="Fc" damping="Fv"/>`` is its drive's
Coulomb and viscous friction (N m and N m s/rad; N and N s/m for a prismatic joint; a negative
value is refused, naming the joint); the rest of a drive (armature, offset, effort meaning) comes
from a YAML description (docs/drives.md). ``<visual>``, ``<collision>``, ``<limit>``,
transmissions and plugins are ignored.

The XML is untrusted: :mod:`manip_kinematics.model.urdf_tree` parses it with expat, refuses any
DOCTYPE (and so any entity declaration or external reference) before it is read, and fetches
nothing. The ``urdf_to_yaml`` command is :mod:`manip_kinematics.tools.urdf_to_yaml`.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
import math
from pathlib import Path
from typing import Any
import warnings

from manip_kinematics.arrays import FloatArray
from manip_kinematics.errors import DescriptionError, MAX_PROBLEMS, Problem
from manip_kinematics.model.bounded_input import InputError, quote, read_bounded, URDF_BYTES
from manip_kinematics.model.description import (
    combine_bodies,
    did_you_mean,
    DRIVE_KEYS,
    inertia_problem,
    INERTIA_TOLERANCE,
    JointDrive,
    JointType,
    RigidBody,
    Robot,
    robot_from_dict,
    STANDARD_GRAVITY,
)
from manip_kinematics.model.schema import MAX_ABS_ANGLE, MAX_ABS_INERTIA, MAX_ABS_LENGTH, MAX_MASS
from manip_kinematics.model.transforms import rpy_matrix, transform
from manip_kinematics.model.urdf_tree import parse_xml, read_tree, UrdfJoint, UrdfTree
import numpy as np

OFF_CHAIN_POLICIES = ('error', 'ignore', 'lump')
"""How links hanging off the chain on moving joints are treated."""

GRIPPER_SUFFIX = '_gripper'
"""Appended to the tip link's name for the default name of the gripper frame when a tip offset
moves it off the tip link frame (which keeps the tip link's name)."""

_MOVING_TYPES = {
    'revolute': JointType.REVOLUTE,
    'continuous': JointType.REVOLUTE,
    'prismatic': JointType.PRISMATIC,
}


class UrdfWarning(UserWarning):
    """A URDF is usable but incomplete (links without ``<inertial>``, taken as massless)."""


# --- the serial chain ---------------------------------------------------------------------------


def _chain_path(tree: UrdfTree, base_link: str, tip_link: str, source: str) -> list[UrdfJoint]:
    """Return the joints from ``base_link`` down to ``tip_link``, base first."""
    selected = (('base_link', base_link), ('tip_link', tip_link))
    unknown = [
        Problem('', f'{role} {name!r} is not a link of the URDF' + _link_hint(tree, name))
        for role, name in selected
        if name not in tree.links
    ]
    if unknown:
        raise DescriptionError(unknown, source)
    if base_link == tip_link:
        problem = Problem('', f'tip_link {tip_link!r} is the base_link; the chain has no joint')
        raise DescriptionError([problem], source)
    path: list[UrdfJoint] = []
    link, seen = tip_link, {tip_link}
    while link != base_link:
        joint = tree.parent_joint.get(link)
        if joint is None or joint.parent in seen:
            swapped = _is_below(tree, base_link, tip_link)
            hint = ' (base_link is downstream of tip_link; swap them)' if swapped else ''
            problem = Problem(
                '', f'tip_link {tip_link!r} is not downstream of base_link {base_link!r}{hint}'
            )
            raise DescriptionError([problem], source)
        path.append(joint)
        link = joint.parent
        seen.add(link)
    return path[::-1]


def _link_hint(tree: UrdfTree, name: str) -> str:
    """
    Return what ``name``, not a link of ``tree``, may have meant.

    The joint of that name's child link, or the closest link names (:func:`did_you_mean`).
    """
    joint = tree.joints.get(name)
    if joint is not None:
        return f' but a joint; its child link is {joint.child!r}'
    return did_you_mean(name, tree.links)


def _is_below(tree: UrdfTree, lower: str, upper: str) -> bool:
    """Whether ``lower`` is downstream of ``upper``."""
    link, seen = lower, set()
    while link in tree.parent_joint and link not in seen:
        seen.add(link)
        link = tree.parent_joint[link].parent
        if link == upper:
            return True
    return False


@dataclass
class _Group:
    """Links moving rigidly with one moving link: their combined body in that link's frame."""

    links: list[str] = field(default_factory=list)
    bodies: list[RigidBody] = field(default_factory=list)  # each in the group frame
    next_parent: FloatArray | None = None  # the next chain joint's parent link frame, here
    tip: FloatArray | None = None  # the tip link's frame in this link's frame


def _gather(
    tree: UrdfTree, link: str, placement: FloatArray, on_path: set[str], policy: str,
    group: _Group, off_chain: list[Problem], tip_link: str,
) -> None:
    """
    Lump ``link`` and everything rigidly fixed to it into ``group``, depth-first.

    ``link`` is at ``placement`` in the group frame; the walk stops at the next chain joint.
    Iterative (an explicit stack, in the order of a recursive walk), so a long run of fixed
    joints costs no recursion.
    """
    stack: list[tuple[str, FloatArray] | UrdfJoint] = [(link, placement)]
    where_of: dict[str, FloatArray] = {}
    while stack:
        task = stack.pop()
        if isinstance(task, UrdfJoint):  # a child joint that is not lumped
            joint = task
            if joint.name in on_path:
                group.next_parent = where_of[joint.parent]
            else:
                off_chain.append(Problem(
                    '', f'link {joint.child!r} hangs off the chain on moving joint '
                    f"{joint.name!r} ({joint.type}); set off_chain_links to 'ignore' (drop it) "
                    "or 'lump' (fix it rigidly at q = 0)"
                ))
            continue
        link, placement = task
        where_of[link] = placement
        group.links.append(link)
        own = tree.links[link].body
        if own is not None:
            rot, shift = placement[:3, :3], placement[:3, 3]
            group.bodies.append(
                RigidBody(own.mass, rot @ own.com + shift, rot @ own.inertia @ rot.T)
            )
        if link == tip_link:
            group.tip = placement
        for joint in reversed(tree.child_joints.get(link, [])):
            if joint.name in on_path and joint.type != 'fixed':
                stack.append(joint)
            elif joint.name in on_path or joint.type == 'fixed' or policy == 'lump':
                stack.append((joint.child, placement @ joint.origin))
            elif policy == 'error':
                stack.append(joint)


def _combined(bodies: Sequence[RigidBody]) -> RigidBody:
    total = RigidBody.massless()
    for body in bodies:
        total = combine_bodies(total, body)
    return total


def _link_problems(tree: UrdfTree, used: Sequence[str]) -> list[Problem]:
    problems = []
    for name in used:
        body = tree.links[name].body
        if body is None:
            continue
        owner = f'link {name!r}'
        if body.mass < 0.0:
            problems.append(Problem(owner, f'<inertial> mass is negative ({body.mass})'))
        elif body.mass > MAX_MASS:
            problems.append(Problem(
                owner, f'<inertial> mass {body.mass:g} is absurd: the limit is {MAX_MASS:g} kg'
            ))
        largest = np.abs(body.inertia).max()
        if largest > MAX_ABS_INERTIA:
            problems.append(Problem(
                owner, f'<inertial> inertia {largest:g} is absurd: the limit is |term| <= '
                f'{MAX_ABS_INERTIA:g} kg m^2'
            ))
            continue
        reason = inertia_problem(body.inertia, INERTIA_TOLERANCE)
        if reason is not None:
            problems.append(Problem(owner, f'<inertial> inertia {reason}'))
    return problems


def _six(value: Sequence[float], what: str, source: str) -> FloatArray:
    try:
        values = np.array([float(v) for v in value], dtype=float)
    except (TypeError, ValueError, OverflowError):
        problem = Problem(what, f'expected 6 numbers (x y z roll pitch yaw), got {quote(value)}')
        raise DescriptionError([problem], source) from None
    if values.shape != (6,) or not np.all(np.isfinite(values)):
        problem = Problem(
            what, f'expected 6 finite numbers (x y z roll pitch yaw), got {quote(list(value))}'
        )
        raise DescriptionError([problem], source)
    if np.abs(values[:3]).max() > MAX_ABS_LENGTH or np.abs(values[3:]).max() > MAX_ABS_ANGLE:
        problem = Problem(
            what, f'{quote(values.tolist())} is absurd: the limits are |x|, |y|, |z| <= '
            f'{MAX_ABS_LENGTH:g} m and |roll|, |pitch|, |yaw| <= {MAX_ABS_ANGLE:g} rad'
        )
        raise DescriptionError([problem], source)
    return values


def _joint_dynamics(xml_text: str | bytes, names: Sequence[str]) -> tuple[
        dict[str, dict[str, float]], list[Problem]]:
    """
    Return the ``<dynamics friction damping>`` of the joints ``names`` as ``drive:`` values.

    ``{'coulomb': friction, 'viscous': damping}`` for each joint that has either; the problems
    of values that are not finite non-negative numbers, each naming its joint.
    """
    wanted = set(names)
    found: dict[str, dict[str, float]] = {}
    problems: list[Problem] = []
    for element in parse_xml(xml_text).findall('joint'):
        name = element.attrib.get('name', '')
        dynamics = element.find('dynamics')
        if name not in wanted or dynamics is None:
            continue
        values = {}
        for attribute, key in (('friction', 'coulomb'), ('damping', 'viscous')):
            text = dynamics.attrib.get(attribute)
            if text is None:
                continue
            try:
                number = float(text)
            except ValueError:
                number = math.nan
            if not math.isfinite(number) or number < 0.0:
                problems.append(Problem(
                    f'joint {name!r}', f'<dynamics {attribute}={text!r}>: expected a finite '
                    'number >= 0 (N m or N m s/rad; N or N s/m on a prismatic joint)'))
            else:
                values[key] = number
        if values:
            found[name] = values
    return found, problems


def robot_from_urdf(
    xml_text: str | bytes,
    base_link: str,
    tip_link: str,
    tip_offset: Sequence[float] = (0, 0, 0, 0, 0, 0),
    off_chain_links: str = 'error',
    source: str = '<urdf>',
    gravity: Sequence[float] = STANDARD_GRAVITY,
    gripper_frame: str = '',
) -> Robot:
    """
    Return the serial chain ``base_link`` -> ``tip_link`` of a URDF as a validated Robot.

    Joint ``i``'s origin is ``T_f1 ... T_fk T_i``: the fixed placements met on the path since the
    previous moving link, then its own ``<origin>``. The gripper origin is
    ``T_f1 ... T_fk T_offset`` (tip link frame in the last moving link frame, times
    ``tip_offset = (x, y, z, roll, pitch, yaw)``). The gripper frame is named
    :func:`gripper_frame_name`: the tip link's name when the offset is zero, else
    ``gripper_frame`` (default ``<tip_link>_gripper``), never another link's name.
    ``gravity`` is in ``base_link`` axes. The result goes through the YAML validator
    (``robot_from_dict(robot_to_dict(...))``), so it is exactly what the emitted YAML loads to.

    >>> urdf = '''<robot name="r"><link name="a"/><link name="b"><inertial><mass value="1"/>
    ... <inertia ixx="1" iyy="1" izz="1" ixy="0" ixz="0" iyz="0"/></inertial></link>
    ... <joint name="j" type="continuous"><parent link="a"/><child link="b"/></joint></robot>'''
    >>> robot_from_urdf(urdf, "a", "b").joints[0].axis
    array([1., 0., 0.])
    """
    if off_chain_links not in OFF_CHAIN_POLICIES:
        problem = Problem(
            'off_chain_links',
            f"expected one of {', '.join(OFF_CHAIN_POLICIES)}, got {quote(off_chain_links)}",
        )
        raise DescriptionError([problem], source)
    offset_values = _six(tip_offset, 'tip_offset', source)
    offset = transform(rpy_matrix(offset_values[3:]), offset_values[:3])
    tree = read_tree(xml_text, source)
    path = _chain_path(tree, base_link, tip_link, source)

    refused = []
    for joint in path:
        owner = f'joint {joint.name!r}'
        if joint.type in ('floating', 'planar'):
            refused.append(
                Problem(owner, f'{joint.type} joints cannot be part of the serial chain')
            )
        elif joint.mimic:
            refused.append(Problem(
                owner, f'mimics {joint.mimic!r}; coupled (mimic) joints are not supported in '
                'the chain (choose a tip_link above it)'
            ))
    moving = [j for j in path if j.type in _MOVING_TYPES]
    if not moving and not refused:
        refused.append(Problem(
            '', f'no moving joint between base_link {base_link!r} and tip_link {tip_link!r}'
        ))
    if refused:
        raise DescriptionError(refused, source)

    # Ground: fixed placements from base_link to the first moving joint.
    pending = np.eye(4)
    for joint in path[: path.index(moving[0])]:
        pending = pending @ joint.origin
    on_path = {j.name for j in path}
    off_chain: list[Problem] = []
    groups = []
    for joint in moving:
        group = _Group()
        _gather(
            tree, joint.child, np.eye(4), on_path, off_chain_links, group, off_chain, tip_link
        )
        groups.append(group)
    if off_chain:
        raise DescriptionError(off_chain, source)
    used = [name for group in groups for name in group.links]
    problems = _link_problems(tree, used)
    if problems:
        raise DescriptionError(problems, source)
    massless = [name for name in used if tree.links[name].body is None]

    dynamics, problems = _joint_dynamics(xml_text, [j.name for j in moving])
    if problems:
        raise DescriptionError(problems, source)
    joints = []
    for k, (joint, group) in enumerate(zip(moving, groups)):
        origin = pending @ joint.origin
        joints.append(
            {
                'name': joint.name,
                'type': _MOVING_TYPES[joint.type].value,
                'origin': _origin_dict(origin),
                'axis': [float(v) for v in joint.axis],
                'link': {'name': joint.child, **_body_dict(_combined(group.bodies))},
                **({'drive': dynamics[joint.name]} if joint.name in dynamics else {}),
            }
        )
        if k + 1 < len(groups):
            assert group.next_parent is not None
            pending = group.next_parent
    tip = groups[-1].tip
    assert tip is not None
    gripper_origin = tip @ offset
    gripper_name = gripper_frame_name(tree.links, tip_link, list(offset_values), gripper_frame,
                                      source)
    if massless:
        listed = ', '.join(massless[:MAX_PROBLEMS])
        more = f' and {len(massless) - MAX_PROBLEMS} more' if len(massless) > MAX_PROBLEMS else ''
        warnings.warn(
            UrdfWarning(f'{source}: links without <inertial>, taken as massless: {listed}{more}'),
            stacklevel=2,
        )
    data = {
        'name': tree.name,
        'base_frame': base_link,
        'gravity': [float(v) for v in gravity],
        'joints': joints,
        'gripper': {'name': gripper_name, 'origin': _origin_dict(gripper_origin)},
        'payload': _body_dict(RigidBody.massless()),
    }
    return robot_from_dict(data, source)


def gripper_frame_name(
    links: Sequence[str] | Mapping[str, Any], tip_link: str, tip_offset: Sequence[float],
    gripper_frame: str = '', source: str = '<urdf>',
) -> str:
    """
    Return the name of the gripper frame.

    It is ``tip_link`` when ``tip_offset`` is zero (the gripper frame is then the tip link's
    frame, which robot_state_publisher publishes), and otherwise ``gripper_frame``, by default
    ``tip_link + GRIPPER_SUFFIX``. Raises :class:`DescriptionError` when that name is a link of
    the URDF (``links``) other than a zero-offset tip link, since the node would then label the
    gripper with a frame that is somewhere else in the TF tree.
    """
    if not isinstance(gripper_frame, str):
        problem = Problem('gripper_frame', f'expected a string, got {gripper_frame!r}')
        raise DescriptionError([problem], source)
    zero = all(float(v) == 0.0 for v in tip_offset)
    name = gripper_frame or (tip_link if zero else tip_link + GRIPPER_SUFFIX)
    if name in links and not (zero and name == tip_link):
        if name == tip_link:
            offset = [float(v) for v in tip_offset]
            why = f"it is the tip link's frame, but tip_offset {offset} moves the gripper off it"
        else:
            why = 'robot_state_publisher publishes that frame, elsewhere in the tree'
        problem = Problem(
            'gripper_frame', f'{name!r} is a link of the URDF: {why}. Set gripper_frame to a '
            'name no link has (the node publishes the gripper outputs in that frame; publish '
            'its transform from the tip link, e.g. with tf2_ros static_transform_publisher)'
        )
        raise DescriptionError([problem], source)
    return name


def read_urdf_file(path: str | Path) -> bytes:
    """
    Return the bytes of a URDF file, at most ``URDF_BYTES`` (``model.bounded_input``).

    Bytes, not text: expat then reads the encoding the XML declaration names (UTF-8, UTF-16,
    Latin-1...), the one way every URDF source is parsed.
    """
    try:
        return read_bounded(path, URDF_BYTES, 'urdf file')
    except InputError as exc:  # the message names the file
        raise DescriptionError([str(exc)], str(path), located=False) from None


def robot_from_urdf_file(path: str | Path, base_link: str, tip_link: str, **kw: Any) -> Robot:
    """:func:`robot_from_urdf` on a file (:func:`read_urdf_file`)."""
    kw.setdefault('source', str(path))
    return robot_from_urdf(read_urdf_file(path), base_link, tip_link, **kw)


# --- the canonical YAML form --------------------------------------------------------------------


def rotation_rpy(rotation: FloatArray) -> FloatArray:
    """
    Return roll, pitch, yaw with ``rpy_matrix(rpy) == rotation``.

    ``yaw = atan2(R10, R00)``, then from ``M = Rz(yaw)^T R = Ry(pitch) Rx(roll)``:
    ``roll = atan2(-M12, M11)``, ``pitch = atan2(-M20, M00)``. Stable at pitch = +-pi/2 (any yaw
    then fits; roll follows it).
    """
    yaw = math.atan2(rotation[1, 0], rotation[0, 0])
    cy, sy = math.cos(yaw), math.sin(yaw)
    m00 = cy * rotation[0, 0] + sy * rotation[1, 0]
    m11 = -sy * rotation[0, 1] + cy * rotation[1, 1]
    m12 = -sy * rotation[0, 2] + cy * rotation[1, 2]
    return np.array([math.atan2(-m12, m11), math.atan2(-rotation[2, 0], m00), yaw])


def _floats(values: FloatArray) -> list[float]:
    return [float(v) + 0.0 for v in values]  # + 0.0 turns -0.0 into 0.0


def _origin_dict(t: FloatArray) -> dict[str, list[float]]:
    return {'xyz': _floats(t[:3, 3]), 'rpy': _floats(rotation_rpy(t[:3, :3]))}


def _body_dict(body: RigidBody) -> dict[str, Any]:
    i = body.inertia
    terms = {
        'ixx': i[0, 0], 'ixy': i[0, 1], 'ixz': i[0, 2], 'iyy': i[1, 1], 'iyz': i[1, 2],
        'izz': i[2, 2],
    }
    return {
        'mass': float(body.mass),
        'com': [float(v) for v in body.com],
        'inertia': {k: float(v) for k, v in terms.items()},
    }


def drive_dict(drive: JointDrive) -> dict[str, Any]:
    """Return the ``drive:`` block of ``drive``: the keys whose values are not the defaults."""
    default = JointDrive()
    out: dict[str, Any] = {}
    for key in DRIVE_KEYS:
        value = getattr(drive, key)
        if value != getattr(default, key):
            out[key] = float(value)
    if drive.sign != default.sign:
        out['sign'] = int(drive.sign)
    if drive.effort_meaning is not default.effort_meaning:
        out['effort_meaning'] = drive.effort_meaning.value
    return out


def robot_to_dict(robot: Robot) -> dict[str, Any]:
    """
    Return the canonical YAML description of ``robot``, ready for ``yaml.safe_dump``.

    The keys are those :func:`robot_from_dict` reads, every placement is ``origin: {xyz, rpy}``,
    every number a plain float.
    """
    return {
        'name': robot.name,
        'base_frame': robot.base_frame,
        'gravity': [float(v) for v in robot.gravity],
        'joints': [
            {
                'name': j.name,
                'type': j.type.value,
                'origin': _origin_dict(j.origin),
                'axis': [float(v) for v in j.axis],
                'link': {'name': j.link.name, **_body_dict(j.link.body)},
                **({'drive': drive_dict(j.drive)} if drive_dict(j.drive) else {}),
            }
            for j in robot.joints
        ],
        'gripper': {'name': robot.gripper.name, 'origin': _origin_dict(robot.gripper.origin)},
        'payload': _body_dict(robot.payload),
    }
