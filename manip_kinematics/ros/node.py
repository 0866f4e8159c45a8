"""
The ``kinematics_node``: a thin rclpy adapter over the core.

    joint_states (bytes) --JointStateReader--> --JointStream--> q, qd, qdd --Computer-->
        Outputs --SerializedOutputMessages--> topics (bytes)

It declares the parameters (:mod:`~manip_kinematics.ros.params`), loads the robot
(:mod:`~manip_kinematics.ros.robot_source`), subscribes to ``joint_states`` raw, hands the bytes to
the stream and the computer (or, for a steady input, to the compiled
:mod:`~manip_kinematics.compiled.fast_path` in one call), and publishes the topics of
:func:`~manip_kinematics.method.outputs.output_topics` (minus those the ``publish_*`` flags switch
off) with the input's stamp, serialized. ``/diagnostics`` comes on a steady timer
(:mod:`~manip_kinematics.ros.diagnostics`). The frames the outputs name that no link of the URDF
is go on TF (:mod:`~manip_kinematics.ros.tf`), fed by the same reader (the node has one
``joint_states`` subscription). A backlog (inputs queued behind the one being
handled) is taken in the same callback: up to ``BACKLOG_BATCH - 1`` more inputs through the stream
in order, their samples in one computer call, published in order. ``main()`` runs it
(:mod:`~manip_kinematics.ros.runner`). Stamps are integer nanoseconds from the input bytes to the
outputs, so an output's stamp is exactly its input's; the zero-stamp rule is the stream's.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
import dataclasses
import sys
import time
from typing import Any

from diagnostic_msgs.msg import DiagnosticArray
from manip_kinematics.compiled import kernel
from manip_kinematics.errors import Problem
from manip_kinematics.method.outputs import WrenchFrame
from manip_kinematics.model.description import RigidBody, Robot
from manip_kinematics.model.names import renamed
from manip_kinematics.ros.diagnostics import (
    EXTERNAL_LOADS_TASK,
    JOINT_STATES_TASK,
    NodeCounters,
    Reporter,
    status_name,
)
from manip_kinematics.ros.external_node import ExternalWiring
from manip_kinematics.ros.live_path import LivePath
from manip_kinematics.ros.messages import (
    diagnostic_status,
    MESSAGE_TYPES,
    OutputMessages,
    SerializedOutputMessages,
)
from manip_kinematics.ros.params import (
    declare,
    EXTERNAL_SPECS,
    integer_widening,
    OUTPUT_SPECS,
    parameter_help,
    ParameterError,
    ParameterSpec,
    payload_specs,
    PROCESS_NOISE,
    SOURCE_SPECS,
    STREAM_PARAMETERS,
    stream_specs,
    wants_help,
)
from manip_kinematics.ros.qos_events import publisher_events, subscription_events, WARN_THROTTLE_S
from manip_kinematics.ros.robot_source import (
    gripper_frame_hint,
    PayloadParameters,
    RobotSource,
    topic_problem,
)
from manip_kinematics.ros.runner import run_node
from manip_kinematics.ros.tf import FramePublisher, StaticFrame, tf_message_type
from manip_kinematics.stream.joint_stream import Fit, JointStream, StreamConfig, StreamStats
from manip_kinematics.wire import output_table
from manip_kinematics.wire import output_table as contract
from manip_kinematics.wire.cdr import TemplateError
from manip_kinematics.wire.output_table import introduced_frames, output_topics, Topic
from rcl_interfaces.msg import SetParametersResult
from rclpy.clock import Clock
from rclpy.clock_type import ClockType
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import qos_profile_sensor_data, QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import JointState
from std_msgs.msg import Header

__all__ = [
    'BACKLOG_BATCH', 'HELP_NOTES', 'INPUT_DEPTH', 'KinematicsNode', 'NODE_NAME', 'OUTPUT_DEPTH',
    'help_text', 'main', 'node_parameter_specs', 'selected_topics',
]

NODE_NAME = 'manip_kinematics'
DIAGNOSTICS_TOPIC = '/diagnostics'
INPUT_DEPTH = 100  # 0.1 s of input at 1 kHz, so a scheduling stall does not drop samples
OUTPUT_DEPTH = 10
#: Counters of the node itself, next to the stream's rejection reasons.
NODE_FAULTS = ('internal_error', 'non_finite_output')
#: Inputs handled per callback at most: the current one and those already queued behind it (a
#: backlog), whose samples share one ``compute_outputs`` call. 1 turns the draining off.
BACKLOG_BATCH = 8
#: Parameter name of each StreamConfig field.
_STREAM_FIELDS = {field: name for name, field in STREAM_PARAMETERS.items()}


#: What ``kinematics_node --help`` says the node does.
HELP_SUMMARY = (
    'Gripper twist and acceleration (v_M, a_M) of a serial arm, its joint reactions and '
    "efforts (d'Alembert kinetostatics) from sensor_msgs/JointState on joint_states; the robot "
    'from a YAML description or a URDF (file, string or robot_description topic).'
)
#: What ``kinematics_node --help`` says after the parameters.
HELP_NOTES = (
    "payload.*: the defaults shown are a massless payload's; the node's are the description's "
    "payload (a YAML description's payload: block; massless for a URDF).",
    'Every parameter with its default: config/kinematics_node.params.yaml, installed in '
    'share/manip_kinematics/config (use it with --ros-args --params-file FILE). Units: SI '
    '(m, kg, s, rad, N, N m), REP 103.',
    'Example: ros2 run manip_kinematics kinematics_node --ros-args -p urdf_path:=arm.urdf '
    '-p base_link:=base_link -p tip_link:=tool0 -p echo_period:=1.0',
)


def node_parameter_specs(
    source: Sequence[ParameterSpec] = SOURCE_SPECS,
) -> tuple[ParameterSpec, ...]:
    """
    Return the specs of every parameter the node declares, in the order it declares them.

    The robot source's (``source``), the outputs', the stream's, the external loads' and the
    payload's (with a massless payload's defaults; the node takes the description's).
    """
    return (*source, *OUTPUT_SPECS, *stream_specs(StreamConfig), *EXTERNAL_SPECS,
            *payload_specs(RigidBody.massless()))


def help_text(program: str, summary: str, source: Sequence[ParameterSpec] = SOURCE_SPECS) -> str:
    """
    Return the ``--help`` text of ``program``, a form of the node with ``source`` parameters.

    The usage, ``summary``, the ROS arguments, every parameter (:func:`node_parameter_specs`)
    and :data:`HELP_NOTES`.
    """
    return parameter_help(program, summary, node_parameter_specs(source), HELP_NOTES)


def selected_topics(topics: Sequence[Topic], flags: dict[str, Any]) -> list[Topic]:
    """Return the topics whose output-table row's ``publish_*`` gates are all on in ``flags``."""
    return output_table.selected_topics(topics, flags)


class KinematicsNode(Node):
    """
    Gripper twist and acceleration, joint reactions and efforts from ``joint_states``.

    ``KinematicsNode(context=ctx, parameter_overrides=[...])``: keyword arguments go to ``Node``.
    Raises :class:`ParameterError` (every bad parameter, each named) when it cannot start.
    """

    def __init__(self, node_name: str = NODE_NAME, **kwargs: Any) -> None:
        super().__init__(node_name, **kwargs)
        try:
            self._configure()
        except Exception:
            self.destroy_node()
            raise

    # -- start-up -----------------------------------------------------------------------------

    def _configure(self) -> None:
        robot = self._declare_parameters()
        self._init_state()
        self._diagnostics = self.create_publisher(
            DiagnosticArray, DIAGNOSTICS_TOPIC, OUTPUT_DEPTH,
            event_callbacks=publisher_events(self, DIAGNOSTICS_TOPIC))
        period = float(self._settings['diagnostics_period'])
        if period > 0.0:  # steady: ROS time may stand still (use_sim_time, no /clock yet)
            steady = Clock(clock_type=ClockType.STEADY_TIME)
            self.create_timer(period, self._publish_diagnostics, clock=steady)
        self._begin(robot)

    def _begin(self, robot: Robot | None) -> None:
        """Start on ``robot``, or wait for it on the description topic (``None``)."""
        if robot is not None:
            self._start(robot)
        else:
            self._source.subscribe(self._start, self._fault)

    def _source_specs(self) -> tuple[ParameterSpec, ...]:
        """Return the specs of the robot source's parameters (read-only in the plain node)."""
        return SOURCE_SPECS

    def _load_robot(self) -> Robot | None:
        """Return the robot of the source parameters (``None``: it comes from the topic)."""
        return self._source.load()

    def _declare_parameters(self) -> Robot | None:
        """Declare and check every parameter; load the robot unless it comes from a topic."""
        problems: list[Problem | str] = []
        source, found = declare(self, self._source_specs())
        problems += found
        self._settings, found = declare(self, OUTPUT_SPECS)
        problems += found
        self._stream_specs = stream_specs(StreamConfig)
        stream_values, found = declare(self, self._stream_specs)
        problems += found
        self._external_settings, found = declare(self, EXTERNAL_SPECS)  # issue 14: external_node
        problems += found
        self._source = RobotSource(self, source, self._settings['frame_prefix'])
        robot = None
        try:
            robot = self._load_robot()
        except ParameterError as error:
            problems += error.items
        self._payload_parameters = PayloadParameters(self, robot)
        problems += self._payload_parameters.problems
        self._config = StreamConfig(**{field: stream_values[name]
                                       for name, field in STREAM_PARAMETERS.items()})
        problems += [Problem(_STREAM_FIELDS.get(p.path, p.path), f'{p.path} {p.message}')
                     for p in self._config.problems()]
        if self._settings['compute_path'] == 'compiled' and not kernel.kernel_available():
            problems.append(Problem('compute_path',
                                    f'compiled kernel requested, but {kernel.BUILD_PROBLEM}'))
        if problems:
            raise ParameterError(problems)
        self._wrench_frame = WrenchFrame(self._settings['wrench_frame'])
        self._echo_period = float(self._settings['echo_period'])
        self.add_pre_set_parameters_callback(integer_widening(
            OUTPUT_SPECS + self._payload_parameters.specs + self._stream_specs))
        self.add_on_set_parameters_callback(self._payload_parameters.check)
        self.add_on_set_parameters_callback(self._check_process_noise)
        self.add_post_set_parameters_callback(self._apply_parameters)
        return robot

    def _init_state(self) -> None:
        self._robot: Robot | None = None
        self._messages: OutputMessages | None = None
        self._live: LivePath | None = None  # the path of one input, once the robot is known
        self._frames: FramePublisher | None = None  # the node's own frames on TF
        self._counts = NodeCounters(dict.fromkeys(NODE_FAULTS, 0))
        self._reporter = Reporter(time.perf_counter())

    def _start(self, robot: Robot) -> None:
        """Start the stream, publishers and the joint_states subscription for ``robot``."""
        prefix = self._settings['frame_prefix']
        topics = selected_topics(output_topics(robot, self._wrench_frame, prefix), self._settings)
        invalid = [Problem(topic.name, error) for topic in topics
                   if (error := topic_problem(self, topic.name))]
        if invalid:
            raise ParameterError(invalid)
        self._robot = robot
        computer = self._make_computer(robot)
        kalman = self._config.estimator == 'kalman'
        fit: Callable[[int, int, int], Fit] | None = None  # the config's: savgol or kalman
        if computer.path == 'compiled' and not kalman:
            fit = kernel.CompiledCausalSavitzkyGolay
        if computer.path == 'numpy' and self._settings['compute_path'] == 'auto':
            self.get_logger().warning(f'outputs by the numpy core: {computer.reason}')
        else:
            self.get_logger().info(f'outputs by the {computer.path} path ({computer.reason})')
        messages = self._messages = self._output_messages(robot, topics)
        publishers = [self.create_publisher(MESSAGE_TYPES[topic.type], topic.name, OUTPUT_DEPTH,
                                            event_callbacks=publisher_events(self, topic.name))
                      for topic in topics]
        live = self._live = LivePath(
            self, JointStream(robot.joint_names, self._config, fit=fit), computer, messages,
            publishers, self._counts, receive_time_ns=self._receive_time_ns,
            backlog=BACKLOG_BATCH,
            fast=not (self._external_settings['tool_wrench.enabled'] or kalman),
            echo_period=self._echo_period)
        self.get_logger().info(f'estimator: {self.estimator_summary}; input path: '
                               f'{self.input_path}')
        live.external = self._external_wiring(robot)
        if self._settings['input_qos'] == 'sensor_data':
            qos = qos_profile_sensor_data
        else:
            qos = QoSProfile(depth=INPUT_DEPTH, reliability=ReliabilityPolicy.RELIABLE)
        live.subscription = self.create_subscription(
            JointState, contract.INPUT_TOPIC, live.on_joint_state, qos,
            event_callbacks=subscription_events(self, contract.INPUT_TOPIC), raw=True)
        self._frames = live.frames = self._frame_publisher(robot, topics)
        self.get_logger().info(
            f"{robot.name}: {robot.dof} joints ({', '.join(robot.joint_names)}); {len(topics)} "
            f'output topics; listening on {self.resolve_topic_name(contract.INPUT_TOPIC)} '
            f"({self._settings['input_qos']})")
        for name, token in renamed(robot.joint_names):
            self.get_logger().info(f'joint {name!r} is not a topic-name token: its reactions go '
                                   f'to {contract.REACTIONS_PREFIX}{token}')

    def _frame_publisher(self, robot: Robot, topics: list[Topic]) -> FramePublisher | None:
        """
        Publish on TF the frames the outputs name that robot_state_publisher does not.

        ``None`` when there are none, or without tf2_msgs (then a warning names them). It has no
        subscription: the live path feeds it each input the stream accepts (one joint_states
        reader per node).
        """
        prefix = self._settings['frame_prefix']
        frames = introduced_frames(topics, robot, prefix)
        static = self._source.static_frames
        if not frames and not static:
            return None
        message = tf_message_type()
        if message is None:
            names = [f.name for f in frames] + [prefix + f.child for f in static]
            self.get_logger().warning(
                f"tf2_msgs is not installed: the frames {', '.join(names)} are not published on "
                'TF, so RViz cannot draw the outputs in them (apt install ros-jazzy-tf2-msgs)')
            for frame in static:
                self.get_logger().info(gripper_frame_hint(prefix, frame.parent, frame.child,
                                                          frame.offset))
            return None
        return FramePublisher(self, robot, frames, static, prefix, message, self._receive_time_ns)

    @property
    def static_frames(self) -> list[StaticFrame]:
        """Return the robot's frames that no URDF link is (the gripper with a tip offset)."""
        return list(self._source.static_frames)

    @property
    def frame_publisher(self) -> FramePublisher | None:
        """Return what publishes the node's own frames on TF (``None``: none, or no tf2_msgs)."""
        return self._frames

    def _stop(self) -> None:
        """Stop the outputs: destroy what :meth:`_start` made, and forget the robot."""
        live, self._live = self._live, None
        if live is not None:
            if live.subscription is not None:
                self.destroy_subscription(live.subscription)
            for publisher in live.publishers:
                self.destroy_publisher(publisher)
            if live.external is not None:
                live.external.close()
        if self._frames is not None:
            self._frames.close()
        self._frames, self._messages, self._robot = None, None, None

    def _make_computer(self, robot: Robot) -> kernel.Computer:
        """Return the outputs' computer for ``robot`` and the payload (``compute_path``)."""
        return kernel.make_computer(robot, self.payload, self._wrench_frame,
                                    self._settings['compute_path'])

    def _external_wiring(self, robot: Robot) -> ExternalWiring | None:
        """Return the tool_wrench input and the external wrench outputs (``None``: all off)."""
        wiring = ExternalWiring(
            self, robot, self._external_settings, self._settings['frame_prefix'],
            self._config.max_age, self._config.max_abs_effort, self._receive_time_ns,
            publisher_events, subscription_events,
            serialized=bool(self._settings['publish_serialized']),
            compiled=self._settings['compute_path'] != 'numpy')
        return wiring if wiring.loads.active else None

    def _output_messages(self, robot: Robot, topics: list[Topic]) -> OutputMessages:
        """
        Build the output messages: serialized or message objects.

        The serialized form when ``publish_serialized`` is on and rclpy's serialization of
        every topic is a template; otherwise message objects (with a warning saying why).
        """
        if self._settings['publish_serialized']:
            try:
                return SerializedOutputMessages(robot.joint_names, topics, self._wrench_frame)
            except TemplateError as error:
                self.get_logger().warning(f'publishing message objects: {error}')
        return OutputMessages(robot.joint_names, topics, self._wrench_frame)

    @property
    def publishes_serialized(self) -> bool:
        """Return whether the outputs go out serialized (:class:`SerializedOutputMessages`)."""
        return isinstance(self._messages, SerializedOutputMessages)

    # -- state, for diagnostics and tests -----------------------------------------------------

    @property
    def robot(self) -> Robot | None:
        """Return the robot model in use; ``None`` while waiting for the description topic."""
        return self._robot

    @property
    def compute_path(self) -> str:
        """Return how the outputs are computed: ``compiled``, ``numpy`` (``''``: no robot yet)."""
        return self._live.computer.path if self._live is not None else ''

    @property
    def estimator_summary(self) -> str:
        """Return which estimator differentiates joint_states, with its settings."""
        config = self._config
        if config.estimator == 'kalman':
            return (f'kalman (process noise {config.process_noise:g} rad^2/s^7, position noise '
                    f'{config.position_noise:g} rad, velocity noise {config.velocity_noise:g} '
                    f'rad/s)')
        return f'savgol (window {config.window}, order {config.order})'

    @property
    def input_path(self) -> str:
        """Return the path an input takes: the compiled fast path or Python (and why)."""
        live = self._live
        if live is None:
            return 'none yet (no robot)'
        if live.fast_path is not None:
            return 'compiled fast path for steady inputs, Python for the others'
        if self._config.estimator == 'kalman':
            return 'Python (the compiled fast path has only the savgol fit)'
        return 'Python'

    @property
    def external(self) -> ExternalWiring | None:
        """Return the tool_wrench input and external wrench outputs; ``None``: all off."""
        return self._live.external if self._live is not None else None

    @property
    def executor_name(self) -> str:
        """Return the ``executor`` parameter: which executor main() spins this node with."""
        return str(self._settings['executor'])

    @property
    def payload(self) -> RigidBody:
        """Return the payload the outputs use now."""
        return self._payload_parameters.body

    @property
    def faults(self) -> dict[str, int]:
        """Return the node's own fault counters (internal_error, non_finite_output)."""
        return dict(self._counts.faults)

    @property
    def published_topics(self) -> list[Topic]:
        """Return the output topics this node publishes (after the publish_* flags), in order."""
        return self._messages.topics if self._messages is not None else []

    def stream_estimators(self) -> tuple[Fit, ...]:
        """Return the stream's fits ``(positions, velocities)``; ``()`` before the robot."""
        return self._live.stream.estimators if self._live is not None else ()

    def stream_stats(self) -> StreamStats | None:
        """Return the stream's counters; ``None`` before the robot is known."""
        return self._live.stream.stats() if self._live is not None else None

    def _check_process_noise(self, parameters: list[Parameter]) -> SetParametersResult:
        """Refuse a process noise that is not a finite number > 0, or without the kalman."""
        for p in parameters:
            if p.name != PROCESS_NOISE:
                continue
            if self._config.estimator != 'kalman':
                return SetParametersResult(
                    successful=False, reason=f'{PROCESS_NOISE} applies to estimator.method '
                                             f'kalman; this node uses {self._config.estimator}')
            changed = dataclasses.replace(self._config, process_noise=p.value)
            for problem in changed.problems():
                if problem.path == 'process_noise':
                    return SetParametersResult(successful=False,
                                               reason=f'{PROCESS_NOISE}: {problem.message}')
        return SetParametersResult(successful=True)

    def _apply_parameters(self, parameters: list[Parameter]) -> None:
        """After a successful set: the next outputs use the new payload / echo period."""
        if self._payload_parameters.apply():
            self.get_logger().info(f'payload changed: {self._payload_parameters.last_change}')
            if self._robot is not None and self._live is not None:  # a new kernel or workspace
                self._live.use(self._make_computer(self._robot))
        for p in parameters:
            if p.name == PROCESS_NOISE:
                self._config = dataclasses.replace(self._config, process_noise=float(p.value))
                if self._live is not None:
                    self._live.stream.set_process_noise(float(p.value))
                self.get_logger().info(f'estimator: {self.estimator_summary}')
            if p.name == 'echo_period':
                self._echo_period = float(p.value)
                if self._live is not None:
                    self._live.echo_period = self._echo_period

    def _on_joint_state(self, message: bytes | JointState) -> None:
        """Handle one joint_states input (:meth:`LivePath.on_joint_state`)."""
        assert self._live is not None
        self._live.on_joint_state(message)

    def _receive_time_ns(self) -> int:
        """Return the node clock's time (without ROS time: time.time_ns(), a third the cost)."""
        clock = self.get_clock()
        if clock.ros_time_is_active:  # type: ignore[attr-defined]
            return int(clock.now().nanoseconds)
        return time.time_ns()

    def _fault(self, key: str, text: str) -> None:
        self._counts.faults[key] += 1
        self.get_logger().error(text, throttle_duration_sec=WARN_THROTTLE_S)

    # -- diagnostics --------------------------------------------------------------------------

    def _clock_note(self) -> str:
        """Return what keeps the node's clock from serving receive times (``''``: nothing)."""
        clock = self.get_clock()
        active = clock.ros_time_is_active  # type: ignore[attr-defined]
        if active and clock.now().nanoseconds == 0:
            return ('use_sim_time is true and no /clock has arrived (ROS time is 0: zero stamps '
                    'cannot be replaced)')
        return ''

    def diagnostic_values(self) -> list[tuple[str, object]]:
        """Return the key-value pairs of a report of the period since the last one."""
        return list(self._diagnostics_report().values)

    def _diagnostics_report(self) -> Any:
        report = self._reporter.report(self._counts.state(
            time.perf_counter(), self._robot.name if self._robot else '', self._source.waiting,
            self.stream_stats(), self._clock_note()))
        values = [*report.values, ('estimator', self.estimator_summary),
                  ('input path', self.input_path)]
        return dataclasses.replace(report, values=values)

    def _publish_diagnostics(self) -> None:
        report, robot = self._diagnostics_report(), self._robot.name if self._robot else ''
        name = self.get_fully_qualified_name()
        statuses = [diagnostic_status(status_name(name, JOINT_STATES_TASK), robot,
                                      bytes([report.level]), report.message, report.values)]
        external = self.external
        if external is not None:
            statuses.append(external.diagnostic_status(status_name(name, EXTERNAL_LOADS_TASK),
                                                       robot))
        self._diagnostics.publish(DiagnosticArray(header=self._header_now(), status=statuses))

    def _header_now(self) -> Header:
        return Header(stamp=self.get_clock().now().to_msg())


def main(args: Sequence[str] | None = None) -> int:
    """
    Run ``ros2 run manip_kinematics kinematics_node``; return the exit status.

    0, or 2 for a bad configuration (one message naming each bad parameter, no traceback). The
    ``executor`` parameter picks the executor; SIGINT and SIGTERM end either one cleanly.
    ``-h``/``--help`` (before ``--ros-args``) prints the usage and every parameter and exits 0
    without starting anything (no ``rclpy.init``).

    Example: ``main(['--help'])`` prints ``usage: ros2 run manip_kinematics kinematics_node ...``
    and returns 0.
    """
    if wants_help(args):
        print(help_text('kinematics_node', HELP_SUMMARY), end='')
        return 0
    return run_node(KinematicsNode, args, NODE_NAME)


if __name__ == '__main__':
    sys.exit(main())
