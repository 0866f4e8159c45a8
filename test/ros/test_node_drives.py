"""
The node with drives as real ones report them (issue 21), through real DDS.

``effort_meaning``, the drive efforts on ``joint_efforts_drive``, the estimate against them,
and no confident nonsense: mock-hardware zeros give no external wrench and no residual, and a
WARN on /diagnostics.

Reference: Pinocchio (``rnea`` with ``fext``, the armature added:
``drive_sim.rnea_with_armature``) plus the friction written out here from its definition; no
package code builds the expected values.
"""

from __future__ import annotations

from conftest import ConstantAcceleration, output_collector, stamp_ns, vector
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from geometry_msgs.msg import WrenchStamped
from manip_kinematics.model.description import load_description
from manip_kinematics.wire import output_table as contract
import numpy as np
import pinocchio as pin
import pytest
from sensor_msgs.msg import JointState
from support.drive_sim import rnea_with_armature
from support.reference_pinocchio import build
import yaml

pytestmark = pytest.mark.ros

SAMPLES = 20
ESTIMATE_TOLERANCE = 1e-6  # N, N m
DRIVE_TOLERANCE = 1e-7  # N m
EFFORT_TOLERANCE = 1e-7  # N m: the paper's rigid-body efforts against Pinocchio's rnea
Q0 = [0.3, -1.2, 1.4, -0.8, 1.1, 0.2]
V0 = [0.2, -0.1, 0.15, 0.1, -0.2, 0.3]
A = [0.5, -0.4, 0.3, 0.6, -0.5, 0.4]
WRENCH = np.array([12.0, -7.0, 25.0, 1.5, -2.0, 0.8])  # on the gripper, gripper axes, about M
COULOMB, VISCOUS, ARMATURE, OFFSET = 2.0, 1.0, 0.05, 0.3
EPS = 0.02  # rad/s, the description's coulomb_smoothing
K_T = [0.125, 0.125, 0.1, 0.09, 0.09, 0.09]  # N m/A
GEAR = 101.0


def _description(tmp_path, current: bool = False) -> str:
    data = yaml.safe_load(open('config/robots/ur5e.yaml'))
    data['drive'] = {'coulomb': COULOMB, 'viscous': VISCOUS, 'armature': ARMATURE,
                     'offset': OFFSET, 'coulomb_smoothing': EPS, 'gear_ratio': GEAR}
    if current:
        data['drive']['effort_meaning'] = 'current'
        for joint, k in zip(data['joints'], K_T):
            joint['drive'] = {'torque_constant': k}
    path = tmp_path / ('drives_current.yaml' if current else 'drives.yaml')
    path.write_text(yaml.safe_dump(data))
    return str(path)


def pin_drive_effort(robot, q, qd, qdd, wrench=None) -> np.ndarray:
    """Pinocchio's rnea with the armature (and ``wrench`` on the gripper), plus the friction."""
    arm = build(robot)
    fext = None
    if wrench is not None:
        pin.forwardKinematics(arm.model, arm.data, q)
        pin.updateFramePlacements(arm.model, arm.data)
        world = arm.data.oMf[arm.gripper_frame].act(pin.Force(wrench[:3], wrench[3:]))
        fext = [pin.Force.Zero() for _ in range(arm.model.njoints)]
        fext[-1] = arm.data.oMi[arm.model.njoints - 1].actInv(world)
    tau = rnea_with_armature(arm.model, arm.data, q, qd, qdd, np.full(robot.dof, ARMATURE), fext)
    friction = COULOMB * np.tanh(np.asarray(qd) / EPS) + VISCOUS * np.asarray(qd)
    return np.asarray(tau) + friction + OFFSET


class Rig:
    """A node, a JointState driver, collectors on the estimate topics and /diagnostics."""

    def __init__(self, ros, **parameters):
        self.ros = ros
        self.node = ros.kinematics_node(diagnostics_period=0.2, **parameters)
        self.robot = self.node.robot
        self.outputs = output_collector(ros, self.robot)
        self.external = ros.collector([
            (contract.EXTERNAL_WRENCH_TOPIC, WrenchStamped),
            (contract.EFFORT_RESIDUAL_TOPIC, JointState),
            (contract.DRIVE_EFFORTS_TOPIC, JointState),
        ])
        self.statuses: list[DiagnosticStatus] = []
        ros.node('diag_listener').create_subscription(
            DiagnosticArray, '/diagnostics', self._on_diagnostics, 10)
        self.pub = ros.node('driver').create_publisher(JointState, 'joint_states', 10)
        assert ros.wait_for(lambda: self.pub.get_subscription_count() > 0
                            and self.outputs.connected()
                            and self.external.connected())

    def _on_diagnostics(self, message: DiagnosticArray) -> None:
        self.statuses += [s for s in message.status if s.name.endswith(': external loads')]

    def messages(self, efforts):
        """Constant-acceleration JointStates with ``efforts(q, qd, qdd)`` as their efforts."""
        motion = ConstantAcceleration(Q0, V0, A)
        messages, last = motion.messages(list(self.robot.joint_names), 1000.0, SAMPLES)
        for message in messages:
            state = motion.at(stamp_ns(message.header.stamp))
            message.effort = [float(v) for v in efforts(*state)]
        return motion, messages, last

    def run(self, messages) -> int:
        processed = self.node.stream_stats().processed
        self.ros.feed(self.node, self.pub, messages)
        new = lambda: self.node.stream_stats().processed - processed  # noqa: E731
        assert self.ros.wait_for(
            lambda: new() > 0 and all(len(v) >= new() for v in self.outputs.messages.values()))
        return new()

    def status_after(self, count: int) -> DiagnosticStatus:
        """Return the first external-loads status of a period with ``count`` estimates done."""
        self.statuses.clear()
        assert self.ros.wait_for(lambda: len(self.statuses) >= 2)
        return self.statuses[-1]


def test_mock_hardware_zeros_publish_no_wrench_and_no_residual_and_warn(ros):
    rig = Rig(ros, description='ur5e')
    robot = rig.robot
    wrenches = rig.external.messages[contract.EXTERNAL_WRENCH_TOPIC]
    residuals = rig.external.messages[contract.EFFORT_RESIDUAL_TOPIC]
    _, zeros, _ = rig.messages(lambda q, qd, qdd: np.zeros(6))
    count = rig.run(zeros)
    assert count > 0
    assert not wrenches and not residuals
    rig.statuses.clear()
    assert ros.wait_for(lambda: any(s.level == DiagnosticStatus.WARN for s in rig.statuses))
    warn = next(s for s in rig.statuses if s.level == DiagnosticStatus.WARN)
    assert 'every effort exactly 0.0' in warn.message and 'mock hardware' in warn.message
    assert 'shoulder_lift_joint' in warn.message and 'elbow_joint' in warn.message
    values = {kv.key: kv.value for kv in warn.values}
    assert int(values['estimates withheld: efforts all zero']) == count
    # positive control: the same motion with Pinocchio's efforts is estimated
    _, real, _ = rig.messages(lambda q, qd, qdd: pin.rnea(build(robot).model, build(robot).data,
                                                          q, qd, qdd))
    count = rig.run(real)
    assert ros.wait_for(lambda: len(wrenches) >= count and len(residuals) >= count)


def test_drive_efforts_are_published_and_the_estimate_is_against_them(ros, tmp_path):
    rig = Rig(ros, description=_description(tmp_path))
    robot = rig.robot
    motion, messages, last = rig.messages(
        lambda q, qd, qdd: pin_drive_effort(robot, q, qd, qdd, WRENCH))
    count = rig.run(messages)
    drives = rig.external.messages[contract.DRIVE_EFFORTS_TOPIC]
    wrenches = rig.external.messages[contract.EXTERNAL_WRENCH_TOPIC]
    assert ros.wait_for(lambda: len(drives) >= count and len(wrenches) >= count)
    q, qd, qdd = motion.at(last)
    assert stamp_ns(drives[-1].header.stamp) == last
    np.testing.assert_allclose(drives[-1].effort, pin_drive_effort(robot, q, qd, qdd),
                               rtol=0, atol=DRIVE_TOLERANCE)
    got = np.array(vector(wrenches[-1].wrench.force) + vector(wrenches[-1].wrench.torque))
    np.testing.assert_allclose(got, WRENCH, rtol=0, atol=ESTIMATE_TOLERANCE)
    # the paper's rigid-body efforts are unchanged: Pinocchio's rnea without the armature
    arm = build(robot)
    np.testing.assert_allclose(rig.outputs.last(contract.EFFORTS_TOPIC).effort,
                               pin.rnea(arm.model, arm.data, q, qd, qdd), rtol=0,
                               atol=EFFORT_TOLERANCE)


def test_currents_with_the_declared_torque_constants_give_the_wrench(ros, tmp_path):
    rig = Rig(ros, description=_description(tmp_path, current=True))
    robot = rig.robot
    scale = np.array(K_T) * GEAR
    _, messages, _ = rig.messages(
        lambda q, qd, qdd: pin_drive_effort(robot, q, qd, qdd, WRENCH) / scale)
    count = rig.run(messages)
    wrenches = rig.external.messages[contract.EXTERNAL_WRENCH_TOPIC]
    assert ros.wait_for(lambda: len(wrenches) >= count)
    got = np.array(vector(wrenches[-1].wrench.force) + vector(wrenches[-1].wrench.torque))
    np.testing.assert_allclose(got, WRENCH, rtol=0, atol=ESTIMATE_TOLERANCE)


def test_currents_read_as_torques_are_out_of_scale_and_warn(ros, tmp_path):
    rig = Rig(ros, description=_description(tmp_path), effort_meaning='torque')
    robot = rig.robot
    scale = np.array(K_T) * GEAR
    at_rest = ConstantAcceleration(Q0, [0.0] * 6, [0.0] * 6)
    messages, _ = at_rest.messages(list(robot.joint_names), 1000.0, SAMPLES)
    for message in messages:
        q, qd, qdd = at_rest.at(stamp_ns(message.header.stamp))
        message.effort = list(pin_drive_effort(robot, q, qd, qdd) / scale)
    count = rig.run(messages)
    assert count > 0 and not rig.external.messages[contract.EXTERNAL_WRENCH_TOPIC]
    assert ros.wait_for(lambda: any(s.level == DiagnosticStatus.WARN for s in rig.statuses))
    warn = next(s for s in rig.statuses if s.level == DiagnosticStatus.WARN)
    assert 'out of scale' in warn.message and 'shoulder_lift_joint (measured/model' in warn.message
    assert 'wrong effort_meaning' in warn.message


def test_effort_meaning_none_ignores_the_efforts(ros):
    rig = Rig(ros, description='ur5e', effort_meaning='none')
    _, zeros, _ = rig.messages(lambda q, qd, qdd: np.zeros(6))
    count = rig.run(zeros)
    assert count > 0
    assert not any(rig.external.messages.values())
    status = rig.status_after(count)
    assert status.level == DiagnosticStatus.OK
    values = {kv.key: kv.value for kv in status.values}
    assert values['effort meaning'] == 'none'
    assert int(values['samples with efforts ignored (effort_meaning none)']) >= count


def test_bad_effort_meaning_stops_start_up_naming_the_parameter(ros):
    with pytest.raises(Exception, match='effort_meaning'):
        ros.kinematics_node(description='ur5e', effort_meaning='amps')
    assert load_description('ur5e').dof == 6


def test_friction_missing_from_the_model_is_published_with_a_warn_naming_the_joints(ros):
    rig = Rig(ros, description='ur5e')
    robot = rig.robot
    arm = build(robot)

    def with_friction(q, qd, qdd):  # type: ignore[no-untyped-def]
        return pin.rnea(arm.model, arm.data, q, qd, qdd) + COULOMB * np.sign(qd)

    _, messages, _ = rig.messages(with_friction)
    count = rig.run(messages)
    wrenches = rig.external.messages[contract.EXTERNAL_WRENCH_TOPIC]
    assert ros.wait_for(lambda: len(wrenches) >= count)  # published: it is a measurement
    assert ros.wait_for(lambda: any(s.level == DiagnosticStatus.WARN for s in rig.statuses))
    warn = next(s for s in rig.statuses if s.level == DiagnosticStatus.WARN)
    assert 'friction missing from the drive model' in warn.message
    assert all(name in warn.message for name in robot.joint_names)  # every joint moves (V0)
