"""
The node's ``compute_path`` switch.

The compiled kernel by default when it is built, the numpy core on request, a clear refusal when
the kernel is required and missing, a warning when ``auto`` falls back. Both paths' published
outputs match Pinocchio and carry their input stamps to the nanosecond (real rclpy and DDS).
"""

from __future__ import annotations

from conftest import (
    assert_outputs_match,
    ConstantAcceleration,
    expected_outputs,
    joint_state,
    output_collector,
    stamp_ns,
    wait_for_outputs,
)
from manip_kinematics.compiled import kernel
from manip_kinematics.ros.params import ParameterError
import numpy as np
import pytest
from sensor_msgs.msg import JointState

TOLERANCE = 1e-9
SAMPLES = 40
MOTION = ([0.1, -1.2, 1.4, -0.5, 1.2, 0.3], [0.3, -0.2, 0.4, 0.5, -0.6, 0.7],
          [1.0, -0.5, 0.8, -1.2, 0.6, 2.0])


@pytest.mark.parametrize(('compute_path', 'expected_path'),
                         [('auto', 'compiled'), ('compiled', 'compiled'), ('numpy', 'numpy')])
def test_each_compute_path_publishes_what_pinocchio_computes(
    ros, compute_path: str, expected_path: str,
) -> None:
    payload = {'payload.mass': 1.5, 'payload.com': [0.01, -0.02, 0.05]}
    node = ros.kinematics_node(description='ur5e', compute_path=compute_path, **payload)
    assert node.compute_path == expected_path
    robot = node.robot
    motion = ConstantAcceleration(*MOTION)
    messages, last = motion.messages(list(robot.joint_names), 1000.0, SAMPLES)
    collector = output_collector(ros, robot)
    pub = ros.node('driver').create_publisher(JointState, 'joint_states', 10)
    assert ros.wait_for(lambda: pub.get_subscription_count() > 0 and collector.connected())
    ros.feed(node, pub, messages)
    assert wait_for_outputs(ros, node, collector)
    q, qd, qdd = motion.at(last)
    expected = expected_outputs(robot, q, qd, qdd, payload=node.payload)
    assert_outputs_match(collector, robot, expected, last, TOLERANCE)


@pytest.mark.parametrize('compute_path', ['numpy', 'compiled'])
def test_output_stamps_equal_the_input_stamps_to_the_nanosecond(ros, compute_path: str) -> None:
    """
    Each output carries its input's stamp exactly, the sub-microsecond digits too.

    On ``numpy`` the node has no fast path, so every output is stamped by the Python publish path
    (``live_path``); on ``compiled`` the fast path takes the steady inputs. Two timelines (one
    like the wall clock, one near zero, as after a simulator restart), every input stamp with
    non-zero digits below the microsecond.
    """
    node = ros.kinematics_node(description='ur5e', compute_path=compute_path)
    assert (node._live.fast_path is None) == (compute_path == 'numpy')
    names = list(node.robot.joint_names)
    collector = output_collector(ros, node.robot)
    pub = ros.node('driver').create_publisher(JointState, 'joint_states', 10)
    assert ros.wait_for(lambda: pub.get_subscription_count() > 0 and collector.connected())
    motion = ConstantAcceleration(*MOTION)
    expected: list[int] = []
    for start in (1_700_000_000_123_456_789, 12_987_654_321):
        sent = [start + k * 1_000_037 for k in range(SAMPLES)]  # 37 ns steps: digits vary
        assert all(s % 1000 for s in sent)
        motion.start_ns = start
        before = node.stream_stats().processed
        ros.feed(node, pub, [joint_state(names, s, *motion.at(s)[:2]) for s in sent])
        assert wait_for_outputs(ros, node, collector)
        published = node.stream_stats().processed - before
        assert 0 < published < SAMPLES  # the estimator warms up on each timeline
        expected += sent[-published:]
    assert node.stream_stats().resets['stamp_backwards'] == 1
    for name, messages in collector.messages.items():
        if hasattr(messages[0], 'header'):
            assert [stamp_ns(m.header.stamp) for m in messages] == expected, name


def test_a_payload_change_at_run_time_reaches_the_compiled_kernel(ros) -> None:
    from rclpy.parameter import Parameter

    node = ros.kinematics_node(description='ur5e')
    assert node.compute_path == 'compiled'
    before = node._live.computer
    assert node.set_parameters([Parameter('payload.mass', value=2.5)])[0].successful
    assert node._live.computer is not before and node._live.computer.path == 'compiled'
    q = np.array(MOTION[0])
    ours = node._live.computer.outputs(q, q * 0.0, q * 0.0)
    from support.reference_pinocchio import build, reference

    expected = reference(build(node.robot, node.payload), q, q * 0.0, q * 0.0)
    assert np.max(np.abs(ours.reactions.effort[0] - expected.effort)) < TOLERANCE
    assert node.payload.mass == 2.5


def test_compiled_required_but_not_built_stops_start_up_naming_why(ros, monkeypatch) -> None:
    monkeypatch.setattr(kernel, '_extension', None)
    monkeypatch.setattr(kernel, 'BUILD_PROBLEM', "compiled kernel not built: No module named 'x'")
    with pytest.raises(ParameterError) as raised:
        ros.kinematics_node(description='ur5e', compute_path='compiled')
    refusal = ('compute_path: compiled kernel requested, but compiled kernel not built: '
               "No module named 'x'")
    assert any(refusal in p for p in raised.value.problems), raised.value.problems


def test_auto_without_a_build_runs_the_numpy_core(ros, monkeypatch) -> None:
    monkeypatch.setattr(kernel, '_extension', None)
    monkeypatch.setattr(kernel, 'BUILD_PROBLEM', "compiled kernel not built: No module named 'x'")
    node = ros.kinematics_node(description='ur5e')
    assert node.compute_path == 'numpy'
    assert node._live.computer.reason == "compiled kernel not built: No module named 'x'"


def test_an_unknown_compute_path_is_refused(ros) -> None:
    with pytest.raises(ParameterError, match='compute_path'):
        ros.kinematics_node(description='ur5e', compute_path='fast')
