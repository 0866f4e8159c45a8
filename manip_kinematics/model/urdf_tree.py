"""
A URDF document read into a tree of links and joints, safely, every problem named.

The XML is untrusted: it is parsed with expat (:func:`parse_xml`), any DOCTYPE (and so any entity
declaration or external reference) is refused before it is read, and nothing is fetched. Its
``<link>`` and ``<joint>`` elements are then read (:func:`read_tree`) into :class:`UrdfLink` and
:class:`UrdfJoint` values: numbers finite and within the description's magnitude limits, axes
normalised, every joint's links defined, each link with at most one parent, no loop. A link's
``<inertial>`` gives ``com = origin.xyz`` and the inertia in link axes
``I_link = R(origin.rpy) I R(origin.rpy)^T``. :mod:`manip_kinematics.model.urdf` selects the serial
chain from the tree.
"""

from __future__ import annotations

from collections.abc import Iterator, Sequence
from dataclasses import dataclass, field
import math
import re
from typing import Any
import xml.parsers.expat

from manip_kinematics.arrays import FloatArray
from manip_kinematics.errors import DescriptionError, Problem
from manip_kinematics.model.bounded_input import quote, URDF_BYTES, URDF_ELEMENTS
from manip_kinematics.model.description import inertia_matrix, RigidBody
from manip_kinematics.model.schema import MAX_ABS_ANGLE, MAX_ABS_LENGTH, MAX_NAME_LENGTH
from manip_kinematics.model.transforms import rpy_matrix, transform
import numpy as np

AXIS_NORM_MIN = 1e-12
"""An axis shorter than this is refused as zero."""

JOINT_TYPES = ('revolute', 'continuous', 'prismatic', 'fixed', 'floating', 'planar')
"""The joint types of URDF."""

_NUMBER = re.compile(r'[+-]?(?:\d+\.?\d*|\.\d+)(?:[eE][+-]?\d+)?')
_INERTIA_TERMS = ('ixx', 'ixy', 'ixz', 'iyy', 'iyz', 'izz')


# --- safe XML ---------------------------------------------------------------------------------


@dataclass
class Element:
    """An XML element: tag, attributes, the line it starts on, and its child elements."""

    tag: str
    attrib: dict[str, str]
    line: int
    children: list[Element] = field(default_factory=list)

    def find(self, tag: str) -> Element | None:
        return next((c for c in self.children if c.tag == tag), None)

    def findall(self, tag: str) -> Iterator[Element]:
        return (c for c in self.children if c.tag == tag)


class _Refused(Exception):
    """Raised inside expat handlers to stop parsing a document we will not read."""


def parse_xml(xml_text: str | bytes) -> Element:
    """
    Parse untrusted XML into a tree of elements, refusing any DOCTYPE.

    Entities can only be declared in a DTD, so with the DOCTYPE refused at its first byte there is
    no entity expansion (billion laughs) and no external reference; an undeclared ``&name;`` is a
    well-formedness error. Raises :class:`DescriptionError` on any problem.
    """
    if len(xml_text) > URDF_BYTES.value():
        raise DescriptionError([URDF_BYTES.refusal('urdf', len(xml_text))])
    parser = xml.parsers.expat.ParserCreate()
    parser.SetParamEntityParsing(xml.parsers.expat.XML_PARAM_ENTITY_PARSING_NEVER)
    stack: list[Element] = []
    roots: list[Element] = []
    max_elements = URDF_ELEMENTS.value()
    elements = 0

    def refuse_doctype(*_: Any) -> None:
        raise _Refused(
            f'line {parser.CurrentLineNumber}: the document has a DOCTYPE; DTDs, entities and '
            'external references are refused in URDF'
        )

    def refuse_entity(*_: Any) -> None:
        raise _Refused(f'line {parser.CurrentLineNumber}: entity declarations are refused in URDF')

    def start(tag: str, attrib: dict[str, str]) -> None:
        nonlocal elements
        elements += 1
        if elements > max_elements:
            raise _Refused(
                URDF_ELEMENTS.refusal(
                    f'line {parser.CurrentLineNumber}', f'more than {max_elements}'
                )
            )
        element = Element(tag, attrib, parser.CurrentLineNumber)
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
        raise DescriptionError([Problem('urdf', str(exc))]) from None
    except xml.parsers.expat.ExpatError as exc:
        raise DescriptionError([Problem('urdf', f'not well-formed XML: {exc}')]) from None
    return roots[0]


# --- URDF elements ------------------------------------------------------------------------------


@dataclass(frozen=True)
class UrdfLink:
    """A ``<link>``: its name and its body in the link frame (``None``: no ``<inertial>``)."""

    name: str
    body: RigidBody | None


@dataclass(frozen=True)
class UrdfJoint:
    """A ``<joint>``: its placement ``origin`` in the parent link frame and its unit ``axis``."""

    name: str
    type: str  # noqa: A003 (the URDF attribute's name)
    parent: str
    child: str
    origin: FloatArray
    axis: FloatArray
    mimic: str | None


class _Reader:
    """
    Reads URDF attributes, collecting every problem.

    Each problem has the element's name (``owner``, as ``link 'wrist'``) as its path.
    """

    def __init__(self) -> None:
        self.problems: list[Problem] = []

    def add(self, owner: str, message: str) -> None:
        self.problems.append(Problem(owner, message))

    def numbers(
        self,
        element: Element | None,
        attr: str,
        count: int,
        owner: str,
        part: str,
        default: Sequence[float],
        limit: float = math.inf,
        unit: str = '',
    ) -> FloatArray:
        """
        Return the ``count`` numbers of attribute ``attr`` (``default`` when absent).

        ``part`` (such as ``inertial``) says where in ``owner`` the element is.
        """
        if element is None or attr not in element.attrib:
            return np.array(default, dtype=float)
        text = element.attrib[attr]
        tokens = text.split()
        what = ' '.join(w for w in (part, element.tag, attr) if w)
        if len(tokens) != count or not all(_NUMBER.fullmatch(t) for t in tokens):
            expected = '1 finite number' if count == 1 else f'{count} finite numbers'
            self.add(owner, f'{what}: expected {expected}, got {quote(text)}')
            return np.array(default, dtype=float)
        values = np.array([float(t) for t in tokens])
        if not np.all(np.isfinite(values)):
            self.add(owner, f'{what}: expected finite numbers, got {quote(text)}')
            return np.array(default, dtype=float)
        if np.abs(values).max() > limit:
            bound = f'|value| <= {limit:g} {unit}'.rstrip()
            self.add(owner, f'{what}: {quote(text)} is absurd: the limit is {bound}')
            return np.array(default, dtype=float)
        return values

    def number(self, element: Element, attr: str, owner: str, part: str) -> float:
        if attr not in element.attrib:
            self.add(owner, f'{part} <{element.tag}> has no {attr!r} attribute')
            return 0.0
        return float(self.numbers(element, attr, 1, owner, part, (0.0,))[0])

    def origin(self, element: Element | None, owner: str, part: str = '') -> FloatArray:
        """Return ``<origin>`` as a 4x4 matrix; a missing element or attribute: identity, zero."""
        if element is None:
            return np.eye(4)
        zero = (0.0, 0.0, 0.0)
        xyz = self.numbers(element, 'xyz', 3, owner, part, zero, MAX_ABS_LENGTH, 'm')
        rpy = self.numbers(element, 'rpy', 3, owner, part, zero, MAX_ABS_ANGLE, 'rad')
        return transform(rpy_matrix(rpy), xyz)

    def name(self, element: Element) -> str | None:
        """Return the element's ``name`` attribute, or ``None`` (a problem noted) if none."""
        name = element.attrib.get('name')
        if not name:
            self.add('', f'<{element.tag}> at line {element.line} has no name')
            return None
        if len(name) > MAX_NAME_LENGTH:
            self.add(
                f'<{element.tag}> at line {element.line}',
                f'a name of {len(name)} characters; at most {MAX_NAME_LENGTH}',
            )
            return None
        return name

    def link(self, element: Element) -> UrdfLink | None:
        name = self.name(element)
        if name is None:
            return None
        owner = f'link {name!r}'
        inertials = list(element.findall('inertial'))
        if not inertials:
            return UrdfLink(name, None)
        if len(inertials) > 1:
            self.add(owner, 'more than one <inertial>')
        inertial = inertials[0]
        placement = self.origin(inertial.find('origin'), owner, 'inertial')
        mass_element = inertial.find('mass')
        inertia_element = inertial.find('inertia')
        if mass_element is None or inertia_element is None:
            self.add(owner, '<inertial> needs both <mass> and <inertia>')
            return UrdfLink(name, None)
        mass = self.number(mass_element, 'value', owner, 'inertial')
        terms = {k: self.number(inertia_element, k, owner, 'inertial') for k in _INERTIA_TERMS}
        rotation = placement[:3, :3]
        inertia = rotation @ inertia_matrix(**terms) @ rotation.T
        return UrdfLink(name, RigidBody(mass, placement[:3, 3].copy(), inertia))

    def joint(self, element: Element) -> UrdfJoint | None:
        name = self.name(element)
        if name is None:
            return None
        owner = f'joint {name!r}'
        jtype = element.attrib.get('type', '')
        if jtype not in JOINT_TYPES:
            self.add(
                owner, f"unknown type {quote(jtype)} (expected one of: {', '.join(JOINT_TYPES)})"
            )
        ends = []
        for tag in ('parent', 'child'):
            end = element.find(tag)
            link = end.attrib.get('link', '') if end is not None else ''
            if not link:
                self.add(owner, f'missing <{tag} link=...>')
            ends.append(link)
        origin = self.origin(element.find('origin'), owner)
        axis = self.numbers(element.find('axis'), 'xyz', 3, owner, '', (1.0, 0.0, 0.0))
        if jtype in ('revolute', 'continuous', 'prismatic', 'planar'):
            norm = float(np.linalg.norm(axis))
            if norm < AXIS_NORM_MIN:
                self.add(owner, 'zero axis')
            else:
                axis = axis / norm
        mimic = element.find('mimic')
        mimicked = None
        if mimic is not None:
            mimicked = mimic.attrib.get('joint', '')
            if not mimicked:
                self.add(owner, '<mimic> has no joint attribute')
        return UrdfJoint(name, jtype, ends[0], ends[1], origin, axis, mimicked)


@dataclass(frozen=True)
class UrdfTree:
    """The links and joints of a URDF, and how they hang together."""

    name: str
    links: dict[str, UrdfLink]
    joints: dict[str, UrdfJoint]
    parent_joint: dict[str, UrdfJoint]  # child link -> the joint above it
    child_joints: dict[str, list[UrdfJoint]]  # parent link -> joints below it


def read_tree(xml_text: str | bytes, source: str) -> UrdfTree:
    """Return the URDF ``xml_text`` as a tree; :class:`DescriptionError` lists every problem."""
    try:
        root = parse_xml(xml_text)
    except DescriptionError as exc:
        raise DescriptionError(exc.items, source) from None
    reader = _Reader()
    if root.tag != 'robot':
        problem = Problem('urdf', f'root element is <{root.tag}>, expected <robot>')
        raise DescriptionError([problem], source)
    name = root.attrib.get('name', '')
    if not name:
        reader.add('urdf', '<robot> has no name attribute')
    links: dict[str, UrdfLink] = {}
    joints: dict[str, UrdfJoint] = {}
    for element in root.findall('link'):
        link = reader.link(element)
        if link is not None:
            if link.name in links:
                reader.add(f'link {link.name!r}', 'defined twice')
            links[link.name] = link
    for element in root.findall('joint'):
        joint = reader.joint(element)
        if joint is not None:
            if joint.name in joints:
                reader.add(f'joint {joint.name!r}', 'defined twice')
            joints[joint.name] = joint
    parent_joint: dict[str, UrdfJoint] = {}
    child_joints: dict[str, list[UrdfJoint]] = {}
    for joint in joints.values():
        owner = f'joint {joint.name!r}'
        for role, link_name in (('parent', joint.parent), ('child', joint.child)):
            if link_name and link_name not in links:
                reader.add(owner, f'{role} link {quote(link_name)} is not defined')
        if joint.child in parent_joint:
            reader.add(
                owner,
                f'link {quote(joint.child)} already has parent joint '
                f'{parent_joint[joint.child].name!r} (URDF must be a tree)',
            )
        parent_joint[joint.child] = joint
        child_joints.setdefault(joint.parent, []).append(joint)
        if joint.mimic and joint.mimic not in joints:
            reader.add(owner, f'mimics undefined joint {quote(joint.mimic)}')
    for loop in _loops(parent_joint):
        names = ', '.join(repr(j.name) for j in loop)
        reader.add(
            '',
            f'joints {names} form a loop (link {quote(loop[0].child)} is its own '
            'ancestor); URDF must be a tree',
        )
    if reader.problems:
        raise DescriptionError(reader.problems, source)
    return UrdfTree(name, links, joints, parent_joint, child_joints)


def _loops(parent_joint: dict[str, UrdfJoint]) -> list[list[UrdfJoint]]:
    """
    Return every cycle of parent joints.

    Walking up from each link, one parent joint at a time, either ends at a root or comes back
    to a link of the same walk (a loop).
    """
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
            loops.append([parent_joint[name] for name in walk[walk.index(link):]])
        done.update(walk)
    return loops
