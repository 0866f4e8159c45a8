"""
The demo publisher: its motion law, its messages and the node running on them.

The motion law against finite differences and, in-process over DDS, its messages and the node
running on them.
"""

from __future__ import annotations

import os
import subprocess
import sys

from conftest import expected_outputs, stamp_ns, wall_clock_ns
from geometry_msgs.msg import TwistStamped
from manip_kinematics.model.description import bundled_descriptions, JointType, load_description
from manip_kinematics.ros.demo import JointStateDemo, MotionLaw
from manip_kinematics.ros.params import wants_help
from manip_kinematics.wire import output_table as contract
import numpy as np
import pytest
from rclpy.parameter import Parameter
from sensor_msgs.msg import JointState

#: Central-difference step (s) and the bound of its error, |q'''| h^2 / 6 <= A w^3 h^2 / 6.
STEP_S = 1e-4
SAMPLE_TIMES_S = np.linspace(0.0, 20.0, 41)
DEMO_RATE_HZ = 200.0
MESSAGES = 20
TWIST_TOLERANCE = 1e-9  # m/s, rad/s: the twist uses the demo's exact velocities
STARTUP_TIMEOUT_S = 60.0
#: Relative float64 rounding of a position (a few ulps), which a difference quotient divides by
#: the step: the rounding part of every finite-difference bound.
POSITION_ROUNDING = 1e-15
#: rad/s: the rounding of a slope between two stamped samples (positions of order 1 rad over
#: 5 ms: 1e-16 / 5e-3 ~ 2e-14, with a wide margin).
SLOPE_ROUNDING = 1e-12


def fd_bound(law: MotionLaw, order: int) -> np.ndarray:
    """Bound of the central-difference error of the ``order``-th derivative (plus rounding)."""
    largest = np.max(np.abs(law.centre) + law.amplitude)
    rounding = POSITION_ROUNDING / STEP_S**order * 10.0 * largest
    return law.amplitude * law.omega ** (2 + order) * STEP_S**2 / 6.0 + rounding


@pytest.mark.parametrize('name', sorted(bundled_descriptions()))
def test_motion_law_velocity_and_acceleration_are_the_derivatives_of_position(name):
    law = MotionLaw.for_robot(load_description(name))
    for t in SAMPLE_TIMES_S:
        q, qd, qdd = law.at(t)
        q_plus, q_minus = law.at(t + STEP_S)[0], law.at(t - STEP_S)[0]
        assert np.all(np.abs((q_plus - q_minus) / (2 * STEP_S) - qd) <= fd_bound(law, 1))
        assert np.all(np.abs((q_plus - 2 * q + q_minus) / STEP_S**2 - qdd) <= fd_bound(law, 2))


@pytest.mark.parametrize('name', ['spherical_3dof', 'cylindrical_3dof', 'cartesian_3dof'])
def test_prismatic_joints_stay_positive(name):
    robot = load_description(name)
    law = MotionLaw.for_robot(robot)
    prismatic = [i for i, j in enumerate(robot.joints) if j.type is JointType.PRISMATIC]
    assert prismatic
    positions = np.array([law.at(t)[0] for t in np.linspace(0.0, 60.0, 6001)])
    assert positions[:, prismatic].min() > 0.0


def demo(ros, description='angular_3dof', rate_hz=DEMO_RATE_HZ):
    return ros.add(
        JointStateDemo(
            context=ros.context,
            namespace=ros.namespace,
            parameter_overrides=[Parameter('description', value=description),
                                 Parameter('rate_hz', value=rate_hz)],
        )
    )


@pytest.mark.ros
def test_demo_publishes_wall_clock_stamps_and_velocities_consistent_with_positions(ros):
    started = wall_clock_ns()
    node = demo(ros, 'spherical_3dof')
    received = []
    ros.node('listener').create_subscription(JointState, 'joint_states', received.append, 100)
    assert ros.wait_for(lambda: len(received) >= MESSAGES)
    finished = wall_clock_ns()
    law = node.law
    times = np.array([stamp_ns(m.header.stamp) for m in received])
    assert all(list(m.name) == list(node.robot.joint_names) for m in received)
    assert started <= times[0] and times[-1] <= finished and np.all(np.diff(times) > 0)
    q = np.array([m.position for m in received])
    qd = np.array([m.velocity for m in received])
    dt = np.diff(times)[:, None] * 1e-9
    # Mean slope between two samples equals the mean of their velocities up to |q'''| dt^2 / 12.
    bound = law.amplitude * law.omega**3 * dt**2 / 12.0 + SLOPE_ROUNDING
    assert np.all(np.abs(np.diff(q, axis=0) / dt - 0.5 * (qd[1:] + qd[:-1])) <= bound)
    assert q[:, 2].min() > 0.0  # the extension r


@pytest.mark.ros
def test_node_running_on_the_demo_publishes_the_twist_pinocchio_gives(ros, capfd):
    demo(ros, 'ur5e')
    node = ros.kinematics_node(description='ur5e', echo_period=0.05)
    inputs, twists = {}, []
    listener = ros.node('listener')
    listener.create_subscription(
        JointState, 'joint_states', lambda m: inputs.setdefault(stamp_ns(m.header.stamp), m), 100
    )
    listener.create_subscription(TwistStamped, contract.TWIST_STAMPED_TOPIC, twists.append, 100)
    assert ros.wait_for(lambda: len(twists) >= 3 and stamp_ns(twists[-1].header.stamp) in inputs)
    twist = twists[-1]
    source = inputs[stamp_ns(twist.header.stamp)]
    robot = node.robot
    want = expected_outputs(robot, source.position, source.velocity, np.zeros(robot.dof))[
        contract.TWIST_STAMPED_TOPIC
    ]
    got = twist.twist
    np.testing.assert_allclose(
        [got.linear.x, got.linear.y, got.linear.z], want[0], rtol=0, atol=TWIST_TOLERANCE
    )
    np.testing.assert_allclose(
        [got.angular.x, got.angular.y, got.angular.z], want[1], rtol=0, atol=TWIST_TOLERANCE
    )
    assert ros.wait_for(lambda: '|v_M|' in capfd.readouterr().err)


@pytest.mark.parametrize('flag', ['--help', '-h'])
def test_demo_help_prints_the_parameters_and_starts_nothing(flag):
    result = subprocess.run(
        [sys.executable, '-m', 'manip_kinematics.ros.demo', flag],
        capture_output=True, text=True, timeout=STARTUP_TIMEOUT_S, env=dict(os.environ),
        stdin=subprocess.DEVNULL,
    )
    assert result.returncode == 0, result.stdout + result.stderr
    assert result.stdout.startswith('usage: ros2 run manip_kinematics joint_state_demo')
    assert 'rate_hz (default 100.0 in [0.1, 10000])' in result.stdout
    assert result.stderr == ''  # no node started: it would log its start


def test_help_is_asked_for_outside_ros_args_only():
    assert wants_help(['--help']) and wants_help(['-h', '--ros-args', '-p', 'a:=1'])
    assert not wants_help(['--ros-args', '-p', 'description:=--help'])
    assert not wants_help(['--ros-args', '--help'])  # rclpy's own
    assert wants_help(['--ros-args', '-p', 'a:=1', '--', '--help'])


def test_demo_with_an_unknown_description_exits_nonzero_without_traceback():
    result = subprocess.run(
        [sys.executable, '-m', 'manip_kinematics.ros.demo', '--ros-args', '-p',
         'description:=no_such_robot'],
        capture_output=True,
        text=True,
        timeout=STARTUP_TIMEOUT_S,
        env=dict(os.environ),
    )
    output = result.stdout + result.stderr
    assert result.returncode == 2, output
    assert 'no_such_robot' in output and 'Traceback' not in output


@pytest.mark.ros
def test_an_integer_rate_is_taken_as_that_rate(ros):
    """``-p rate_hz:=100`` reaches the node as an integer (YAML typing); it is the double 100."""
    node = demo(ros, 'spherical_3dof', rate_hz=40)
    assert node.get_parameter('rate_hz').value == 40.0
    received = []
    ros.node('listener').create_subscription(JointState, 'joint_states', received.append, 100)
    assert ros.wait_for(lambda: len(received) >= 3)
    (timer,) = node.timers
    assert timer.timer_period_ns == 25_000_000


@pytest.mark.parametrize('value', ['0', '1.0e9', 'fast'])
def test_a_bad_rate_exits_with_status_2_naming_rate_hz(value):
    result = subprocess.run(
        [sys.executable, '-m', 'manip_kinematics.ros.demo', '--ros-args',
         '-p', f'rate_hz:={value}'],
        capture_output=True, text=True, timeout=STARTUP_TIMEOUT_S, env=dict(os.environ),
    )
    output = result.stdout + result.stderr
    assert result.returncode == 2, output
    assert 'rate_hz' in output and 'Traceback' not in output
