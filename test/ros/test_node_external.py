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
    joint_state,
    output_collector,
    stamp_ns,
    vector,
    wait_for_outputs,
    WAIT_TIMEOUT_S,
)
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from geometry_msgs.msg import WrenchStamped
from manip_kinematics.ros.diagnostics import EXTERNAL_LOADS_TASK, status_name
from manip_kinematics.wire import output_table as contract
import numpy as np
import pinocchio as pin
import pytest
from rclpy.serialization import deserialize_message
from sensor_msgs.msg import JointState
from support.compute_paths import COMPUTE_PATHS
from support.external_pinocchio import pin_efforts, pin_expected, pin_fext, WRENCH
from support.hostile_cdr import hand_wrench_stamped
from support.reference_pinocchio import build
import support.tool_wrench_timeline as timeline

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
MS = 1_000_000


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
        self.status_names: list[list[str]] = []  # of each DiagnosticArray, in order
        driver = ros.node('driver')
        self.pub = driver.create_publisher(JointState, 'joint_states', 10)
        self.tool = driver.create_publisher(WrenchStamped, contract.TOOL_WRENCH_TOPIC, 10)
        wanted = [lambda: self.pub.get_subscription_count() > 0, self.outputs.connected]
        if self.node.external is not None and self.node.external.tool is not None:
            wanted.append(lambda: self.tool.get_subscription_count() > 0)
        assert ros.wait_for(lambda: all(w() for w in wanted))

    def _on_diagnostics(self, message: DiagnosticArray) -> None:
        name = status_name(self.node.get_fully_qualified_name(), EXTERNAL_LOADS_TASK)
        self.statuses += [s for s in message.status if s.name == name]
        self.status_names.append([s.name for s in message.status])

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


def test_wrenches_an_hour_ahead_lock_nothing_out_and_the_choice_is_process_bags(ros):
    """The timeline of support.tool_wrench_timeline, as test_external_offline runs it offline."""
    zeros = [0.0] * 6
    rig = Rig(ros, ('ur5e', list(timeline.POSE), zeros, zeros), **{'tool_wrench.enabled': True})
    robot, tool = rig.robot, rig.node.external.tool
    names = list(robot.joint_names)
    for k, wrenches in timeline.timeline():
        for w in wrenches:
            rig.send_wrench(w.stamp, timeline.frame_name(robot, w.frame_kind), WRENCH)
        ros.feed(rig.node, rig.pub,
                 [joint_state(names, timeline.sample_stamp(k), list(timeline.POSE), zeros)])
    assert wait_for_outputs(ros, rig.node, rig.outputs)
    efforts = {stamp_ns(m.header.stamp): m for m in rig.outputs.messages[contract.EFFORTS_TOPIC]}
    expected = timeline.expected_frame_kinds()
    assert len(efforts) >= timeline.COUNT // 2 and set(efforts) <= set(expected)
    q = np.array(timeline.POSE)
    for stamp, message in sorted(efforts.items()):
        kind = expected[stamp]
        fext = (None if kind is None
                else pin_fext(build(robot), q, timeline.frame_name(robot, kind), robot, WRENCH))
        want = pin_expected(robot, q, np.zeros(6), np.zeros(6), fext)[contract.EFFORTS_TOPIC]
        np.testing.assert_allclose(message.effort, want, rtol=0, atol=TOLERANCE,
                                   err_msg=f'sample at {stamp}: expected wrench {kind}')
    assert {expected[s] for s in efforts} == {'gripper', 'link', 'base', None}
    assert tool.refused['future'] > 0
    assert tool.refused['future'] + tool.evicted + tool.held() == tool.received
    assert tool.received == 2 * timeline.FLOOD + 4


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


def test_a_period_without_samples_does_not_say_the_tool_wrench_is_in_use(ros):
    rig = Rig(ros, ANGULAR, **{'tool_wrench.enabled': True, 'diagnostics_period': 0.2})
    motion, messages, _ = rig.motion()
    rig.send_wrench(first_stamp(messages) - 1 * MS, rig.robot.gripper.name, WRENCH)
    start = len(rig.statuses)
    rig.run(messages)
    wait_for_status(rig)
    wait_for_status(rig)  # a whole period after the last sample
    busy = [s.message for s in rig.statuses[start:] if 'tool_wrench in use (' in s.message]
    assert busy and 'samples in this period)' in busy[0], busy  # the positive control
    idle = rig.statuses[-1]
    assert idle.level == DiagnosticStatus.OK
    assert idle.message.startswith('tool_wrench: no samples in this period'), idle.message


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


def test_both_diagnostics_statuses_are_named_node_colon_task(ros):
    rig = Rig(ros, ANGULAR, diagnostics_period=0.2)
    assert rig.ros.wait_for(lambda: bool(rig.status_names), timeout=5.0)
    node = rig.node.get_fully_qualified_name()
    assert rig.status_names[-1] == [f'{node}: joint_states', f'{node}: external loads']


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
        description='angular_3dof', publish_external_wrench=False, publish_effort_residual=False,
        publish_drive_efforts=False,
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


@pytest.mark.parametrize(('frame_id', 'used'), [(b'gripper', True), (b'gripper\x00x\x00', True),
                                                (b'grip\x00per\x00', False)])
def test_a_frame_id_without_its_one_nul_is_read_as_rclpy_reads_it(ros, frame_id, used):
    """Read up to the first NUL, as rclpy reads: 'gripper' for the first two, 'grip' after."""
    rig = Rig(ros, ANGULAR, **{'tool_wrench.enabled': True})
    tool = rig.node.external.tool
    motion, messages, last = rig.motion()
    stamp = first_stamp(messages) - 1 * MS
    raw = hand_wrench_stamped(frame_id, list(WRENCH), (stamp // 10**9, stamp % 10**9))
    assert deserialize_message(raw, WrenchStamped).header.frame_id == (
        'gripper' if used else 'grip')  # what rclpy makes of these bytes
    rig.node.external._on_tool_wrench(raw)  # what the raw subscription gets
    assert tool.refused['undecodable'] == 0
    assert tool.refused['unknown_frame'] == (0 if used else 1)
    rig.run(messages)
    assert (tool.used > 0) == used
