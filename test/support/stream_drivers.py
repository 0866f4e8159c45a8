"""
Drivers of the kinematics node in its tests: JointState publishers, bounded sends, the truth.

One publisher node per driver (:func:`driver`), a wait until the node and a collector are
matched (:func:`connect`), bursts sent and waited for (:func:`send`), the node's /diagnostics
statuses (:class:`Diagnostics`), Pinocchio's outputs along a known motion by stamp
(:class:`Truth`, :func:`assert_exact`), jittered driver stamps and constant-acceleration motions.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

from conftest import Collector, ConstantAcceleration, message_values, stamp_ns, WAIT_TIMEOUT_S
from diagnostic_msgs.msg import DiagnosticArray
from manip_kinematics.method.outputs import WrenchFrame
from manip_kinematics.ros.diagnostics import JOINT_STATES_TASK, status_name
from manip_kinematics.stream.joint_stream import StreamConfig
from manip_kinematics.wire import output_table as contract
from manip_kinematics.wire.output_table import output_topics
import numpy as np
from rclpy.qos import QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import JointState
from support.reference_pinocchio import build, reference

NS_PER_S = 1_000_000_000
DEFAULTS = StreamConfig()
WINDOW = DEFAULTS.window
#: Outputs vs Pinocchio along a constant-acceleration motion (SI units): the estimator is exact
#: on it once warm, up to float64 rounding; the worst case is the double differentiation of
#: positions at 1 kHz with jitter (observed <= 6e-9).
EXACT_TOLERANCE = 1e-7
#: Messages published before the test waits for the node to take them all (below the output
#: publishers' depth of 10 and the node's input depth, so DDS drops nothing).
BURST = 8
#: Publisher depth of the test drivers (>= BURST).
DRIVER_DEPTH = 100
#: Timeout of a wait for a whole burst (s); generous for a loaded 2-core machine.
BURST_TIMEOUT_S = 30.0
#: Stamp jitter, as a fraction of the nominal period (uniform +-), of a non-real-time driver.
JITTER_FRACTION = 0.3


def reliable(depth: int = DRIVER_DEPTH) -> QoSProfile:
    return QoSProfile(depth=depth, reliability=ReliabilityPolicy.RELIABLE)


def driver(ros, name: str = 'driver', topic: str = 'joint_states') -> Any:
    """Return a JointState publisher on its own node (one per driver, as on a real robot)."""
    return ros.node(name).create_publisher(JointState, topic, reliable())


def connect(ros, publishers: Sequence[Any], collector: Collector | None = None) -> None:
    assert ros.wait_for(
        lambda: all(p.get_subscription_count() > 0 for p in publishers)
    ), 'node never subscribed'
    if collector is not None:
        assert ros.wait_for(collector.connected), 'outputs never matched'


def outputs_complete(node, collector: Collector) -> Callable[[], bool]:
    """Every collected topic holds one message per sample the node has processed."""
    def complete() -> bool:
        processed = node.stream_stats().processed
        return all(len(v) >= processed for v in collector.messages.values())
    return complete


def send(ros, node, publisher, messages: Sequence[JointState], collector: Collector | None = None,
         burst: int = BURST) -> None:
    """
    Publish ``messages`` in bursts.

    After each, spin until the node has received every one of them (and the collector every
    output), bounded, so no queue overflows and counts are exact.
    """
    for start in range(0, len(messages), burst):
        chunk = messages[start:start + burst]
        target = node.stream_stats().received + len(chunk)
        for message in chunk:
            publisher.publish(message)
        assert ros.wait_for(lambda: node.stream_stats().received >= target, BURST_TIMEOUT_S), \
            f'node received {node.stream_stats().received} of {target} messages'
        if collector is not None:
            assert ros.wait_for(
                outputs_complete(node, collector), BURST_TIMEOUT_S
            ), 'outputs did not arrive'


class Diagnostics:
    """The node's /diagnostics statuses, as dicts of their key-values (plus level and message)."""

    def __init__(self, ros, node) -> None:
        self.statuses: list[dict[str, Any]] = []
        name = status_name(node.get_fully_qualified_name(), JOINT_STATES_TASK)

        def take(message: DiagnosticArray) -> None:
            self.statuses.extend(
                {'level': s.level, 'message': s.message, **{kv.key: kv.value for kv in s.values}}
                for s in message.status
                if s.name == name
            )

        ros.node('diagnostics_listener').create_subscription(
            DiagnosticArray, '/diagnostics', take, 10
        )

    def wait(
        self,
        ros,
        predicate: Callable[[dict[str, Any]], bool],
        timeout: float = WAIT_TIMEOUT_S,
        spin: Callable[[], None] | None = None,
        after: int = 0,
    ) -> dict[str, Any]:
        """
        Return the newest status from index ``after`` on for which ``predicate`` holds.

        ``spin`` runs between spins.
        """
        def found() -> bool:
            if spin is not None:
                spin()
            return any(predicate(s) for s in self.statuses[after:])
        assert ros.wait_for(found, timeout), self.statuses[-1:] or 'no diagnostics'
        return [s for s in self.statuses[after:] if predicate(s)][-1]

    def first(self, ros, predicate: Callable[[dict[str, Any]], bool],
              timeout: float = WAIT_TIMEOUT_S) -> dict[str, Any]:
        """
        Return the first status for which ``predicate`` holds (waiting for it, bounded).

        The status of the period in which something first showed, however many periods a
        loaded machine lets pass before the test looks.
        """
        self.wait(ros, predicate, timeout)
        return next(s for s in self.statuses if predicate(s))


class Truth:
    """Pinocchio's outputs along a known motion, by output stamp."""

    def __init__(self, robot, wrench_frame: WrenchFrame = WrenchFrame.LINK) -> None:
        self.robot = robot
        self.arm = build(robot)
        self.frames = {t.name: t.frame_id for t in output_topics(robot, wrench_frame)}
        self.local = wrench_frame is WrenchFrame.LINK
        self.states: dict[int, tuple[np.ndarray, np.ndarray, np.ndarray]] = {}

    def add(self, stamp_nanoseconds: int, q, qd, qdd) -> None:
        self.states[stamp_nanoseconds] = tuple(np.asarray(x, dtype=float) for x in (q, qd, qdd))

    def expected(self, stamp_nanoseconds: int) -> dict[str, Any]:
        ref = reference(self.arm, *self.states[stamp_nanoseconds])
        force, moment = (
            (ref.force_local, ref.moment_local) if self.local else (ref.force, ref.moment)
        )
        values: dict[str, Any] = {
            contract.TWIST_TOPIC: (ref.velocity, ref.omega),
            contract.ACCEL_TOPIC: (ref.acceleration, ref.epsilon),
            contract.TWIST_LOCAL_TOPIC: (ref.velocity_local, ref.omega_local),
            contract.ACCEL_LOCAL_TOPIC: (ref.acceleration_local, ref.epsilon_local),
            contract.EFFORTS_TOPIC: (ref.effort,),
        }
        values[contract.TWIST_STAMPED_TOPIC] = values[contract.TWIST_TOPIC]
        values[contract.ACCEL_STAMPED_TOPIC] = values[contract.ACCEL_TOPIC]
        values[contract.TWIST_LOCAL_STAMPED_TOPIC] = values[contract.TWIST_LOCAL_TOPIC]
        values[contract.ACCEL_LOCAL_STAMPED_TOPIC] = values[contract.ACCEL_LOCAL_TOPIC]
        for i, joint in enumerate(self.robot.joints):
            values[contract.REACTIONS_PREFIX + joint.name] = (force[i], moment[i])
        return {
            name: np.concatenate([np.ravel(v) for v in parts]) for name, parts in values.items()
        }


@dataclass
class Published:
    """The messages of a collector from sample ``start`` on (``.messages`` like a Collector's)."""

    messages: dict[str, list[Any]]


def output_stamps(collector: Collector | Published) -> list[int]:
    """Return the stamps of the published samples, in order (one message per topic each)."""
    stamps = [stamp_ns(m.header.stamp) for m in collector.messages[contract.TWIST_STAMPED_TOPIC]]
    for name, messages in collector.messages.items():
        assert len(messages) == len(
            stamps
        ), f'{name}: {len(messages)} messages for {len(stamps)} samples'
        if hasattr(messages[0] if messages else None, 'header'):
            assert [stamp_ns(m.header.stamp) for m in messages] == stamps, f'{name}: stamps'
    return stamps


def published_value(message: Any) -> np.ndarray:
    if isinstance(message, JointState):
        return np.asarray(message.effort, dtype=float)
    return np.concatenate(message_values(message))


def output_errors(collector: Collector | Published, truth: Truth) -> dict[str, np.ndarray]:
    """Per topic, ``|published - Pinocchio|`` (max over components) of every published sample."""
    stamps = output_stamps(collector)
    errors: dict[str, list[float]] = {name: [] for name in collector.messages}
    for k, stamp in enumerate(stamps):
        want = truth.expected(stamp)
        for name, messages in collector.messages.items():
            errors[name].append(float(np.max(np.abs(published_value(messages[k]) - want[name]))))
    return {name: np.array(e) for name, e in errors.items()}


def assert_exact(
    collector: Collector | Published, truth: Truth, tolerance: float = EXACT_TOLERANCE
) -> None:
    for name, error in output_errors(collector, truth).items():
        assert (
            error.size and error.max() <= tolerance
        ), f'{name}: max error {error.max() if error.size else None}'


def jittered_stamps(rng: np.random.Generator, start_ns: int, rate_hz: float, count: int,
                    jitter: float = JITTER_FRACTION) -> list[int]:
    """Return ``count`` increasing stamps (ns) at ``rate_hz``, jittered by +-``jitter`` periods."""
    period = NS_PER_S / rate_hz
    offsets = np.arange(count) * period + rng.uniform(-jitter, jitter, count) * period
    return [start_ns + int(round(x)) for x in offsets]


def motion_from(start_ns: int, q0, v0, a) -> ConstantAcceleration:
    motion = ConstantAcceleration(q0, v0, a)
    motion.start_ns = start_ns
    return motion
