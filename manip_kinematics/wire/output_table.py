"""
The output table: every topic the node publishes, one row each, and what derives from it.

A row (:class:`Output`) is one topic: its relative name (``reactions/<joint>``: one topic per
joint, named by the joint's topic-name token), its message type, its frame, the value it
carries (one entry of :data:`SOURCES` per field of the type that :data:`MESSAGES` lists) and the
``publish_*`` parameters that gate it (:class:`Gate`). :data:`TABLE` holds them all, the
external wrench estimate's rows too (``estimate=True``: published only for inputs with a finite
effort for every joint, by ``external_node`` live and ``tools/external_estimate`` offline), and
the momentum observer's (``contact=True``: ``joint_external_torques``, ``gripper/contact``,
``contact/<joint>``; :func:`contact_topics`, docs/contact.md).

From the table derive, for a robot:

- the topics (:func:`output_topics`, :func:`external_topics`): names, types and frame ids;
- what the ``publish_*`` flags keep (:func:`selected_topics`), and the gates themselves
  (:func:`gates`: name, default, description; ``params.py`` declares them);
- where every number goes (:class:`~manip_kinematics.wire.fill_plan.FillPlan`): the flat row of
  values one sample fills, the message fields each part of it lands in, and the *sentinel
  message* of each topic, which a library serializer turns into that topic's CDR template
  (:mod:`manip_kinematics.wire.cdr`): rclpy's for the live node (``messages.py``), rosbags' for the
  bags (``tools/bag_writer.py``);
- the topics that carry a value (:func:`carrying`; the report of a recorded bag reads those).

No ROS here. docs/outputs.md adds a row, step by step.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from enum import Enum
from typing import Any, TYPE_CHECKING

from manip_kinematics.method.outputs import WrenchFrame
from manip_kinematics.model.names import topic_tokens

if TYPE_CHECKING:
    from manip_kinematics.model.description import Robot


# --- message types -------------------------------------------------------------------------------

TWIST_TYPE = 'geometry_msgs/msg/Twist'
ACCEL_TYPE = 'geometry_msgs/msg/Accel'
TWIST_STAMPED_TYPE = 'geometry_msgs/msg/TwistStamped'
ACCEL_STAMPED_TYPE = 'geometry_msgs/msg/AccelStamped'
WRENCH_STAMPED_TYPE = 'geometry_msgs/msg/WrenchStamped'
JOINT_STATE_TYPE = 'sensor_msgs/msg/JointState'
BOOL_TYPE = 'std_msgs/msg/Bool'


@dataclass(frozen=True)
class MessageShape:
    """
    What a row's value fills in a message type.

    ``fields``: the dotted paths of the fields, in order; each is a geometry_msgs/Vector3 (three
    numbers) or, with ``per_joint``, a float64 sequence of one number per joint (the type's
    ``name`` then carries the joint names), or, with ``boolean``, one ``bool`` (a uint8 in CDR).
    ``header``: the type starts with a std_msgs/Header (stamp and frame id).
    """

    fields: tuple[str, ...]
    header: bool = False
    per_joint: bool = False
    boolean: bool = False


MESSAGES: dict[str, MessageShape] = {
    TWIST_TYPE: MessageShape(('linear', 'angular')),
    ACCEL_TYPE: MessageShape(('linear', 'angular')),
    TWIST_STAMPED_TYPE: MessageShape(('twist.linear', 'twist.angular'), header=True),
    ACCEL_STAMPED_TYPE: MessageShape(('accel.linear', 'accel.angular'), header=True),
    WRENCH_STAMPED_TYPE: MessageShape(('wrench.force', 'wrench.torque'), header=True),
    JOINT_STATE_TYPE: MessageShape(('position', 'velocity', 'effort'), header=True,
                                   per_joint=True),
    BOOL_TYPE: MessageShape(('data',), boolean=True),
}


# --- values --------------------------------------------------------------------------------------


class Shape(Enum):
    """
    The shape of one sample of a value.

    A 3-vector, a 3-vector per joint, a number per joint; a flag (a boolean: 0.0 or 1.0 in the
    extended row, a ``bool`` field in the message), a flag per joint.
    """

    VECTOR = 'vector'
    JOINT_VECTORS = 'joint_vectors'
    JOINTS = 'joints'
    FLAG = 'flag'
    JOINT_FLAGS = 'joint_flags'


@dataclass(frozen=True)
class Source:
    """
    A value a row can carry.

    ``field``: where :class:`~manip_kinematics.method.outputs.Outputs` holds it (``gripper.<name>``
    or ``reactions.<name>``; ``link_field``: the field to take instead with ``wrench_frame`` link);
    ``''``: the caller hands it in with the sample (the joint state used, the estimate).
    """

    shape: Shape
    meaning: str
    field: str = ''
    link_field: str = ''

    def field_for(self, wrench_frame: WrenchFrame) -> str:
        """Return the ``Outputs`` field of this value for ``wrench_frame``."""
        if self.link_field and wrench_frame is WrenchFrame.LINK:
            return self.link_field
        return self.field


_V, _JV, _J = Shape.VECTOR, Shape.JOINT_VECTORS, Shape.JOINTS
FLAG_SHAPES = (Shape.FLAG, Shape.JOINT_FLAGS)
"""The shapes of boolean values (a ``bool`` field; a uint8 slot of the CDR templates)."""

SOURCES: dict[str, Source] = {
    'velocity': Source(_V, 'v_M, velocity of M (m/s), base axes', 'gripper.velocity'),
    'omega': Source(_V, 'omega, gripper angular velocity (rad/s), base axes', 'gripper.omega'),
    'acceleration': Source(_V, 'a_M, classical acceleration of M (m/s^2), base axes',
                           'gripper.acceleration'),
    'epsilon': Source(_V, 'epsilon = d omega/dt (rad/s^2), base axes', 'gripper.epsilon'),
    'velocity_local': Source(_V, 'v_M, gripper axes', 'gripper.velocity_local'),
    'omega_local': Source(_V, 'omega, gripper axes', 'gripper.omega_local'),
    'acceleration_local': Source(_V, 'a_M, gripper axes', 'gripper.acceleration_local'),
    'epsilon_local': Source(_V, 'epsilon, gripper axes', 'gripper.epsilon_local'),
    'force': Source(_JV, 'F_i on link i by link i-1 (N), base axes', 'reactions.force'),
    'moment': Source(_JV, 'M_i about O_i (N m), base axes', 'reactions.moment'),
    'force_local': Source(_JV, 'F_i, link i axes', 'reactions.force_local'),
    'moment_local': Source(_JV, 'M_i, link i axes', 'reactions.moment_local'),
    'wrench_force': Source(_JV, 'F_i in the axes wrench_frame names', 'reactions.force',
                           'reactions.force_local'),
    'wrench_moment': Source(_JV, 'M_i in the axes wrench_frame names', 'reactions.moment',
                            'reactions.moment_local'),
    'effort': Source(_J, 'drive efforts M_i . z_i (N m) or F_i . z_i (N)', 'reactions.effort'),
    'q': Source(_J, 'joint positions used (rad or m)'),
    'qd': Source(_J, 'joint velocities used (rad/s or m/s)'),
    'external_force': Source(_V, 'estimated external force at M (N), gripper axes'),
    'external_moment': Source(_V, 'estimated external moment about M (N m), gripper axes'),
    'effort_residual': Source(_J, 'measured joint torques minus the drive efforts'),
    'drive_effort': Source(_J, 'drive efforts: rigid body + friction + armature qdd + offset '
                           '(N m or N)'),
    # issue 22, docs/contact.md
    'external_torque': Source(_J, 'tau_ext of the momentum observer (N m or N)'),
    'contact': Source(Shape.FLAG, 'any joint in contact (collision detection)'),
    'contact_joints': Source(Shape.JOINT_FLAGS, 'each joint above its contact threshold'),
}
"""Every value a row can carry, by name (the row's ``value`` names them)."""


# --- the table -----------------------------------------------------------------------------------


class Frame(Enum):
    """
    The ``frame_id`` of a row's header (every frame id gets ``frame_prefix`` in front).

    Each is a frame whose origin is the point the row's numbers refer to and whose axes are the
    axes they are in (:data:`FRAME_MEANINGS`), so RViz, which draws a TwistStamped, AccelStamped or
    WrenchStamped at the origin of its frame and in its axes, draws it where it acts. The node
    publishes on TF the frames it introduces (:func:`introduced_frames`): those with base axes at
    a moving point, and a gripper frame that is no link of the URDF.
    """

    NONE = 'none'  # a type without a header
    BASE = 'base'  # the robot's base frame (a JointState's: its numbers refer to no point)
    GRIPPER = 'gripper'  # the gripper frame: origin M, gripper axes
    GRIPPER_BASE_AXES = 'gripper_base_axes'  # origin M, base axes: <gripper>_base_axes
    LINK = 'link'  # the frame of the link the row's joint moves: origin O_i, link i axes
    LINK_BASE_AXES = 'link_base_axes'  # origin O_i, base axes: <link>_base_axes
    WRENCH = 'wrench'  # LINK or LINK_BASE_AXES, as the wrench_frame parameter says


BASE_AXES_SUFFIX = '_base_axes'
"""Appended to the gripper's or a link's name for the frame at its origin with base axes."""

FRAME_MEANINGS: dict[Frame, tuple[str, str]] = {
    Frame.BASE: ('none (joint values)', 'base'),
    Frame.GRIPPER: ('M, the gripper centre', 'gripper'),
    Frame.GRIPPER_BASE_AXES: ('M, the gripper centre', 'base'),
    Frame.LINK: ('O_i, the origin of joint i', 'link i'),
    Frame.LINK_BASE_AXES: ('O_i, the origin of joint i', 'base'),
}
"""The point a frame's origin is, and the axes it has (docs/frames.md)."""

_M, _O = 'M', 'O_i'
VALUE_PLACES: dict[str, tuple[str, str]] = {
    'velocity': (_M, 'base'), 'omega': (_M, 'base'), 'acceleration': (_M, 'base'),
    'epsilon': (_M, 'base'), 'velocity_local': (_M, 'gripper'), 'omega_local': (_M, 'gripper'),
    'acceleration_local': (_M, 'gripper'), 'epsilon_local': (_M, 'gripper'),
    'force': (_O, 'base'), 'moment': (_O, 'base'), 'force_local': (_O, 'link'),
    'moment_local': (_O, 'link'), 'wrench_force': (_O, 'wrench'), 'wrench_moment': (_O, 'wrench'),
    'external_force': (_M, 'gripper'), 'external_moment': (_M, 'gripper'),
}
"""The point each vector value refers to and the axes it is in (``wrench``: as wrench_frame)."""
FRAME_PLACES: dict[Frame, tuple[str, str]] = {
    Frame.GRIPPER: (_M, 'gripper'), Frame.GRIPPER_BASE_AXES: (_M, 'base'),
    Frame.LINK: (_O, 'link'), Frame.LINK_BASE_AXES: (_O, 'base'), Frame.WRENCH: (_O, 'wrench'),
}
"""The point and axes of each frame a vector row may carry; :func:`table_problems` holds every
stamped row's values to its frame's."""


@dataclass(frozen=True)
class Gate:
    """A ``publish_*`` parameter: a row is published when every gate it names is true."""

    name: str
    default: bool
    description: str


@dataclass(frozen=True)
class Output:
    """
    One row of the table: one topic, or one per joint when ``topic`` holds :data:`JOINT`.

    ``value``: one name of :data:`SOURCES` per field of ``MESSAGES[type]``; ``gates``: the
    ``publish_*`` parameters that must all be true; ``estimate``: a row of the external wrench
    estimate, published only for inputs with a finite effort for every joint; ``contact``: an
    estimate row of the momentum observer and its collision detection (issue 22,
    docs/contact.md; :func:`contact_topics`), published with ``external_estimator``
    ``momentum_observer`` only, and not among :func:`external_topics`.
    """

    topic: str
    type: str  # noqa: A003 - the ROS message type name
    frame: Frame
    value: tuple[str, ...]
    gates: tuple[Gate, ...]
    estimate: bool = False
    contact: bool = False

    @property
    def per_joint(self) -> bool:
        """Whether the row is one topic per joint."""
        return JOINT in self.topic


JOINT = '<joint>'
"""Placeholder of a per-joint topic name, replaced by each joint's topic-name token."""

INPUT_TOPIC = 'joint_states'
TWIST_TOPIC = 'gripper/twist'
ACCEL_TOPIC = 'gripper/accel'
TWIST_LOCAL_TOPIC = 'gripper/twist_local'
ACCEL_LOCAL_TOPIC = 'gripper/accel_local'
TWIST_STAMPED_TOPIC = 'gripper/twist_stamped'
ACCEL_STAMPED_TOPIC = 'gripper/accel_stamped'
TWIST_LOCAL_STAMPED_TOPIC = 'gripper/twist_local_stamped'
ACCEL_LOCAL_STAMPED_TOPIC = 'gripper/accel_local_stamped'
REACTIONS_PREFIX = 'reactions/'
REACTIONS_TOPIC = REACTIONS_PREFIX + JOINT
EFFORTS_TOPIC = 'joint_efforts'
TOOL_WRENCH_TOPIC = 'tool_wrench'
"""Input: ``geometry_msgs/WrenchStamped``, a wrench on the gripper (a wrist F/T sensor)."""
EXTERNAL_WRENCH_TOPIC = 'gripper/external_wrench'
EFFORT_RESIDUAL_TOPIC = 'joint_efforts_residual'
EXTERNAL_TORQUES_TOPIC = 'joint_external_torques'
CONTACT_TOPIC = 'gripper/contact'
CONTACT_JOINT_TOPIC = 'contact/' + JOINT
DRIVE_EFFORTS_TOPIC = 'joint_efforts_drive'

UNSTAMPED = Gate('publish_unstamped', True,
                 'Publish gripper/twist, gripper/accel (and their _local forms).')
LOCAL = Gate('publish_local', True,
             'Publish the gripper-axes forms (*_local, *_local_stamped).')
STAMPED = Gate('publish_stamped', True,
               'Publish the stamped twins (*_stamped, *_local_stamped).')
REACTIONS = Gate('publish_reactions', True, 'Publish reactions/<joint> (WrenchStamped).')
EFFORTS = Gate('publish_efforts', True, 'Publish joint_efforts (JointState).')
EXTERNAL_WRENCH = Gate('publish_external_wrench', True,
                       'Publish gripper/external_wrench (WrenchStamped, gripper frame), estimated '
                       'from the measured efforts, for inputs with a finite effort for every '
                       'joint.')
EFFORT_RESIDUAL = Gate('publish_effort_residual', True,
                       'Publish joint_efforts_residual (JointState: measured joint torques minus '
                       'the drive efforts) for inputs with a finite effort for every joint.')
DRIVE_EFFORTS = Gate('publish_drive_efforts', True,
                     'Publish joint_efforts_drive (JointState: rigid-body efforts plus the drive '
                     "model's friction, armature qdd and offset) for inputs with a finite effort "
                     'for every joint.')
EXTERNAL_TORQUES = Gate('publish_external_torques', True,
                        'Publish joint_external_torques (JointState: effort tau_ext of the '
                        'momentum observer) with external_estimator momentum_observer, for '
                        'inputs with a finite effort for every joint.')
CONTACT = Gate('publish_contact', True,
               'Publish gripper/contact (Bool, one per sample: a joint is above its contact '
               'threshold) with external_estimator momentum_observer.')
CONTACT_JOINTS = Gate('publish_contact_joints', True,
                      'Publish contact/<joint> (Bool, one per sample: that joint is above its '
                      'contact threshold) with external_estimator momentum_observer.')

_NONE, _BASE, _GRIPPER, _WRENCH = Frame.NONE, Frame.BASE, Frame.GRIPPER, Frame.WRENCH
_AT_M = Frame.GRIPPER_BASE_AXES
_TW, _AC, _TWS, _ACS = TWIST_TYPE, ACCEL_TYPE, TWIST_STAMPED_TYPE, ACCEL_STAMPED_TYPE

TABLE: tuple[Output, ...] = (
    # topic                     type  frame     value: (linear, angular) or arrays      gates
    Output(TWIST_TOPIC, _TW, _NONE, ('velocity', 'omega'), (UNSTAMPED,)),
    Output(ACCEL_TOPIC, _AC, _NONE, ('acceleration', 'epsilon'), (UNSTAMPED,)),
    Output(TWIST_LOCAL_TOPIC, _TW, _NONE, ('velocity_local', 'omega_local'), (UNSTAMPED, LOCAL)),
    Output(ACCEL_LOCAL_TOPIC, _AC, _NONE, ('acceleration_local', 'epsilon_local'),
           (UNSTAMPED, LOCAL)),
    Output(TWIST_STAMPED_TOPIC, _TWS, _AT_M, ('velocity', 'omega'), (STAMPED,)),
    Output(ACCEL_STAMPED_TOPIC, _ACS, _AT_M, ('acceleration', 'epsilon'), (STAMPED,)),
    Output(TWIST_LOCAL_STAMPED_TOPIC, _TWS, _GRIPPER, ('velocity_local', 'omega_local'),
           (STAMPED, LOCAL)),
    Output(ACCEL_LOCAL_STAMPED_TOPIC, _ACS, _GRIPPER, ('acceleration_local', 'epsilon_local'),
           (STAMPED, LOCAL)),
    Output(REACTIONS_TOPIC, WRENCH_STAMPED_TYPE, _WRENCH, ('wrench_force', 'wrench_moment'),
           (REACTIONS,)),
    Output(EFFORTS_TOPIC, JOINT_STATE_TYPE, _BASE, ('q', 'qd', 'effort'), (EFFORTS,)),
    # the external wrench estimate (docs/external_loads.md)
    Output(EXTERNAL_WRENCH_TOPIC, WRENCH_STAMPED_TYPE, _GRIPPER,
           ('external_force', 'external_moment'), (EXTERNAL_WRENCH,), estimate=True),
    Output(EFFORT_RESIDUAL_TOPIC, JOINT_STATE_TYPE, _BASE, ('q', 'qd', 'effort_residual'),
           (EFFORT_RESIDUAL,), estimate=True),
    # the drive efforts (docs/drives.md), beside the measured ones they are compared with
    Output(DRIVE_EFFORTS_TOPIC, JOINT_STATE_TYPE, _BASE, ('q', 'qd', 'drive_effort'),
           (DRIVE_EFFORTS,), estimate=True),
    # the momentum observer's torques and collision detection (docs/contact.md)
    Output(EXTERNAL_TORQUES_TOPIC, JOINT_STATE_TYPE, _BASE, ('q', 'qd', 'external_torque'),
           (EXTERNAL_TORQUES,), estimate=True, contact=True),
    Output(CONTACT_TOPIC, BOOL_TYPE, _NONE, ('contact',), (CONTACT,), estimate=True,
           contact=True),
    Output(CONTACT_JOINT_TOPIC, BOOL_TYPE, _NONE, ('contact_joints',), (CONTACT_JOINTS,),
           estimate=True, contact=True),
)
"""Every output topic, in publication order (docs/outputs.md)."""


def table_problems(table: Iterable[Output]) -> list[str]:
    """Return what is wrong with the rows of ``table`` (empty when each row is consistent)."""
    problems = []
    names: set[str] = set()
    for row in table:
        where = f'{row.topic}: '
        shape = MESSAGES.get(row.type)
        if row.topic in names:
            problems.append(where + 'a second row of the same topic')
        names.add(row.topic)
        if shape is None:
            problems.append(where + f'no MessageShape for {row.type} in MESSAGES')
            continue
        if shape.header == (row.frame is Frame.NONE):
            problems.append(where + f'frame {row.frame.value} for a type with'
                            + ('' if shape.header else 'out') + ' a header')
        placed = True  # whether the frame can be held to the values' place (below)
        if row.frame in (Frame.LINK, Frame.LINK_BASE_AXES, Frame.WRENCH) and not row.per_joint:
            problems.append(where + f'frame {row.frame.value} needs a per-joint topic ({JOINT})')
            placed = False
        if len(row.value) != len(shape.fields):
            problems.append(where + f'{len(row.value)} values for the {len(shape.fields)} '
                            f'fields {", ".join(shape.fields)}')
        if not row.gates:
            problems.append(where + 'no gate')
        if row.contact and not row.estimate:
            problems.append(where + 'a contact row must be an estimate row')
        for name, field in zip(row.value, shape.fields):
            source = SOURCES.get(name)
            if source is None:
                problems.append(where + f'{name!r} is not a value of SOURCES')
                continue
            wanted = ((Shape.JOINTS,) if shape.per_joint
                      else (Shape.JOINT_FLAGS, Shape.FLAG) if shape.boolean and row.per_joint
                      else (Shape.FLAG,) if shape.boolean
                      else (Shape.JOINT_VECTORS, Shape.VECTOR) if row.per_joint
                      else (Shape.VECTOR,))
            if source.shape not in wanted:
                problems.append(where + f'{name} ({source.shape.value}) cannot fill {field}')
                continue
            if source.field and row.estimate:
                problems.append(where + f'{name} is computed, not part of the estimate')
            place = VALUE_PLACES.get(name)
            if (placed and shape.header and place is not None
                    and FRAME_PLACES.get(row.frame) != place):
                problems.append(where + f'{name} is at {place[0]} in {place[1]} axes; frame '
                                f'{row.frame.value} is not (docs/frames.md)')
    return problems


def _check(table: Iterable[Output]) -> None:
    problems = table_problems(table)
    if problems:
        raise ValueError('output table: ' + '; '.join(problems))


_check(TABLE)


# --- topics of a robot ---------------------------------------------------------------------------


@dataclass(frozen=True)
class Topic:
    """
    One output topic of a robot: relative name, ROS type name, ``frame_id`` (``None``: no header).

    ``row``: the table row it comes from; ``joint``: the joint's index for a per-joint row.
    """

    name: str
    type: str  # noqa: A003 - the ROS message type name
    frame_id: str | None
    row: Output | None = None
    joint: int = -1
    frame: Frame = Frame.NONE  # what frame_id is (WRENCH resolved by wrench_frame)


def topics_of(
    rows: Iterable[Output], robot: Robot, wrench_frame: WrenchFrame = WrenchFrame.LINK,
    frame_prefix: str = '',
) -> list[Topic]:
    """
    Return the topics of ``rows`` for ``robot``, in row order, a per-joint row joint by joint.

    Frame ids are ``frame_prefix + name`` (a plain concatenation, as robot_state_publisher's
    ``frame_prefix``): the base frame, the gripper frame, the link a joint moves, or one of these
    with :data:`BASE_AXES_SUFFIX` for the frame at its origin with base axes
    (:class:`Frame`; :attr:`Frame.WRENCH` is the link's frame or its base-axes twin as
    ``wrench_frame`` says).
    """
    base, gripper = frame_prefix + robot.base_frame, frame_prefix + robot.gripper.name
    names = {Frame.NONE: None, Frame.BASE: base, Frame.GRIPPER: gripper,
             Frame.GRIPPER_BASE_AXES: gripper + BASE_AXES_SUFFIX}
    wrench = Frame.LINK if wrench_frame is WrenchFrame.LINK else Frame.LINK_BASE_AXES
    tokens = topic_tokens(robot.joint_names)
    topics = []
    for row in rows:
        if not row.per_joint:
            topics.append(Topic(row.topic, row.type, names[row.frame], row, frame=row.frame))
            continue
        for j, (joint, token) in enumerate(zip(robot.joints, tokens)):
            link = frame_prefix + joint.link.name
            kind = wrench if row.frame is Frame.WRENCH else row.frame
            frame = {Frame.LINK: link, Frame.LINK_BASE_AXES: link + BASE_AXES_SUFFIX}.get(
                kind, names.get(kind))
            topics.append(Topic(row.topic.replace(JOINT, token), row.type, frame, row, j, kind))
    return topics


@dataclass(frozen=True)
class IntroducedFrame:
    """
    A frame that only the node knows, to publish on TF: ``name`` in ``parent`` (both prefixed).

    ``frame``: :attr:`Frame.GRIPPER_BASE_AXES` (parent the gripper frame) or
    :attr:`Frame.LINK_BASE_AXES` (parent the frame of link ``joint``): at the parent's origin,
    with the base frame's axes, so its rotation in the parent is ``R^T``, ``R`` the parent's
    rotation in the base frame, which changes with ``q``.
    """

    name: str
    parent: str
    frame: Frame
    joint: int = -1


FRAME_NAMES: dict[Frame, str] = {
    Frame.BASE: '<base>', Frame.GRIPPER: '<gripper>',
    Frame.GRIPPER_BASE_AXES: '<gripper>' + BASE_AXES_SUFFIX, Frame.LINK: '<link_i>',
    Frame.LINK_BASE_AXES: '<link_i>' + BASE_AXES_SUFFIX,
}
"""Each frame's name, as docs/frames.md writes it (before ``frame_prefix``)."""


def frame_rows(table: Iterable[Output] = TABLE) -> list[tuple[str, str, str, str, str]]:
    """
    Return the frame table of docs/frames.md: topic, ``wrench_frame``, frame, point, axes.

    One row per stamped topic, two for :attr:`Frame.WRENCH` (``wrench_frame`` ``link`` and
    ``base``; ``''`` where it does not matter).
    """
    rows = []
    for row in table:
        if row.frame is Frame.NONE:
            continue
        kinds = ([('link', Frame.LINK), ('base', Frame.LINK_BASE_AXES)]
                 if row.frame is Frame.WRENCH else [('', row.frame)])
        for wrench_frame, kind in kinds:
            point, axes = FRAME_MEANINGS[kind]
            rows.append((row.topic, wrench_frame, FRAME_NAMES[kind], point, axes))
    return rows


def introduced_frames(topics: Iterable[Topic], robot: Robot,
                      frame_prefix: str = '') -> list[IntroducedFrame]:
    """Return the base-axes frames that ``topics`` name, once each, in topic order."""
    found: dict[str, IntroducedFrame] = {}
    for topic in topics:
        if topic.frame_id is None or topic.frame_id in found:
            continue
        if topic.frame is Frame.GRIPPER_BASE_AXES:
            parent = frame_prefix + robot.gripper.name
            found[topic.frame_id] = IntroducedFrame(topic.frame_id, parent, topic.frame)
        elif topic.frame is Frame.LINK_BASE_AXES:
            parent = frame_prefix + robot.joints[topic.joint].link.name
            found[topic.frame_id] = IntroducedFrame(topic.frame_id, parent, topic.frame,
                                                    topic.joint)
    return list(found.values())


def output_topics(
    robot: Robot, wrench_frame: WrenchFrame = WrenchFrame.LINK, frame_prefix: str = '',
    table: Sequence[Output] = TABLE,
) -> list[Topic]:
    """
    Return every topic the node publishes for each sample, in publication order.

    Stamped gripper twins carry the frame at M with base axes (``*_stamped``:
    ``<gripper>_base_axes``) or the gripper frame (``*_local_stamped``). ``reactions/<joint>``
    carries the frame of the link that joint moves (origin O_i), or the frame at O_i with base
    axes (``<link>_base_axes``) when ``wrench_frame`` is ``BASE``; ``<joint>`` is the joint's
    topic-name token (:func:`~manip_kinematics.model.names.topic_tokens`: the name itself when it
    is a valid token). ``joint_efforts`` carries the base frame. Every frame id is
    ``frame_prefix + name``, a plain concatenation with no separator added, as
    robot_state_publisher prefixes each frame it publishes (``frame_prefix`` parameter).
    """
    return topics_of([r for r in table if not r.estimate], robot, wrench_frame, frame_prefix)


def external_topics(
    robot: Robot, frame_prefix: str = '', table: Sequence[Output] = TABLE,
) -> list[Topic]:
    """
    Return the topics of the external wrench estimate (the ``estimate`` rows).

    They are published for samples whose JointState carries a finite effort for every joint:
    ``gripper/external_wrench`` (the estimated wrench on the gripper, gripper frame: force at M,
    moment about M, gripper axes) and ``joint_efforts_residual`` (measured minus model efforts,
    base frame as ``joint_efforts``). Frame ids are prefixed as in :func:`output_topics`.
    """
    return topics_of([r for r in table if r.estimate and not r.contact], robot, WrenchFrame.LINK,
                     frame_prefix)


def contact_topics(
    robot: Robot, frame_prefix: str = '', table: Sequence[Output] = TABLE,
) -> list[Topic]:
    """
    Return the topics of the momentum observer and its collision detection (the ``contact`` rows).

    ``joint_external_torques`` (JointState, base frame: the joint state used and, as ``effort``,
    ``tau_ext``), ``gripper/contact`` (Bool: any joint in contact) and ``contact/<joint>`` (Bool:
    that joint in contact), published with ``external_estimator`` ``momentum_observer``
    (docs/contact.md). Frame ids are prefixed as in :func:`output_topics`.
    """
    return topics_of([r for r in table if r.contact], robot, WrenchFrame.LINK, frame_prefix)


def selected_topics(topics: Iterable[Topic], flags: Mapping[str, Any]) -> list[Topic]:
    """Return the topics whose row's gates are all true in ``flags`` (``publish_*`` values)."""
    keep = []
    for topic in topics:
        if topic.row is None:
            raise ValueError(f'{topic.name}: not a topic of the output table')
        if all(flags[gate.name] for gate in topic.row.gates):
            keep.append(topic)
    return keep


def gates(table: Iterable[Output] = TABLE, estimate: bool = False) -> tuple[Gate, ...]:
    """Return the gates of the rows (``estimate`` rows or the others), in order of first use."""
    found: dict[str, Gate] = {}
    for row in table:
        if row.estimate == estimate:
            for gate in row.gates:
                if found.setdefault(gate.name, gate) != gate:
                    raise ValueError(f'gate {gate.name}: two different definitions')
    return tuple(found.values())


def carrying(
    wanted: Sequence[str], table: Iterable[Output] = TABLE, stamped: bool = True,
    estimate: bool = False,
) -> dict[str, tuple[Output, str]]:
    """
    Return, for each value in ``wanted``, the first row that carries it, and the field it fills.

    ``stamped``: rows with a header only (samples of several topics join by stamp);
    ``estimate``: among the estimate rows (else the others). A value that no row carries is
    left out.
    """
    found: dict[str, tuple[Output, str]] = {}
    for row in table:
        shape = MESSAGES[row.type]
        if row.estimate != estimate or (stamped and not shape.header):
            continue
        for name, field in zip(row.value, shape.fields):
            if name in wanted and name not in found:
                found[name] = (row, field)
    return found


GRIPPER_FIELDS: dict[str, tuple[str, str]] = {
    row.topic: (SOURCES[row.value[0]].field[len('gripper.'):],
                SOURCES[row.value[1]].field[len('gripper.'):])
    for row in TABLE
    if all(SOURCES[v].field.startswith('gripper.') for v in row.value)
}
"""Gripper topic -> the :class:`GripperMotion` fields of its (linear, angular) parts."""
