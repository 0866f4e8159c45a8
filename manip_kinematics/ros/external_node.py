"""
The node's wiring of the loads from outside the arm (issue 14): the ``tool_wrench`` subscription.

The ``gripper/external_wrench``, ``joint_efforts_residual`` and ``joint_efforts_drive``
publishers, those of the momentum observer (``joint_external_torques``, ``gripper/contact``,
``contact/<joint>``; docs/contact.md) and their /diagnostics status; the ``effort_meaning``
parameter (issue 21: what the JointState's efforts are, overriding the description's drives).
Efforts that do not fit the model (all zero, out of scale at rest) get no wrench and no residual,
and a WARN. A thin rclpy adapter over :mod:`manip_kinematics.stream.external_loads`; the node
calls :meth:`ExternalWiring.adjust` on every batch of samples and :meth:`ExternalWiring.publish`
after each sample's outputs.

``tool_wrench`` is read as raw bytes
(:func:`~manip_kinematics.stream.external_loads.parse_wrench_stamped`) on a best-effort
subscription, which matches reliable and best-effort publishers alike (sensor drivers publish
either way); a zero stamp takes the receive time, as a JointState's does.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

from diagnostic_msgs.msg import DiagnosticStatus
from geometry_msgs.msg import WrenchStamped
from manip_kinematics.arrays import FloatArray
from manip_kinematics.compiled.kernel import kernel_available
from manip_kinematics.compiled.observer import CompiledMomentumObserver
from manip_kinematics.errors import Problem
from manip_kinematics.method.drive import DriveModel
from manip_kinematics.method.dynamics import DynamicsModel
from manip_kinematics.method.external import WrenchConvention
from manip_kinematics.method.observer import (
    CalibratingDetector,
    ContactThresholds,
    DEFAULT_RELEASE_RATIO,
    MomentumObserver,
    ObserverConfig,
)
from manip_kinematics.method.outputs import Outputs
from manip_kinematics.model.description import EffortMeaning, Robot
from manip_kinematics.ros.messages import (
    ContactOutputMessages,
    diagnostic_status,
    ExternalOutputMessages,
    GivenOutputMessages,
    MESSAGE_TYPES,
)
from manip_kinematics.ros.params import ParameterError
from manip_kinematics.stream.external_loads import (
    ExternalLoads,
    JointObserver,
    ObservedSample,
    parse_wrench_stamped,
    SampleEstimate,
    ToolWrenchBuffer,
)
from manip_kinematics.wire import output_table as contract
from manip_kinematics.wire.cdr import NotAsSerialized, TemplateError
from manip_kinematics.wire.output_table import (
    contact_topics,
    external_topics,
    selected_topics,
    Topic,
)
import numpy as np
from rclpy.node import Node
from rclpy.qos import qos_profile_sensor_data
from rclpy.serialization import deserialize_message

WARN_THROTTLE_S = 5.0
OUTPUT_DEPTH = 10
#: ``effort_meaning``'s value that keeps the description's meaning per joint.
EFFORT_MEANING_FROM_DESCRIPTION = 'description'
#: The estimate topics that carry the drive efforts only (published even when the efforts do
#: not fit the model).
_DRIVE_ONLY = (contract.DRIVE_EFFORTS_TOPIC,)


class ExternalWiring:
    """
    The tool wrench input and the estimate's outputs of one node, for ``robot``.

    ``settings``: the values of :data:`manip_kinematics.ros.params.EXTERNAL_SPECS`; ``max_age_s``
    and ``max_abs`` the stream's ``max_age`` and ``limits.max_abs_effort``; ``receive_time_ns`` the
    node's clock (for zero stamps); ``publisher_events``/``subscription_events`` the node's event
    callbacks factories (one incompatible-QoS warning per entity). ``compiled``: whether the
    observer and the wrench fit may be the compiled kernel's (the node's ``compute_path`` is not
    ``numpy``).
    """

    def __init__(
        self,
        node: Node,
        robot: Robot,
        settings: dict[str, Any],
        frame_prefix: str,
        max_age_s: float,
        max_abs: float,
        receive_time_ns: Callable[[], int],
        publisher_events: Callable[[Node, str], Any],
        subscription_events: Callable[[Node, str], Any],
        serialized: bool = True,
        compiled: bool = True,
    ) -> None:
        self._node = node
        self._receive_time_ns = receive_time_ns
        convention = WrenchConvention(settings['tool_wrench.convention'])
        tool = None
        if settings['tool_wrench.enabled']:
            tool = ToolWrenchBuffer(robot, round(max_age_s * 1e9), max_abs, frame_prefix)
        topics = selected_topics(external_topics(robot, frame_prefix), settings)
        meaning = settings.get('effort_meaning', EFFORT_MEANING_FROM_DESCRIPTION)
        drives = DriveModel.from_robot(robot).with_meaning(
            None if meaning == EFFORT_MEANING_FROM_DESCRIPTION else EffortMeaning(meaning))
        observer, detector = observer_of(robot, settings, compiled, drives)
        # the observer's own topics: with external_estimator momentum_observer only
        observed = (selected_topics(contact_topics(robot, frame_prefix), settings)
                    if observer is not None else [])
        # the compiled observer's kernel fits the wrench too (Kernel.external_wrench)
        fit = observer.kernel.external_wrench if isinstance(
            observer, CompiledMomentumObserver) else None
        self.loads = ExternalLoads(robot, tool, convention, estimate=bool(topics or observed),
                                   observer=observer, detector=detector, drives=drives,
                                   wrench_fit=fit)
        unknown = drives.unknown_scales()
        if unknown and (topics or observed):
            node.get_logger().error(
                f"effort_meaning current without a torque constant for {', '.join(unknown)}: "
                'no external wrench or residual (drive.torque_constant in the description, '
                'or identify_dynamics)')
        #: Whether inputs with efforts need the Python path: the estimate from them is published.
        self.estimates = bool(topics or observed)
        self.topics = topics
        self.contact_topics = observed
        #: Whether the momentum observer must see every input, with efforts or not: it
        #: integrates over every sample, and gripper/contact is one per sample. The Python path
        #: takes them all unless the compiled fast path takes the observer's part too
        #: (``StreamFastPath.attach_observer``, :meth:`serialized_outputs`).
        self.observes_every_input = observer is not None and self.estimates
        try:
            self.messages = ExternalOutputMessages(robot.joint_names, topics, serialized)
            self.contact_messages = ContactOutputMessages(robot.joint_names, observed, serialized)
        except TemplateError as error:
            node.get_logger().warning(f'external outputs as message objects: {error}')
            self.messages = ExternalOutputMessages(robot.joint_names, topics, serialized=False)
            self.contact_messages = ContactOutputMessages(robot.joint_names, observed,
                                                          serialized=False)

        def publisher(topic: Topic) -> Any:
            return node.create_publisher(MESSAGE_TYPES[topic.type], topic.name, OUTPUT_DEPTH,
                                         event_callbacks=publisher_events(node, topic.name))

        self._publishers = [publisher(t) for t in topics]
        self._contact_publishers = [publisher(t) for t in observed]
        #: per contact topic: whether it carries tau_ext (published only when every joint runs)
        self._carries_torque = [t.row is not None and 'external_torque' in t.row.value
                                for t in observed]
        self._no_joints = np.zeros(robot.dof, dtype=bool)
        self._estimates: list[SampleEstimate | None] = []
        self._observed: list[ObservedSample] = []
        self.contact_published = 0  # samples whose contact flags were published
        self.torques_published = 0  # samples whose joint_external_torques was published
        self.pending = False  # whether the last batch has estimates to publish
        self.published = 0
        self._subscription: Any = None
        if tool is not None:
            self._subscription = node.create_subscription(
                WrenchStamped,
                contract.TOOL_WRENCH_TOPIC,
                self._on_tool_wrench,
                qos_profile_sensor_data,
                raw=True,
                event_callbacks=subscription_events(node, contract.TOOL_WRENCH_TOPIC),
            )
            node.get_logger().info(
                f'tool_wrench on {node.resolve_topic_name(contract.TOOL_WRENCH_TOPIC)} '
                f'(best effort, convention {convention.value}, frames '
                f"{', '.join(tool.known_frames())})"
            )

    def close(self) -> None:
        """Destroy the tool_wrench subscription and the estimate's publishers."""
        if self._subscription is not None:
            self._node.destroy_subscription(self._subscription)
            self._subscription = None
        for publisher in self._publishers:
            self._node.destroy_publisher(publisher)
        self._publishers = []

    @property
    def tool(self) -> ToolWrenchBuffer | None:
        return self.loads.tool

    def serialized_outputs(self) -> list[GivenOutputMessages] | None:
        """
        Return the estimate's and the observer's serialized messages, for the compiled fast path.

        ``None`` when they are message objects (no bytes to write).
        """
        outputs = [self.messages, self.contact_messages]
        if not all(m.serialized for m in outputs):
            return None
        return list(outputs)

    def publish_compiled(self) -> None:
        """
        Publish the topics the compiled fast path filled for a sample it took with the observer.

        Every one of them (the fit fits and every joint runs, or it would have declined), in the
        order :meth:`publish` uses.
        """
        for publisher, payload in zip(self._publishers, self.messages.payloads()):
            publisher.publish(payload)
        for publisher, payload in zip(self._contact_publishers,
                                      self.contact_messages.payloads()):
            publisher.publish(payload)
        self.published += int(bool(self._publishers))  # as publish counts them
        observed = int(bool(self._contact_publishers))
        self.contact_published += observed
        self.torques_published += observed

    # -- per input ----------------------------------------------------------------------------

    def _on_tool_wrench(self, raw: bytes | WrenchStamped) -> None:
        """
        Take one tool_wrench message: decode, check and keep it.

        A refused one gets a throttled warning and a counter. Never raises.
        """
        tool = self.loads.tool
        assert tool is not None
        try:
            try:
                try:
                    fields = parse_wrench_stamped(raw) if isinstance(raw, bytes) else None
                except NotAsSerialized:  # rclpy reads these its own way
                    fields = None
                if fields is None:
                    message = (
                        raw
                        if isinstance(raw, WrenchStamped)
                        else deserialize_message(raw, WrenchStamped)
                    )
                    w = message.wrench
                    fields = (
                        message.header.stamp.sec,
                        message.header.stamp.nanosec,
                        message.header.frame_id,
                        np.array(
                            [w.force.x, w.force.y, w.force.z, w.torque.x, w.torque.y, w.torque.z]
                        ),
                    )
            except (
                Exception
            ) as error:  # noqa: BLE001 - whatever the decoder raises, the bytes are bad
                self._warn(
                    tool.refuse('undecodable', f'not a geometry_msgs/WrenchStamped: {error}')
                )
                return
            sec, nanosec, frame_id, values = fields
            stamp = int(sec) * 1_000_000_000 + int(nanosec)
            if stamp == 0:
                stamp = self._receive_time_ns()
            refusal = tool.offer(stamp, frame_id, values)
            if refusal:
                self._warn(refusal)
        except Exception as error:  # noqa: BLE001 - never let a message kill the node
            self._node.get_logger().error(
                f'tool_wrench callback failed: {error!r}', throttle_duration_sec=WARN_THROTTLE_S
            )

    def _warn(self, refusal: str) -> None:
        self._node.get_logger().warning(
            f'tool_wrench refused ({refusal})', throttle_duration_sec=WARN_THROTTLE_S
        )

    def adjust(
        self, outputs: Outputs, samples: list[Any], stamp_ns: Callable[[Any], int]
    ) -> Outputs:
        """
        Return the batch's outputs with the tool wrench, where one is used.

        ``stamp_ns(sample)``: the sample's stamp in integer ns. The estimates
        of the samples with measured efforts are kept for :meth:`publish`, and :attr:`pending` says
        whether there are any. Without a tool wrench and without efforts it costs a look at each
        sample's ``effort``.
        """
        loads = self.loads
        if loads.tool is None and loads.observer is None:
            for sample in samples:
                if sample.effort is not None:
                    break
            else:  # nothing external to do for this batch
                loads.fit.without_efforts += len(samples)
                self.pending = False
                return outputs
        efforts = [s.effort for s in samples]
        q = np.stack([s.q for s in samples])
        qd = np.stack([s.qd for s in samples])
        qdd = np.stack([s.qdd for s in samples])
        stamps = [stamp_ns(s) for s in samples]
        outputs, self._estimates = loads.apply(outputs, q, stamps, efforts, qd, qdd)
        self._observed = loads.observed.batch if self._contact_publishers else []
        self.pending = bool(self._observed) or (
            bool(self._publishers) and any(e is not None for e in self._estimates))
        return outputs

    def publish(self, k: int, stamp: Any, q: FloatArray, qd: FloatArray) -> None:
        """
        Publish sample ``k``'s estimate, if it has one, with header ``stamp``.

        And the observer's topics of the sample (:meth:`_publish_observed`). Called after the
        sample's other outputs.
        """
        estimate = self._estimates[k] if self.pending and k < len(self._estimates) else None
        if estimate is not None and self._publishers:
            self._publish_estimate(estimate, stamp, q, qd)
        if k < len(self._observed):
            self._publish_observed(self._observed[k], stamp, q, qd)

    def _publish_estimate(self, estimate: SampleEstimate, stamp: Any, q: FloatArray,
                          qd: FloatArray) -> None:
        """Publish one sample's estimate; only the drive efforts where the efforts misfit."""
        fits = estimate.wrench is not None and estimate.residual is not None
        self.messages.fill(stamp, estimate.wrench if estimate.wrench is not None
                           else np.zeros(6), q, qd,
                           estimate.residual if estimate.residual is not None
                           else np.zeros_like(q), estimate.drive_effort)
        for topic, publisher, payload in zip(self.topics, self._publishers,
                                             self.messages.payloads()):
            if fits or topic.name in _DRIVE_ONLY:
                publisher.publish(payload)
        self.published += int(fits)

    def _publish_observed(self, observed: ObservedSample, stamp: Any, q: FloatArray,
                          qd: FloatArray) -> None:
        """
        Publish one sample's contact flags, and its ``tau_ext`` where every joint runs.

        ``gripper/contact`` and ``contact/<joint>`` go out for every sample the observer took
        (false while the thresholds calibrate, and for a joint that is not running);
        ``joint_external_torques`` only for a sample with efforts, every joint of the observer
        running and ``tau_ext`` finite: never NaN, and never the 0 a stopped joint reports.
        """
        answer, result = observed.answer, observed.contact
        torque = answer.external_torque
        with_torque = (observed.measured and bool(answer.running.all())
                       and bool(np.isfinite(torque).all()))
        exceeding = result.exceeding if result is not None else self._no_joints
        self.contact_messages.fill(stamp, q, qd, torque if with_torque else np.zeros_like(torque),
                                   result is not None and result.contact, exceeding)
        payloads = self.contact_messages.payloads()
        for publisher, payload, torques in zip(self._contact_publishers, payloads,
                                               self._carries_torque):
            if with_torque or not torques:
                publisher.publish(payload)
        self.contact_published += 1
        self.torques_published += int(with_torque)

    # -- diagnostics --------------------------------------------------------------------------

    def diagnostic_status(self, name: str, hardware_id: str) -> DiagnosticStatus:
        """
        Return the ``<node>: external loads`` status.

        ``name``: from :func:`~manip_kinematics.ros.diagnostics.status_name`. WARN when the period
        since the last one had a refused tool wrench, samples without a fresh one, an
        ill-conditioned fit, or efforts that do not fit the model.
        """
        tool = self.loads.tool
        used = tool.period.used if tool is not None else 0  # before report() starts a new period
        warning, values = self.loads.report()
        values = [('external outputs published', self.published)] + values
        if self.loads.observer is not None:
            values.append(('observer path', observer_path(self.loads.observer)))
        if self._contact_publishers:
            values += [('contact flags published (samples)', self.contact_published),
                       ('joint_external_torques published', self.torques_published)]
        if warning:
            level, text = DiagnosticStatus.WARN, warning
        else:
            level, text = DiagnosticStatus.OK, self._summary(used)
        return diagnostic_status(name, hardware_id, level, text, values)

    def _summary(self, used: int) -> str:
        """Say what the period did (``used``: its samples with a tool wrench)."""
        parts = []
        if self.loads.tool is not None:
            parts.append(f'tool_wrench in use ({used} samples in this period)' if used
                         else 'tool_wrench: no samples in this period')
        if self.topics:
            parts.append(f'external wrench estimated for {self.loads.fit.estimates} samples')
        if self.loads.detector is not None:
            parts.append(f'{self.loads.contacts} contacts')
        return '; '.join(parts) or 'off'


def observer_path(observer: JointObserver) -> str:
    """Say which implementation of the momentum observer runs (/diagnostics ``observer path``)."""
    if isinstance(observer, CompiledMomentumObserver):
        return 'compiled kernel (observer.c, contact hysteresis in it; wrench fit wrench.c)'
    return 'numpy (method/observer.py)'


def _each(values: list[float], dof: int) -> tuple[float, ...]:
    return tuple(values) * dof if len(values) == 1 else tuple(values)


def observer_of(
    robot: Robot, settings: dict[str, Any], compiled: bool = True,
    drives: DriveModel | None = None,
) -> tuple[JointObserver | None, CalibratingDetector | None]:
    """
    Return the momentum observer and the contact detector the parameters ask for, or ``None``s.

    ``settings``: the values of :data:`~manip_kinematics.ros.params.EXTERNAL_SPECS`;
    :class:`~manip_kinematics.ros.params.ParameterError` naming each bad one
    (``observer.gain[2]``, ``contact.threshold[1]``). The observer is the compiled one
    (:class:`~manip_kinematics.compiled.observer.CompiledMomentumObserver`, which then also
    carries the detector's hysteresis) when ``compiled`` and the kernel is built, else the numpy
    :class:`~manip_kinematics.method.observer.MomentumObserver`: the same answers
    (test/compiled/test_compiled_observer.py). Its momentum holds the armature of ``drives``
    (``p = (M + diag(I_a)) qd``; ``None``: the description's drives), the drive model the
    node's :class:`~manip_kinematics.stream.external_loads.ExternalLoads` gets too.

    Example::

        >>> observer, detector = observer_of(load_description('ur5e'), {
        ...     'external_estimator': 'momentum_observer', 'observer.gain': [50.0],
        ...     'contact.threshold': [0.0], 'contact.calibration': 2.0, 'contact.factor': 5.0,
        ...     'contact.floor': 0.0})
        >>> type(observer).__name__, detector.calibrating
        ('CompiledMomentumObserver', True)
    """
    if settings['external_estimator'] != 'momentum_observer':
        return None, None
    dof = robot.dof
    config = ObserverConfig(_each(list(settings['observer.gain']), dof))
    problems = [p for p in config.problems(dof) if p.path != 'observer.reset_gap']
    given = list(settings['contact.threshold'])
    thresholds = None
    if given != [0.0]:
        high = _each(given, dof)
        thresholds = ContactThresholds(high, tuple(DEFAULT_RELEASE_RATIO * h for h in high))
        problems += [Problem(p.path.replace('contact.high', 'contact.threshold'), p.message)
                     for p in thresholds.problems(dof) if not p.path.startswith('contact.low')]
    if problems:
        raise ParameterError(problems)
    try:
        detector = CalibratingDetector(dof, thresholds, float(settings['contact.calibration']),
                                       float(settings['contact.factor']),
                                       floor=float(settings['contact.floor']))
    except ValueError as error:  # contact.calibration, contact.factor or contact.floor, named
        raise ParameterError([str(error)]) from None
    armature = (DriveModel.from_robot(robot) if drives is None else drives).armature
    if compiled and kernel_available():
        return CompiledMomentumObserver(robot, config, armature=armature), detector
    return MomentumObserver(DynamicsModel.build(robot), config, armature), detector
