"""
kinematics_node's ``executor`` parameter.

The deployed main() with each executor delivers outputs and ends with exit status 0 on SIGINT (and
SIGTERM) within a bounded time.
"""

from __future__ import annotations

import dataclasses
import os
import signal
import subprocess
import sys
import time
from types import SimpleNamespace

from conftest import RosHarness, run_node_process
from manip_kinematics.model.description import load_description
from manip_kinematics.ros import runner
from manip_kinematics.ros.runner import make_executor
from manip_kinematics.stream.joint_stream import StreamConfig
import numpy as np
import pytest
from sensor_msgs.msg import JointState

#: Upper bound for the node process to start and answer its first input (s).
STARTUP_TIMEOUT_S = 60.0
#: Upper bound of the wait for the process to exit after the signal (s): a hang fails, a slow
#: machine does not (no duration is asserted).
EXIT_TIMEOUT_S = 60.0
#: Outputs that must arrive before the node counts as working.
OUTPUTS_WANTED = 3
PUBLISH_PERIOD_S = 0.01
SPIN_STEP_S = 0.005
EXIT_OK = 0
EXIT_BAD_CONFIGURATION = 2
ROBOT = 'angular_3dof'


def _start_node(executor: str, namespace: str) -> subprocess.Popen[str]:
    command = [
        sys.executable,
        '-m',
        'manip_kinematics.ros.node',
        '--ros-args',
        '-r',
        f'__ns:={namespace}',
        '-p',
        f'description:={ROBOT}',
        '-p',
        f'executor:={executor}',
        '-p',
        'diagnostics_period:=0.0',
    ]
    # faulthandler: a crash at exit prints the stack of every thread into the output asserted on
    return subprocess.Popen(
        command, env=dict(os.environ, PYTHONFAULTHANDLER='1'), stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT, text=True,
    )


def _outputs_arrive(harness: RosHarness, namespace: str, process: subprocess.Popen[str]) -> int:
    """
    Publish joint_states into ``namespace`` until OUTPUTS_WANTED joint_efforts arrived.

    Or until the timeout; return how many arrived.
    """
    node = harness.node('executor_probe', namespace=namespace)
    arrived: list[JointState] = []
    node.create_subscription(JointState, 'joint_efforts', arrived.append, 10)
    publisher = node.create_publisher(JointState, 'joint_states', 10)
    names = list(load_description(ROBOT).joint_names)
    deadline = time.monotonic() + STARTUP_TIMEOUT_S
    next_publish = time.monotonic()
    k = 0
    while time.monotonic() < deadline and len(arrived) < OUTPUTS_WANTED and process.poll() is None:
        if time.monotonic() >= next_publish:
            stamp = time.time_ns()
            message = JointState(
                name=names, position=[0.01 * k, 0.2, -0.1], velocity=[0.1, 0.0, 0.0]
            )
            message.header.stamp.sec, message.header.stamp.nanosec = divmod(stamp, 1_000_000_000)
            publisher.publish(message)
            k += 1
            next_publish += PUBLISH_PERIOD_S
        harness.executor.spin_once(timeout_sec=SPIN_STEP_S)
    return len(arrived)


@pytest.mark.parametrize('executor', ['single', 'events'])
@pytest.mark.parametrize(
    'signal_number', [signal.SIGINT, signal.SIGTERM], ids=['SIGINT', 'SIGTERM']
)
def test_node_executor_publishes_and_exits_cleanly_on_signal(ros, executor, signal_number):
    namespace = f'{ros.namespace}_{executor}_{signal_number.name}'
    process = _start_node(executor, namespace)
    try:
        arrived = _outputs_arrive(ros, namespace, process)
        assert process.poll() is None, process.communicate()[0]
        assert arrived >= OUTPUTS_WANTED
        process.send_signal(signal_number)
        output, _ = process.communicate(timeout=EXIT_TIMEOUT_S)
        assert process.returncode == EXIT_OK, output
        assert 'Traceback' not in output, output
    finally:
        if process.poll() is None:
            process.kill()
            process.communicate()


def test_the_default_executor_is_the_events_executor(ros):
    """The executor that held p99 within 2 ms at 1 kHz (docs/benchmarks.md); single did not."""
    assert ros.kinematics_node(description=ROBOT).executor_name == 'events'
    executor = make_executor('events', context=ros.context)
    try:
        assert type(executor).__name__ == 'EventsExecutor'  # rclpy.experimental's, C++ bound
    finally:
        executor.shutdown()


def test_run_node_freezes_the_start_up_objects_before_it_spins(monkeypatch):
    """A full collection over the start-up heap stalls for ~20 ms: it happens before spinning."""
    from rclpy.node import Node

    calls = []
    monkeypatch.setattr(runner, 'gc', SimpleNamespace(collect=lambda: calls.append('collect'),
                                                      freeze=lambda: calls.append('freeze')))
    monkeypatch.setattr(runner, 'spin_until_shutdown',
                        lambda executor, context=None, stop=None: calls.append('spin'))
    built = []

    def build():
        built.append(Node('freeze_probe'))
        calls.append('built')
        return built[-1]

    assert runner.run_node(build, [], 'freeze_probe') == EXIT_OK
    assert calls == ['built', 'collect', 'freeze', 'spin']


def test_node_rejects_unknown_executor():
    code, output = run_node_process('-p', 'executor:=multi')
    assert code == EXIT_BAD_CONFIGURATION, output
    assert 'executor' in output


# --- QoS event handlers: one warning per endpoint instead of rclpy's defaults --------------------

#: Event handlers per publisher/subscription: the node's incompatible-QoS warning only (rclpy's
#: defaults would add two: incompatible QoS and incompatible type).
HANDLERS_PER_ENDPOINT = 1
#: The endpoints rclpy makes for every node.
RCLPY_OWN_TOPICS = frozenset({'/parameter_events', '/rosout'})


def test_node_endpoints_carry_only_the_qos_warning_handler(ros):
    node = ros.kinematics_node(description=ROBOT)
    own = {node.resolve_topic_name(t.name) for t in node.published_topics}
    own |= {'/diagnostics', node.resolve_topic_name('joint_states')}
    endpoints = [  # rclpy's own /parameter_events and /rosout are not the node's
        e for e in list(node.publishers) + list(node.subscriptions)
        if e.topic_name not in RCLPY_OWN_TOPICS
    ]
    # every endpoint of the node: the outputs, the input, and (with tf2_msgs) /tf; the frames on
    # /tf are fed by the one joint_states reader, which has no twin
    assert own <= {e.topic_name for e in endpoints}
    topics = [e.topic_name for e in node.subscriptions]
    assert topics.count(node.resolve_topic_name('joint_states')) == 1
    for endpoint in endpoints:
        assert len(endpoint.event_handlers) == HANDLERS_PER_ENDPOINT, endpoint.topic_name


def test_node_warns_of_a_subscriber_with_incompatible_qos(ros, monkeypatch):
    from geometry_msgs.msg import TwistStamped
    import manip_kinematics.ros.qos_events as qos_events
    from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy

    warned: list[str] = []
    monkeypatch.setattr(
        qos_events, 'qos_warning', lambda node, topic, status: warned.append(topic)
    )
    ros.kinematics_node(description=ROBOT)
    # a transient-local subscriber cannot match the node's volatile publisher
    demanding = QoSProfile(
        depth=1,
        reliability=ReliabilityPolicy.RELIABLE,
        durability=DurabilityPolicy.TRANSIENT_LOCAL,
    )
    ros.node('demanding_listener').create_subscription(
        TwistStamped, 'gripper/twist_stamped', lambda m: None, demanding
    )
    assert ros.wait_for(lambda: bool(warned)), 'no incompatible-QoS warning'
    assert warned[0] == 'gripper/twist_stamped'


# --- a backlog is drained into one batched compute_outputs, outputs still exact and in order -----

#: Messages published back to back without spinning the node (below the input depth of 10).
BURST = 8
#: Upper bound of the bursts tried until one reaches the node as a backlog. Each burst is first
#: seen whole by a probe subscriber spun apart from the node, so the node's reader holds it too
#: before the node spins; the first burst is a backlog but for delivery delays.
BURST_ATTEMPTS = 50
WARM_UP = 20
RATE_HZ = 1000.0
#: Outputs vs Pinocchio (as test_node.py: the estimator is exact on constant acceleration).
TOLERANCE = 1e-7
Q0, QD0, QDD = np.array([0.3, 0.4, -0.6]), np.array([0.5, -0.3, 0.8]), np.array([1.5, 2.0, -1.0])


class BurstProbe:
    """A joint_states subscriber in its own executor: spinning it does not spin the node."""

    def __init__(self, ros) -> None:
        from rclpy.executors import SingleThreadedExecutor
        from rclpy.node import Node
        from rclpy.qos import QoSProfile, ReliabilityPolicy

        self.received: list[JointState] = []
        self.node = Node('burst_probe', context=ros.context, namespace=ros.namespace)
        self.node.create_subscription(
            JointState,
            'joint_states',
            self.received.append,
            QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE),
        )
        self.executor = SingleThreadedExecutor(context=ros.context)
        self.executor.add_node(self.node)

    def wait_for(self, predicate, timeout: float = STARTUP_TIMEOUT_S) -> bool:
        deadline = time.monotonic() + timeout
        while not predicate():
            if time.monotonic() > deadline:
                return False
            self.executor.spin_once(timeout_sec=SPIN_STEP_S)
        return True

    def close(self) -> None:
        self.executor.remove_node(self.node)
        self.node.destroy_node()
        self.executor.shutdown()


@pytest.mark.parametrize('path', ['python', 'fast'])
def test_node_drains_a_backlog_into_one_batch_with_exact_outputs_in_order(ros, monkeypatch, path):
    """
    python: the backlog's samples go through one batched computation; fast.

    The compiled fast path takes the backlog's inputs one by one in the same callback.
    """
    from conftest import joint_state
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from support.reference_pinocchio import build, reference

    batches: list[int] = []
    robot = load_description(ROBOT)
    node = ros.kinematics_node(description=ROBOT)
    if path == 'python':  # another computer: the fast path then declines every input
        original = node._live.computer.live

        def recording(q, qd, qdd):
            batches.append(int(np.atleast_2d(q).shape[0]))
            return original(q, qd, qdd)

        monkeypatch.setattr(
            node._live, 'computer', dataclasses.replace(node._live.computer, live=recording)
        )
    else:
        assert node._live.fast_path is not None, 'the compiled fast path is not on'
        take_waiting = node._live.take_waiting

        def recording_take():  # a callback's first input plus those taken behind it
            waiting = take_waiting()
            batches.append(1 + len(waiting))
            return waiting

        monkeypatch.setattr(node._live, 'take_waiting', recording_take)
    collector = ros.collector([('joint_efforts', JointState)])
    publisher = ros.node('burst_driver').create_publisher(
        JointState, 'joint_states', QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE))
    assert ros.wait_for(lambda: publisher.get_subscription_count() > 0 and collector.connected())
    start_ns = time.time_ns()
    step_ns = round(1e9 / RATE_HZ)

    def message(k: int) -> JointState:
        t = k * step_ns * 1e-9
        return joint_state(list(robot.joint_names), start_ns + k * step_ns,
                           list(Q0 + QD0 * t + 0.5 * QDD * t * t), list(QD0 + QDD * t))

    ros.feed(node, publisher, [message(k) for k in range(WARM_UP)])
    probe = BurstProbe(ros)
    assert ros.wait_for(lambda: publisher.get_subscription_count() >= 2)
    window = StreamConfig().window
    k = WARM_UP
    taken_before = node._live.fast_path.taken if path == 'fast' else 0
    bursts = 0
    try:
        for _ in range(BURST_ATTEMPTS):
            bursts += 1
            batches.clear()
            expected = k + BURST - (window - 1)  # outputs start with the window's first full fit
            target = len(probe.received) + BURST
            for _ in range(BURST):
                publisher.publish(message(k))
                k += 1
            assert probe.wait_for(
                lambda: len(probe.received) >= target
            ), 'the probe missed a burst'
            assert ros.wait_for(lambda: len(collector.messages['joint_efforts']) >= expected)
            if max(batches) > 1:
                break
    finally:
        probe.close()
    assert max(batches) > 1, f'no backlog reached the node in {BURST_ATTEMPTS} bursts: {batches}'

    arm = build(robot)
    outputs = collector.messages['joint_efforts']
    sent = [start_ns + j * step_ns for j in range(k)]
    received = [
        int(m.header.stamp.sec) * 1_000_000_000 + int(m.header.stamp.nanosec) for m in outputs
    ]
    first = sent.index(received[0])
    assert received == sent[first:], (
        first,
        [(r - start_ns) // step_ns for r in received],
    )  # all, in order
    for m, stamp in zip(outputs, received):
        t = (stamp - start_ns) * 1e-9
        truth = reference(arm, Q0 + QD0 * t + 0.5 * QDD * t * t, QD0 + QDD * t, QDD)
        np.testing.assert_allclose(m.effort, np.ravel(truth.effort), atol=TOLERANCE, rtol=0)
    if path == 'fast':  # the bursts went through the compiled path, backlog included
        assert node._live.fast_path is not None
        assert node._live.fast_path.taken - taken_before >= bursts * (BURST - 1), (
            node._live.fast_path.taken - taken_before, bursts)
