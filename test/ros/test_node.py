"""
The kinematics node in-process over real DDS.

Topics, values against Pinocchio, name matching, frames and stamps, flags, QoS, namespaces,
diagnostics, URDF sources and start-up failures.
"""

from __future__ import annotations

import dataclasses
import importlib.util
from pathlib import Path
import sys

from conftest import (
    assert_outputs_match,
    ConstantAcceleration,
    expected_outputs,
    joint_state,
    output_collector,
    run_node_process,
    stamp_ns,
    wait_for_outputs,
    wall_clock_ns,
)
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import Twist, TwistStamped
from manip_kinematics.method.outputs import WrenchFrame
from manip_kinematics.model.description import load_description
from manip_kinematics.ros.diagnostics import JOINT_STATES_TASK, status_name
from manip_kinematics.ros.node import KinematicsNode
from manip_kinematics.ros.params import ParameterError
from manip_kinematics.wire import output_table as contract
from manip_kinematics.wire.output_table import external_topics, output_topics
import numpy as np
import pytest
from rclpy.parameter import Parameter
from rclpy.qos import DurabilityPolicy, qos_profile_sensor_data, QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import JointState
from std_msgs.msg import String
from support.compute_paths import COMPUTE_PATHS
import yaml

pytestmark = pytest.mark.ros

ROOT = Path(__file__).resolve().parents[2]
PARAMS_FILE = ROOT / 'config' / 'kinematics_node.params.yaml'
#: Estimator window (default) plus a few samples so the outputs come from a full window.
SAMPLES = 20
#: Outputs vs Pinocchio, SI units. The estimator is exact on constant acceleration up to the
#: rounding of float64 stamps (~1e-10 s against a window of 14 ms..140 ms); observed <= 3e-9.
TOLERANCE = 1e-7
#: rad, rad/s: joint_efforts echoes the input's positions and measured velocities.
ECHO_TOLERANCE = 1e-12
URDF_DIR = next(
    (
        Path(p) / 'cmeel.prefix' / 'share' / 'example-robot-data' / 'robots'
        for p in sys.path
        if (Path(p) / 'cmeel.prefix' / 'share' / 'example-robot-data').is_dir()
    ),
    Path('/nonexistent'),
)
UR5_URDF = URDF_DIR / 'ur_description' / 'urdf' / 'ur5_robot.urdf'
#: Parameters every rclpy node declares by itself.
RCLPY_BUILTIN_PARAMETERS = {'use_sim_time', 'start_type_description_service'}

MOTIONS = {
    'angular_3dof': ([0.3, 0.4, -0.6], [0.5, -0.3, 0.8], [1.5, 2.0, -1.0]),
    'spherical_3dof': ([0.2, 0.7, 0.5], [0.4, -0.2, 0.1], [-1.0, 0.8, 0.5]),
    'cylindrical_3dof': ([0.1, 0.4, 0.3], [0.6, 0.1, -0.2], [1.2, -0.5, 0.4]),
    'ur5e': (
        [0.1, -1.2, 1.4, -0.5, 1.2, 0.3],
        [0.3, -0.2, 0.4, 0.5, -0.6, 0.7],
        [1.0, -0.5, 0.8, -1.2, 0.6, 2.0],
    ),
}


def publisher(ros, qos=10, topic='joint_states'):
    peer = ros.node('driver')
    return peer.create_publisher(JointState, topic, qos)


def connected(ros, pub):
    assert ros.wait_for(lambda: pub.get_subscription_count() > 0), 'node never subscribed'


def run_constant_acceleration(ros, node, robot, rate_hz, order=None, wrench_frame='link'):
    """Feed a constant-acceleration motion; return the collector and the expected outputs."""
    motion = ConstantAcceleration(*MOTIONS[robot.name])
    messages, last = motion.messages(list(robot.joint_names), rate_hz, SAMPLES, order)
    collector = output_collector(ros, robot, wrench_frame)
    pub = publisher(ros)
    connected(ros, pub)
    assert ros.wait_for(collector.connected), 'outputs never matched'
    ros.feed(node, pub, messages)
    assert wait_for_outputs(ros, node, collector)
    q, qd, qdd = motion.at(last)
    return collector, expected_outputs(robot, q, qd, qdd, wrench_frame), last, (q, qd)


@pytest.mark.parametrize('compute_path', COMPUTE_PATHS)
@pytest.mark.parametrize(
    ('name', 'rate_hz'), [('angular_3dof', 100.0), ('ur5e', 1000.0), ('spherical_3dof', 1000.0)]
)
def test_every_output_matches_pinocchio_under_constant_acceleration(
    ros, name, rate_hz, compute_path
):
    node = ros.kinematics_node(description=name, compute_path=compute_path)
    assert node.compute_path == compute_path
    robot = node.robot
    collector, expected, last, (q, qd) = run_constant_acceleration(ros, node, robot, rate_hz)
    assert_outputs_match(collector, robot, expected, last, TOLERANCE)
    efforts = collector.last(contract.EFFORTS_TOPIC)
    assert list(efforts.name) == list(robot.joint_names)
    np.testing.assert_allclose(efforts.position, q, rtol=0, atol=ECHO_TOLERANCE)
    np.testing.assert_allclose(efforts.velocity, qd, rtol=0, atol=ECHO_TOLERANCE)


def test_a_shutdown_that_lands_in_the_callback_is_not_a_fault():
    import rclpy
    from rclpy.serialization import serialize_message

    context = rclpy.Context()
    rclpy.init(context=context)
    node = KinematicsNode(
        context=context,
        parameter_overrides=[
            Parameter('description', value='angular_3dof'),
            Parameter('diagnostics_period', value=0.0),
        ],
    )
    names = list(node.robot.joint_names)
    start = wall_clock_ns()
    messages = [
        bytes(
            serialize_message(joint_state(names, start + k * 1_000_000, [0.1 * k] * 3, [0.1] * 3))
        )
        for k in range(SAMPLES)
    ]
    try:
        for message in messages[:-1]:
            node._on_joint_state(message)
        assert dict(node.diagnostic_values())['outputs published'] > 0
        context.shutdown()  # what SIGINT does while a callback runs
        node._on_joint_state(messages[-1])
        assert node.faults == {'internal_error': 0, 'non_finite_output': 0}
    finally:
        node.destroy_node()
        context.try_shutdown()


def test_node_publishes_serialized_messages_by_default(ros):
    assert ros.kinematics_node(description='ur5e').publishes_serialized


def test_message_objects_carry_the_same_outputs_as_serialized_messages(ros):
    node = ros.kinematics_node(description='angular_3dof', publish_serialized=False)
    assert not node.publishes_serialized
    collector, expected, last, _ = run_constant_acceleration(ros, node, node.robot, 100.0)
    assert_outputs_match(collector, node.robot, expected, last, TOLERANCE)


def test_node_publishes_message_objects_when_the_serialized_layout_does_not_match(
    ros, monkeypatch
):
    from manip_kinematics.ros import messages

    real = messages.serialize_message  # a middleware whose bytes are not little-endian CDR
    monkeypatch.setattr(messages, 'serialize_message', lambda m: b'\0\0\0\0' + bytes(real(m))[4:])
    node = ros.kinematics_node(description='angular_3dof')
    assert not node.publishes_serialized
    collector, expected, last, _ = run_constant_acceleration(ros, node, node.robot, 100.0)
    assert_outputs_match(collector, node.robot, expected, last, TOLERANCE)


def test_bytes_the_fast_reader_refuses_go_to_rclpy_and_garbage_is_a_counted_rejection(ros):
    from rclpy.serialization import serialize_message

    node = ros.kinematics_node(description='angular_3dof')
    names = list(node.robot.joint_names)
    message = joint_state(names, wall_clock_ns(), [0.1, 0.2, 0.3], [0.4, 0.5, 0.6])
    padded = bytes(serialize_message(message)) + bytes(
        64
    )  # more end padding than the reader takes
    fields = node._live.reader.read(padded)
    assert fields.layout is None  # read by rclpy
    assert (list(fields.name), list(fields.position), list(fields.velocity)) == (
        names,
        [0.1, 0.2, 0.3],
        [0.4, 0.5, 0.6],
    )
    node._on_joint_state(b'\x00\x01\x00\x00 not a JointState')
    assert node.faults['internal_error'] == 0
    assert node.stream_stats().rejected['undecodable'] == node.stream_stats().received == 1


@pytest.mark.parametrize('compute_path', COMPUTE_PATHS)
def test_joints_are_matched_by_name_in_any_order_and_extra_joints_ignored(ros, compute_path):
    node = ros.kinematics_node(description='ur5e', compute_path=compute_path)
    assert node.compute_path == compute_path
    robot = node.robot
    # The order a UR driver publishes in, plus gripper joints the node does not know.
    order = [
        'elbow_joint',
        'finger_left',
        'shoulder_lift_joint',
        'shoulder_pan_joint',
        'wrist_1_joint',
        'wrist_2_joint',
        'finger_right',
        'wrist_3_joint',
    ]
    collector, expected, last, _ = run_constant_acceleration(ros, node, robot, 1000.0, order)
    assert_outputs_match(collector, robot, expected, last, TOLERANCE)


@pytest.mark.parametrize('compute_path', COMPUTE_PATHS)
def test_wrench_frame_base_gives_reactions_in_base_axes_in_the_base_axes_frame_at_the_joint(
    ros, compute_path
):
    node = ros.kinematics_node(
        description='angular_3dof', wrench_frame='base', compute_path=compute_path
    )
    assert node.compute_path == compute_path
    robot = node.robot
    collector, expected, last, _ = run_constant_acceleration(
        ros, node, robot, 100.0, wrench_frame='base'
    )
    assert_outputs_match(collector, robot, expected, last, TOLERANCE, wrench_frame='base')
    for joint in robot.joints:  # at O_i with base axes (docs/frames.md)
        assert (
            collector.last(contract.REACTIONS_PREFIX + joint.name).header.frame_id
            == joint.link.name + '_base_axes'
        )


def advertised(ros, node):
    """``{relative topic name: type}`` of the node's publishers, in its namespace."""
    prefix = ros.namespace + '/'
    peer = ros.node('observer')
    found = {}

    def look():
        found.clear()
        for name, types in peer.get_publisher_names_and_types_by_node(
            node.get_name(), node.get_namespace()
        ):
            if name.startswith(prefix):
                found[name[len(prefix):]] = types[0]
        return bool(found)

    assert ros.wait_for(look)
    return found


def test_node_advertises_exactly_the_contract_topics(ros):
    node = ros.kinematics_node(description='ur5e')
    want = {t.name: t.type for t in output_topics(node.robot, WrenchFrame.LINK)}
    want.update({t.name: t.type for t in external_topics(node.robot)})  # issue 14, with efforts
    assert ros.wait_for(lambda: set(advertised(ros, node)) >= set(want))
    assert advertised(ros, node) == want


def test_publish_flags_cut_topics(ros):
    node = ros.kinematics_node(
        description='angular_3dof',
        publish_local=False,
        publish_reactions=False,
        publish_unstamped=False,
    )
    got = advertised(ros, node)
    assert set(got) == {contract.TWIST_STAMPED_TOPIC, contract.ACCEL_STAMPED_TOPIC,
                        contract.EFFORTS_TOPIC, contract.EXTERNAL_WRENCH_TOPIC,
                        contract.EFFORT_RESIDUAL_TOPIC, contract.DRIVE_EFFORTS_TOPIC}


def subscription_reliability(ros, node):
    peer = ros.node('qos_observer')
    topic = ros.namespace + '/joint_states'
    assert ros.wait_for(lambda: bool(peer.get_subscriptions_info_by_topic(topic)))
    return peer.get_subscriptions_info_by_topic(topic)[0].qos_profile.reliability


def test_input_qos_is_reliable_by_default(ros):
    node = ros.kinematics_node()
    assert subscription_reliability(ros, node) == ReliabilityPolicy.RELIABLE


def test_input_qos_sensor_data_takes_best_effort_publishers(ros):
    node = ros.kinematics_node(input_qos='sensor_data')
    assert subscription_reliability(ros, node) == ReliabilityPolicy.BEST_EFFORT
    pub = publisher(
        ros, qos_profile_sensor_data
    )  # a best-effort driver: a reliable reader would not match
    connected(ros, pub)
    robot = node.robot
    motion = ConstantAcceleration(*MOTIONS[robot.name])
    messages, _ = motion.messages(list(robot.joint_names), 100.0, SAMPLES)
    ros.feed(node, pub, messages)
    assert node.stream_stats().processed > 0


def test_namespace_and_remapping_apply_to_every_topic(ros):
    node = ros.add(
        KinematicsNode(
            context=ros.context,
            namespace='/arm',
            cli_args=['--ros-args', '-r', 'joint_states:=/driver/joint_states'],
        )
    )
    peer = ros.node('remap_peer', namespace='/')
    twist = []
    peer.create_subscription(Twist, '/arm/gripper/twist', twist.append, 10)
    pub = peer.create_publisher(JointState, '/driver/joint_states', 10)
    connected(ros, pub)
    motion = ConstantAcceleration(*MOTIONS['angular_3dof'])
    messages, _ = motion.messages(list(node.robot.joint_names), 100.0, SAMPLES)
    ros.feed(node, pub, messages)
    assert ros.wait_for(lambda: len(twist) > 0)
    assert node.get_fully_qualified_name() == '/arm/manip_kinematics'


def test_zero_stamp_outputs_carry_the_receive_time_and_warn_once(ros, capfd):
    node = ros.kinematics_node(description='angular_3dof')
    robot = node.robot
    collector = ros.collector([(contract.TWIST_STAMPED_TOPIC, TwistStamped)])
    pub = publisher(ros)
    connected(ros, pub)
    before = wall_clock_ns()
    q = [0.1, 0.2, 0.3]
    ros.feed(
        node,
        pub,
        [joint_state(list(robot.joint_names), 0, q, [0.1, 0.1, 0.1]) for _ in range(SAMPLES)],
    )
    assert ros.wait_for(lambda: len(collector.messages[contract.TWIST_STAMPED_TOPIC]) > 0)
    stamp = stamp_ns(collector.last(contract.TWIST_STAMPED_TOPIC).header.stamp)
    assert before <= stamp <= wall_clock_ns()
    assert node.stream_stats().zero_stamps == SAMPLES
    assert capfd.readouterr().err.count('zero stamp') == 1


def test_use_sim_time_keeps_the_input_stamps(ros):
    node = ros.kinematics_node(description='angular_3dof', use_sim_time=True)
    robot = node.robot
    assert node.get_clock().ros_time_is_active
    collector, expected, last, _ = run_constant_acceleration(ros, node, robot, 100.0)
    assert_outputs_match(collector, robot, expected, last, TOLERANCE)


def diagnostics_of(ros, node, predicate):
    """Return the newest of the node's diagnostic statuses (dicts) where ``predicate`` holds."""
    statuses = []
    peer = ros.node('diagnostics_listener')
    name = status_name(node.get_fully_qualified_name(), JOINT_STATES_TASK)
    peer.create_subscription(
        DiagnosticArray,
        '/diagnostics',
        lambda m: statuses.extend(
            {'level': s.level, 'message': s.message, **{kv.key: kv.value for kv in s.values}}
            for s in m.status
            if s.name == name
        ),
        10,
    )
    assert ros.wait_for(lambda: any(predicate(s) for s in statuses)), (
        statuses[-1:] or 'no diagnostics'
    )
    return [s for s in statuses if predicate(s)][-1]


def test_diagnostics_say_why_nothing_is_published_before_input(ros):
    node = ros.kinematics_node(diagnostics_period=0.1)
    status = diagnostics_of(ros, node, lambda s: True)
    assert status['level'] == b'\x01'  # WARN
    assert 'no message yet' in status['message']
    assert status['messages processed'] == '0'


def test_rejected_messages_are_counted_by_reason_warned_throttled_and_outputs_continue(ros, capfd):
    node = ros.kinematics_node(description='angular_3dof', diagnostics_period=0.1)
    robot = node.robot
    names = list(robot.joint_names)
    pub = publisher(ros)
    connected(ros, pub)
    motion = ConstantAcceleration(*MOTIONS[robot.name])
    good, _ = motion.messages(names, 1000.0, SAMPLES)
    now = wall_clock_ns()
    bad = [
        joint_state(names, now, [float('nan'), 0.0, 0.0]),
        joint_state(names, now, [0.0, 0.0]),  # 2 positions for 3 names
        joint_state(names[:1] * 3, now, [0.0, 0.0, 0.0]),
        joint_state([], now, []),
        joint_state(['unknown'], now, [0.0]),
        joint_state(names, now, [1e9, 0.0, 0.0]),
    ]
    ros.feed(node, pub, bad + good)
    assert (
        capfd.readouterr().err.count('joint_states rejected') == 1
    )  # throttled: one line per 5 s
    stats = node.stream_stats()
    assert stats.rejected == {
        'non_finite': 1,
        'length_mismatch': 1,
        'duplicate_name': 1,
        'empty': 1,
        'missing_joints': 1,
        'absurd_magnitude': 1,
        'undecodable': 0,
        'negative_stamp': 0,
    }
    assert stats.processed == SAMPLES - (node.get_parameter('estimator.window').value - 1)
    assert node.faults == {'internal_error': 0, 'non_finite_output': 0}
    status = diagnostics_of(
        ros, node, lambda s: s.get('messages processed') == str(stats.processed)
    )
    assert status['rejected: non_finite'] == '1' and status['rejected: empty'] == '1'
    assert float(status['compute time max (ms)']) >= float(status['compute time mean (ms)']) >= 0.0
    assert status['estimator state'] == 'warm'


def test_bad_parameters_are_all_named_at_start_up(ros):
    overrides = {
        'wrench_frame': 'sideways',
        'input_qos': 'fast',
        'estimator.window': 2,
        'tip_offset': [0.0, 1.0],
        'payload.mass': -1.0,
    }
    with pytest.raises(ParameterError) as raised:
        KinematicsNode(context=ros.context, namespace=ros.namespace,
                       parameter_overrides=[Parameter(k, value=v) for k, v in overrides.items()])
    text = str(raised.value)
    for key in overrides:
        assert key in text


def test_start_up_problems_carry_the_parameter_as_their_path(ros):
    """
    Each problem names its parameter structurally (``Problem.path``), not inside a text.

    The stream settings by their parameter names, the URDF source by its keys; the lines read as
    before.
    """
    overrides = {'urdf_path': '/nonexistent.urdf', 'estimator.window': 2, 'max_age': 0.0}
    with pytest.raises(ParameterError) as raised:
        KinematicsNode(context=ros.context, namespace=ros.namespace,
                       parameter_overrides=[Parameter(k, value=v) for k, v in overrides.items()])
    by_path = {p.path: p.message for p in raised.value.items}
    assert by_path['estimator.window'] == 'window must be an integer >= order + 2 = 4, got 2'
    assert by_path['max_age'] == 'max_age must be a finite number > 0, got 0.0'
    assert by_path['base_link'] == by_path['tip_link'] == 'required with urdf_path'
    assert (
        'estimator.window: window must be an integer >= order + 2 = 4, got 2'
        in raised.value.problems
    )


def write_broken_description(tmp_path):
    data = yaml.safe_load((ROOT / 'config' / 'robots' / 'angular_3dof.yaml').read_text())
    data['joints'][1]['link']['mass'] = -4.0
    data['joints'][2]['type'] = 'telescopic'
    path = tmp_path / 'broken.yaml'
    path.write_text(yaml.safe_dump(data))
    return path


def test_executable_exits_nonzero_naming_each_bad_key_without_traceback(tmp_path):
    broken = write_broken_description(tmp_path)
    code, output = run_node_process('-p', f'description:={broken}', '-p', 'wrench_frame:=sideways')
    assert code == 2, output
    assert 'joints[1].link.mass' in output
    assert 'joints[2].type' in output
    assert 'wrench_frame' in output
    assert 'Traceback' not in output


def test_params_file_lists_every_declared_parameter_with_its_default(ros):
    """
    Check that every parameter is in the file with the node's default, but the payload.

    The payload's defaults come from the description: it is documented there, commented out.
    """
    from manip_kinematics.model.payload import PAYLOAD_PARAMETERS

    node = ros.kinematics_node()
    text = PARAMS_FILE.read_text()
    listed = yaml.safe_load(text)['/**']['ros__parameters']

    def flatten(mapping, prefix=''):
        for key, value in mapping.items():
            if isinstance(value, dict):
                yield from flatten(value, f'{prefix}{key}.')
            else:
                yield f'{prefix}{key}', value

    listed = dict(flatten(listed))
    names = node.list_parameters([], 0).names
    declared = {n: node.get_parameter(n).value for n in names if n not in RCLPY_BUILTIN_PARAMETERS}
    assert set(listed) == set(declared) - set(PAYLOAD_PARAMETERS)
    for name, value in listed.items():
        if isinstance(value, list):
            np.testing.assert_array_equal(value, list(declared[name]), err_msg=name)
        else:
            assert value == declared[name] and type(value) is type(declared[name]), name
    for name in PAYLOAD_PARAMETERS:
        assert (
            f"# {name.rsplit('.', 1)[-1]}:" in text or f"{name.rsplit('.', 1)[-1]}: " in text
        ), name


def test_params_file_starts_the_executable(tmp_path):
    """
    Check that the shipped params file is accepted by --params-file.

    A bad override after it proves the node got as far as validating parameters, then exits
    quickly.
    """
    code, output = run_node_process('--params-file', str(PARAMS_FILE), '-p', 'estimator.order:=0')
    assert code == 2, output
    assert 'estimator.order' in output and 'Traceback' not in output


# --- URDF sources --------------------------------------------------------------------------------

needs_urdf = pytest.mark.skipif(
    importlib.util.find_spec('manip_kinematics.model.urdf') is None or not UR5_URDF.is_file(),
    reason='manip_kinematics.model.urdf or the example-robot-data URDFs not available yet',
)


def pinocchio_urdf_reference(gravity, q, qd, qdd):
    """Twist and efforts of tool0 by Pinocchio loading the UR5 URDF itself (independent parser)."""
    import pinocchio as pin

    model = pin.buildModelFromUrdf(str(UR5_URDF))
    model.gravity.linear = np.asarray(gravity, dtype=float)  # Pinocchio's default is 9.81
    data = model.createData()
    frame = model.getFrameId('tool0')
    pin.forwardKinematics(model, data, q, qd, qdd)
    pin.updateFramePlacements(model, data)
    v = pin.getFrameVelocity(model, data, frame, pin.LOCAL_WORLD_ALIGNED)
    a = pin.getFrameClassicalAcceleration(model, data, frame, pin.LOCAL_WORLD_ALIGNED)
    return v.linear, v.angular, a.linear, pin.rnea(model, data, q, qd, qdd)


@needs_urdf
def test_urdf_from_transient_local_topic_published_before_the_node_starts(ros):
    text = UR5_URDF.read_text()
    source = ros.node('robot_state_publisher')
    latched = QoSProfile(
        depth=1,
        reliability=ReliabilityPolicy.RELIABLE,
        durability=DurabilityPolicy.TRANSIENT_LOCAL,
    )
    source.create_publisher(String, 'robot_description', latched).publish(String(data=text))
    node = ros.kinematics_node(robot_description_topic=ros.namespace + '/robot_description',
                               base_link='base_link', tip_link='tool0')
    assert ros.wait_for(lambda: node.robot is not None)
    robot = node.robot
    assert robot.joint_names == ('shoulder_pan_joint', 'shoulder_lift_joint', 'elbow_joint',
                                 'wrist_1_joint', 'wrist_2_joint', 'wrist_3_joint')
    motion = ConstantAcceleration(
        [0.1, -1.0, 1.2, -0.4, 1.0, 0.2],
        [0.3, -0.2, 0.4, 0.5, -0.6, 0.7],
        [1.0, -0.5, 0.8, -1.2, 0.6, 2.0],
    )
    messages, last = motion.messages(list(robot.joint_names), 1000.0, SAMPLES)
    collector = output_collector(ros, robot)
    pub = publisher(ros)
    connected(ros, pub)
    ros.feed(node, pub, messages)
    assert wait_for_outputs(ros, node, collector)
    v, w, a, tau = pinocchio_urdf_reference(robot.gravity, *motion.at(last))
    twist = collector.last(contract.TWIST_TOPIC)
    np.testing.assert_allclose([twist.linear.x, twist.linear.y, twist.linear.z], v, rtol=0,
                               atol=TOLERANCE)
    np.testing.assert_allclose(
        [twist.angular.x, twist.angular.y, twist.angular.z], w, rtol=0, atol=TOLERANCE
    )
    accel = collector.last(contract.ACCEL_TOPIC)
    np.testing.assert_allclose([accel.linear.x, accel.linear.y, accel.linear.z], a, rtol=0,
                               atol=TOLERANCE)
    np.testing.assert_allclose(collector.last(contract.EFFORTS_TOPIC).effort, tau, rtol=0,
                               atol=TOLERANCE)


@needs_urdf
def test_descriptions_arriving_on_the_topic_are_logged_throttled(ros, capfd):
    text = UR5_URDF.read_text()
    publisher_node = ros.node('robot_state_publisher')
    latched = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                         durability=DurabilityPolicy.TRANSIENT_LOCAL)
    publisher_ = publisher_node.create_publisher(String, 'robot_description', latched)
    node = ros.kinematics_node(robot_description_topic=ros.namespace + '/robot_description',
                               base_link='base_link', tip_link='tool0')
    source = node._source
    assert ros.wait_for(lambda: publisher_.get_subscription_count() > 0)
    invalid = [f'<robot name="broken{k}">' for k in range(20)]
    for data in invalid:  # before the start: each one is invalid
        publisher_.publish(String(data=data))
        assert ros.wait_for(lambda: source._text == data)
    publisher_.publish(String(data=text))
    assert ros.wait_for(lambda: node.robot is not None)
    changed = [text + f'<!-- change {k} -->' for k in range(20)]
    for data in changed:  # after it: each one is a change the node does not take
        publisher_.publish(String(data=data))
        assert ros.wait_for(lambda: source._text == data)
    assert source.invalid == len(invalid) and source.ignored_changes == len(changed)
    err = capfd.readouterr().err
    assert err.count('invalid so far') == 1, err  # one line per 5 s, with the count
    assert err.count('robot description changed on the topic') == 1, err


@needs_urdf
def test_nothing_is_published_while_waiting_for_the_description_topic(ros):
    node = ros.kinematics_node(robot_description_topic=ros.namespace + '/robot_description',
                               base_link='base_link', tip_link='tool0', diagnostics_period=0.1)
    status = diagnostics_of(ros, node, lambda s: True)
    assert 'waiting for the robot description' in status['message']
    assert node.robot is None
    assert set(advertised_or_empty(ros, node)) == set()


def advertised_or_empty(ros, node):
    """
    Return the node's publishers in the test's namespace.

    Positive control instead of a quiet wait: a publisher created on the node now, after everything
    it advertised, must be seen first; endpoints the node made earlier are announced before it.
    """
    from std_msgs.msg import Empty

    prefix = ros.namespace + '/'
    peer = ros.node('observer_empty')
    control = node.create_publisher(Empty, 'discovery_control', 1)
    try:
        def names():
            return [
                n
                for n, _ in peer.get_publisher_names_and_types_by_node(
                    node.get_name(), node.get_namespace()
                )
                if n.startswith(prefix)
            ]

        assert ros.wait_for(
            lambda: control.topic_name in names()
        ), 'the control publisher was not discovered'
        return [n for n in names() if n != control.topic_name]
    finally:
        node.destroy_publisher(control)


@needs_urdf
def test_urdf_path_and_robot_description_string_give_the_same_model(ros):
    from_path = ros.kinematics_node(
        urdf_path=str(UR5_URDF), base_link='base_link', tip_link='tool0'
    )
    from_text = KinematicsNode(
        'second',
        context=ros.context,
        namespace=ros.namespace,
        parameter_overrides=[
            Parameter('robot_description', value=UR5_URDF.read_text()),
            Parameter('base_link', value='base_link'),
            Parameter('tip_link', value='tool0'),
        ],
    )
    ros.add(from_text)
    assert from_path.robot.joint_names == from_text.robot.joint_names
    for a, b in zip(from_path.robot.joints, from_text.robot.joints):
        np.testing.assert_array_equal(a.origin, b.origin)


@needs_urdf
def test_urdf_with_unknown_tip_link_is_refused_naming_it(ros):
    with pytest.raises(ParameterError, match='urdf_path'):
        KinematicsNode(context=ros.context, namespace=ros.namespace, parameter_overrides=[
            Parameter('urdf_path', value=str(UR5_URDF)),
            Parameter('base_link', value='base_link'),
            Parameter('tip_link', value='no_such_link'),
        ])


def test_bundled_descriptions_all_start(ros):
    """Every bundled description yields a node with the contract's publishers."""
    from manip_kinematics.model.description import bundled_descriptions

    for name in bundled_descriptions():
        node = ros.add(
            KinematicsNode(
                f'node_{name}',
                context=ros.context,
                namespace=ros.namespace,
                parameter_overrides=[Parameter('description', value=name)],
            )
        )
        assert node.robot.joint_names == load_description(name).joint_names
        assert [t.name for t in node.published_topics] == [
            t.name for t in output_topics(node.robot)
        ]


def test_non_finite_outputs_are_withheld_and_counted(ros, monkeypatch):
    node = ros.kinematics_node(description='angular_3dof')
    healthy_computer = node._live.computer
    real = healthy_computer.live

    def poisoned(*args, **kwargs):
        outputs = real(*args, **kwargs)
        outputs.reactions.effort[...] = np.inf
        return outputs

    monkeypatch.setattr(
        node._live, 'computer', dataclasses.replace(healthy_computer, live=poisoned)
    )
    collector = output_collector(ros, node.robot)
    pub = publisher(ros)
    assert ros.wait_for(lambda: pub.get_subscription_count() > 0 and collector.connected())
    messages, _ = ConstantAcceleration(*MOTIONS['angular_3dof']).messages(
        list(node.robot.joint_names), 100.0, SAMPLES
    )
    ros.feed(node, pub, messages)
    processed = node.stream_stats().processed
    assert processed > 0
    assert node.faults == {'internal_error': 0, 'non_finite_output': processed}
    # Positive control instead of a quiet wait: healthy outputs after the poisoned ones. Once the
    # last of them arrived, any withheld output published before would have arrived too.
    monkeypatch.setattr(node._live, 'computer', healthy_computer)
    poisoned_stamps = {stamp_ns(m.header.stamp) for m in messages}
    messages, last = ConstantAcceleration(*MOTIONS['angular_3dof']).messages(
        list(node.robot.joint_names), 100.0, SAMPLES
    )
    ros.feed(node, pub, messages)
    healthy = node.stream_stats().processed - processed
    assert healthy > 0
    assert ros.wait_for(lambda: all(len(v) >= healthy for v in collector.messages.values()))
    assert collector.has_stamp(contract.TWIST_STAMPED_TOPIC, last)
    assert collector.count() == healthy * len(collector.messages)
    stamped = collector.messages[contract.TWIST_STAMPED_TOPIC]
    assert not poisoned_stamps & {stamp_ns(m.header.stamp) for m in stamped}


def test_an_exception_in_the_computation_is_counted_and_the_node_goes_on(ros, monkeypatch):
    def broken(*args, **kwargs):
        raise RuntimeError('injected')

    node = ros.kinematics_node(description='angular_3dof')
    healthy_computer = node._live.computer
    monkeypatch.setattr(node._live, 'computer', dataclasses.replace(healthy_computer, live=broken))
    collector = output_collector(ros, node.robot)
    pub = publisher(ros)
    assert ros.wait_for(lambda: pub.get_subscription_count() > 0 and collector.connected())
    motion = ConstantAcceleration(*MOTIONS['angular_3dof'])
    messages, _ = motion.messages(list(node.robot.joint_names), 100.0, SAMPLES)
    ros.feed(node, pub, messages)
    failed = node.stream_stats().processed
    assert failed > 0 and node.faults['internal_error'] == failed
    monkeypatch.setattr(node._live, 'computer', healthy_computer)
    messages, last = motion.messages(list(node.robot.joint_names), 100.0, SAMPLES)
    ros.feed(node, pub, messages)
    assert ros.wait_for(lambda: collector.has_stamp(contract.TWIST_STAMPED_TOPIC, last))
