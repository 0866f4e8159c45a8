"""
The node's path of one input: bytes in, the stream, the computer, the output bytes published.

:class:`LivePath` holds what the node made for its robot: the stream, the computer, the output
messages and their publishers, the compiled fast path and the external loads. For each input
(:meth:`LivePath.on_joint_state`) it offers the bytes to the fast path
(:class:`~manip_kinematics.compiled.fast_path.StreamFastPath`: checks, fits, kernel and output
bytes in one C call; with the momentum observer on, its step, the estimate and the bytes of its
topics too, :meth:`~manip_kinematics.compiled.fast_path.StreamFastPath.attach_observer`).
What the fast path declines goes the Python way: the fields read
(:class:`~manip_kinematics.ros.joint_state_input.JointStateReader`), the stream's rules and
estimator (:meth:`JointStream.push <manip_kinematics.stream.joint_stream.JointStream.push>`), the
outputs computed (one computer call for the samples of a backlog) and filled. Nothing here computes
kinematics, and no input makes it raise: faults are counted (:class:`NodeCounters
<manip_kinematics.ros.diagnostics.NodeCounters>`) and logged.
"""

from __future__ import annotations

from collections.abc import Callable
import math
import os
import time
from typing import Any

from manip_kinematics.compiled import kernel
from manip_kinematics.compiled.fast_path import FastPathStatus, StreamFastPath
from manip_kinematics.errors import JointStateError
from manip_kinematics.ros.diagnostics import NodeCounters
from manip_kinematics.ros.external_node import ExternalWiring
from manip_kinematics.ros.joint_state_input import JointStateReader, take_waiting
from manip_kinematics.ros.messages import OutputMessages, SerializedOutputMessages, stamp_message
from manip_kinematics.ros.qos_events import WARN_THROTTLE_S
from manip_kinematics.ros.tf import FramePublisher
from manip_kinematics.stream.joint_stream import JointStream, Sample
import numpy as np
from rclpy.node import Node
from sensor_msgs.msg import JointState

#: Environment variable: ``off`` keeps the compiled fast path off (a benchmarking switch: the
#: before/after of docs/benchmarks.md in one build).
FAST_PATH_SWITCH = 'MANIP_KINEMATICS_FAST_PATH'
DECLINED = FastPathStatus.DECLINED


class LivePath:
    """
    The live path of ``node`` for one robot (see the module docstring).

    ``backlog``: inputs handled per callback at most, the current one included (1: no draining);
    ``fast``: whether the compiled fast path may be used (not with a tool wrench);
    ``receive_time_ns``: the node clock; ``echo_period``: seconds between two log lines of
    outputs (0: none; the fast path is off while it is on).
    """

    def __init__(self, node: Node, stream: JointStream, computer: kernel.Computer,
                 messages: OutputMessages, publishers: list[Any], counts: NodeCounters, *,
                 receive_time_ns: Callable[[], int], backlog: int, fast: bool,
                 echo_period: float) -> None:
        self.stream, self.messages, self.publishers = stream, messages, publishers
        self.counts, self.echo_period = counts, echo_period
        self._external: ExternalWiring | None = None  # tool_wrench, the external wrench estimate
        self.subscription: Any = None  # for the backlog; None: no draining
        #: The node's frames on TF, fed by every input the stream accepts, on either path (TF has
        #: no joint_states reader of its own). A new fast path must feed it too (take_fast).
        self.frames: FramePublisher | None = None
        self.reader = JointStateReader()
        self._node, self._logger = node, node.get_logger()
        self._receive_time_ns, self._backlog, self._fast = receive_time_ns, backlog, fast
        self._zero_stamp_warned = False
        self._last_echo = -math.inf
        self._callback_started = 0.0  # steady time (time.perf_counter) of the current callback
        self.use(computer)

    @property
    def external(self) -> ExternalWiring | None:
        """Return the tool_wrench input and the external wrench estimate (``None``: all off)."""
        return self._external

    @external.setter
    def external(self, wiring: ExternalWiring | None) -> None:
        self._external = wiring
        self._attach_observer()

    def use(self, computer: kernel.Computer) -> None:
        """Compute the outputs by ``computer`` from now on (a new payload: a new computer)."""
        self.computer = self._fast_path_computer = computer
        self.fast_path: StreamFastPath | None = None  # the compiled per-input path
        if (self._fast and computer.kernel is not None
                and type(self.messages) is SerializedOutputMessages
                and os.environ.get(FAST_PATH_SWITCH) != 'off'):
            self.fast_path = StreamFastPath(self.stream, computer.kernel, self.messages)
        self._attach_observer()

    def _attach_observer(self) -> None:
        """Let the fast path take the momentum observer's inputs too, when it can."""
        fast, external = self.fast_path, self._external
        if fast is None or external is None or not external.observes_every_input:
            return
        outputs = external.serialized_outputs()
        try:
            if outputs is not None:
                fast.attach_observer(external.loads, outputs)
        except Exception as error:  # noqa: BLE001 - the Python path takes them all then
            self._fast_path_failed(error)

    def on_joint_state(self, message: bytes | JointState) -> None:
        """
        Handle one input, and the inputs already waiting behind it (a backlog).

        Each goes through the stream in order, the samples of all of them through one computer
        call, and their outputs are published in input order.
        """
        started = self._callback_started = time.perf_counter()
        status = self._push_fast(message)
        if not status:
            inputs = [message, *self.take_waiting()]
        else:
            self._published_fast(status, started)
            # The backlog: through the fast path while it takes them, the rest by the stream.
            inputs = self.take_waiting()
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
        if samples and self._publish_samples(samples):
            self.counts.computed(time.perf_counter() - started, len(samples))

    def take_waiting(self) -> list[bytes | JointState]:
        """Return the joint_states messages queued behind the current one (a backlog)."""
        subscription = self.subscription
        if subscription is None or self._backlog <= 1:
            return []
        try:
            return take_waiting(subscription, self._backlog - 1)
        except Exception as error:  # noqa: BLE001 - never let batching kill the callback
            self.subscription = None
            self._logger.warning(f'backlog batching disabled: {error!r}')
            return []

    def fault(self, key: str, text: str) -> None:
        """Count the fault ``key`` and log ``text`` (throttled)."""
        self.counts.faults[key] += 1
        self._logger.error(text, throttle_duration_sec=WARN_THROTTLE_S)

    def _estimates_from_efforts(self) -> bool:
        """Whether an input with efforts needs the Python path for its external estimate."""
        fast = self.fast_path
        return (self._external is not None and self._external.estimates
                and not (fast is not None and fast.observing))

    def _push_fast(self, message: bytes | JointState) -> int:
        """Push ``message`` through the compiled fast path; DECLINED (0) when it does not."""
        fast = self.fast_path
        if (fast is None or type(message) is not bytes or self.echo_period > 0.0
                or self.computer is not self._fast_path_computer):
            return DECLINED
        try:
            external = self._external
            if external is not None and external.estimates and not fast.observing and (
                    external.observes_every_input or fast.has_finite_efforts(message)):
                return DECLINED  # the Python path publishes the estimate too (and feeds the
                # momentum observer every input: a gap in its samples would bias its integral)
            # observing: the fast path takes the observer's part too, or declines the input
            status = fast.push(message, self._receive_time_ns())
            if status and self.frames is not None:  # taken: TF from the stream's merged q
                self.frames.take_fast(message, self.stream)
            return status
        except Exception as error:  # never let the fast path kill the node: turn it off
            return self._fast_path_failed(error)

    def _fast_path_failed(self, error: Exception) -> int:
        """Count an error of the fast path and turn it off; return DECLINED."""
        self.fast_path = None
        self.fault('internal_error', f'compiled fast path failed, turned off: {error!r}')
        return DECLINED

    def _published_fast(self, status: int, started: float) -> None:
        """Publish what the fast path wrote for an input it took (status from its push)."""
        counts = self.counts
        counts.last_input = counts.last_accepted = started
        if status == FastPathStatus.OUTPUT_NON_FINITE:
            self.fault('non_finite_output', 'non-finite outputs withheld')
        if status != FastPathStatus.PUBLISH:
            return
        try:
            for publisher, payload in zip(self.publishers, self.messages.payloads()):
                publisher.publish(payload)
            counts.published += 1
            fast = self.fast_path
            if fast is not None and fast.observing and self._external is not None:
                self._external.publish_compiled()
        except Exception as error:
            if self._node.context.ok():  # not SIGINT/SIGTERM shutting the context down
                self.fault('internal_error', f'publishing outputs failed: {error!r}')
            return
        counts.computed(time.perf_counter() - started)

    def _push(self, message: bytes | JointState) -> Sample | None:
        """Stamp ``message`` and push it into the stream; ``None`` when rejected or not ready."""
        stream, counts = self.stream, self.counts
        counts.last_input = self._callback_started
        try:
            fields = self.reader.read(message)
        except JointStateError as error:  # rule 0 of the stream (undecodable): counted there
            stream.refuse(error)
            self._warn_rejected(error)
            return None
        except Exception as error:  # never let a message kill the node
            self.fault('internal_error', f'joint_states callback failed: {error!r}')
            return None
        try:
            stamp = fields.sec * 1_000_000_000 + fields.nanosec
            sample = stream.push(stamp, self._receive_time_ns(), fields.name, fields.position,
                                 fields.velocity, fields.effort)
            if self.frames is not None:  # accepted (push did not raise): TF at its positions
                self.frames.take(stamp, fields.name, fields.position)
            if self.fast_path is not None:  # hand it the stream's state, or turn it off
                try:
                    steady = sample is not None and not (
                        sample.effort is not None and self._estimates_from_efforts())
                    self.fast_path.rearm(fields.layout, steady)
                except Exception as error:  # noqa: BLE001 - the sample is still good
                    self._fast_path_failed(error)
            counts.last_accepted = counts.last_input
            if not self._zero_stamp_warned and stream.zero_stamps:
                self._zero_stamp_warned = True
                self._logger.warning('joint_states with a zero stamp: using the receive time '
                                     'instead')
            return sample
        except JointStateError as error:
            self._warn_rejected(error)
        except Exception as error:  # never let a message kill the node
            self.fault('internal_error', f'joint_states callback failed: {error!r}')
        return None

    def _warn_rejected(self, error: JointStateError) -> None:
        self._logger.warning(f'joint_states rejected ({error.reason}): {error.detail}',
                             throttle_duration_sec=WARN_THROTTLE_S)

    def _publish_samples(self, samples: list[Sample]) -> bool:
        """Publish the outputs of ``samples`` (one computer call); False when computing failed."""
        computer, messages = self.computer, self.messages
        try:
            if len(samples) == 1:
                sample = samples[0]
                outputs = computer.live(sample.q, sample.qd, sample.qdd)
            else:
                outputs = computer.live(*(np.stack([getattr(s, name) for s in samples])
                                          for name in ('q', 'qd', 'qdd')))
            external = self.external
            if external is not None:
                outputs = external.adjust(outputs, samples, _stamp_ns)
        except Exception as error:
            self.fault('internal_error', f'computing outputs failed: {error!r}')
            return False
        for k, sample in enumerate(samples):
            try:
                stamp = stamp_message(sample.stamp)
                if not messages.fill_finite(outputs, stamp, sample.q, sample.qd, sample=k):
                    self.fault('non_finite_output', 'non-finite outputs withheld')
                    continue
                for publisher, payload in zip(self.publishers, messages.payloads()):
                    publisher.publish(payload)
                self.counts.published += 1
                if external is not None and external.pending:
                    external.publish(k, stamp, sample.q, sample.qd)
            except Exception as error:
                if not self._node.context.ok():  # SIGINT/SIGTERM shut the context down
                    return True
                self.fault('internal_error', f'publishing outputs failed: {error!r}')
                continue
            now = time.perf_counter()
            if self.echo_period > 0.0 and now - self._last_echo >= self.echo_period:
                self._last_echo = now
                self._echo(outputs, k)
        return True

    def _echo(self, outputs: Any, sample: int = 0) -> None:
        g = outputs.gripper
        efforts = ', '.join(f'{v:.3g}' for v in outputs.reactions.effort[sample])
        self._logger.info(
            f'|v_M| {float(np.linalg.norm(g.velocity[sample])):.4f} m/s  '
            f'|a_M| {float(np.linalg.norm(g.acceleration[sample])):.4f} m/s^2  '
            f'efforts [{efforts}]')


def _stamp_ns(sample: Sample) -> int:
    """Return the stamp (integer ns) that ``sample``'s outputs carry."""
    return int(sample.stamp)
