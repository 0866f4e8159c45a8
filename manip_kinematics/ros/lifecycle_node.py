r"""
The ``kinematics_lifecycle_node``: the same node as a managed (lifecycle) node.

    ros2 run manip_kinematics kinematics_lifecycle_node --ros-args -p urdf_path:=arm.urdf \\
        -p base_link:=base_link -p tip_link:=tool0
    ros2 lifecycle set /manip_kinematics configure    # loads and checks the robot
    ros2 lifecycle set /manip_kinematics activate     # starts the outputs (and its TF frames)
    ros2 lifecycle set /manip_kinematics deactivate   # stops them
    ros2 lifecycle set /manip_kinematics cleanup      # forgets the robot

The transitions (rclpy.lifecycle, the services of lifecycle_msgs):

- **configure** reads the robot source parameters as they are now (``description``, ``urdf_path``,
  ``robot_description``, ``robot_description_topic``, ``base_link``, ``tip_link``,
  ``tip_offset``, ``gripper_frame``, ``off_chain_links``: writable here, unlike in the plain
  node), loads the robot and checks it and the output topic names; a problem fails the
  transition (the node stays unconfigured) and is logged naming its parameter. With
  ``robot_description_topic`` the latest URDF received on that topic (subscribed at start-up,
  transient local, as robot_state_publisher latches it) is the one loaded; none yet fails. A
  topic changed since is subscribed by the configure that finds it (forgetting the old topic's
  URDF), which therefore fails: the next one, once the URDF has arrived, loads it.
- **activate** creates the output publishers, the ``joint_states`` subscription and the TF
  frames (:meth:`KinematicsNode._start`); **deactivate** destroys them; **cleanup** forgets the
  robot; **shutdown** stops everything.

So a new robot description (a new ``urdf_path`` or ``robot_description``, or a new URDF on the
topic) is applied by deactivate, cleanup, configure, activate, in the same process. The other
parameters are read once, at start-up, as in the plain node (an invalid one ends the process with
exit status 2); the ``payload.*`` parameters start massless and, while they are, a configure
makes a description's payload theirs. /diagnostics is
published in every state and says, while there are no outputs, which state the node is in.
The plain ``kinematics_node`` stays the default.
"""

from __future__ import annotations

from collections.abc import Sequence
import dataclasses
import sys
from typing import Any

from manip_kinematics.errors import DescriptionError, Problem
from manip_kinematics.model.description import RigidBody, Robot
from manip_kinematics.ros.node import help_text, KinematicsNode, NODE_NAME, selected_topics
from manip_kinematics.ros.params import (
    ParameterError,
    ParameterSpec,
    payload_specs,
    SOURCE_SPECS,
    wants_help,
)
from manip_kinematics.ros.qos_events import subscription_events
from manip_kinematics.ros.robot_source import named, RobotSource, topic_problem
from manip_kinematics.ros.runner import run_node
from manip_kinematics.wire.output_table import output_topics
from rclpy.impl.rcutils_logger import RcutilsLogger
from rclpy.lifecycle import LifecycleNode, LifecycleState, TransitionCallbackReturn
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from rclpy.subscription import Subscription
from std_msgs.msg import String

__all__ = ['HELP_SUMMARY', 'KinematicsLifecycleNode', 'main']

#: The source parameters, writable: a reconfigure reads them anew.
WRITABLE_SOURCE_SPECS = tuple(dataclasses.replace(s, read_only=False) for s in SOURCE_SPECS)
#: What ``kinematics_lifecycle_node --help`` says the node does.
HELP_SUMMARY = (
    'kinematics_node as a managed (lifecycle) node; it starts unconfigured. ros2 lifecycle set '
    '/manip_kinematics configure (loads and checks the robot from the source parameters as they '
    'are then), activate (starts the outputs), deactivate (stops them), cleanup (forgets the '
    'robot). The robot source parameters (description ... off_chain_links, marked [runtime]) '
    'apply at the next configure (a new robot_description_topic is subscribed by it); the '
    'others are read once, at start-up.'
)
_LATCHED = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                      durability=DurabilityPolicy.TRANSIENT_LOCAL)


class KinematicsLifecycleNode(KinematicsNode, LifecycleNode):
    """
    :class:`KinematicsNode` as a managed node (see the module docstring).

    ``KinematicsLifecycleNode(context=ctx, parameter_overrides=[...])``; it starts unconfigured.
    Raises :class:`ParameterError` when a parameter other than the robot source's is bad.
    """

    def __init__(self, node_name: str = NODE_NAME, **kwargs: Any) -> None:
        self._configured: Robot | None = None
        self._description_text: str | None = None
        self._description_topic = ''  # the topic followed now ('' = none)
        self._description_subscription: Subscription | None = None
        self._state_note = 'unconfigured (lifecycle: configure, then activate)'
        super().__init__(node_name, **kwargs)

    def _log(self) -> RcutilsLogger:
        logger: RcutilsLogger = Node.get_logger(self)  # typed; LifecycleNode's MRO entry is not
        return logger

    # -- KinematicsNode's hooks ------------------------------------------------------------

    def _source_specs(self) -> tuple[ParameterSpec, ...]:
        return WRITABLE_SOURCE_SPECS

    def _load_robot(self) -> Robot | None:
        """Load nothing at start-up: configure does."""
        return None

    def _begin(self, robot: Robot | None) -> None:
        """Wait for configure; keep the latest URDF on the description topic, if one is set."""
        self._source.waiting = self._state_note
        self._follow(self._source.values['robot_description_topic'])

    def _follow(self, topic: str) -> bool:
        """
        Keep the latest URDF on ``topic`` (``''``: none); return whether it was not followed yet.

        A new topic forgets the URDF of the one before: only what arrives on it counts.
        """
        if topic == self._description_topic:
            return False
        if self._description_subscription is not None:
            self.destroy_subscription(self._description_subscription)
            self._description_subscription = None
        self._description_text = None
        self._description_topic = topic
        if topic:
            self._description_subscription = self.create_subscription(
                String, topic, self._on_description, _LATCHED,
                event_callbacks=subscription_events(self, topic))
        return True

    def _on_description(self, message: String) -> None:
        changed = message.data != self._description_text
        self._description_text = message.data
        if changed and self._configured is not None:
            self._log().info(
                'a new robot description arrived: it is applied by the next configure '
                '(deactivate, cleanup, configure, activate)')

    # -- transitions ------------------------------------------------------------------------

    def on_configure(self, state: LifecycleState) -> TransitionCallbackReturn:
        """Load and check the robot from the source parameters as they are now."""
        try:
            self._configured = self._configured_robot()
        except ParameterError as error:
            self._log().error(f'configure failed: {error}')
            return TransitionCallbackReturn.FAILURE
        except Exception as error:  # noqa: BLE001 - a transition fails, the node lives on
            self._log().error(f'configure failed: {error!r}')
            return TransitionCallbackReturn.FAILURE
        robot = self._configured
        if _massless(self.payload) and not _massless(robot.payload):  # the description's
            specs = payload_specs(robot.payload)
            self.set_parameters([Parameter(s.name, value=s.default) for s in specs])
        self._set_note(f'inactive: {robot.name} configured (lifecycle: activate)')
        self._log().info(f'configured: {robot.name}, {robot.dof} joints')
        return TransitionCallbackReturn.SUCCESS

    def on_activate(self, state: LifecycleState) -> TransitionCallbackReturn:
        """Start the outputs for the configured robot."""
        assert self._configured is not None
        try:
            self._start(self._configured)
        except ParameterError as error:
            self._log().error(f'activate failed: {error}')
            self._stop()
            return TransitionCallbackReturn.FAILURE
        self._set_note('')
        return super().on_activate(state)

    def on_deactivate(self, state: LifecycleState) -> TransitionCallbackReturn:
        """Stop the outputs; the robot stays configured."""
        self._stop()
        robot = self._configured
        self._set_note(f"inactive: {robot.name if robot else ''} configured (lifecycle: activate)")
        return super().on_deactivate(state)

    def on_cleanup(self, state: LifecycleState) -> TransitionCallbackReturn:
        """Forget the robot."""
        self._stop()
        self._configured = None
        self._set_note('unconfigured (lifecycle: configure, then activate)')
        return TransitionCallbackReturn.SUCCESS

    def on_shutdown(self, state: LifecycleState) -> TransitionCallbackReturn:
        """Stop everything."""
        self._stop()
        self._configured = None
        self._set_note('shut down')
        return TransitionCallbackReturn.SUCCESS

    @property
    def latest_description(self) -> str | None:
        """Return the latest URDF received on ``robot_description_topic`` (``None``: none)."""
        return self._description_text

    @property
    def configured_robot(self) -> Robot | None:
        """Return the robot configure loaded (``None`` while unconfigured)."""
        return self._configured

    # -- configure's work -------------------------------------------------------------------

    def _set_note(self, note: str) -> None:
        self._state_note = self._source.waiting = note

    def _configured_robot(self) -> Robot:
        """Return the robot of the source parameters now; ParameterError names each problem."""
        values, problems = self._source_values()
        if problems:
            raise ParameterError(problems)
        topic = values['robot_description_topic']
        if topic and (reason := topic_problem(self, topic)):
            raise ParameterError([Problem('robot_description_topic', reason)])
        newly = self._follow(topic)  # a topic set since the last configure is subscribed now
        prefix = self._settings['frame_prefix']
        self._source = RobotSource(self, values, prefix)
        robot = self._source.load()
        if robot is None:  # the description topic
            if self._description_text is None:
                later = ' (subscribed now: configure again once it has arrived)' if newly else ''
                raise ParameterError([Problem(
                    'robot_description_topic',
                    f'no robot description received on {topic} yet{later}')])
            try:
                robot = self._source.from_urdf(self._description_text, topic)
            except DescriptionError as error:
                raise ParameterError(named('robot_description_topic', error)) from None
        topics = selected_topics(output_topics(robot, self._wrench_frame, prefix), self._settings)
        invalid = [Problem(topic.name, reason) for topic in topics
                   if (reason := topic_problem(self, topic.name))]
        if invalid:
            raise ParameterError(invalid)
        return robot

    def _source_values(self) -> tuple[dict[str, Any], list[Problem]]:
        """Return the source parameters' values now, and the problems of those out of bounds."""
        values: dict[str, Any] = {}
        problems: list[Problem] = []
        for spec in WRITABLE_SOURCE_SPECS:
            value = self.get_parameter(spec.name).value
            if isinstance(spec.default, list):
                value = [float(v) for v in value]
            problem = spec.problem(value)
            if problem is not None:
                problems.append(problem)
            values[spec.name] = value
        return values, problems


def _massless(body: RigidBody) -> bool:
    return body.mass == 0.0 and not body.com.any() and not body.inertia.any()


def main(args: Sequence[str] | None = None) -> int:
    """
    Run ``ros2 run manip_kinematics kinematics_lifecycle_node``; return the exit status.

    0, or 2 for a bad configuration of a parameter read at start-up. It starts unconfigured.
    ``-h``/``--help`` (before ``--ros-args``) prints the usage and every parameter and exits 0
    without starting anything (no ``rclpy.init``).

    Example: ``main(['--help'])`` prints ``usage: ros2 run manip_kinematics
    kinematics_lifecycle_node ...`` and returns 0.
    """
    if wants_help(args):
        print(help_text('kinematics_lifecycle_node', HELP_SUMMARY, WRITABLE_SOURCE_SPECS), end='')
        return 0
    return run_node(KinematicsLifecycleNode, args, NODE_NAME)


if __name__ == '__main__':
    sys.exit(main())
