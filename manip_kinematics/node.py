"""The ``kinematics_node``: a thin rclpy adapter over the core.

    joint_states (bytes) --parse_joint_state--> --JointStream--> q, qd, qdd --compute_outputs-->
        Outputs --SerializedOutputMessages--> topics (bytes)

It declares the parameters (:mod:`manip_kinematics.params`), loads the robot (YAML description,
URDF file, URDF string, or URDF from a transient-local topic), subscribes to ``joint_states``,
publishes the topics of :func:`manip_kinematics.outputs.output_topics` (minus those switched off
by the ``publish_*`` flags) with the input's stamp, and reports on ``/diagnostics``
(:mod:`manip_kinematics.diagnostics`, on a steady timer: reports come with ``use_sim_time`` and
no ``/clock`` too). Both ends
stay serialized: the subscription is raw and the JointState is read from its CDR bytes
(:mod:`manip_kinematics.cdr`), and the outputs go out as serialized messages
(``publish_serialized``), which skips rclpy's conversions between Python and C messages. Every
publisher and subscription has one incompatible-QoS warning (:func:`qos_warning`) instead of
rclpy's two default event handlers, and ``main()`` spins the node with the executor named by the
``executor`` parameter. When inputs queue up behind the one being handled (a backlog), the
callback takes up to ``BACKLOG_BATCH - 1`` of them as well, pushes all through the stream in
order, computes their samples in one ``compute_outputs`` call and publishes them in order. The math
lives in the core; nothing here computes kinematics.

Stamps: the header stamp of the JointState (or the receive time for a zero stamp, warned once)
is carried to every stamped output. They are integer nanoseconds from the bytes to the output
(``sec * 10**9 + nanosec`` in, ``stamp_message(ns)`` out), so an output's stamp is exactly its
input's, on any timeline; the zero-stamp rule lives in the stream alone.
"""

from __future__ import annotations

import functools
import math
import os
import sys
import time
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np
import rclpy
from diagnostic_msgs.msg import DiagnosticArray
from rcl_interfaces.msg import SetParametersResult
from rclpy.event_handler import PublisherEventCallbacks, QoSRequestedIncompatibleQoSInfo, SubscriptionEventCallbacks
from rclpy.clock import Clock
from rclpy.clock_type import ClockType
from rclpy.executors import Executor, ExternalShutdownException, SingleThreadedExecutor
from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy, qos_profile_sensor_data
from rclpy.serialization import deserialize_message
from sensor_msgs.msg import JointState
from std_msgs.msg import Header, String

from manip_kinematics import outputs as contract
from manip_kinematics.cdr import JointStateLayout, RawJointState, TemplateError, parse_joint_state
from manip_kinematics.description import RigidBody, Robot, load_description
from manip_kinematics.diagnostics import NodeState, Reporter
from manip_kinematics.errors import DescriptionError, JointStateError, Problem
from manip_kinematics.estimation import CausalSavitzkyGolay
from manip_kinematics.external_node import ExternalWiring
from manip_kinematics.messages import (
    MESSAGE_TYPES,
    OutputMessages,
    SerializedOutputMessages,
    diagnostic_status,
    stamp_message,
)
from manip_kinematics import kernel, output_table
from manip_kinematics.names import renamed
from manip_kinematics.outputs import Topic, WrenchFrame, output_topics
from manip_kinematics.params import (
    EXTERNAL_SPECS,
    OUTPUT_SPECS,
    PAYLOAD_PARAMETERS,
    SOURCE_SPECS,
    STREAM_PARAMETERS,
    ParameterError,
    PayloadValues,
    declare,
    integer_widening,
    parse_payload,
    payload_rejection,
    payload_specs,
    stream_specs,
)
from manip_kinematics.stream import (
    Fit,
    JointStream,
    Sample,
    StreamConfig,
    StreamStats,
)

NODE_NAME = "manip_kinematics"
DIAGNOSTICS_TOPIC = "/diagnostics"
INPUT_DEPTH = 100  # 0.1 s of input at 1 kHz, so a scheduling stall does not drop samples
OUTPUT_DEPTH = 10
WARN_THROTTLE_S = 5.0
EXIT_BAD_CONFIGURATION = 2
#: Counters of the node itself, next to the stream's rejection reasons.
NODE_FAULTS = ("internal_error", "non_finite_output")
URDF_SOURCES = ("urdf_path", "robot_description", "robot_description_topic")
#: Period of main()'s spin_once loop when the EventsExecutor drives the node (s): how soon it
#: notices a shutdown when no message arrives.
EVENTS_SPIN_PERIOD_S = 0.1
#: Inputs handled per callback at most: the current one and those already queued behind it (a
#: backlog), whose samples share one ``compute_outputs`` call. 1 turns the draining off.
BACKLOG_BATCH = 8
#: Environment variable: ``off`` keeps the compiled fast path off (a benchmarking switch: the
#: before/after of docs/benchmarks.md in one build).
FAST_PATH_SWITCH = "MANIP_KINEMATICS_FAST_PATH"


def qos_warning(node: Node, topic: str, status: QoSRequestedIncompatibleQoSInfo) -> None:
    """The one incompatible-QoS callback of every publisher and subscription: a throttled warning
    naming the topic and the offending policy. It replaces rclpy's two default event handlers
    (incompatible QoS, incompatible type) per entity: each is a waitable the executor adds to its
    wait set on every spin, about 20 % of the node's CPU per input with 16 publishers."""
    node.get_logger().warning(
        f"{topic}: incompatible QoS with a matched endpoint (policy {status.last_policy_kind}, "
        f"{status.total_count} so far)", throttle_duration_sec=WARN_THROTTLE_S)


def publisher_events(node: Node, topic: str) -> PublisherEventCallbacks:
    """Event callbacks for a publisher on ``topic``: :func:`qos_warning` only."""
    return PublisherEventCallbacks(incompatible_qos=functools.partial(qos_warning, node, topic),
                                   use_default_callbacks=False)


def subscription_events(node: Node, topic: str) -> SubscriptionEventCallbacks:
    """Event callbacks for a subscription on ``topic``: :func:`qos_warning` only."""
    return SubscriptionEventCallbacks(incompatible_qos=functools.partial(qos_warning, node, topic),
                                      use_default_callbacks=False)


def make_executor(name: str, context: Any = None) -> Executor:
    """``single``: SingleThreadedExecutor; ``events``: rclpy.experimental.EventsExecutor."""
    if name == "events":
        from rclpy.experimental import EventsExecutor

        return EventsExecutor(context=context)
    return SingleThreadedExecutor(context=context)


def spin_until_shutdown(executor: Executor, context: Any = None) -> None:
    """Spin until the context shuts down (SIGINT/SIGTERM through rclpy's signal handler). The
    EventsExecutor is driven by ``spin_once``: its ``spin()`` received nothing and used 100 % CPU
    here (rclpy Jazzy). A signal that shuts the context down while the executor builds its wait
    set raises RCLError ("the given context is not valid"): that, too, is a shutdown."""
    try:
        if type(executor) is SingleThreadedExecutor:
            executor.spin()
            return
        while rclpy.ok(context=context):
            executor.spin_once(timeout_sec=EVENTS_SPIN_PERIOD_S)
    except _rclpy.RCLError:
        if rclpy.ok(context=context):
            raise


def selected_topics(topics: Sequence[Topic], flags: dict[str, Any]) -> list[Topic]:
    """The topics whose output-table row's ``publish_*`` gates are all on in ``flags``."""
    return output_table.selected_topics(topics, flags)


def gripper_frame_hint(prefix: str, tip_link: str, gripper: str, offset: Sequence[float]) -> str:
    """What to tell a user whose gripper frame is not a link of the URDF: its name, and the
    command that puts it into the TF tree (tf2_ros on Jazzy: ``--x ... --yaw`` in the URDF's
    fixed-axis roll-pitch-yaw, ``--frame-id``, ``--child-frame-id``)."""
    axes = ("x", "y", "z", "roll", "pitch", "yaw")
    values = " ".join(f"--{axis} {float(v):g}" for axis, v in zip(axes, offset))
    return (f"gripper frame {prefix + gripper!r} (tip_offset from {prefix + tip_link!r}) is not a "
            "link of the URDF; to put it into the TF tree: ros2 run tf2_ros "
            f"static_transform_publisher {values} --frame-id {prefix + tip_link} "
            f"--child-frame-id {prefix + gripper}")


def _named(parameter: str, error: DescriptionError) -> list[Problem]:
    """The description's problems seen from the parameter that named its source (and the file,
    for the problems inside it: :meth:`DescriptionError.named`)."""
    return error.named(parameter) or [Problem(parameter, str(error))]


def _topic_problem(node: Node, name: str) -> str:
    """Why ``name`` cannot be a topic of ``node`` (rclpy's validation), or ``""``."""
    try:
        node.resolve_topic_name(name)
    except Exception as error:  # rclpy raises InvalidTopicNameException, RCLError, ValueError
        return str(error).splitlines()[0]
    return ""


def _urdf_loader() -> Any:
    """``manip_kinematics.urdf.robot_from_urdf``, imported only when a URDF source is used."""
    from manip_kinematics.urdf import robot_from_urdf

    return robot_from_urdf


def _urdf_reader() -> Any:
    """``manip_kinematics.urdf.read_urdf_file`` (bounded size, bytes), imported on use."""
    from manip_kinematics.urdf import read_urdf_file

    return read_urdf_file


class KinematicsNode(Node):
    """Gripper twist and acceleration, joint reactions and efforts from ``joint_states``.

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
        self._diagnostics = self.create_publisher(DiagnosticArray, DIAGNOSTICS_TOPIC, OUTPUT_DEPTH,
                                                  event_callbacks=publisher_events(self, DIAGNOSTICS_TOPIC))
        period = float(self._settings["diagnostics_period"])
        if period > 0.0:  # steady: ROS time may stand still (use_sim_time, no /clock yet)
            steady = Clock(clock_type=ClockType.STEADY_TIME)
            self.create_timer(period, self._publish_diagnostics, clock=steady)
        if robot is not None:
            self._start(robot)
        else:
            topic = self._source["robot_description_topic"]
            latched = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                                 durability=DurabilityPolicy.TRANSIENT_LOCAL)
            self.create_subscription(String, topic, self._on_robot_description, latched,
                                     event_callbacks=subscription_events(self, topic))
            self._description_waiting = f"waiting for the robot description on {topic}"
            self.get_logger().info(self._description_waiting + "; nothing is published until it arrives")

    def _declare_parameters(self) -> Robot | None:
        """Declare and validate every parameter; load the robot unless it comes from a topic.
        Raises :class:`ParameterError` listing every bad parameter."""
        problems: list[Problem | str] = []
        source, found = declare(self, SOURCE_SPECS)
        problems += found
        self._settings, found = declare(self, OUTPUT_SPECS)
        problems += found
        stream_values, found = declare(self, stream_specs(StreamConfig))
        problems += found
        self._external_settings, found = declare(self, EXTERNAL_SPECS)  # issue 14: external_node
        problems += found
        self._source = source

        robot = None
        try:
            robot = self._load_robot(source)
        except ParameterError as error:
            problems += error.problems

        payload_parameters = payload_specs(robot.payload if robot else RigidBody.massless())
        payload, found = declare(self, payload_parameters)
        problems += found
        self._payload_values = PayloadValues(
            payload["payload.mass"], payload["payload.com"],
            {name.rsplit(".", 1)[1]: payload[name] for name in PAYLOAD_PARAMETERS[2:]},
        )
        try:
            self._payload = parse_payload(self._payload_values)
        except DescriptionError as error:
            problems += error.problems

        self._config = StreamConfig(**{field: stream_values[name] for name, field in STREAM_PARAMETERS.items()})
        fields_to_parameters = {field: name for name, field in STREAM_PARAMETERS.items()}
        for problem in self._config.problems():
            field = problem.split(" ", 1)[0]
            problems.append(f"{fields_to_parameters.get(field, field)}: {problem}")
        if self._settings["compute_path"] == "compiled" and not kernel.kernel_available():
            problems.append(f"compute_path: compiled kernel requested, but {kernel.BUILD_PROBLEM}")
        if problems:
            raise ParameterError(problems)

        self._wrench_frame = WrenchFrame(self._settings["wrench_frame"])
        self._echo_period = float(self._settings["echo_period"])
        self._pending_payload: tuple[PayloadValues, RigidBody] | None = None
        self.add_pre_set_parameters_callback(integer_widening(OUTPUT_SPECS + payload_parameters))
        self.add_on_set_parameters_callback(self._validate_parameters)
        self.add_post_set_parameters_callback(self._apply_parameters)
        return robot

    def _init_state(self) -> None:
        self._robot: Robot | None = None
        self._stream: JointStream | None = None
        self._messages: OutputMessages | None = None
        self._computer: kernel.Computer | None = None
        self._fast_path: kernel.StreamFastPath | None = None  # the compiled per-input path
        self._fast_path_computer: kernel.Computer | None = None  # the computer it stands for
        self._publishers_by_topic: dict[str, Any] = {}
        self._zero_stamp_warned = False
        self._faults = dict.fromkeys(NODE_FAULTS, 0)
        self._published = 0
        self._compute_sum = 0.0
        self._compute_max = 0.0
        self._compute_count = 0
        self._last_echo = -math.inf
        self._description_text: str | None = None
        self._description_waiting = ""
        self._output_publishers: list[Any] = []
        self._subscription: Any = None
        self._input_layout: JointStateLayout | None = None  # of the last joint_states bytes read
        # Steady times (time.perf_counter) for the diagnostics: the current callback's start, and
        # when the newest message, and the newest accepted one, arrived.
        self._callback_started = 0.0
        self._last_input: float | None = None
        self._last_accepted: float | None = None
        self._reporter = Reporter(time.perf_counter())
        self._external: ExternalWiring | None = None  # tool_wrench, the external wrench estimate

    def _load_robot(self, source: dict[str, Any]) -> Robot | None:
        """The robot from the configured source; ``None`` when it will come from a topic."""
        given = [key for key in URDF_SOURCES if source[key]]
        if len(given) > 1:
            raise ParameterError([f"{key}: give only one URDF source, got {', '.join(given)}" for key in given[1:]])
        if not given:
            try:
                return load_description(source["description"])
            except DescriptionError as error:
                raise ParameterError(_named("description", error)) from None
        problems = [f"{key}: required with {given[0]}" for key in ("base_link", "tip_link") if not source[key]]
        try:
            _urdf_loader()
        except ImportError as error:
            problems.append(f"{given[0]}: URDF support is not available ({error})")
        if problems:
            raise ParameterError(problems)
        if given[0] == "robot_description_topic":
            return None
        try:
            if given[0] == "urdf_path":  # bytes: expat honours the file's encoding declaration
                text: str | bytes = _urdf_reader()(source["urdf_path"])
                where = source["urdf_path"]
            else:
                text, where = source["robot_description"], "robot_description"
            return self._robot_from_urdf(text, where)
        except DescriptionError as error:
            raise ParameterError(_named(given[0], error)) from None

    def _robot_from_urdf(self, text: str | bytes, where: str) -> Robot:
        s = self._source
        robot: Robot = _urdf_loader()(
            text, s["base_link"], s["tip_link"], tuple(s["tip_offset"]), s["off_chain_links"],
            source=where, gripper_frame=s["gripper_frame"],
        )
        if robot.gripper.name != s["tip_link"]:
            hint = gripper_frame_hint(self._settings["frame_prefix"], s["tip_link"],
                                      robot.gripper.name, s["tip_offset"])
            self.get_logger().info(hint)
        return robot

    def _on_robot_description(self, message: String) -> None:
        """The URDF from the topic: start on the first valid one; later changes need a restart."""
        if message.data == self._description_text:
            return
        self._description_text = message.data
        if self._robot is not None:
            self.get_logger().warning("robot description changed on the topic; restart the node to use it")
            return
        try:
            robot = self._robot_from_urdf(message.data, self._source["robot_description_topic"])
            self._start(robot)
        except (DescriptionError, ParameterError) as error:
            self._description_waiting = "the robot description on the topic is invalid (see log)"
            self.get_logger().error(f"{self._source['robot_description_topic']}: {error}")
            return
        except Exception as error:  # never let a message kill the node
            self._description_waiting = (
                "the robot description on the topic could not be used (see log)"
            )
            self._fault("internal_error", f"robot description from the topic failed: {error!r}")
            return
        self.get_logger().info(f"robot description received: {robot.name}, {robot.dof} joints")

    def _start(self, robot: Robot) -> None:
        """Stream, publishers and the joint_states subscription for ``robot``."""
        prefix = self._settings["frame_prefix"]
        topics = selected_topics(output_topics(robot, self._wrench_frame, prefix), self._settings)
        invalid = [
            f"{topic.name}: {error}"
            for topic in topics
            if (error := _topic_problem(self, topic.name))
        ]
        if invalid:
            raise ParameterError(invalid)
        self._robot = robot
        self._description_waiting = ""
        computer = self._computer = self._make_computer(robot)
        compiled = computer.path == "compiled"
        fit: Callable[[int, int, int], Fit] = CausalSavitzkyGolay
        if compiled:
            fit = kernel.CompiledCausalSavitzkyGolay
        self._stream = JointStream(robot.joint_names, self._config, fit=fit)
        if computer.path == "numpy" and self._settings["compute_path"] == "auto":
            self.get_logger().warning(f"outputs by the numpy core: {computer.reason}")
        else:
            self.get_logger().info(f"outputs by the {computer.path} path ({computer.reason})")
        self._messages = self._output_messages(robot, topics)
        self._fast_path = self._make_fast_path()
        for topic in topics:
            self._publishers_by_topic[topic.name] = self.create_publisher(
                MESSAGE_TYPES[topic.type], topic.name, OUTPUT_DEPTH, event_callbacks=publisher_events(self, topic.name)
            )
        self._output_publishers = [self._publishers_by_topic[topic.name] for topic in topics]
        self._external = self._external_wiring(robot)
        if self._settings["input_qos"] == "sensor_data":
            qos = qos_profile_sensor_data
        else:
            qos = QoSProfile(depth=INPUT_DEPTH, reliability=ReliabilityPolicy.RELIABLE)
        self._subscription = self.create_subscription(
            JointState, contract.INPUT_TOPIC, self._on_joint_state, qos,
            event_callbacks=subscription_events(self, contract.INPUT_TOPIC), raw=True)
        self.get_logger().info(
            f"{robot.name}: {robot.dof} joints ({', '.join(robot.joint_names)}); {len(topics)} output topics; "
            f"listening on {self.resolve_topic_name(contract.INPUT_TOPIC)} ({self._settings['input_qos']})"
        )
        for name, token in renamed(robot.joint_names):
            self.get_logger().info(
                f"joint {name!r} is not a topic-name token: its reactions go to "
                f"{contract.REACTIONS_PREFIX}{token}"
            )

    def _make_computer(self, robot: Robot) -> kernel.Computer:
        """The outputs' computer for ``robot`` and the current payload (``compute_path``)."""
        prefer = self._settings["compute_path"]
        return kernel.make_computer(robot, self._payload, self._wrench_frame, prefer)

    def _make_fast_path(self) -> kernel.StreamFastPath | None:
        """The compiled per-input path (kernel.StreamFastPath) when the outputs are compiled and
        serialized; ``None`` otherwise (every input then takes the Python path)."""
        computer, messages, stream = self._computer, self._messages, self._stream
        self._fast_path_computer = computer  # it computes what this computer computes, only
        if (computer is None or computer.kernel is None or stream is None
                or type(messages) is not SerializedOutputMessages
                or self._external_settings["tool_wrench.enabled"]  # tool wrench: Python path
                or os.environ.get(FAST_PATH_SWITCH) == "off"):
            return None
        return kernel.StreamFastPath(stream, computer.kernel, messages)

    @property
    def compute_path(self) -> str:
        """``compiled`` or ``numpy``: how the outputs are computed (``""`` before the robot)."""
        return self._computer.path if self._computer is not None else ""

    def _external_wiring(self, robot: Robot) -> ExternalWiring | None:
        """The tool_wrench input and the external wrench outputs (``None`` when all are off)."""
        wiring = ExternalWiring(
            self, robot, self._external_settings, self._settings["frame_prefix"],
            self._config.max_age, self._config.max_abs_effort, self._receive_time_ns,
            publisher_events, subscription_events,
            serialized=bool(self._settings["publish_serialized"]))
        return wiring if wiring.loads.active else None

    @property
    def external(self) -> ExternalWiring | None:
        """The tool_wrench input and external wrench outputs; ``None`` when all are off."""
        return self._external

    def _output_messages(self, robot: Robot, topics: list[Topic]) -> OutputMessages:
        """The serialized form when ``publish_serialized`` is on and rclpy's serialization of
        every topic is a template; otherwise message objects (with a warning saying why)."""
        if self._settings["publish_serialized"]:
            try:
                return SerializedOutputMessages(robot.joint_names, topics, self._wrench_frame)
            except TemplateError as error:
                self.get_logger().warning(f"publishing message objects: {error}")
        return OutputMessages(robot.joint_names, topics, self._wrench_frame)

    @property
    def publishes_serialized(self) -> bool:
        """Whether the outputs go out as serialized messages (:class:`SerializedOutputMessages`)."""
        return isinstance(self._messages, SerializedOutputMessages)

    # -- state, for diagnostics and tests -----------------------------------------------------

    @property
    def robot(self) -> Robot | None:
        """The robot model in use; ``None`` while waiting for the description topic."""
        return self._robot

    @property
    def executor_name(self) -> str:
        """The ``executor`` parameter: which executor main() spins this node with."""
        return str(self._settings["executor"])

    @property
    def payload(self) -> RigidBody:
        """The payload the outputs use now."""
        return self._payload

    @property
    def faults(self) -> dict[str, int]:
        """The node's own fault counters (internal_error, non_finite_output)."""
        return dict(self._faults)

    @property
    def published_topics(self) -> list[Topic]:
        """The output topics this node publishes (after the publish_* flags), in order."""
        return self._messages.topics if self._messages is not None else []

    def stream_stats(self) -> StreamStats | None:
        """The stream's counters; ``None`` before the robot is known."""
        return self._stream.stats() if self._stream is not None else None

    # -- parameters at runtime ----------------------------------------------------------------

    def _validate_parameters(self, parameters: list[Parameter]) -> SetParametersResult:
        """Refuse a payload that is not physical (reason returned, old payload kept)."""
        changes = {p.name: p.value for p in parameters if p.name in PAYLOAD_PARAMETERS}
        self._pending_payload = None
        if changes:
            candidate = self._payload_values.with_changes(changes)
            try:
                body = parse_payload(candidate)
            except DescriptionError as error:
                return SetParametersResult(successful=False, reason=payload_rejection(error))
            self._pending_payload = (candidate, body)
        return SetParametersResult(successful=True)

    def _apply_parameters(self, parameters: list[Parameter]) -> None:
        """After a successful set: the next outputs use the new payload / echo period."""
        if self._pending_payload is not None:
            self._payload_values, self._payload = self._pending_payload
            self._pending_payload = None
            self.get_logger().info(f"payload changed: mass {self._payload.mass:g} kg")
            if self._robot is not None:  # a new payload: a new kernel or numpy workspace
                self._computer = self._make_computer(self._robot)
                self._fast_path = self._make_fast_path()
        for p in parameters:
            if p.name == "echo_period":
                self._echo_period = float(p.value)

    # -- the 1 kHz path -----------------------------------------------------------------------

    def _on_joint_state(self, message: bytes | JointState) -> None:
        """One input, plus (``BACKLOG_BATCH`` > 1) the inputs already waiting behind it: each goes
        through the stream in order, the samples of all of them through one ``compute_outputs``
        call, and their outputs are published in input order."""
        started = self._callback_started = time.perf_counter()
        status = self._push_fast(message)
        if not status:
            inputs = [message, *self._take_waiting()]
        else:
            self._published_fast(status, started)
            # The backlog: through the fast path while it takes them, the rest by the stream.
            inputs = self._take_waiting()
            while inputs:
                status = self._push_fast(inputs[0])
                if not status:
                    break
                self._published_fast(status, time.perf_counter())
                inputs.pop(0)
            if not inputs:
                return
            started = time.perf_counter()
        samples = [sample for sample in map(self._push, inputs) if sample is not None]
        if not samples:
            return
        if not self._publish_samples(samples):
            return
        elapsed = time.perf_counter() - started
        self._compute_sum += elapsed
        self._compute_count += len(samples)
        self._compute_max = max(self._compute_max, elapsed / len(samples))

    def _push_fast(self, message: bytes | JointState) -> int:
        """``message`` through the compiled fast path; its status, DECLINED (0) when the path is
        off, when the message is not for it, or when the path declines it."""
        fast = self._fast_path
        if (fast is None or type(message) is not bytes or self._echo_period > 0.0
                or self._computer is not self._fast_path_computer):
            return kernel.StreamFastPath.DECLINED
        try:
            if self._has_efforts_to_estimate(fast, message):
                return kernel.StreamFastPath.DECLINED
            return fast.push(message, self._receive_time_ns())
        except Exception as error:  # never let the fast path kill the node: turn it off
            return self._fast_path_failed(error)

    def _estimates_from_efforts(self) -> bool:
        """Whether an input with efforts gets the external-wrench estimate (Python path only)."""
        return self._external is not None and self._external.estimates

    def _has_efforts_to_estimate(self, fast: kernel.StreamFastPath, message: bytes) -> bool:
        """Whether ``message`` (of the fast path's byte layout) carries a finite effort while the
        estimate from efforts is on: such an input takes the Python path, which publishes it."""
        layout = fast.layout
        if layout is None or not layout.effort_count or not self._estimates_from_efforts():
            return False
        if len(message) < layout.effort_offset + 8 * layout.effort_count:
            return False  # not of that layout: the fast path declines it anyway
        efforts = np.frombuffer(message, dtype="<f8", count=layout.effort_count,
                                offset=layout.effort_offset)
        return bool(np.isfinite(efforts).any())

    def _fast_path_failed(self, error: Exception) -> int:
        """Count an error of the fast path and turn it off (every input then takes the Python
        path); DECLINED, for the caller."""
        self._fast_path = None
        self._fault("internal_error", f"compiled fast path failed, turned off: {error!r}")
        return kernel.StreamFastPath.DECLINED

    def _published_fast(self, status: int, started: float) -> None:
        """Publish what the fast path wrote for an input it took (status from its push)."""
        self._last_input = self._last_accepted = started
        if status == kernel.StreamFastPath.OUTPUT_NON_FINITE:
            self._fault("non_finite_output", "non-finite outputs withheld")
        if status != kernel.StreamFastPath.PUBLISH:
            return
        messages = self._messages
        assert messages is not None
        try:
            for publisher, payload in zip(self._output_publishers, messages.payloads()):
                publisher.publish(payload)
            self._published += 1
        except Exception as error:
            if self.context.ok():  # not SIGINT/SIGTERM shutting the context down mid-callback
                self._fault("internal_error", f"publishing outputs failed: {error!r}")
            return
        elapsed = time.perf_counter() - started
        self._compute_sum += elapsed
        self._compute_count += 1
        self._compute_max = max(self._compute_max, elapsed)

    def _take_waiting(self) -> list[bytes | JointState]:
        """The joint_states messages already queued behind the current one, oldest first (at
        most ``BACKLOG_BATCH - 1``); empty when there is no backlog."""
        subscription = self._subscription
        if subscription is None or BACKLOG_BATCH <= 1:
            return []
        waiting: list[bytes | JointState] = []
        try:
            # The handle-level take the executors use; not a documented user API, so if a
            # future rclpy changes it, batching turns off and every message still arrives.
            with subscription.handle:
                while len(waiting) < BACKLOG_BATCH - 1:
                    taken = subscription.handle.take_message(subscription.msg_type, subscription.raw)
                    if taken is None:
                        break
                    waiting.append(taken[0])
        except Exception as error:  # noqa: BLE001 - never let batching kill the callback
            self._subscription = None
            self.get_logger().warning(f"backlog batching disabled: {error!r}")
        return waiting

    def _receive_time_ns(self) -> int:
        """The node clock's time: with ROS time inactive (no use_sim_time) the ROS clock is the
        system clock, which ``time.time_ns()`` reads at a third of the cost."""
        clock = self.get_clock()
        return clock.now().nanoseconds if clock.ros_time_is_active else time.time_ns()  # type: ignore[attr-defined]

    def _joint_state(self, message: bytes | JointState) -> RawJointState:
        """The fields of a joint_states message: serialized bytes (the subscription is raw) are
        read by :func:`parse_joint_state`, and later messages of the same layout straight from
        their bytes; bytes it does not read (another encoding, a layout it refuses) are
        deserialized by rclpy. Raises ``JointStateError("undecodable")`` for bytes that are not a
        JointState."""
        if isinstance(message, bytes):
            layout = self._input_layout
            if layout is not None and layout.matches(message):
                return layout.read(message)
            try:
                fields = parse_joint_state(message)
            except ValueError:
                fields = None
            if fields is not None:
                self._input_layout = fields.layout
                return fields
            try:
                message = deserialize_message(message, JointState)
            except Exception as error:  # noqa: BLE001 - whatever rclpy raises, the bytes are bad
                raise JointStateError("undecodable", f"{len(message)} bytes are not a "
                                                     f"sensor_msgs/JointState: {error}") from None
        stamp = message.header.stamp
        return RawJointState(stamp.sec, stamp.nanosec, message.name, message.position, message.velocity,
                             message.effort, None)

    def _push(self, message: bytes | JointState) -> Sample | None:
        """Stamp ``message`` and push it into the stream; ``None`` when rejected or not ready."""
        stream = self._stream
        assert stream is not None
        self._last_input = self._callback_started
        try:
            fields = self._joint_state(message)
        except JointStateError as error:  # rule 0 of the stream (undecodable): counted there
            stream.refuse(error)
            self._warn_rejected(error)
            return None
        except Exception as error:  # never let a message kill the node
            self._fault("internal_error", f"joint_states callback failed: {error!r}")
            return None
        try:
            stamp = fields.sec * 1_000_000_000 + fields.nanosec
            sample = stream.push(stamp, self._receive_time_ns(), fields.name, fields.position,
                                 fields.velocity, fields.effort)
            if self._fast_path is not None:  # hand it the stream's state, or turn it off
                try:
                    steady = sample is not None and not (
                        sample.effort is not None and self._estimates_from_efforts())
                    self._fast_path.rearm(fields.layout, steady)
                except Exception as error:  # noqa: BLE001 - the sample is still good
                    self._fast_path_failed(error)
            self._last_accepted = self._last_input
            if not self._zero_stamp_warned and stream.zero_stamps:
                self._zero_stamp_warned = True
                self.get_logger().warning("joint_states with a zero stamp: using the receive time instead")
            return sample
        except JointStateError as error:
            self._warn_rejected(error)
        except Exception as error:  # never let a message kill the node
            self._fault("internal_error", f"joint_states callback failed: {error!r}")
        return None

    def _warn_rejected(self, error: JointStateError) -> None:
        self.get_logger().warning(f"joint_states rejected ({error.reason}): {error.detail}",
                                  throttle_duration_sec=WARN_THROTTLE_S)

    def _publish_samples(self, samples: list[Sample]) -> bool:
        """Outputs of ``samples`` (one batched ``compute_outputs``), published sample by sample;
        False when computing failed."""
        computer, messages = self._computer, self._messages
        assert computer is not None and messages is not None
        try:
            if len(samples) == 1:
                sample = samples[0]
                outputs = computer.live(sample.q, sample.qd, sample.qdd)
            else:
                outputs = computer.live(*(np.stack([getattr(s, name) for s in samples])
                                          for name in ("q", "qd", "qdd")))
            external = self._external
            if external is not None:
                outputs = external.adjust(outputs, samples, self._stamp_ns)
        except Exception as error:
            self._fault("internal_error", f"computing outputs failed: {error!r}")
            return False
        for k, sample in enumerate(samples):
            try:
                stamp = stamp_message(sample.stamp)
                if not messages.fill_finite(outputs, stamp, sample.q, sample.qd, sample=k):
                    self._fault("non_finite_output", "non-finite outputs withheld")
                    continue
                for publisher, payload in zip(self._output_publishers, messages.payloads()):
                    publisher.publish(payload)
                self._published += 1
                if external is not None and external.pending:
                    external.publish(k, stamp, sample.q, sample.qd)
            except Exception as error:
                if not self.context.ok():  # SIGINT/SIGTERM shut the context down mid-callback
                    return True
                self._fault("internal_error", f"publishing outputs failed: {error!r}")
                continue
            now = time.perf_counter()
            if self._echo_period > 0.0 and now - self._last_echo >= self._echo_period:
                self._last_echo = now
                self._echo(outputs, k)
        return True

    @staticmethod
    def _stamp_ns(sample: Sample) -> int:
        """The stamp (integer ns) that ``sample``'s outputs carry."""
        return int(sample.stamp)

    def _fault(self, key: str, text: str) -> None:
        self._faults[key] += 1
        self.get_logger().error(text, throttle_duration_sec=WARN_THROTTLE_S)

    def _echo(self, outputs: Any, sample: int = 0) -> None:
        g = outputs.gripper
        efforts = ", ".join(f"{v:.3g}" for v in outputs.reactions.effort[sample])
        self.get_logger().info(
            f"|v_M| {float(np.linalg.norm(g.velocity[sample])):.4f} m/s  "
            f"|a_M| {float(np.linalg.norm(g.acceleration[sample])):.4f} m/s^2  efforts [{efforts}]"
        )

    # -- diagnostics --------------------------------------------------------------------------

    def _clock_note(self) -> str:
        """What keeps the node's clock from serving receive times ("" when nothing does)."""
        clock = self.get_clock()
        if clock.ros_time_is_active and clock.now().nanoseconds == 0:  # type: ignore[attr-defined]
            return ("use_sim_time is true and no /clock has arrived (ROS time is 0: zero stamps "
                    "cannot be replaced)")
        return ""

    def _diagnostics_report(self) -> Any:
        """The :class:`~manip_kinematics.diagnostics.Report` of the period since the last one."""
        mean = self._compute_sum / self._compute_count if self._compute_count else 0.0
        report = self._reporter.report(NodeState(
            now=time.perf_counter(), robot=self._robot.name if self._robot else "",
            description_waiting=self._description_waiting, stats=self.stream_stats(),
            published=self._published, faults=self._faults, last_input=self._last_input,
            last_accepted=self._last_accepted, compute_mean=mean, compute_max=self._compute_max,
            clock_note=self._clock_note()))
        self._compute_sum, self._compute_max, self._compute_count = 0.0, 0.0, 0
        return report

    def diagnostic_values(self) -> list[tuple[str, object]]:
        """Key-value pairs of a report of the period since the last one (also used by tests)."""
        return list(self._diagnostics_report().values)

    def _publish_diagnostics(self) -> None:
        report = self._diagnostics_report()
        robot = self._robot.name if self._robot else ""
        status = diagnostic_status(f"{self.get_fully_qualified_name()}: joint_states", robot,
                                   bytes([report.level]), report.message, report.values)
        statuses = [status]
        if self._external is not None:
            statuses.append(self._external.diagnostic_status(
                f"external loads ({self.get_fully_qualified_name()})", robot))
        self._diagnostics.publish(DiagnosticArray(header=self._header_now(), status=statuses))

    def _header_now(self) -> Header:
        return Header(stamp=self.get_clock().now().to_msg())


def run_node(
    build: Callable[[], Node],
    args: Sequence[str] | None = None,
    name: str = NODE_NAME,
    bad_configuration: tuple[type[BaseException], ...] = (ParameterError,),
) -> int:
    """The Jazzy ``main()`` of this package's executables: ``rclpy.init``, ``build()`` the node,
    spin it with the executor its ``executor_name`` names (``single`` when it has none;
    :func:`make_executor`, :func:`spin_until_shutdown`) until SIGINT or SIGTERM, then clean up
    in ``finally``. Exit status 0, or 2 for a bad configuration (``bad_configuration`` raised by
    ``build``, or rclpy refusing the arguments): one message, no traceback."""
    try:
        rclpy.init(args=None if args is None else list(args))
    except Exception as error:  # e.g. an unreadable --params-file
        print(f"{name}: cannot start: {error}", file=sys.stderr)
        return EXIT_BAD_CONFIGURATION
    node: Node | None = None
    executor: Executor | None = None
    status = 0
    try:
        node = build()
        executor_name = str(getattr(node, "executor_name", "single"))
        executor = make_executor(executor_name)
        executor.add_node(node)
        spin_until_shutdown(executor)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except bad_configuration as error:
        rclpy.logging.get_logger(name).error(f"cannot start: {error}")
        status = EXIT_BAD_CONFIGURATION
    finally:
        if executor is not None:
            executor.shutdown()
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()
    return status


def main(args: Sequence[str] | None = None) -> int:
    """``ros2 run manip_kinematics kinematics_node``: exit status 0, or 2 for a bad configuration
    (one message naming each bad parameter, no traceback). The ``executor`` parameter picks the
    executor; SIGINT and SIGTERM end either one cleanly (:func:`run_node`)."""
    return run_node(KinematicsNode, args)


if __name__ == "__main__":
    sys.exit(main())
