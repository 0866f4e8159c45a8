"""URDF robot descriptions mapped onto the same :class:`Robot` the YAML loader produces.

``base_link`` and ``tip_link`` select the serial chain: the path of joints from ``base_link`` down
to ``tip_link``. Its moving joints become the model's joints, in order from the base:

- ``revolute`` and ``continuous`` become revolute, ``prismatic`` stays prismatic;
- ``fixed`` joints are merged. For consecutive placements ``T_a, T_b`` the next moving joint's
  origin is ``T_a T_b T_joint``; a child body rigidly fixed in its parent at ``T = [R, p]`` moves
  into the parent frame as ``com' = R com + p``, ``I' = R I R^T`` and is combined by the
  parallel-axis theorem (:func:`~manip_kinematics.description.combine_bodies`);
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
one :class:`UrdfWarning` (``warnings.warn``) per conversion names all such links. ``<visual>``,
``<collision>``, ``<limit>``, ``<dynamics>``, transmissions and plugins are ignored.

The XML is untrusted: it is parsed with expat, any DOCTYPE (and so any entity declaration or
external reference) is refused before it is read, and nothing is fetched.
"""

from __future__ import annotations

import argparse
import math
import os
import re
import sys
import warnings
import xml.parsers.expat
from collections.abc import Iterator, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt
import yaml

from manip_kinematics.description import (
    INERTIA_TOLERANCE,
    MAX_ABS_ANGLE,
    MAX_ABS_INERTIA,
    MAX_ABS_LENGTH,
    MAX_MASS,
    MAX_NAME_LENGTH,
    STANDARD_GRAVITY,
    JointType,
    RigidBody,
    Robot,
    combine_bodies,
    inertia_matrix,
    inertia_problem,
    robot_from_dict,
    rpy_matrix,
    transform,
)
from manip_kinematics.errors import MAX_PROBLEMS, DescriptionError
from manip_kinematics.inputs import URDF_BYTES, URDF_ELEMENTS, InputError, quote, read_bounded
from manip_kinematics.names import renamed

FloatArray = npt.NDArray[np.float64]

OFF_CHAIN_POLICIES = ("error", "ignore", "lump")
"""How links hanging off the chain on moving joints are treated."""

AXIS_NORM_MIN = 1e-12
"""An axis shorter than this is refused as zero."""

GRIPPER_SUFFIX = "_gripper"
"""Appended to the tip link's name for the default name of the gripper frame when a tip offset
moves it off the tip link frame (which keeps the tip link's name)."""

_NUMBER = re.compile(r"[+-]?(?:\d+\.?\d*|\.\d+)(?:[eE][+-]?\d+)?")
_MOVING_TYPES = {"revolute": JointType.REVOLUTE, "continuous": JointType.REVOLUTE, "prismatic": JointType.PRISMATIC}
_JOINT_TYPES = ("revolute", "continuous", "prismatic", "fixed", "floating", "planar")
_INERTIA_TERMS = ("ixx", "ixy", "ixz", "iyy", "iyz", "izz")


class UrdfWarning(UserWarning):
    """A URDF is usable but incomplete (links without ``<inertial>``, taken as massless)."""


# --- safe XML ---------------------------------------------------------------------------------


@dataclass
class _Element:
    tag: str
    attrib: dict[str, str]
    line: int
    children: list[_Element] = field(default_factory=list)

    def find(self, tag: str) -> _Element | None:
        return next((c for c in self.children if c.tag == tag), None)

    def findall(self, tag: str) -> Iterator[_Element]:
        return (c for c in self.children if c.tag == tag)


class _Refused(Exception):
    """Raised inside expat handlers to stop parsing a document we will not read."""


def parse_xml(xml_text: str | bytes) -> _Element:
    """Parse untrusted XML into a tree of elements, refusing any DOCTYPE.

    Entities can only be declared in a DTD, so with the DOCTYPE refused at its first byte there is
    no entity expansion (billion laughs) and no external reference; an undeclared ``&name;`` is a
    well-formedness error. Raises :class:`DescriptionError` on any problem.
    """
    if len(xml_text) > URDF_BYTES.value():
        raise DescriptionError([URDF_BYTES.refusal("urdf", len(xml_text))])
    parser = xml.parsers.expat.ParserCreate()
    parser.SetParamEntityParsing(xml.parsers.expat.XML_PARAM_ENTITY_PARSING_NEVER)
    stack: list[_Element] = []
    roots: list[_Element] = []
    max_elements = URDF_ELEMENTS.value()
    elements = 0

    def refuse_doctype(*_: Any) -> None:
        raise _Refused(
            f"line {parser.CurrentLineNumber}: the document has a DOCTYPE; DTDs, entities and "
            "external references are refused in URDF"
        )

    def refuse_entity(*_: Any) -> None:
        raise _Refused(f"line {parser.CurrentLineNumber}: entity declarations are refused in URDF")

    def start(tag: str, attrib: dict[str, str]) -> None:
        nonlocal elements
        elements += 1
        if elements > max_elements:
            raise _Refused(
                URDF_ELEMENTS.refusal(
                    f"line {parser.CurrentLineNumber}", f"more than {max_elements}"
                )
            )
        element = _Element(tag, attrib, parser.CurrentLineNumber)
        (stack[-1].children if stack else roots).append(element)
        stack.append(element)

    def end(_: str) -> None:
        stack.pop()

    parser.StartDoctypeDeclHandler = refuse_doctype
    parser.EntityDeclHandler = refuse_entity
    parser.UnparsedEntityDeclHandler = refuse_entity
    parser.ExternalEntityRefHandler = lambda *_: 0  # never fetch (unreachable without a DTD)
    parser.StartElementHandler = start
    parser.EndElementHandler = end
    try:
        parser.Parse(xml_text, True)
    except _Refused as exc:
        raise DescriptionError([f"urdf: {exc}"]) from None
    except xml.parsers.expat.ExpatError as exc:
        raise DescriptionError([f"urdf: not well-formed XML: {exc}"]) from None
    return roots[0]


# --- URDF elements ------------------------------------------------------------------------------


@dataclass(frozen=True)
class _UrdfLink:
    name: str
    body: RigidBody | None  # None: no <inertial>


@dataclass(frozen=True)
class _UrdfJoint:
    name: str
    type: str
    parent: str
    child: str
    origin: FloatArray
    axis: FloatArray
    mimic: str | None


class _Reader:
    """Reads URDF attributes, collecting every problem with the element's name."""

    def __init__(self) -> None:
        self.problems: list[str] = []

    def numbers(
        self,
        element: _Element | None,
        attr: str,
        count: int,
        where: str,
        default: Sequence[float],
        limit: float = math.inf,
        unit: str = "",
    ) -> FloatArray:
        if element is None or attr not in element.attrib:
            return np.array(default, dtype=float)
        text = element.attrib[attr]
        tokens = text.split()
        if len(tokens) != count or not all(_NUMBER.fullmatch(t) for t in tokens):
            expected = "1 finite number" if count == 1 else f"{count} finite numbers"
            self.problems.append(
                f"{where} {element.tag} {attr}: expected {expected}, got {quote(text)}"
            )
            return np.array(default, dtype=float)
        values = np.array([float(t) for t in tokens])
        if not np.all(np.isfinite(values)):
            self.problems.append(
                f"{where} {element.tag} {attr}: expected finite numbers, got {quote(text)}"
            )
            return np.array(default, dtype=float)
        if np.abs(values).max() > limit:
            self.problems.append(
                f"{where} {element.tag} {attr}: {quote(text)} is absurd: the limit is "
                f"|value| <= {limit:g} {unit}".rstrip()
            )
            return np.array(default, dtype=float)
        return values

    def number(self, element: _Element, attr: str, where: str) -> float:
        if attr not in element.attrib:
            self.problems.append(f"{where} <{element.tag}> has no {attr!r} attribute")
            return 0.0
        return float(self.numbers(element, attr, 1, where, (0.0,))[0])

    def origin(self, element: _Element | None, where: str) -> FloatArray:
        """``<origin xyz rpy>`` as a 4x4 matrix; missing element or attributes are identity/zero."""
        if element is None:
            return np.eye(4)
        xyz = self.numbers(element, "xyz", 3, where, (0.0, 0.0, 0.0), MAX_ABS_LENGTH, "m")
        rpy = self.numbers(element, "rpy", 3, where, (0.0, 0.0, 0.0), MAX_ABS_ANGLE, "rad")
        return transform(rpy_matrix(rpy), xyz)

    def name(self, element: _Element) -> str | None:
        """The element's ``name`` attribute, or ``None`` (a problem noted) when it has none."""
        name = element.attrib.get("name")
        if not name:
            self.problems.append(f"<{element.tag}> at line {element.line} has no name")
            return None
        if len(name) > MAX_NAME_LENGTH:
            self.problems.append(
                f"<{element.tag}> at line {element.line}: a name of {len(name)} characters; "
                f"at most {MAX_NAME_LENGTH}"
            )
            return None
        return name

    def link(self, element: _Element) -> _UrdfLink | None:
        name = self.name(element)
        if name is None:
            return None
        where = f"link {name!r}:"
        inertials = list(element.findall("inertial"))
        if not inertials:
            return _UrdfLink(name, None)
        if len(inertials) > 1:
            self.problems.append(f"{where} more than one <inertial>")
        inertial = inertials[0]
        placement = self.origin(inertial.find("origin"), f"{where} inertial")
        mass_element = inertial.find("mass")
        inertia_element = inertial.find("inertia")
        if mass_element is None or inertia_element is None:
            self.problems.append(f"{where} <inertial> needs both <mass> and <inertia>")
            return _UrdfLink(name, None)
        mass = self.number(mass_element, "value", f"{where} inertial")
        terms = {k: self.number(inertia_element, k, f"{where} inertial") for k in _INERTIA_TERMS}
        rotation = placement[:3, :3]
        inertia = rotation @ inertia_matrix(**terms) @ rotation.T
        return _UrdfLink(name, RigidBody(mass, placement[:3, 3].copy(), inertia))

    def joint(self, element: _Element) -> _UrdfJoint | None:
        name = self.name(element)
        if name is None:
            return None
        where = f"joint {name!r}:"
        jtype = element.attrib.get("type", "")
        if jtype not in _JOINT_TYPES:
            self.problems.append(
                f"{where} unknown type {quote(jtype)} (expected one of: {', '.join(_JOINT_TYPES)})"
            )
        ends = []
        for tag in ("parent", "child"):
            end = element.find(tag)
            link = end.attrib.get("link", "") if end is not None else ""
            if not link:
                self.problems.append(f"{where} missing <{tag} link=...>")
            ends.append(link)
        origin = self.origin(element.find("origin"), where)
        axis = self.numbers(element.find("axis"), "xyz", 3, where, (1.0, 0.0, 0.0))
        if jtype in ("revolute", "continuous", "prismatic", "planar"):
            norm = float(np.linalg.norm(axis))
            if norm < AXIS_NORM_MIN:
                self.problems.append(f"{where} zero axis")
            else:
                axis = axis / norm
        mimic = element.find("mimic")
        mimicked = None
        if mimic is not None:
            mimicked = mimic.attrib.get("joint", "")
            if not mimicked:
                self.problems.append(f"{where} <mimic> has no joint attribute")
        return _UrdfJoint(name, jtype, ends[0], ends[1], origin, axis, mimicked)


@dataclass(frozen=True)
class _Tree:
    name: str
    links: dict[str, _UrdfLink]
    joints: dict[str, _UrdfJoint]
    parent_joint: dict[str, _UrdfJoint]  # child link -> the joint above it
    child_joints: dict[str, list[_UrdfJoint]]  # parent link -> joints below it


def _read_tree(xml_text: str | bytes, source: str) -> _Tree:
    try:
        root = parse_xml(xml_text)
    except DescriptionError as exc:
        raise DescriptionError(exc.problems, source) from None
    reader = _Reader()
    if root.tag != "robot":
        raise DescriptionError([f"urdf: root element is <{root.tag}>, expected <robot>"], source)
    name = root.attrib.get("name", "")
    if not name:
        reader.problems.append("urdf: <robot> has no name attribute")
    links: dict[str, _UrdfLink] = {}
    joints: dict[str, _UrdfJoint] = {}
    for element in root.findall("link"):
        link = reader.link(element)
        if link is not None:
            if link.name in links:
                reader.problems.append(f"link {link.name!r}: defined twice")
            links[link.name] = link
    for element in root.findall("joint"):
        joint = reader.joint(element)
        if joint is not None:
            if joint.name in joints:
                reader.problems.append(f"joint {joint.name!r}: defined twice")
            joints[joint.name] = joint
    parent_joint: dict[str, _UrdfJoint] = {}
    child_joints: dict[str, list[_UrdfJoint]] = {}
    for joint in joints.values():
        for role, link_name in (("parent", joint.parent), ("child", joint.child)):
            if link_name and link_name not in links:
                reader.problems.append(
                    f"joint {joint.name!r}: {role} link {quote(link_name)} is not defined"
                )
        if joint.child in parent_joint:
            reader.problems.append(
                f"joint {joint.name!r}: link {quote(joint.child)} already has parent joint "
                f"{parent_joint[joint.child].name!r} (URDF must be a tree)"
            )
        parent_joint[joint.child] = joint
        child_joints.setdefault(joint.parent, []).append(joint)
        if joint.mimic and joint.mimic not in joints:
            reader.problems.append(
                f"joint {joint.name!r}: mimics undefined joint {quote(joint.mimic)}"
            )
    for loop in _loops(parent_joint):
        names = ", ".join(repr(j.name) for j in loop)
        reader.problems.append(
            f"joints {names} form a loop (link {quote(loop[0].child)} is its own "
            "ancestor); URDF must be a tree"
        )
    if reader.problems:
        raise DescriptionError(reader.problems, source)
    return _Tree(name, links, joints, parent_joint, child_joints)


def _loops(parent_joint: dict[str, _UrdfJoint]) -> list[list[_UrdfJoint]]:
    """Every cycle of parent joints: walking up from each link, one parent joint at a time,
    either ends at a root or comes back to a link of the same walk (a loop)."""
    done: set[str] = set()
    loops = []
    for start in parent_joint:
        walk: list[str] = []
        on_walk: set[str] = set()
        link = start
        while link in parent_joint and link not in done and link not in on_walk:
            walk.append(link)
            on_walk.add(link)
            link = parent_joint[link].parent
        if link in on_walk:
            loops.append([parent_joint[name] for name in walk[walk.index(link) :]])
        done.update(walk)
    return loops


def _chain_path(tree: _Tree, base_link: str, tip_link: str, source: str) -> list[_UrdfJoint]:
    """The joints from ``base_link`` down to ``tip_link``, base first."""
    selected = (("base_link", base_link), ("tip_link", tip_link))
    unknown = [f"{role} {name!r} is not a link of the URDF" for role, name in selected if name not in tree.links]
    if unknown:
        raise DescriptionError(unknown, source)
    if base_link == tip_link:
        raise DescriptionError([f"tip_link {tip_link!r} is the base_link; the chain has no joint"], source)
    path: list[_UrdfJoint] = []
    link, seen = tip_link, {tip_link}
    while link != base_link:
        joint = tree.parent_joint.get(link)
        if joint is None or joint.parent in seen:
            hint = " (base_link is downstream of tip_link; swap them)" if _is_below(tree, base_link, tip_link) else ""
            raise DescriptionError([f"tip_link {tip_link!r} is not downstream of base_link {base_link!r}{hint}"], source)
        path.append(joint)
        link = joint.parent
        seen.add(link)
    return path[::-1]


def _is_below(tree: _Tree, lower: str, upper: str) -> bool:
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
    next_parent: FloatArray | None = None  # the next chain joint's parent link frame in this link's frame
    tip: FloatArray | None = None  # the tip link's frame in this link's frame


def _gather(
    tree: _Tree, link: str, placement: FloatArray, on_path: set[str], policy: str,
    group: _Group, off_chain: list[str], tip_link: str,
) -> None:
    """Depth-first: lump ``link`` (at ``placement`` in the group frame) and everything rigidly
    fixed to it into ``group``; stop at the next chain joint. Iterative (an explicit stack, in
    the order of a recursive walk), so a long run of fixed joints costs no recursion."""
    stack: list[tuple[str, FloatArray] | _UrdfJoint] = [(link, placement)]
    where_of: dict[str, FloatArray] = {}
    while stack:
        task = stack.pop()
        if isinstance(task, _UrdfJoint):  # a child joint that is not lumped
            joint = task
            if joint.name in on_path:
                group.next_parent = where_of[joint.parent]
            else:
                off_chain.append(
                    f"link {joint.child!r} hangs off the chain on moving joint {joint.name!r} ({joint.type}); "
                    "set off_chain_links to 'ignore' (drop it) or 'lump' (fix it rigidly at q = 0)"
                )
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
            if joint.name in on_path and joint.type != "fixed":
                stack.append(joint)
            elif joint.name in on_path or joint.type == "fixed" or policy == "lump":
                stack.append((joint.child, placement @ joint.origin))
            elif policy == "error":
                stack.append(joint)


def _combined(bodies: Sequence[RigidBody]) -> RigidBody:
    total = RigidBody.massless()
    for body in bodies:
        total = combine_bodies(total, body)
    return total


def _link_problems(tree: _Tree, used: Sequence[str]) -> list[str]:
    problems = []
    for name in used:
        body = tree.links[name].body
        if body is None:
            continue
        if body.mass < 0.0:
            problems.append(f"link {name!r}: <inertial> mass is negative ({body.mass})")
        elif body.mass > MAX_MASS:
            problems.append(
                f"link {name!r}: <inertial> mass {body.mass:g} is absurd: the limit is {MAX_MASS:g} kg"
            )
        if np.abs(body.inertia).max() > MAX_ABS_INERTIA:
            problems.append(
                f"link {name!r}: <inertial> inertia {np.abs(body.inertia).max():g} is absurd: the limit "
                f"is |term| <= {MAX_ABS_INERTIA:g} kg m^2"
            )
            continue
        reason = inertia_problem(body.inertia, INERTIA_TOLERANCE)
        if reason is not None:
            problems.append(f"link {name!r}: <inertial> inertia {reason}")
    return problems


def _six(value: Sequence[float], what: str, source: str) -> FloatArray:
    try:
        values = np.array([float(v) for v in value], dtype=float)
    except (TypeError, ValueError, OverflowError):
        raise DescriptionError(
            [f"{what}: expected 6 numbers (x y z roll pitch yaw), got {quote(value)}"], source
        ) from None
    if values.shape != (6,) or not np.all(np.isfinite(values)):
        raise DescriptionError(
            [
                f"{what}: expected 6 finite numbers (x y z roll pitch yaw), got {quote(list(value))}"
            ],
            source,
        )
    if np.abs(values[:3]).max() > MAX_ABS_LENGTH or np.abs(values[3:]).max() > MAX_ABS_ANGLE:
        raise DescriptionError(
            [
                f"{what}: {quote(values.tolist())} is absurd: the limits are |x|, |y|, |z| <= "
                f"{MAX_ABS_LENGTH:g} m and |roll|, |pitch|, |yaw| <= {MAX_ABS_ANGLE:g} rad"
            ],
            source,
        )
    return values


def robot_from_urdf(
    xml_text: str | bytes,
    base_link: str,
    tip_link: str,
    tip_offset: Sequence[float] = (0, 0, 0, 0, 0, 0),
    off_chain_links: str = "error",
    source: str = "<urdf>",
    gravity: Sequence[float] = STANDARD_GRAVITY,
    gripper_frame: str = "",
) -> Robot:
    """The serial chain ``base_link`` -> ``tip_link`` of a URDF as a validated :class:`Robot`.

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
        raise DescriptionError(
            [
                f"off_chain_links: expected one of {', '.join(OFF_CHAIN_POLICIES)}, got {quote(off_chain_links)}"
            ],
            source,
        )
    offset_values = _six(tip_offset, "tip_offset", source)
    offset = transform(rpy_matrix(offset_values[3:]), offset_values[:3])
    tree = _read_tree(xml_text, source)
    path = _chain_path(tree, base_link, tip_link, source)

    refused = []
    for joint in path:
        if joint.type in ("floating", "planar"):
            refused.append(f"joint {joint.name!r}: {joint.type} joints cannot be part of the serial chain")
        elif joint.mimic:
            refused.append(
                f"joint {joint.name!r}: mimics {joint.mimic!r}; coupled (mimic) joints are not supported "
                "in the chain (choose a tip_link above it)"
            )
    moving = [j for j in path if j.type in _MOVING_TYPES]
    if not moving and not refused:
        refused.append(f"no moving joint between base_link {base_link!r} and tip_link {tip_link!r}")
    if refused:
        raise DescriptionError(refused, source)

    # Ground: fixed placements from base_link to the first moving joint.
    pending = np.eye(4)
    for joint in path[: path.index(moving[0])]:
        pending = pending @ joint.origin
    on_path = {j.name for j in path}
    off_chain: list[str] = []
    groups = []
    for joint in moving:
        group = _Group()
        _gather(tree, joint.child, np.eye(4), on_path, off_chain_links, group, off_chain, tip_link)
        groups.append(group)
    if off_chain:
        raise DescriptionError(off_chain, source)
    used = [name for group in groups for name in group.links]
    problems = _link_problems(tree, used)
    if problems:
        raise DescriptionError(problems, source)
    massless = [name for name in used if tree.links[name].body is None]

    joints = []
    for k, (joint, group) in enumerate(zip(moving, groups)):
        origin = pending @ joint.origin
        joints.append(
            {
                "name": joint.name,
                "type": _MOVING_TYPES[joint.type].value,
                "origin": _origin_dict(origin),
                "axis": [float(v) for v in joint.axis],
                "link": {"name": joint.child, **_body_dict(_combined(group.bodies))},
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
        listed = ", ".join(massless[:MAX_PROBLEMS])
        more = f" and {len(massless) - MAX_PROBLEMS} more" if len(massless) > MAX_PROBLEMS else ""
        warnings.warn(
            UrdfWarning(f"{source}: links without <inertial>, taken as massless: {listed}{more}"), stacklevel=2
        )
    data = {
        "name": tree.name,
        "base_frame": base_link,
        "gravity": [float(v) for v in gravity],
        "joints": joints,
        "gripper": {"name": gripper_name, "origin": _origin_dict(gripper_origin)},
        "payload": _body_dict(RigidBody.massless()),
    }
    return robot_from_dict(data, source)


def gripper_frame_name(
    links: Sequence[str] | Mapping[str, Any], tip_link: str, tip_offset: Sequence[float],
    gripper_frame: str = "", source: str = "<urdf>",
) -> str:
    """The name of the gripper frame: ``tip_link`` when ``tip_offset`` is zero (the gripper frame
    is then the tip link's frame, which robot_state_publisher publishes), and otherwise
    ``gripper_frame``, by default ``tip_link + GRIPPER_SUFFIX``. Raises :class:`DescriptionError`
    when that name is a link of the URDF (``links``) other than a zero-offset tip link, since the
    node would then label the gripper with a frame that is somewhere else in the TF tree."""
    if not isinstance(gripper_frame, str):
        raise DescriptionError([f"gripper_frame: expected a string, got {gripper_frame!r}"],
                               source)
    zero = all(float(v) == 0.0 for v in tip_offset)
    name = gripper_frame or (tip_link if zero else tip_link + GRIPPER_SUFFIX)
    if name in links and not (zero and name == tip_link):
        if name == tip_link:
            offset = [float(v) for v in tip_offset]
            why = f"it is the tip link's frame, but tip_offset {offset} moves the gripper off it"
        else:
            why = "robot_state_publisher publishes that frame, elsewhere in the tree"
        raise DescriptionError(
            [f"gripper_frame: {name!r} is a link of the URDF: {why}. Set gripper_frame to a "
             "name no link has (the node publishes the gripper outputs in that frame; publish "
             "its transform from the tip link, e.g. with tf2_ros static_transform_publisher)"],
            source,
        )
    return name


def read_urdf_file(path: str | Path) -> bytes:
    """The bytes of a URDF file, within :data:`~manip_kinematics.inputs.URDF_BYTES`. Bytes, not
    text: expat then reads the encoding the XML declaration names (UTF-8, UTF-16, Latin-1...),
    the one way every URDF source is parsed."""
    try:
        return read_bounded(path, URDF_BYTES, "urdf file")
    except InputError as exc:
        raise DescriptionError([str(exc)], str(path)) from None


def robot_from_urdf_file(path: str | Path, base_link: str, tip_link: str, **kw: Any) -> Robot:
    """:func:`robot_from_urdf` on a file (:func:`read_urdf_file`)."""
    kw.setdefault("source", str(path))
    return robot_from_urdf(read_urdf_file(path), base_link, tip_link, **kw)


# --- the canonical YAML form --------------------------------------------------------------------


def rotation_rpy(rotation: FloatArray) -> FloatArray:
    """Roll, pitch, yaw with ``rpy_matrix(rpy) == rotation``: ``yaw = atan2(R10, R00)``, then from
    ``M = Rz(yaw)^T R = Ry(pitch) Rx(roll)``: ``roll = atan2(-M12, M11)``,
    ``pitch = atan2(-M20, M00)``. Stable at pitch = +-pi/2 (any yaw then fits; roll follows it)."""
    yaw = math.atan2(rotation[1, 0], rotation[0, 0])
    cy, sy = math.cos(yaw), math.sin(yaw)
    m00 = cy * rotation[0, 0] + sy * rotation[1, 0]
    m11 = -sy * rotation[0, 1] + cy * rotation[1, 1]
    m12 = -sy * rotation[0, 2] + cy * rotation[1, 2]
    return np.array([math.atan2(-m12, m11), math.atan2(-rotation[2, 0], m00), yaw])


def _floats(values: FloatArray) -> list[float]:
    return [float(v) + 0.0 for v in values]  # + 0.0 turns -0.0 into 0.0


def _origin_dict(t: FloatArray) -> dict[str, list[float]]:
    return {"xyz": _floats(t[:3, 3]), "rpy": _floats(rotation_rpy(t[:3, :3]))}


def _body_dict(body: RigidBody) -> dict[str, Any]:
    i = body.inertia
    terms = {"ixx": i[0, 0], "ixy": i[0, 1], "ixz": i[0, 2], "iyy": i[1, 1], "iyz": i[1, 2], "izz": i[2, 2]}
    return {"mass": float(body.mass), "com": [float(v) for v in body.com], "inertia": {k: float(v) for k, v in terms.items()}}


def robot_to_dict(robot: Robot) -> dict[str, Any]:
    """The canonical YAML description of ``robot`` (the keys :func:`robot_from_dict` reads), with
    every placement as ``origin: {xyz, rpy}`` and plain floats, ready for ``yaml.safe_dump``."""
    return {
        "name": robot.name,
        "base_frame": robot.base_frame,
        "gravity": [float(v) for v in robot.gravity],
        "joints": [
            {
                "name": j.name,
                "type": j.type.value,
                "origin": _origin_dict(j.origin),
                "axis": [float(v) for v in j.axis],
                "link": {"name": j.link.name, **_body_dict(j.link.body)},
            }
            for j in robot.joints
        ],
        "gripper": {"name": robot.gripper.name, "origin": _origin_dict(robot.gripper.origin)},
        "payload": _body_dict(robot.payload),
    }


# --- urdf_to_yaml -------------------------------------------------------------------------------


def _parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="urdf_to_yaml",
        description="Convert the serial chain base_link -> tip_link of a URDF into a manip_kinematics YAML description.",
    )
    parser.add_argument("urdf", help="URDF file")
    parser.add_argument("--base-link", required=True, help="link the chain starts from (fixed base)")
    parser.add_argument("--tip-link", required=True, help="link whose frame is the gripper frame")
    parser.add_argument("--tip-offset", type=float, nargs=6, default=[0.0] * 6, metavar=("X", "Y", "Z", "R", "P", "Y"),
                        help="fixed offset of the gripper centre M from the tip link frame (m, rad)")
    parser.add_argument("--gripper-frame", default="",
                        help="name of the gripper frame when --tip-offset is not zero (default: "
                        f"<tip-link>{GRIPPER_SUFFIX}); not the name of a link of the URDF")
    parser.add_argument("--off-chain-links", choices=OFF_CHAIN_POLICIES, default="error",
                        help="links off the chain on moving joints: error (default), ignore or lump at q = 0")
    parser.add_argument(
        "-o",
        "--output",
        help="output YAML file (default: standard output). It may overwrite only an "
        "existing file named here, and only with --force; never the input URDF",
    )
    parser.add_argument("--force", action="store_true", help="replace an existing output file")
    return parser


def _output_problem(output: Path, urdf: Path, force: bool) -> str:
    """Why ``output`` must not be written, or ``""``."""
    if output.exists() or output.is_symlink():
        if urdf.exists() and output.exists() and os.path.samefile(output, urdf):
            return f"{output} is the input URDF; choose another output file"
        if output.is_dir():
            return f"{output} is a directory; name a file"
        if not force:
            return f"{output} exists (use --force to replace it)"
    return ""


def _write_atomically(output: Path, text: str) -> None:
    """Write ``text`` next to ``output`` and rename it over ``output``: a failure leaves the old
    file as it was."""
    temporary = output.with_name(f".{output.name}.partial-{os.getpid()}")
    try:
        temporary.write_text(text, encoding="utf-8")
        os.replace(temporary, output)
    except BaseException:
        temporary.unlink(missing_ok=True)
        raise


def main(argv: Sequence[str] | None = None) -> int:
    """``urdf_to_yaml URDF --base-link B --tip-link T [...] [-o out.yaml]``; exit 2 on bad input."""
    try:
        args = _parser().parse_args(argv)
    except SystemExit as exc:  # argparse has printed usage and the message
        return int(exc.code or 0)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always", UrdfWarning)
        try:
            robot = robot_from_urdf_file(
                args.urdf, args.base_link, args.tip_link,
                tip_offset=args.tip_offset, off_chain_links=args.off_chain_links,
                gripper_frame=args.gripper_frame,
            )
        except DescriptionError as exc:
            print(f"urdf_to_yaml: error: {exc}", file=sys.stderr)
            return 2
    for warning in caught:
        print(f"urdf_to_yaml: warning: {warning.message}", file=sys.stderr)
    offset = " ".join(f"{v:g}" for v in args.tip_offset)
    header = (
        f"# Generated by urdf_to_yaml from {Path(args.urdf).name}: base_link {args.base_link}, "
        f"tip_link {args.tip_link}, tip_offset [{offset}], off_chain_links {args.off_chain_links}"
        f"; gripper frame {robot.gripper.name}.\n"
    )
    for name, token in renamed(robot.joint_names):  # the rule of manip_kinematics.names
        note = f"joint {name!r} is not a topic-name token: its reactions go to reactions/{token}"
        header += f"# {note}\n"
        print(f"urdf_to_yaml: note: {note}", file=sys.stderr)
    text = header + yaml.safe_dump(
        robot_to_dict(robot), sort_keys=False, default_flow_style=None, allow_unicode=True
    )
    if args.output is None:
        sys.stdout.write(text)
        return 0
    output = Path(args.output).expanduser()
    problem = _output_problem(output, Path(args.urdf).expanduser(), args.force)
    if problem:
        print(f"urdf_to_yaml: error: {problem}", file=sys.stderr)
        return 2
    try:
        _write_atomically(output, text)
    except OSError as exc:
        print(f"urdf_to_yaml: error: could not write {args.output}: {exc.strerror or exc}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
