"""
The node's momentum observer (``external_estimator`` ``momentum_observer``), through real DDS.

Reference: Pinocchio alone. The arm holds still while the environment pushes on the gripper with
a known wrench; the measured efforts are Pinocchio's ``rnea(q, 0, 0, fext)`` with that wrench
transported by Pinocchio's ``SE3.act``, so ``tau_ext = J^T W`` and the observer must read ``W``
back on ``gripper/external_wrench``. And a simulated contact (:mod:`support.contact_sim`:
Pinocchio's forward dynamics with a known force at the gripper, the issue's sensor noise): the
node's ``gripper/contact`` goes true within the issue's 20 ms and ``joint_external_torques``
follows the simulator's ``tau_ext = J_M^T F``.
"""

from __future__ import annotations

from conftest import ConstantAcceleration, joint_state, stamp_ns
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from geometry_msgs.msg import WrenchStamped
from manip_kinematics.compiled.kernel import kernel_available
from manip_kinematics.compiled.observer import CompiledMomentumObserver
from manip_kinematics.method.observer import MomentumObserver
from manip_kinematics.model.description import load_description
from manip_kinematics.ros.external_node import observer_of, observer_path
from manip_kinematics.ros.params import ParameterError
from manip_kinematics.wire import output_table as contract
import numpy as np
import pinocchio as pin
import pytest
from sensor_msgs.msg import JointState
from std_msgs.msg import Bool
from support.contact_sim import ContactEvent, simulate, UR5E_HOME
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


@pytest.mark.parametrize('compute_path', ['auto', 'numpy'])
def test_the_observer_reads_the_wrench_on_a_held_arm_and_counts_the_contact(
    ros, compute_path
) -> None:
    node = ros.kinematics_node(description='ur5e', external_estimator='momentum_observer',
                               compute_path=compute_path,
                               diagnostics_period=0.2, **{'observer.gain': [GAIN],
                                                          'contact.threshold': [1.0]})
    robot = node.robot
    collector = ros.collector([(contract.EXTERNAL_WRENCH_TOPIC, WrenchStamped)])
    statuses: list[DiagnosticStatus] = []
    ros.node('diag_listener').create_subscription(
        DiagnosticArray, '/diagnostics',
        lambda m: statuses.extend(s for s in m.status if s.name.endswith(': external loads')),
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
    assert values['observer path'] == (
        'compiled kernel (observer.c, contact hysteresis in it; wrench fit wrench.c)'
        if kernel_available() and compute_path != 'numpy'
        else 'numpy (method/observer.py)')


@pytest.mark.parametrize('parameters, key', [
    ({'observer.gain': [50.0, 50.0, 0.0, 50.0, 50.0, 50.0]}, r'observer\.gain\[2\]'),
    ({'observer.gain': [50.0, 50.0]}, r'observer\.gain: must have one value per joint \(6\)'),
    ({'observer.gain': [1e9]}, r'observer\.gain\[0\]'),
    ({'contact.threshold': [1.0, -2.0, 1.0, 1.0, 1.0, 1.0]}, r'contact\.threshold\[1\]'),
    ({'contact.floor': -1.0}, r'contact\.floor'),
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


# --- a simulated contact: gripper/contact and joint_external_torques -------------------------

CALIBRATION = 1.0
"""s of free motion that set the thresholds (contact.calibration)."""
CONTACT = ContactEvent(1.2, 1.5, (-12.0, 6.0, -14.0))
"""About 20 N at the gripper, base axes, after the calibration."""
SIMULATED = 1.6
"""s simulated at 500 Hz: 800 samples."""
STOPPED_AT = 1.1
"""s: this sample's efforts are NaN (the observer stops every joint for it)."""
DETECTION_DELAY = 0.020
"""Issue 22's target for a 20 N contact, s: 10 samples at 500 Hz."""
SETTLE = 0.1
"""s after the onset: five time constants 1/K_O at the default K_O = 50 1/s."""
TORQUE_RMS_TOLERANCE = 0.5
"""joint_external_torques against the simulator's tau_ext during the steady contact, rms per
joint, N m (docs/contact.md: the noise of r is K_O M_jj sigma_qd, 0.2 N m on the UR5e's
shoulder-lift joint; measured 0.06-0.19 N m)."""


def test_a_simulated_contact_sets_gripper_contact_within_20_ms_and_tau_ext_follows(ros) -> None:
    node = ros.kinematics_node(description='ur5e', external_estimator='momentum_observer',
                               **{'contact.calibration': CALIBRATION})
    robot = node.robot
    names = list(robot.joint_names)
    recording = simulate(robot, SIMULATED, [CONTACT], seed=3, centre=UR5E_HOME,
                         integrator='euler')
    flag_topics = [contract.CONTACT_TOPIC] + [f'contact/{j}' for j in names]
    collector = ros.collector([(contract.EXTERNAL_TORQUES_TOPIC, JointState)]
                              + [(t, Bool) for t in flag_topics], depth=1000)
    publisher = ros.node('driver').create_publisher(JointState, 'joint_states', 10)
    assert ros.wait_for(lambda: publisher.get_subscription_count() > 0)
    assert ros.wait_for(collector.connected)
    start = 1_800_000_000 * 10**9
    stopped = int(round(STOPPED_AT * 500))
    messages = []
    for k, stamp in enumerate(recording.stamps.tolist()):
        effort = recording.effort[k].tolist() if k != stopped else [float('nan')] * robot.dof
        messages.append(joint_state(names, start + stamp, recording.q[k].tolist(),
                                    recording.qd[k].tolist(), effort))
    ros.feed(node, publisher, messages)
    # the stream's estimator warms up on the first samples: every one after gets its outputs
    count = node.stream_stats().processed
    skipped = len(messages) - count
    flags = collector.messages[contract.CONTACT_TOPIC]
    torques = collector.messages[contract.EXTERNAL_TORQUES_TOPIC]
    assert 0 <= skipped < 0.1 * len(messages)
    assert ros.wait_for(lambda: all(len(collector.messages[t]) == count for t in flag_topics))
    # one Bool per sample: the k-th is sample skipped + k's
    contact = np.concatenate([np.zeros(skipped, dtype=bool), [m.data for m in flags]])
    t = recording.times
    onset = int(np.argmax(t >= CONTACT.start))
    assert not contact[:onset].any()  # no false contact, calibration and the NaN sample included
    first = int(np.argmax(contact))
    assert first >= onset and t[first] - t[onset] <= DETECTION_DELAY
    assert contact[first:int(np.argmax(t >= CONTACT.end))].all()
    # which joints: the loaded ones, and the arm in contact exactly while one of them is
    exceeding = np.array([[False] * skipped + [m.data for m in collector.messages[f'contact/{j}']]
                          for j in names]).T
    np.testing.assert_array_equal(contact, exceeding.any(axis=1))
    assert exceeding[first:onset + 50, names.index('shoulder_lift_joint')].any()
    # joint_external_torques: every sample but the observer's first (the integral starts), the
    # NaN one and the one after it (that sample restarts the joints), at its stamp, never NaN
    stamp_of = {stamp_ns(m.header.stamp): m for m in torques}
    withheld = {int(start + recording.stamps[k]) for k in (skipped, stopped, stopped + 1)}
    assert set(stamp_of) == set((start + recording.stamps[skipped:]).tolist()) - withheld
    for m in torques:
        assert list(m.name) == names and m.header.frame_id == robot.base_frame
        assert np.isfinite(m.effort).all() and len(m.effort) == robot.dof
    steady = np.flatnonzero((t >= CONTACT.start + SETTLE) & (t < CONTACT.end))
    published = np.array([stamp_of[int(start + recording.stamps[k])].effort for k in steady])
    error = published - recording.external_torque[steady]
    assert (np.sqrt((error**2).mean(axis=0)) <= TORQUE_RMS_TOLERANCE).all(), error
    assert np.abs(recording.external_torque[steady]).max() > 5 * TORQUE_RMS_TOLERANCE  # loaded
    np.testing.assert_array_equal(stamp_of[int(start + recording.stamps[-1])].position,
                                  recording.q[-1])


def test_the_residual_estimator_publishes_no_observer_topics(ros) -> None:
    node = ros.kinematics_node(description='ur5e')
    assert node.external.contact_topics == []
    assert not node.external.observes_every_input


OBSERVER_SETTINGS = {'external_estimator': 'momentum_observer', 'observer.gain': [50.0],
                     'contact.threshold': [0.0], 'contact.calibration': 2.0,
                     'contact.factor': 5.0, 'contact.floor': 0.0}
"""The observer parameters at their defaults (ros/params.py EXTERNAL_SPECS)."""


@pytest.mark.skipif(not kernel_available(), reason='the compiled kernel is not built')
def test_the_node_takes_the_compiled_observer_when_the_kernel_is_built() -> None:
    robot = load_description('ur5e')
    compiled, _ = observer_of(robot, OBSERVER_SETTINGS)
    reference, _ = observer_of(robot, OBSERVER_SETTINGS, compiled=False)
    assert isinstance(compiled, CompiledMomentumObserver)
    assert isinstance(reference, MomentumObserver)
    assert observer_path(reference) == 'numpy (method/observer.py)'
