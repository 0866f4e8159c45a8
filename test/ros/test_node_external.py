"""
The node's loads from outside the arm, through real DDS.

The ``tool_wrench`` input in the reactions and efforts, and ``gripper/external_wrench`` /
``joint_efforts_residual`` estimated from measured efforts.

Reference: Pinocchio alone. Efforts are ``rnea(q, v, a, fext)`` and the reactions ``data.f``
after it, with ``fext`` the wrench on the last body formed by Pinocchio's own force transport
(``SE3.act`` of a ``Force`` from the frame it is given in), so no package code builds the
expected values.
"""

from __future__ import annotations

from builtin_interfaces.msg import Time
from conftest import (
    assert_outputs_match,
    ConstantAcceleration,
    output_collector,
    stamp_ns,
    vector,
    WAIT_TIMEOUT_S,
)
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from geometry_msgs.msg import WrenchStamped
from manip_kinematics.wire import output_table as contract
import numpy as np
import pinocchio as pin
import pytest
from sensor_msgs.msg import JointState
from support.compute_paths import COMPUTE_PATHS
from support.reference_pinocchio import build, reference, topic_values

pytestmark = pytest.mark.ros

SAMPLES = 20
TOLERANCE = 1e-7  # reactions and efforts (N, N m), as test_node_reactions
ESTIMATE_TOLERANCE = 1e-6  # the issue's bound on the estimated wrench (N, N m)
UR5E = (
    'ur5e',
    [0.3, -1.2, 1.4, -0.8, 1.1, 0.2],
    [0.2, -0.1, 0.15, 0.1, -0.2, 0.3],
    [0.5, -0.4, 0.3, 0.6, -0.5, 0.4],
)
ANGULAR = ('angular_3dof', [0.3, 0.4, -0.6], [0.5, -0.3, 0.8], [1.5, 2.0, -1.0])
#: A wrench on the gripper: [F (N); M (N m)] in the axes of the frame it is given in.
WRENCH = np.array([12.0, -7.0, 25.0, 1.5, -2.0, 0.8])
MS = 1_000_000


# --- Pinocchio with an external wrench ------------------------------------------------------


def pin_fext(arm, q, frame: str, robot, wrench) -> list:
    """
    Return ``fext`` for ``wrench`` ``[F; M]`` given in ``frame``, by Pinocchio's transport.

    The frame is the base, a link or the gripper frame: its axes, moment about its origin.
    """
    model, data = arm.model, arm.data
    pin.forwardKinematics(model, data, q)
    pin.updateFramePlacements(model, data)
    force = pin.Force(np.array(wrench[:3]), np.array(wrench[3:]))
    if frame == robot.base_frame:
        world = force
    elif frame == robot.gripper.name:
        world = data.oMf[arm.gripper_frame].act(force)
    else:
        world = data.oMi[list(robot.link_names).index(frame) + 1].act(force)
    fext = [pin.Force.Zero() for _ in range(model.njoints)]
    last = model.njoints - 1
    fext[last] = data.oMi[last].actInv(world)
    return fext


def pin_expected(robot, q, qd, qdd, fext=None) -> dict:
    """Every contract topic's value (base-axes wrenches) by Pinocchio, with ``fext`` applied."""
    arm = build(robot)
    ref = reference(arm, q, qd, qdd)
    if fext is not None:
        ref.effort = pin.rnea(arm.model, arm.data, q, qd, qdd, fext).copy()
        n = robot.dof
        rotations = [arm.data.oMi[i + 1].rotation for i in range(n)]
        ref.force = np.array([r @ arm.data.f[i + 1].linear for i, r in enumerate(rotations)])
        ref.moment = np.array([r @ arm.data.f[i + 1].angular for i, r in enumerate(rotations)])
    return topic_values(robot, ref, 'base')


def pin_efforts(robot, q, qd, qdd, wrench_gripper) -> np.ndarray:
    """Pinocchio's efforts with ``wrench_gripper`` (gripper axes, about M) on the gripper."""
    arm = build(robot)
    return pin.rnea(
        arm.model,
        arm.data,
        q,
        qd,
        qdd,
        pin_fext(arm, q, robot.gripper.name, robot, wrench_gripper),
    ).copy()


def pin_jacobian_local(robot, q) -> np.ndarray:
    """Pinocchio's gripper Jacobian in gripper axes (LOCAL), ``(6, n)``."""
    arm = build(robot)
    pin.computeJointJacobians(arm.model, arm.data, q)
    pin.updateFramePlacements(arm.model, arm.data)
    return pin.getFrameJacobian(arm.model, arm.data, arm.gripper_frame, pin.LOCAL).copy()


# --- the rig -------------------------------------------------------------------------------


def wrench_message(stamp: int, frame_id: str, values) -> WrenchStamped:
    message = WrenchStamped()
    message.header.stamp = Time(sec=stamp // 1_000_000_000, nanosec=stamp % 1_000_000_000)
    message.header.frame_id = frame_id
    f, m = message.wrench.force, message.wrench.torque
    f.x, f.y, f.z, m.x, m.y, m.z = (float(v) for v in values)
    return message


class Rig:
    """
    A node with its drivers and collectors.

    The node (base-axes wrenches), a JointState driver, a tool_wrench driver, and collectors on
    every contract topic, the two estimate topics and /diagnostics.
    """

    def __init__(self, ros, arm=UR5E, **parameters):
        self.ros = ros
        name, self.q0, self.v0, self.a = arm
        self.node = ros.kinematics_node(description=name, wrench_frame='base', **parameters)
        if 'compute_path' in parameters:
            assert self.node.compute_path == parameters['compute_path']
        self.robot = self.node.robot
        self.outputs = output_collector(ros, self.robot, 'base')
        self.external = ros.collector(
            [
                (contract.EXTERNAL_WRENCH_TOPIC, WrenchStamped),
                (contract.EFFORT_RESIDUAL_TOPIC, JointState),
            ]
        )
        self.diagnostics = ros.node('diag_listener').create_subscription(
            DiagnosticArray, '/diagnostics', self._on_diagnostics, 10
        )
        self.statuses: list[DiagnosticStatus] = []
        driver = ros.node('driver')
        self.pub = driver.create_publisher(JointState, 'joint_states', 10)
        self.tool = driver.create_publisher(WrenchStamped, contract.TOOL_WRENCH_TOPIC, 10)
        wanted = [lambda: self.pub.get_subscription_count() > 0, self.outputs.connected]
        if self.node.external is not None and self.node.external.tool is not None:
            wanted.append(lambda: self.tool.get_subscription_count() > 0)
        assert ros.wait_for(lambda: all(w() for w in wanted))

    def _on_diagnostics(self, message: DiagnosticArray) -> None:
        self.statuses += [s for s in message.status if s.name.startswith('external loads (')]

    def motion(self, efforts_wrench=None, count=SAMPLES):
        """
        Constant-acceleration JointStates (measured velocities).

        With ``efforts_wrench``, each carries Pinocchio's efforts with that wrench (gripper axes)
        on the gripper.
        """
        motion = ConstantAcceleration(self.q0, self.v0, self.a)
        messages, last = motion.messages(list(self.robot.joint_names), 1000.0, count)
        if efforts_wrench is not None:
            for message in messages:
                q, qd, qdd = motion.at(stamp_ns(message.header.stamp))
                message.effort = pin_efforts(self.robot, q, qd, qdd, efforts_wrench).tolist()
        return motion, messages, last

    def send_wrench(self, stamp: int, frame_id: str, values) -> None:
        """Publish one tool wrench and wait until the node has taken it (accepted or refused)."""
        tool = self.node.external.tool
        before = tool.received
        self.tool.publish(wrench_message(stamp, frame_id, values))
        assert self.ros.wait_for(lambda: tool.received > before), 'node got no tool_wrench'

    def run(self, messages):
        processed = self.node.stream_stats().processed
        for topic in list(self.outputs.messages.values()) + list(self.external.messages.values()):
            topic.clear()
        self.ros.feed(self.node, self.pub, messages)
        new = lambda: self.node.stream_stats().processed - processed  # noqa: E731
        assert self.ros.wait_for(
            lambda: new() > 0 and all(len(v) >= new() for v in self.outputs.messages.values())
        )
        return new()


def first_stamp(messages) -> int:
    return stamp_ns(messages[0].header.stamp)


# --- tool_wrench in the reactions and efforts ------------------------------------------------


@pytest.mark.parametrize(
    ('frame_kind', 'convention', 'compute_path'),
    [(frame, convention, 'compiled') for frame in ('base', 'link', 'gripper')
     for convention in ('on_gripper', 'by_gripper')]
    + [('link', 'on_gripper', 'numpy'), ('gripper', 'by_gripper', 'numpy')],
)
def test_tool_wrench_in_any_frame_gives_pinocchio_rnea_with_fext(
    ros, frame_kind, convention, compute_path
):
    rig = Rig(ros, **{'tool_wrench.enabled': True, 'tool_wrench.convention': convention,
                      'compute_path': compute_path})
    robot = rig.robot
    frame = {'base': robot.base_frame, 'link': robot.link_names[2], 'gripper': robot.gripper.name}[
        frame_kind
    ]
    motion, messages, last = rig.motion()
    sent = WRENCH if convention == 'on_gripper' else -WRENCH  # the gripper's wrench on the world
    rig.send_wrench(first_stamp(messages) - 1 * MS, frame, sent)
    rig.run(messages)
    q, qd, qdd = motion.at(last)
    expected = pin_expected(robot, q, qd, qdd, pin_fext(build(robot), q, frame, robot, WRENCH))
    assert_outputs_match(rig.outputs, robot, expected, last, TOLERANCE, 'base')
    # the positive control of the comparison: without the wrench the efforts differ clearly
    plain = pin_expected(robot, q, qd, qdd)[contract.EFFORTS_TOPIC]
    assert np.abs(plain - expected[contract.EFFORTS_TOPIC]).max() > 0.1
    assert rig.node.external.tool.used > 0


def test_stale_unknown_frame_and_non_finite_wrenches_are_not_used_and_counted(ros):
    rig = Rig(ros, ANGULAR, **{'tool_wrench.enabled': True, 'max_age': 0.05})
    robot, tool = rig.robot, rig.node.external.tool
    gripper = robot.gripper.name

    def check(messages, last, motion, fext_frame):
        rig.run(messages)
        q, qd, qdd = motion.at(last)
        fext = None if fext_frame is None else pin_fext(build(robot), q, fext_frame, robot, WRENCH)
        assert_outputs_match(
            rig.outputs, robot, pin_expected(robot, q, qd, qdd, fext), last, TOLERANCE, 'base'
        )

    motion, messages, last = rig.motion()
    rig.send_wrench(first_stamp(messages) - 200 * MS, gripper, WRENCH)  # 0.2 s > max_age
    check(messages, last, motion, None)
    assert tool.unused['stale'] > 0
    assert tool.used == 0

    motion, messages, last = rig.motion()
    rig.send_wrench(first_stamp(messages) - 1 * MS, 'nowhere_link', WRENCH)
    rig.send_wrench(first_stamp(messages) - 1 * MS, gripper, [np.nan, 0, 0, 0, 0, 0])
    rig.send_wrench(first_stamp(messages) - 1 * MS, gripper, [0, 0, 1e9, 0, 0, 0])
    check(messages, last, motion, None)
    assert tool.refused['unknown_frame'] == 1
    assert tool.refused['non_finite'] == 1
    assert tool.refused['absurd_magnitude'] == 1
    assert 'nowhere_link' in tool.last_refusal or 'absurd' in tool.last_refusal
    assert tool.used == 0

    # a wrench newer than every sample is not used either (the older buffered one is stale)
    motion, messages, last = rig.motion()
    rig.send_wrench(stamp_ns(messages[-1].header.stamp) + 10 * MS, gripper, WRENCH)
    check(messages, last, motion, None)
    assert tool.used == 0

    # positive control: a fresh wrench in a known frame is used
    motion, messages, last = rig.motion()
    rig.send_wrench(first_stamp(messages) - 1 * MS, gripper, WRENCH)
    check(messages, last, motion, gripper)
    assert tool.used > 0

    status = wait_for_status(
        rig, lambda s: 'samples without tool_wrench: stale' in status_values(s))
    values = status_values(status)
    assert values['tool_wrench refused: unknown_frame'] == '1'
    assert int(values['samples without tool_wrench: stale']) > 0


def status_values(status: DiagnosticStatus) -> dict[str, str]:
    return {kv.key: kv.value for kv in status.values}


def wait_for_status(rig, condition=lambda status: True) -> DiagnosticStatus:
    """
    Return the first status received from now on for which ``condition`` holds.

    Bounded by WAIT_TIMEOUT_S, however many periods pass on a loaded machine meanwhile (a
    status published before the event being waited for may still be on its way).
    """
    before = len(rig.statuses)

    def found() -> list[DiagnosticStatus]:
        return [s for s in rig.statuses[before:] if condition(s)]

    assert rig.ros.wait_for(lambda: bool(found()), WAIT_TIMEOUT_S), rig.statuses[-1:]
    return found()[0]


def test_unknown_frame_status_is_a_warning_that_names_the_frame(ros):
    rig = Rig(ros, ANGULAR, **{'tool_wrench.enabled': True, 'diagnostics_period': 0.2})
    wait_for_status(rig)  # a period before the refusal
    motion, messages, _ = rig.motion()
    rig.send_wrench(first_stamp(messages), 'sensor_link', WRENCH)
    status = wait_for_status(
        rig, lambda s: status_values(s).get('tool_wrench refused: unknown_frame') == '1')
    assert status.level == DiagnosticStatus.WARN
    assert 'sensor_link' in status.message and 'unknown_frame' in status.message


def test_frame_prefix_applies_to_the_tool_wrench_frame(ros):
    rig = Rig(ros, ANGULAR, **{'tool_wrench.enabled': True, 'frame_prefix': 'left/'})
    robot, tool = rig.robot, rig.node.external.tool
    motion, messages, last = rig.motion()
    rig.send_wrench(first_stamp(messages) - 1 * MS, robot.gripper.name, WRENCH)  # no prefix
    assert tool.refused['unknown_frame'] == 1 and "'left/" in tool.last_refusal
    rig.send_wrench(first_stamp(messages) - 1 * MS, 'left/' + robot.link_names[1], WRENCH)
    processed = rig.node.stream_stats().processed
    rig.ros.feed(rig.node, rig.pub, messages)
    efforts = rig.outputs.messages[contract.EFFORTS_TOPIC]
    assert rig.ros.wait_for(
        lambda: len(efforts) >= rig.node.stream_stats().processed - processed > 0
    )
    q, qd, qdd = motion.at(last)
    fext = pin_fext(build(robot), q, robot.link_names[1], robot, WRENCH)
    want = pin_expected(robot, q, qd, qdd, fext)[contract.EFFORTS_TOPIC]
    got = efforts[-1]
    assert got.header.frame_id == 'left/' + robot.base_frame
    np.testing.assert_allclose(got.effort, want, rtol=0, atol=TOLERANCE)


# --- the external wrench from measured efforts ----------------------------------------------


@pytest.mark.parametrize('compute_path', COMPUTE_PATHS)
def test_estimate_from_pinocchio_efforts_with_an_external_wrench_matches_it(ros, compute_path):
    rig = Rig(ros, compute_path=compute_path)
    robot = rig.robot
    motion, messages, last = rig.motion(efforts_wrench=WRENCH)
    count = rig.run(messages)
    wrenches = rig.external.messages[contract.EXTERNAL_WRENCH_TOPIC]
    residuals = rig.external.messages[contract.EFFORT_RESIDUAL_TOPIC]
    assert ros.wait_for(lambda: len(wrenches) >= count and len(residuals) >= count)
    assert len(wrenches) == count and len(residuals) == count  # one per published sample
    got = wrenches[-1]
    assert stamp_ns(got.header.stamp) == last
    assert got.header.frame_id == robot.gripper.name
    np.testing.assert_allclose(
        vector(got.wrench.force) + vector(got.wrench.torque),
        WRENCH,
        rtol=0,
        atol=ESTIMATE_TOLERANCE,
    )
    q, qd, qdd = motion.at(last)
    arm = build(robot)
    plain = pin.rnea(arm.model, arm.data, q, qd, qdd).copy()
    residual = residuals[-1]
    assert list(residual.name) == list(robot.joint_names)
    assert residual.header.frame_id == robot.base_frame and stamp_ns(residual.header.stamp) == last
    np.testing.assert_allclose(
        residual.effort,
        pin_efforts(robot, q, qd, qdd, WRENCH) - plain,
        rtol=0,
        atol=ESTIMATE_TOLERANCE,
    )
    np.testing.assert_allclose(residual.position, q, rtol=0, atol=1e-12)
    assert np.abs(residual.effort).max() > 1.0  # the wrench is clearly visible in the efforts


@pytest.mark.parametrize('compute_path', COMPUTE_PATHS)
def test_tool_wrench_and_measured_efforts_together(ros, compute_path):
    """
    A wrist sensor reading the wrench that the efforts also carry.

    Joint_efforts (model plus sensor) equal the measured efforts, and the estimate (against the
    model without the sensor) equals the sensor's wrench.
    """
    rig = Rig(ros, **{'tool_wrench.enabled': True, 'compute_path': compute_path})
    robot = rig.robot
    motion, messages, last = rig.motion(efforts_wrench=WRENCH)
    rig.send_wrench(first_stamp(messages) - 1 * MS, robot.gripper.name, WRENCH)
    count = rig.run(messages)
    wrenches = rig.external.messages[contract.EXTERNAL_WRENCH_TOPIC]
    assert ros.wait_for(lambda: len(wrenches) >= count)
    q, qd, qdd = motion.at(last)
    np.testing.assert_allclose(
        rig.outputs.last(contract.EFFORTS_TOPIC).effort,
        pin_efforts(robot, q, qd, qdd, WRENCH),
        rtol=0,
        atol=ESTIMATE_TOLERANCE,
    )
    got = wrenches[-1]
    np.testing.assert_allclose(
        vector(got.wrench.force) + vector(got.wrench.torque),
        WRENCH,
        rtol=0,
        atol=ESTIMATE_TOLERANCE,
    )


@pytest.mark.parametrize('compute_path', COMPUTE_PATHS)
def test_three_joints_estimate_explains_the_efforts_and_diagnostics_name_the_unseen(
    ros, compute_path
):
    rig = Rig(ros, ANGULAR, diagnostics_period=0.2, compute_path=compute_path)
    robot = rig.robot
    motion, messages, last = rig.motion(efforts_wrench=WRENCH)
    count = rig.run(messages)
    wrenches = rig.external.messages[contract.EXTERNAL_WRENCH_TOPIC]
    assert ros.wait_for(lambda: len(wrenches) >= count)
    q, _, _ = motion.at(last)
    jacobian = pin_jacobian_local(robot, q)
    got = np.array(vector(wrenches[-1].wrench.force) + vector(wrenches[-1].wrench.torque))
    # what 3 joints see of a wrench is J^T W; the rest is not observable
    np.testing.assert_allclose(
        jacobian.T @ got, jacobian.T @ WRENCH, rtol=0, atol=ESTIMATE_TOLERANCE
    )
    assert np.abs(got - WRENCH).max() > 1.0  # the unseen part of WRENCH is not recovered
    status = wait_for_status(rig, lambda s: 'unobservable directions' in status_values(s))
    values = status_values(status)
    assert values['unobservable directions'].startswith('3 of 6')
    assert float(values['fit condition (last)']) >= 1.0


def test_no_estimate_without_efforts_for_every_joint(ros):
    rig = Rig(ros, ANGULAR)
    wrenches = rig.external.messages[contract.EXTERNAL_WRENCH_TOPIC]
    _, plain, _ = rig.motion()  # no efforts
    partial_motion, partial, _ = rig.motion(efforts_wrench=WRENCH)
    for message in partial:  # efforts of two joints only: a message without the third joint
        message.name, message.position = list(message.name[:2]), list(message.position[:2])
        message.velocity, message.effort = list(message.velocity[:2]), list(message.effort[:2])
    _, absent, _ = rig.motion(efforts_wrench=WRENCH)
    for message in absent:  # joint_state_broadcaster: NaN for a joint without an effort interface
        message.effort = [float('nan')] + list(message.effort[1:])
    rig.run(plain)
    rig.ros.feed(rig.node, rig.pub, partial)
    processed = rig.node.stream_stats().processed
    rig.run(absent)  # accepted and published, but not estimated
    assert rig.node.stream_stats().processed > processed
    # positive control: with efforts for every joint, the estimate arrives
    _, full, _ = rig.motion(efforts_wrench=WRENCH)
    count = rig.run(full)
    assert ros.wait_for(lambda: len(wrenches) >= count)
    full_stamps = {stamp_ns(m.header.stamp) for m in full}
    assert all(stamp_ns(w.header.stamp) in full_stamps for w in wrenches)
    assert rig.node.external.loads.fit.without_efforts > 0


def test_publish_flags_and_enabled_switch_off_the_topics_and_the_subscription(ros):
    node = ros.kinematics_node(
        description='angular_3dof', publish_external_wrench=False, publish_effort_residual=False
    )
    assert node.external is None
    assert node.count_publishers(contract.EFFORTS_TOPIC) > 0  # positive control
    assert node.count_publishers(contract.EXTERNAL_WRENCH_TOPIC) == 0
    assert node.count_publishers(contract.EFFORT_RESIDUAL_TOPIC) == 0
    assert node.count_subscribers(contract.TOOL_WRENCH_TOPIC) == 0
    only = ros.kinematics_node(
        description='angular_3dof', publish_external_wrench=False, **{'tool_wrench.enabled': True}
    )
    assert only.count_publishers(contract.EFFORT_RESIDUAL_TOPIC) > 0
    assert only.count_subscribers(contract.TOOL_WRENCH_TOPIC) > 0


def test_bad_convention_stops_start_up_naming_the_parameter(ros):
    from manip_kinematics.ros.params import ParameterError

    with pytest.raises(ParameterError, match='tool_wrench.convention'):
        ros.kinematics_node(**{'tool_wrench.convention': 'sensor_frame'})


def test_garbage_tool_wrench_bytes_are_refused_and_the_node_keeps_running(ros):
    rig = Rig(ros, ANGULAR, **{'tool_wrench.enabled': True})
    tool = rig.node.external.tool
    rig.node.external._on_tool_wrench(
        b'\x00\x01\x00\x00\x01\x02'
    )  # what the raw subscription gets
    assert tool.refused['undecodable'] == 1
    motion, messages, last = rig.motion()
    rig.run(messages)  # still publishing, without a wrench
    q, qd, qdd = motion.at(last)
    assert_outputs_match(
        rig.outputs, rig.robot, pin_expected(rig.robot, q, qd, qdd), last, TOLERANCE, 'base'
    )
