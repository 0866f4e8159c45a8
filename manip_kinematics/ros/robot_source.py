"""
Where the node's robot comes from, and its payload parameters.

:class:`RobotSource` reads the source parameters (``params.SOURCE_SPECS``): a YAML description
or bundled name (``description``), a URDF file (``urdf_path``), a URDF string
(``robot_description``), or a URDF that arrives on a transient-local topic
(``robot_description_topic``, as robot_state_publisher latches it). Every problem is a
:class:`~manip_kinematics.errors.Problem` whose path starts with the parameter that named the
source (:meth:`DescriptionError.named <manip_kinematics.errors.DescriptionError.named>`).
A URDF's warnings (:class:`~manip_kinematics.model.urdf.UrdfWarning`) go to the node's logger, so
to /rosout, not to Python's ``warnings``. :class:`PayloadParameters` declares the ``payload.*``
parameters with the robot's payload as their defaults, and checks a change before it takes
effect.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any
import warnings

from manip_kinematics.errors import DescriptionError, Problem
from manip_kinematics.model.description import load_description, RigidBody, Robot
from manip_kinematics.model.payload import (
    inertia_terms,
    parse_payload,
    PAYLOAD_PARAMETERS,
    payload_rejection,
    PayloadValues,
)
from manip_kinematics.ros.params import declare, ParameterError, payload_specs
from manip_kinematics.ros.qos_events import subscription_events
from manip_kinematics.ros.tf import StaticFrame
import numpy as np
from rcl_interfaces.msg import SetParametersResult
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from std_msgs.msg import String

URDF_SOURCES = ('urdf_path', 'robot_description', 'robot_description_topic')
#: Shortest period (s) between two log lines about descriptions arriving on the topic.
LOG_THROTTLE_S = 5.0


def gripper_frame_hint(prefix: str, tip_link: str, gripper: str, offset: Sequence[float]) -> str:
    """
    Tell a user whose gripper frame is not a link of the URDF how to put it into the TF tree.

    For a node that cannot publish it itself (no tf2_msgs). The command is tf2_ros's on Jazzy:
    ``--x ... --yaw`` in the URDF's fixed-axis roll-pitch-yaw, ``--frame-id``,
    ``--child-frame-id``.
    """
    axes = ('x', 'y', 'z', 'roll', 'pitch', 'yaw')
    values = ' '.join(f'--{axis} {float(v):g}' for axis, v in zip(axes, offset))
    return (f'gripper frame {prefix + gripper!r} (tip_offset from {prefix + tip_link!r}) is not '
            'a link of the URDF; to put it into the TF tree: ros2 run tf2_ros '
            f'static_transform_publisher {values} --frame-id {prefix + tip_link} '
            f'--child-frame-id {prefix + gripper}')


def named(parameter: str, error: DescriptionError) -> list[Problem]:
    """Return the description's problems as seen from the parameter that named its source."""
    return error.named(parameter) or [Problem(parameter, str(error))]


def topic_problem(node: Node, name: str) -> str:
    """Return why ``name`` cannot be a topic of ``node`` (rclpy's validation), or ``''``."""
    try:
        node.resolve_topic_name(name)
    except Exception as error:  # rclpy raises InvalidTopicNameException, RCLError, ValueError
        return str(error).splitlines()[0]
    return ''


def _urdf_loader() -> Any:
    """Return ``urdf.robot_from_urdf``, imported only when a URDF source is used."""
    from manip_kinematics.model.urdf import robot_from_urdf

    return robot_from_urdf


def _urdf_warning() -> Any:
    """Return ``urdf.UrdfWarning``, imported on use."""
    from manip_kinematics.model.urdf import UrdfWarning

    return UrdfWarning


def _urdf_reader() -> Any:
    """Return ``urdf.read_urdf_file`` (bounded size, bytes), imported on use."""
    from manip_kinematics.model.urdf import read_urdf_file

    return read_urdf_file


class RobotSource:
    """
    The robot of ``node`` from the source parameters ``values`` (frame ids get ``frame_prefix``).

    :meth:`load` returns the robot, or ``None`` when it comes from the topic: then
    :meth:`subscribe` waits for it, and :attr:`waiting` says why there is no robot yet.
    """

    def __init__(self, node: Node, values: dict[str, Any], frame_prefix: str) -> None:
        self.values = values
        self.waiting = ''
        self._node = node
        self._frame_prefix = frame_prefix
        self._text: str | None = None
        self._started = False
        self.ignored_changes = 0  # descriptions that changed on the topic after the start
        self.invalid = 0  # invalid descriptions on the topic before it
        #: Frames of the robot that no link of its URDF is (the gripper with a tip offset),
        #: which the node publishes on /tf_static (:mod:`~manip_kinematics.ros.tf`).
        self.static_frames: list[StaticFrame] = []

    def load(self) -> Robot | None:
        """Return the robot from the configured source; ``None`` when it comes from a topic."""
        source = self.values
        given = [key for key in URDF_SOURCES if source[key]]
        if len(given) > 1:
            sources = ', '.join(given)
            raise ParameterError([Problem(key, f'give only one URDF source, got {sources}')
                                  for key in given[1:]])
        if not given:
            try:
                return load_description(source['description'])
            except DescriptionError as error:
                raise ParameterError(named('description', error)) from None
        problems = [Problem(key, f'required with {given[0]}')
                    for key in ('base_link', 'tip_link') if not source[key]]
        try:
            _urdf_loader()
        except ImportError as error:
            problems.append(Problem(given[0], f'URDF support is not available ({error})'))
        if problems:
            raise ParameterError(problems)
        if given[0] == 'robot_description_topic':
            return None
        try:
            if given[0] == 'urdf_path':  # bytes: expat honours the file's encoding declaration
                text: str | bytes = _urdf_reader()(source['urdf_path'])
                where = source['urdf_path']
            else:
                text, where = source['robot_description'], 'robot_description'
            return self.from_urdf(text, where)
        except DescriptionError as error:
            raise ParameterError(named(given[0], error)) from None

    def from_urdf(self, text: str | bytes, where: str) -> Robot:
        """Return the robot of the URDF ``text`` (from ``where``) by the source parameters."""
        s = self.values
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter('always', _urdf_warning())
            try:
                robot: Robot = _urdf_loader()(
                    text, s['base_link'], s['tip_link'], tuple(s['tip_offset']),
                    s['off_chain_links'], source=where, gripper_frame=s['gripper_frame'],
                )
            finally:
                self._log_warnings(caught)
        self.static_frames = []
        if robot.gripper.name != s['tip_link']:  # a frame of its own: the node publishes it
            self.static_frames = [StaticFrame(s['tip_link'], robot.gripper.name,
                                              tuple(float(v) for v in s['tip_offset']))]
        return robot

    def _log_warnings(self, caught: list[warnings.WarningMessage]) -> None:
        """
        Log the URDF's warnings (``UrdfWarning``) through the node's logger, so /rosout has them.

        Any other warning raised while loading goes back to Python's warnings, as it came.
        """
        urdf_warning = _urdf_warning()
        for warning in caught:
            if issubclass(warning.category, urdf_warning):
                self._node.get_logger().warning(str(warning.message))
            else:
                warnings.warn_explicit(warning.message, warning.category, warning.filename,
                                       warning.lineno, source=warning.source)

    def subscribe(self, start: Callable[[Robot], None],
                  fault: Callable[[str, str], None]) -> None:
        """Wait for the URDF on the topic; ``start`` the robot of the first valid one."""
        self._start, self._fault = start, fault
        topic = self.values['robot_description_topic']
        latched = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                             durability=DurabilityPolicy.TRANSIENT_LOCAL)
        self._node.create_subscription(String, topic, self._on_description, latched,
                                       event_callbacks=subscription_events(self._node, topic))
        self.waiting = f'waiting for the robot description on {topic}'
        self._node.get_logger().info(self.waiting + '; nothing is published until it arrives')

    def _on_description(self, message: String) -> None:
        """Start on the first valid URDF from the topic; a later change needs a restart."""
        if message.data == self._text:
            return
        self._text = message.data
        logger, topic = self._node.get_logger(), self.values['robot_description_topic']
        if self._started:
            self.ignored_changes += 1
            logger.warning(f'robot description changed on the topic ({self.ignored_changes} '
                           'change(s) so far); restart the node to use it '
                           '(kinematics_lifecycle_node applies it by a reconfigure)',
                           throttle_duration_sec=LOG_THROTTLE_S)
            return
        try:
            robot = self.from_urdf(message.data, topic)
            self._start(robot)
        except (DescriptionError, ParameterError) as error:
            self.invalid += 1
            self.waiting = 'the robot description on the topic is invalid (see log)'
            logger.error(f'{topic} ({self.invalid} invalid so far): {error}',
                         throttle_duration_sec=LOG_THROTTLE_S)
            return
        except Exception as error:  # never let a message kill the node
            self._started = True  # it may have started in part: never start twice
            self.waiting = 'the robot description on the topic could not be used (see log)'
            self._fault('internal_error', f'robot description from the topic failed: {error!r}')
            return
        self._started, self.waiting = True, ''
        logger.info(f'robot description received: {robot.name}, {robot.dof} joints')


def payload_change(before: RigidBody, after: RigidBody) -> str:
    """
    Say what changed from payload ``before`` to ``after``: mass, COM, inertia (about the COM).

    >>> payload_change(RigidBody(1.0, np.zeros(3), np.zeros((3, 3))),
    ...                RigidBody(1.0, np.array([0.0, 0.0, 0.1]), np.zeros((3, 3))))
    'com [0, 0, 0] -> [0, 0, 0.1] m (mass 1 kg)'
    """
    def vector(values: Any) -> str:
        return '[' + ', '.join(f'{float(v):g}' for v in values) + ']'

    parts = []
    if after.mass != before.mass:
        parts.append(f'mass {before.mass:g} -> {after.mass:g} kg')
    if not np.array_equal(after.com, before.com):
        parts.append(f'com {vector(before.com)} -> {vector(after.com)} m')
    if not np.array_equal(after.inertia, before.inertia):
        terms = inertia_terms(np.asarray(after.inertia))
        parts.append('inertia about the COM -> '
                     + ', '.join(f'{k} {v:g}' for k, v in terms.items()) + ' kg m^2')
    if not parts:
        return f'the same values (mass {after.mass:g} kg)'
    text = '; '.join(parts)
    return text if after.mass != before.mass else f'{text} (mass {after.mass:g} kg)'


class PayloadParameters:
    """
    The ``payload.*`` parameters of ``node``, their defaults the payload of ``robot``.

    :attr:`body` is the payload the outputs use; :attr:`problems` what was wrong at start-up.
    :meth:`check` refuses a change that is not physical (the old payload is kept); :meth:`apply`
    then makes an accepted one the payload.
    """

    def __init__(self, node: Node, robot: Robot | None) -> None:
        self.specs = payload_specs(robot.payload if robot else RigidBody.massless())
        payload, found = declare(node, self.specs)
        self.problems: list[Problem] = list(found)
        self.values = PayloadValues(
            payload['payload.mass'], payload['payload.com'],
            {name.rsplit('.', 1)[1]: payload[name] for name in PAYLOAD_PARAMETERS[2:]},
        )
        self.body = RigidBody.massless()
        self.last_change = ''
        try:
            self.body = parse_payload(self.values)
        except DescriptionError as error:
            self.problems += error.items
        self._pending: tuple[PayloadValues, RigidBody] | None = None

    def check(self, parameters: list[Parameter]) -> SetParametersResult:
        """Refuse a payload that is not physical (reason returned, old payload kept)."""
        changes = {p.name: p.value for p in parameters if p.name in PAYLOAD_PARAMETERS}
        self._pending = None
        if changes:
            candidate = self.values.with_changes(changes)
            try:
                body = parse_payload(candidate)
            except DescriptionError as error:
                return SetParametersResult(successful=False, reason=payload_rejection(error))
            self._pending = (candidate, body)
        return SetParametersResult(successful=True)

    def apply(self) -> bool:
        """
        Make the change :meth:`check` accepted the payload; whether there was one.

        :attr:`last_change` then says what changed (:func:`payload_change`).
        """
        if self._pending is None:
            return False
        before = self.body
        (self.values, self.body), self._pending = self._pending, None
        self.last_change = payload_change(before, self.body)
        return True
