"""
The node's momentum observer (``external_estimator`` ``momentum_observer``), through real DDS.

Reference: Pinocchio alone. The arm holds still while the environment pushes on the gripper with
a known wrench; the measured efforts are Pinocchio's ``rnea(q, 0, 0, fext)`` with that wrench
transported by Pinocchio's ``SE3.act``, so ``tau_ext = J^T W`` and the observer must read ``W``
back on ``gripper/external_wrench``.
"""

from __future__ import annotations

from conftest import ConstantAcceleration, stamp_ns
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from geometry_msgs.msg import WrenchStamped
from manip_kinematics.ros.params import ParameterError
from manip_kinematics.wire import output_table as contract
import numpy as np
import pinocchio as pin
import pytest
from sensor_msgs.msg import JointState
from support.reference_pinocchio import build

pytestmark = pytest.mark.ros

Q0 = [0.3, -1.2, 1.4, -0.8, 1.1, 0.2]
WRENCH = np.array([12.0, -7.0, 25.0, 1.5, -2.0, 0.8])
"""The environment's wrench on the gripper, gripper axes, moment about M (N, N m)."""
SAMPLES = 60
GAIN = 1000.0
"""K_O (1/s): at 1 kHz ``K_O dt = 1``, the error halves every sample."""
ESTIMATE_TOLERANCE = 1e-6
"""The estimated wrench against the applied one after SAMPLES samples (N, N m)."""


def held_efforts(robot, q) -> np.ndarray:
    """Pinocchio's efforts holding ``q`` still against gravity and ``WRENCH`` on the gripper."""
    arm = build(robot)
    model, data = arm.model, arm.data
    q = np.asarray(q, dtype=float)
    pin.forwardKinematics(model, data, q)
    pin.updateFramePlacements(model, data)
    world = data.oMf[arm.gripper_frame].act(pin.Force(WRENCH[:3], WRENCH[3:]))
    fext = [pin.Force.Zero() for _ in range(model.njoints)]
    fext[model.njoints - 1] = data.oMi[model.njoints - 1].actInv(world)
    zero = np.zeros(robot.dof)
    return pin.rnea(model, data, q, zero, zero, fext).copy()


def test_the_observer_reads_the_wrench_on_a_held_arm_and_counts_the_contact(ros) -> None:
    node = ros.kinematics_node(description='ur5e', external_estimator='momentum_observer',
                               diagnostics_period=0.2, **{'observer.gain': [GAIN],
                                                          'contact.threshold': [1.0]})
    robot = node.robot
    collector = ros.collector([(contract.EXTERNAL_WRENCH_TOPIC, WrenchStamped)])
    statuses: list[DiagnosticStatus] = []
    ros.node('diag_listener').create_subscription(
        DiagnosticArray, '/diagnostics',
        lambda m: statuses.extend(s for s in m.status if s.name.startswith('external loads (')),
        10)
    publisher = ros.node('driver').create_publisher(JointState, 'joint_states', 10)
    assert ros.wait_for(lambda: publisher.get_subscription_count() > 0)
    motion = ConstantAcceleration(Q0, [0.0] * 6, [0.0] * 6)
    messages, last = motion.messages(list(robot.joint_names), 1000.0, SAMPLES)
    effort = held_efforts(robot, Q0).tolist()
    for message in messages:
        message.effort = effort
    ros.feed(node, publisher, messages)
    received = collector.messages[contract.EXTERNAL_WRENCH_TOPIC]
    assert ros.wait_for(lambda: received and stamp_ns(received[-1].header.stamp) == last)
    w = received[-1].wrench
    estimate = [w.force.x, w.force.y, w.force.z, w.torque.x, w.torque.y, w.torque.z]
    np.testing.assert_allclose(estimate, WRENCH, rtol=0, atol=ESTIMATE_TOLERANCE)
    # the first answers, before the filter settles, are far from it: the check can fail
    first = received[0].wrench.force
    assert abs(first.z - WRENCH[2]) > 1.0
    before = len(statuses)
    assert ros.wait_for(lambda: len(statuses) > before, timeout=5.0)
    values = {kv.key: kv.value for kv in statuses[-1].values}
    assert values['external estimator'] == 'momentum_observer (K_O 1000, 1000, 1000, 1000, ' \
                                           '1000, 1000 1/s)'
    assert values['contacts'] == '1'
    assert values['contact'].startswith('in contact: ')


@pytest.mark.parametrize('parameters, key', [
    ({'observer.gain': [50.0, 50.0, 0.0, 50.0, 50.0, 50.0]}, r'observer\.gain\[2\]'),
    ({'observer.gain': [50.0, 50.0]}, r'observer\.gain: must have one value per joint \(6\)'),
    ({'observer.gain': [1e9]}, r'observer\.gain\[0\]'),
    ({'contact.threshold': [1.0, -2.0, 1.0, 1.0, 1.0, 1.0]}, r'contact\.threshold\[1\]'),
])
def test_bad_observer_parameters_are_refused_at_start_up_with_their_names(
    ros, parameters, key
) -> None:
    with pytest.raises(ParameterError, match=key):
        ros.kinematics_node(description='ur5e', external_estimator='momentum_observer',
                            **parameters)


def test_the_default_estimator_is_the_residual(ros) -> None:
    node = ros.kinematics_node(description='ur5e')
    assert node.external is not None
    assert node.external.loads.observer is None
