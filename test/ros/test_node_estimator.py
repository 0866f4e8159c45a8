"""
The node with ``estimator.method:=kalman`` (issue 21, item 6), through real DDS.

The efforts it publishes from noisy positions match Pinocchio's ``rnea`` at the true motion
within the error the filter's covariance gives; it says which estimator and which input path on
its start-up log and on /diagnostics; a bad ``estimator.kalman.process_noise`` is refused by name
at start-up and at runtime.

Reference: the motion written out here, Pinocchio's ``rnea`` and its derivatives
(``computeRNEADerivatives``) on the arm built from the description by Pinocchio alone.
"""

from __future__ import annotations

import math

from conftest import joint_state, stamp_ns, stamps
from manip_kinematics.compiled import kernel
from manip_kinematics.ros.node import KinematicsNode
from manip_kinematics.ros.params import ParameterError, PROCESS_NOISE
from manip_kinematics.stream.estimation import CausalKalman
from manip_kinematics.stream.joint_stream import KALMAN_WARMUP, StreamConfig
from manip_kinematics.wire import output_table as contract
import numpy as np
import pinocchio as pin
import pytest
from rclpy.parameter import Parameter
from sensor_msgs.msg import JointState
from support.reference_pinocchio import build

pytestmark = pytest.mark.ros

RATE_HZ = 500.0
SAMPLES = 250
POSITION_NOISE = 2e-6  # rad, the encoder noise added to the positions (and the filter's setting)
PROCESS_NOISE_DENSITY = 10.0  # rad^2/s^7, the setting docs/estimation.md recommends
#: The motion: q_i = AMPLITUDE sin(2 pi FREQUENCY t + PHASES_i). Its snap, at most
#: AMPLITUDE (2 pi FREQUENCY)^4 = 3.0 rad/s^4, is what the filter's process noise allows in a
#: fraction of a second, so the estimate is unbiased to well below its noise.
AMPLITUDE = 0.5  # rad
FREQUENCY = 0.25  # Hz
PHASES = np.array([0.0, 1.0, 2.0])
#: Published samples compared: those after the filter's covariance has settled (the first
#: estimates start from an exact polynomial through 4 samples, with the full noise).
SETTLE = 100
#: An effort error of this many standard deviations (from the filter's covariance, carried through
#: d tau/d(q, qd, qdd)) fails: 5 sigma, once in ~1.7 million draws of a Gaussian.
ERROR_SIGMAS = 5.0
SEED = 21


def _motion(t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    w = 2.0 * math.pi * FREQUENCY
    angle = w * t[:, None] + PHASES
    return (AMPLITUDE * np.sin(angle), AMPLITUDE * w * np.cos(angle),
            -AMPLITUDE * w * w * np.sin(angle))


def _kalman_node(ros, **parameters):
    settings = {'estimator.method': 'kalman', 'estimator.kalman.position_noise': POSITION_NOISE,
                PROCESS_NOISE: PROCESS_NOISE_DENSITY, **parameters}
    return ros.kinematics_node(**settings)


def _effort_sigma(arm, q, qd, qdd, covariance) -> np.ndarray:
    """
    Return the standard deviation of each joint effort from errors of covariance ``covariance``.

    The errors of ``(q, qd, qdd)`` of each joint are independent across joints with the same
    ``3 x 3`` covariance ``P``: ``Var tau_i = sum_{a, b} (J_a P_ab J_b^T)_ii`` with ``J`` the
    derivatives of ``tau`` by ``q``, ``qd``, ``qdd`` (Pinocchio's).
    """
    dq, dv, da = pin.computeRNEADerivatives(arm.model, arm.data, q, qd, qdd)
    jacobians = (np.array(dq), np.array(dv), np.array(da))
    variance = np.zeros(len(q))
    for a in range(3):
        for b in range(3):
            variance += covariance[a, b] * np.einsum('ij,ij->i', jacobians[a], jacobians[b])
    return np.sqrt(variance)


def test_kalman_node_efforts_match_pinocchio_within_the_filters_error_from_noisy_positions(ros):
    node = _kalman_node(ros)
    robot = node.robot
    arm = build(robot)
    names = list(robot.joint_names)
    times = stamps(RATE_HZ, SAMPLES)
    t = (np.array(times) - times[0]) / 1e9
    q, qd, qdd = _motion(t)
    noisy = q + np.random.default_rng(SEED).normal(0.0, POSITION_NOISE, q.shape)
    collector = ros.collector([(contract.EFFORTS_TOPIC, JointState)], depth=SAMPLES)
    publisher = ros.node('test_publisher').create_publisher(JointState, 'joint_states', 10)
    assert ros.wait_for(lambda: publisher.get_subscription_count() > 0 and collector.connected())
    ros.feed(node, publisher, [joint_state(names, s, list(p)) for s, p in zip(times, noisy)])
    published = SAMPLES - KALMAN_WARMUP + 1
    assert ros.wait_for(lambda: len(collector.messages[contract.EFFORTS_TOPIC]) >= published)
    # The covariance depends on the stamps only: a filter fed the same stamps gives it.
    covariances = {}
    twin = CausalKalman(1, StreamConfig().order + 1, POSITION_NOISE, PROCESS_NOISE_DENSITY)
    for stamp, time_s in zip(times, t):
        twin.update(time_s, np.zeros(1))
        covariances[stamp] = twin.covariance[:3, :3]
    row = {stamp: k for k, stamp in enumerate(times)}
    checked = 0
    for message in collector.messages[contract.EFFORTS_TOPIC]:
        k = row[stamp_ns(message.header.stamp)]
        if k < KALMAN_WARMUP + SETTLE:
            continue
        want = pin.rnea(arm.model, arm.data, q[k], qd[k], qdd[k])
        sigma = _effort_sigma(arm, q[k], qd[k], qdd[k], covariances[times[k]])
        error = np.abs(np.array(message.effort) - want)
        assert (error <= ERROR_SIGMAS * sigma).all(), (k, error, sigma)
        checked += 1
    assert checked == SAMPLES - KALMAN_WARMUP - SETTLE


def test_kalman_node_says_which_estimator_and_path_in_its_log_and_on_diagnostics(ros, capfd):
    node = _kalman_node(ros)
    log = capfd.readouterr().err
    assert 'estimator: kalman (process noise 10 rad^2/s^7' in log
    assert 'input path: Python (the compiled fast path has only the savgol fit)' in log
    values = dict(node.diagnostic_values())
    assert values['estimator'].startswith('kalman (process noise 10 rad^2/s^7, position noise '
                                          '2e-06 rad')
    assert values['input path'] == 'Python (the compiled fast path has only the savgol fit)'


@pytest.mark.skipif(not kernel.kernel_available(), reason='compiled kernel not built')
def test_savgol_node_with_the_kernel_reports_the_compiled_fast_path(ros):
    node = ros.kinematics_node()
    values = dict(node.diagnostic_values())
    assert values['estimator'] == 'savgol (window 15, order 2)'
    assert values['input path'] == 'compiled fast path for steady inputs, Python for the others'


@pytest.mark.parametrize('value', [0.0, -1.0])
def test_a_process_noise_that_is_not_positive_is_refused_by_name_at_start_up(ros, value):
    with pytest.raises(ParameterError, match=r'estimator\.kalman\.process_noise'):
        KinematicsNode(context=ros.context, namespace=ros.namespace, parameter_overrides=[
            Parameter('estimator.method', value='kalman'), Parameter(PROCESS_NOISE, value=value)])


def test_an_unknown_estimator_method_is_refused_by_name_at_start_up(ros):
    with pytest.raises(ParameterError, match=r"estimator\.method: 'ekf' is not one of savgol, "
                                             r'kalman'):
        KinematicsNode(context=ros.context, namespace=ros.namespace,
                       parameter_overrides=[Parameter('estimator.method', value='ekf')])


@pytest.mark.parametrize('value', [0.0, -5.0, math.nan])
def test_a_bad_process_noise_is_refused_by_name_at_runtime_and_the_old_one_kept(ros, value):
    node = _kalman_node(ros)
    result = node.set_parameters([Parameter(PROCESS_NOISE, value=value)])[0]
    assert not result.successful
    assert PROCESS_NOISE in result.reason
    assert node.get_parameter(PROCESS_NOISE).value == PROCESS_NOISE_DENSITY
    assert all(f.process_noise == PROCESS_NOISE_DENSITY for f in node.stream_estimators())


def test_a_good_process_noise_applies_at_runtime_to_both_filters(ros):
    node = _kalman_node(ros)
    result = node.set_parameters([Parameter(PROCESS_NOISE, value=100)])[0]  # an integer: widened
    assert result.successful, result.reason
    assert all(f.process_noise == 100.0 for f in node.stream_estimators())
    assert dict(node.diagnostic_values())['estimator'].startswith('kalman (process noise 100 ')


def test_process_noise_is_refused_at_runtime_without_the_kalman_estimator(ros):
    node = ros.kinematics_node()
    result = node.set_parameters([Parameter(PROCESS_NOISE, value=100.0)])[0]
    assert not result.successful
    assert result.reason == (f'{PROCESS_NOISE} applies to estimator.method kalman; this node '
                             'uses savgol')
