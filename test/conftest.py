"""
Shared fixtures of the ROS tests.

DDS isolation, a private rclpy Context per test, node factories and a bounded wait.

The environment is set at import, before any test module imports rclpy: discovery stays on this
host (``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST``) and, unless the caller chose one, the run gets
its own ``ROS_DOMAIN_ID``. Each test's nodes also live in their own namespace, so parallel runs
that happen to share a domain still do not hear each other.
"""

from __future__ import annotations

from collections.abc import Callable, Iterator
import itertools
import os
from pathlib import Path
import subprocess
import sys
import time
from typing import Any

os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
os.environ.setdefault('ROS_DOMAIN_ID', str(10 + os.getpid() % 90))

sys.path.insert(0, str(Path(__file__).resolve().parent))  # `from support import ...`

import pytest  # noqa: E402
from support.skip_policy import SkipPolicy  # noqa: E402


def pytest_configure(config: pytest.Config) -> None:
    """Every skip is listed at the end; in CI one not in test/skip_policy.py fails the run."""
    config.pluginmanager.register(SkipPolicy(), 'manip_kinematics_skip_policy')


DOMAIN_ID = int(os.environ['ROS_DOMAIN_ID'])
#: Upper bound of every wait for a message that is expected to arrive (s).
WAIT_TIMEOUT_S = 10.0
SPIN_STEP_S = 0.005
_namespaces = itertools.count()


#: Upper bound for a node process that must stop at start-up to do so (s).
NODE_EXIT_TIMEOUT_S = 60.0


def run_node_process(*ros_args: str) -> tuple[int, str]:
    """
    Run ``python -m manip_kinematics.ros.node --ros-args ROS_ARGS`` to its end.

    Return its exit status and its stdout and stderr together; a node that has not stopped
    after :data:`NODE_EXIT_TIMEOUT_S` fails the test (``subprocess.TimeoutExpired``).
    """
    result = subprocess.run(
        [sys.executable, '-m', 'manip_kinematics.ros.node', '--ros-args', *ros_args],
        capture_output=True, text=True, timeout=NODE_EXIT_TIMEOUT_S, env=dict(os.environ))
    return result.returncode, result.stdout + result.stderr


def help_text(main: Callable[[list[str]], Any], capsys: Any) -> str:
    """Return what ``main(['--help'])`` prints, whitespace collapsed (argparse wraps lines)."""
    with pytest.raises(SystemExit):
        main(['--help'])
    return ' '.join(capsys.readouterr().out.split())


def wall_clock_ns() -> int:
    """Now, in integer nanoseconds since the epoch: what a real driver puts in its stamps."""
    return time.time_ns()


def stamp_ns(message_stamp: Any) -> int:
    """Integer nanoseconds of a builtin_interfaces/Time."""
    return int(message_stamp.sec) * 1_000_000_000 + int(message_stamp.nanosec)


class RosHarness:
    """A private Context, an executor bound to it, the test's nodes, and bounded waits."""

    def __init__(self) -> None:
        import rclpy
        from rclpy.context import Context
        from rclpy.executors import SingleThreadedExecutor

        self.context = Context()
        rclpy.init(context=self.context, domain_id=DOMAIN_ID)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.namespace = f'/t{os.getpid()}_{next(_namespaces)}'
        self.nodes: list[Any] = []

    def add(self, node: Any) -> Any:
        self.nodes.append(node)
        self.executor.add_node(node)
        return node

    def node(self, name: str = 'test_peer', **kwargs: Any) -> Any:
        """Return a plain rclpy node in the test's namespace."""
        from rclpy.node import Node

        kwargs.setdefault('namespace', self.namespace)
        return self.add(Node(name, context=self.context, **kwargs))

    def kinematics_node(self, **parameters: Any) -> Any:
        """
        Return a KinematicsNode in the test's namespace.

        ``parameters`` become overrides (``payload_mass=...`` style keys: use ``**{"payload.mass":
        1.0}``).
        """
        from manip_kinematics.ros.node import KinematicsNode
        from rclpy.parameter import Parameter

        overrides = [Parameter(k, value=v) for k, v in parameters.items()]
        return self.add(
            KinematicsNode(
                context=self.context, namespace=self.namespace, parameter_overrides=overrides
            )
        )

    def wait_for(self, predicate: Callable[[], bool], timeout: float = WAIT_TIMEOUT_S) -> bool:
        """Spin until ``predicate()`` holds; False when ``timeout`` s pass first."""
        deadline = time.monotonic() + timeout
        while not predicate():
            if time.monotonic() > deadline:
                return False
            self.executor.spin_once(timeout_sec=SPIN_STEP_S)
        return True

    def collector(self, topics: list[tuple[str, type]], depth: int = 100) -> Collector:
        """Subscribe to each ``(relative name, message type)``; messages land in ``.messages``."""
        return Collector(self.node('test_listener'), topics, depth)

    def feed(
        self, node: Any, publisher: Any, messages: list[Any], timeout: float = WAIT_TIMEOUT_S
    ) -> None:
        """
        Publish ``messages`` one by one, each time spinning until ``node`` has received it.

        The wait is bounded; no reliable depth-10 queue overflows at any input rate.
        """
        for message in messages:
            before = node.stream_stats().received
            publisher.publish(message)
            assert self.wait_for(
                lambda: node.stream_stats().received > before, timeout
            ), 'node got no message'

    def close(self) -> None:
        for node in reversed(self.nodes):
            self.executor.remove_node(node)
            node.destroy_node()
        self.executor.shutdown()
        self.context.try_shutdown()


class Collector:
    """Every message received on a set of topics, by relative topic name."""

    def __init__(self, node: Any, topics: list[tuple[str, type]], depth: int) -> None:
        from rclpy.qos import QoSProfile, ReliabilityPolicy

        qos = QoSProfile(depth=depth, reliability=ReliabilityPolicy.RELIABLE)
        self.messages: dict[str, list[Any]] = {name: [] for name, _ in topics}
        self.subscriptions = [
            node.create_subscription(message_type, name, self.messages[name].append, qos)
            for name, message_type in topics
        ]

    def connected(self) -> bool:
        """Every subscription has matched a publisher."""
        return all(s.get_publisher_count() > 0 for s in self.subscriptions)

    def last(self, name: str) -> Any:
        return self.messages[name][-1]

    def has_stamp(self, name: str, nanoseconds: int) -> bool:
        return any(stamp_ns(m.header.stamp) == nanoseconds for m in self.messages[name])

    def count(self) -> int:
        return sum(len(v) for v in self.messages.values())


def joint_state(
    names: list[str],
    stamp_nanoseconds: int,
    position: list[float],
    velocity: list[float] | None = None,
    effort: list[float] | None = None,
) -> Any:
    """Return a sensor_msgs/JointState with a header stamp given in integer nanoseconds."""
    from builtin_interfaces.msg import Time
    from sensor_msgs.msg import JointState

    message = JointState()
    message.header.stamp = Time(
        sec=stamp_nanoseconds // 1_000_000_000, nanosec=stamp_nanoseconds % 1_000_000_000
    )
    message.name = list(names)
    message.position = [float(v) for v in position]
    message.velocity = [float(v) for v in (velocity if velocity is not None else [])]
    message.effort = [float(v) for v in (effort if effort is not None else [])]
    return message


def stamps(rate_hz: float, count: int, start_ns: int | None = None) -> list[int]:
    """Return ``count`` wall-clock times (integer ns) at ``rate_hz``, ending about now."""
    step = round(1e9 / rate_hz)
    first = (wall_clock_ns() - count * step) if start_ns is None else start_ns
    return [first + k * step for k in range(count)]


@pytest.fixture
def ros() -> Iterator[RosHarness]:
    """Yield a fresh private Context with its executor; all is shut down afterwards."""
    harness = RosHarness()
    try:
        yield harness
    finally:
        harness.close()


# --- outputs against Pinocchio ------------------------------------------------------------------

def vector(v: Any) -> list[float]:
    return [v.x, v.y, v.z]


def output_collector(harness: RosHarness, robot: Any, wrench_frame: str = 'link') -> Collector:
    """Return a collector on every topic of the output contract."""
    from manip_kinematics.method.outputs import WrenchFrame
    from manip_kinematics.ros.messages import MESSAGE_TYPES
    from manip_kinematics.wire.output_table import output_topics

    topics = output_topics(robot, WrenchFrame(wrench_frame))
    return harness.collector([(t.name, MESSAGE_TYPES[t.type]) for t in topics])


def wait_for_outputs(
    harness: RosHarness, node: Any, collector: Collector, timeout: float = WAIT_TIMEOUT_S
) -> bool:
    """Wait until every collected topic holds one message per sample the node has processed."""
    def complete() -> bool:
        processed = node.stream_stats().processed
        return processed > 0 and all(len(v) >= processed for v in collector.messages.values())
    return harness.wait_for(complete, timeout)


def expected_outputs(
    robot: Any, q: Any, qd: Any, qdd: Any, wrench_frame: str = 'link', payload: Any = None
) -> dict[str, Any]:
    """
    Return Pinocchio's value of every contract topic.

    As ``{topic: (linear, angular)}`` or, for joint_efforts, ``{topic: effort}``.
    """
    import numpy as np
    from support.reference_pinocchio import build, reference, topic_values

    ref = reference(
        build(robot, payload), np.asarray(q, float), np.asarray(qd, float), np.asarray(qdd, float)
    )
    return topic_values(robot, ref, wrench_frame)


def message_values(message: Any) -> Any:
    """``(linear, angular)`` of a Twist/Accel/Wrench message (stamped or not), or the efforts."""
    import numpy as np

    body = (
        getattr(message, 'twist', None)
        or getattr(message, 'accel', None)
        or getattr(message, 'wrench', None)
        or message
    )
    if hasattr(body, 'effort') and hasattr(body, 'name'):
        return np.array(body.effort)
    if hasattr(body, 'force'):
        return np.array(vector(body.force)), np.array(vector(body.torque))
    return np.array(vector(body.linear)), np.array(vector(body.angular))


def assert_outputs_match(
    collector: Collector,
    robot: Any,
    expected: dict[str, Any],
    stamp_nanoseconds: int | None,
    tolerance: float,
    wrench_frame: str = 'link',
) -> None:
    """
    Assert that the newest message on every topic equals ``expected`` within ``tolerance``.

    The tolerance is absolute, in SI units; stamped ones carry the contract's frame_id and
    ``stamp_nanoseconds`` (unless None).
    """
    from manip_kinematics.method.outputs import WrenchFrame
    from manip_kinematics.wire.output_table import output_topics
    import numpy as np

    frames = {t.name: t.frame_id for t in output_topics(robot, WrenchFrame(wrench_frame))}
    assert set(collector.messages) == set(
        expected
    ), 'collector and expectation cover different topics'
    for name, want in expected.items():
        message = collector.last(name)
        if frames[name] is not None:
            if stamp_nanoseconds is not None:
                assert stamp_ns(message.header.stamp) == stamp_nanoseconds, f'{name}: stamp'
            assert message.header.frame_id == frames[name], f'{name}: frame_id'
        got = message_values(message)
        if isinstance(want, tuple):
            np.testing.assert_allclose(
                got[0], want[0], rtol=0, atol=tolerance, err_msg=f'{name} linear/force'
            )
            np.testing.assert_allclose(
                got[1], want[1], rtol=0, atol=tolerance, err_msg=f'{name} angular/moment'
            )
        else:
            np.testing.assert_allclose(got, want, rtol=0, atol=tolerance, err_msg=f'{name} effort')


class ConstantAcceleration:
    """
    q(t) = q0 + v0 t + a t^2 / 2, qd = v0 + a t: the estimator is exact on it once warm.

    ``messages(...)`` gives JointStates at wall-clock stamps; ``order`` lists the names in the
    order the message carries them (any permutation, extra names get zero values).
    """

    def __init__(self, q0: Any, v0: Any, a: Any) -> None:
        import numpy as np

        self.q0, self.v0, self.a = (np.asarray(x, dtype=float) for x in (q0, v0, a))
        self.start_ns = 0

    def at(self, stamp_nanoseconds: int) -> tuple[Any, Any, Any]:
        t = (stamp_nanoseconds - self.start_ns) * 1e-9  # exact integer difference first
        return self.q0 + self.v0 * t + 0.5 * self.a * t * t, self.v0 + self.a * t, self.a.copy()

    def messages(
        self, joint_names: list[str], rate_hz: float, count: int, order: list[str] | None = None
    ) -> tuple[list[Any], int]:
        """``count`` messages at ``rate_hz``; returns them and the last stamp (ns)."""
        times = stamps(rate_hz, count)
        self.start_ns = times[0]
        order = list(joint_names) if order is None else order
        index = {name: i for i, name in enumerate(joint_names)}
        out = []
        for s in times:
            q, qd, _ = self.at(s)
            position = [q[index[n]] if n in index else 0.0 for n in order]
            velocity = [qd[index[n]] if n in index else 0.0 for n in order]
            out.append(joint_state(order, s, position, velocity))
        return out, times[-1]
