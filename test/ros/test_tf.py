"""
The frames the node publishes on TF, held to the URDF through Pinocchio's own URDF parser.

tf2_msgs has no wheel: the module builds it from its interface definition into a temporary
folder (``support.tf2_msgs_build``, about 10 s) and puts it on ``sys.path`` for these tests only.
The TF tree a test resolves is the one RViz would see: robot_state_publisher's part (every URDF
link's placement at ``q``, computed here by Pinocchio from the URDF file) and what the node
published on ``/tf`` and ``/tf_static``. Every stamped output's frame then has, in the base
frame, the origin of the point its numbers refer to and the axes they are in, and its numbers
rotated into base axes are Pinocchio's.
"""

from __future__ import annotations

import contextlib
import io
from pathlib import Path
import sys
from typing import Any

from conftest import ConstantAcceleration, joint_state, stamp_ns, vector, wait_for_outputs
from manip_kinematics.ros.messages import MESSAGE_TYPES
from manip_kinematics.ros.tf import (
    link_rotations,
    PUBLISH_PERIOD_NS,
    quaternion_xyzw,
    TF_QOS,
    TF_STATIC_QOS,
)
from manip_kinematics.wire import output_table as contract
from manip_kinematics.wire.output_table import BASE_AXES_SUFFIX
import numpy as np
import pinocchio as pin
import pytest
from rcl_interfaces.msg import Log
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from rclpy.serialization import serialize_message
from sensor_msgs.msg import JointState
from support.random_chains import random_chain
from support.reference_pinocchio import build
from support.tf2_msgs_build import build_tf2_msgs, BuildError

pytestmark = pytest.mark.ros

ROOT = Path(__file__).resolve().parents[2]
UR5E_URDF = ROOT / 'urdf' / 'ur5e.urdf'
PREFIX = 'arm1/'
OFFSET = (0.01, -0.02, 0.1, 0.3, -0.2, 0.5)  # tip_offset: x y z roll pitch yaw
JOINTS = ('shoulder_pan_joint', 'shoulder_lift_joint', 'elbow_joint', 'wrist_1_joint',
          'wrist_2_joint', 'wrist_3_joint')
MOTION = ([0.3, -1.2, 1.4, -0.8, 1.1, 0.2], [0.2, -0.1, 0.15, 0.1, -0.2, 0.3],
          [0.5, -0.4, 0.3, 0.6, -0.5, 0.4])
POSE_TOLERANCE = 1e-9  # m and rotation-matrix entries (float64 transforms, quaternions)
VELOCITY_TOLERANCE = 1e-7  # m/s: the estimated velocity of a constant acceleration, as node tests
SAMPLES = 40
INPUT_RATE_HZ = 250.0  # 40 inputs in 156 ms: TF at the first, 50 ms, 100 ms and 150 ms
#: /rosout's QoS in rcl (rcl/logging_rosout.c): reliable, transient local, depth 1000.
ROSOUT_QOS = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE,
                        durability=DurabilityPolicy.TRANSIENT_LOCAL)


@pytest.fixture(scope='module')
def tf2_msgs(tmp_path_factory) -> Any:
    """Build tf2_msgs, import it for this module's tests, and forget it after them."""
    folder = tmp_path_factory.mktemp('tf2_msgs')
    try:
        with contextlib.redirect_stdout(io.StringIO()), contextlib.redirect_stderr(io.StringIO()):
            path = build_tf2_msgs(folder)
    except BuildError as error:
        pytest.fail(f'tf2_msgs could not be built: {error}')
    sys.path.insert(0, str(path))
    try:
        from tf2_msgs.msg import TFMessage

        yield TFMessage
    finally:
        sys.path.remove(str(path))
        for name in [m for m in sys.modules if m == 'tf2_msgs' or m.startswith('tf2_msgs.')]:
            del sys.modules[name]


def rotation_of(q: Any) -> np.ndarray:
    return pin.Quaternion(q.w, q.x, q.y, q.z).toRotationMatrix()


def pose_of(transform: Any) -> pin.SE3:
    t = transform.transform
    return pin.SE3(rotation_of(t.rotation), np.array(vector(t.translation)))


class Tree:
    """A TF tree: robot_state_publisher's links (Pinocchio at ``q``) and the node's frames."""

    def __init__(self, q: np.ndarray, transforms: list[Any]) -> None:
        model = pin.buildModelFromUrdf(str(UR5E_URDF))
        data = model.createData()
        pin.framesForwardKinematics(model, data, q)
        self.model, self.data = model, data
        base = data.oMf[model.getFrameId('base')]
        self.poses = {PREFIX + f.name: base.actInv(data.oMf[i])
                      for i, f in enumerate(model.frames) if f.type == pin.FrameType.BODY}
        self.parents = {t.child_frame_id: (t.header.frame_id, pose_of(t)) for t in transforms}

    def pose(self, frame: str) -> pin.SE3:
        """Return ``frame``'s pose in the base frame."""
        if frame in self.poses:
            return self.poses[frame]
        assert frame in self.parents, f'{frame} is on no TF'
        parent, pose = self.parents[frame]
        return self.pose(parent) * pose

    def joint_origin(self, joint: str) -> pin.SE3:
        """Return O_i: joint ``joint``'s frame in the base frame."""
        base = self.data.oMf[self.model.getFrameId('base')]
        return base.actInv(self.data.oMi[self.model.getJointId(joint)])


def tip_offset() -> pin.SE3:
    return pin.SE3(pin.rpy.rpyToMatrix(*OFFSET[3:]), np.array(OFFSET[:3]))


def run(ros, tf_message, wrench_frame: str) -> tuple[Any, dict[str, Any], list[Any], Any]:
    """Run the node on the UR5e URDF with OFFSET; return it, the outputs, the TF and the motion."""
    node = ros.kinematics_node(urdf_path=str(UR5E_URDF), base_link='base', tip_link='tool0',
                               tip_offset=list(OFFSET), frame_prefix=PREFIX,
                               wrench_frame=wrench_frame)
    assert node.frame_publisher is not None
    stamped = [t for t in node.published_topics if t.frame_id is not None]
    collector = ros.collector([(t.name, MESSAGE_TYPES[t.type]) for t in stamped])
    listener = ros.node('tf_listener')
    dynamic: list[Any] = []
    static: list[Any] = []
    listener.create_subscription(tf_message, '/tf', dynamic.append,
                                 QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE))
    listener.create_subscription(tf_message, '/tf_static', static.append, TF_STATIC_QOS)
    publisher = ros.node('driver').create_publisher(JointState, 'joint_states', 10)
    assert ros.wait_for(lambda: publisher.get_subscription_count() >= 1 and collector.connected())
    motion = ConstantAcceleration(*MOTION)
    messages, last = motion.messages(list(JOINTS), INPUT_RATE_HZ, SAMPLES)
    ros.feed(node, publisher, messages)
    assert wait_for_outputs(ros, node, collector)
    assert ros.wait_for(lambda: bool(static) and len(dynamic) == node.frame_publisher.published)
    # at robot_state_publisher's rate (20 Hz) by stamps: the first input's, then 50 ms later...
    stamps = sorted({stamp_ns(t.header.stamp) for m in dynamic for t in m.transforms})
    assert stamps[0] == stamp_ns(messages[0].header.stamp) and len(stamps) == 1 + (
        last - stamps[0]) // PUBLISH_PERIOD_NS
    at = stamps[-1]
    transforms = [t for m in static for t in m.transforms] + [
        t for m in dynamic for t in m.transforms if stamp_ns(t.header.stamp) == at]
    outputs = {name: next(m for m in messages_ if stamp_ns(m.header.stamp) == at)
               for name, messages_ in collector.messages.items()}
    return node, outputs, transforms, motion.at(at)


def test_quaternions_are_pinocchios_up_to_sign():
    rng = np.random.default_rng(7)
    rotations = [pin.exp3(rng.normal(size=3) * s) for s in (0.1, 1.0, 3.0) for _ in range(50)]
    rotations += [np.eye(3), np.diag([1.0, -1.0, -1.0]), np.diag([-1.0, 1.0, -1.0]),
                  np.diag([-1.0, -1.0, 1.0])]  # w = 0: x, y or z the largest
    for rotation in rotations:
        got = np.array(quaternion_xyzw(rotation))
        want = pin.Quaternion(rotation).coeffs()  # x, y, z, w
        assert got[3] >= 0.0
        assert min(np.abs(got - want).max(), np.abs(got + want).max()) < POSE_TOLERANCE


@pytest.mark.parametrize('wrench_frame', ['link', 'base'])
def test_every_stamped_output_frame_is_on_tf_at_its_point_in_its_axes(
        ros, tf2_msgs, wrench_frame):
    node, outputs, transforms, (q, qd, qdd) = run(ros, tf2_msgs, wrench_frame)
    tree = Tree(q, transforms)
    gripper = tree.pose(PREFIX + 'tool0') * tip_offset()  # M and the gripper axes, from the URDF
    base_axes = np.eye(3)
    for topic in node.published_topics:
        if topic.frame_id is None:
            continue
        frame = tree.pose(outputs[topic.name].header.frame_id)
        if topic.name in (contract.TWIST_STAMPED_TOPIC, contract.ACCEL_STAMPED_TOPIC):
            want = pin.SE3(base_axes, gripper.translation)  # at M, base axes
        elif topic.name.endswith('_local_stamped'):
            want = gripper
        elif topic.name.startswith(contract.REACTIONS_PREFIX):
            origin = tree.joint_origin(JOINTS[topic.joint])  # O_i and link i's axes
            want = origin if wrench_frame == 'link' else pin.SE3(base_axes, origin.translation)
        else:  # joint_efforts: the base frame
            want = pin.SE3.Identity()
        np.testing.assert_allclose(frame.translation, want.translation, rtol=0,
                                   atol=POSE_TOLERANCE,
                                   err_msg=topic.name)
        np.testing.assert_allclose(frame.rotation, want.rotation, rtol=0, atol=POSE_TOLERANCE,
                                   err_msg=topic.name)


def test_the_gripper_velocity_in_either_frame_is_pinocchios_once_rotated_to_base_axes(
        ros, tf2_msgs):
    node, outputs, transforms, (q, qd, qdd) = run(ros, tf2_msgs, 'link')
    tree = Tree(q, transforms)
    model, data = tree.model, tree.data
    tool0 = model.getFrameId('tool0')
    frame = model.frames[tool0]
    parent = frame.parentJoint if hasattr(frame, 'parentJoint') else frame.parent  # pin 2.7
    model.addFrame(pin.Frame('M', parent, tool0,
                             model.frames[tool0].placement * tip_offset(), pin.FrameType.OP_FRAME))
    data = model.createData()
    pin.forwardKinematics(model, data, q, qd)
    pin.updateFramePlacements(model, data)
    v_m = pin.getFrameVelocity(model, data, model.getFrameId('M'),
                               pin.ReferenceFrame.LOCAL_WORLD_ALIGNED)
    base = data.oMf[model.getFrameId('base')].rotation
    for name in (contract.TWIST_STAMPED_TOPIC, contract.TWIST_LOCAL_STAMPED_TOPIC):
        message = outputs[name]
        axes = tree.pose(message.header.frame_id).rotation  # the frame's axes in base axes
        np.testing.assert_allclose(axes @ vector(message.twist.linear), base.T @ v_m.linear,
                                   rtol=0, atol=VELOCITY_TOLERANCE, err_msg=name)
        np.testing.assert_allclose(axes @ vector(message.twist.angular), base.T @ v_m.angular,
                                   rtol=0, atol=VELOCITY_TOLERANCE, err_msg=name)


def test_the_gripper_frame_with_a_tip_offset_is_static_in_the_tip_link(ros, tf2_msgs):
    _, outputs, transforms, _ = run(ros, tf2_msgs, 'link')
    static = {t.child_frame_id: t for t in transforms if t.header.frame_id == PREFIX + 'tool0'}
    assert set(static) == {PREFIX + 'tool0_gripper'}
    pose = pose_of(static[PREFIX + 'tool0_gripper'])
    np.testing.assert_allclose(pose.homogeneous, tip_offset().homogeneous, rtol=0,
                               atol=POSE_TOLERANCE)
    names = {t.child_frame_id for t in transforms}
    assert PREFIX + 'tool0_gripper' + BASE_AXES_SUFFIX in names


def test_a_yaml_description_without_base_axes_frames_publishes_no_tf(ros, tf2_msgs):
    node = ros.kinematics_node(description='ur5e', publish_stamped=False)
    assert node.frame_publisher is None  # every frame it names is a link of the bundled URDF


def test_without_tf2_msgs_the_node_starts_and_says_which_frames_are_missing(ros, monkeypatch):
    monkeypatch.setitem(sys.modules, 'tf2_msgs', None)  # import fails, as on a machine without it
    monkeypatch.setitem(sys.modules, 'tf2_msgs.msg', None)
    logs: list[Log] = []
    ros.node('rosout_listener').create_subscription(Log, '/rosout', logs.append, ROSOUT_QOS)
    node = ros.kinematics_node(urdf_path=str(UR5E_URDF), base_link='base', tip_link='tool0',
                               tip_offset=list(OFFSET))
    assert node.frame_publisher is None and node.robot is not None
    assert len(node.published_topics) > 0
    logger = node.get_logger().name
    missing = ('tf2_msgs is not installed: the frames tool0_gripper_base_axes, tool0_gripper '
               'are not published on TF')
    assert ros.wait_for(lambda: any(log.name == logger and missing in log.msg for log in logs))
    assert ros.wait_for(lambda: any(  # the command that publishes the gripper frame instead
        log.name == logger and 'static_transform_publisher' in log.msg for log in logs))


def test_joint_states_in_parts_are_merged_before_the_frames_are_published(ros, tf2_msgs):
    node = ros.kinematics_node(urdf_path=str(UR5E_URDF), base_link='base', tip_link='tool0',
                               frame_prefix=PREFIX)
    dynamic: list[Any] = []
    ros.node('tf_listener').create_subscription(
        tf2_msgs, '/tf', dynamic.append,
        QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE))
    publisher = ros.node('driver').create_publisher(JointState, 'joint_states', 10)
    assert ros.wait_for(lambda: publisher.get_subscription_count() >= 1)
    q = np.array(MOTION[0])
    start = 1_797_000_000 * 10**9
    parts = []
    for k, stamp in enumerate((start, start + PUBLISH_PERIOD_NS)):  # two publishes
        for joints in (slice(0, 3), slice(3, 6)):  # each input: three of the six joints
            message = JointState(name=list(JOINTS[joints]), position=list(q[joints] + 0.1 * k))
            message.header.stamp.sec, message.header.stamp.nanosec = divmod(stamp, 10**9)
            parts.append(message)
    for message in parts:
        publisher.publish(message)
    assert ros.wait_for(lambda: len(dynamic) == 2 and node.frame_publisher.published == 2)
    # the second is published at the first part of the second pair: its three joints new, the
    # other three still the first pair's
    merged = np.concatenate([q[:3] + 0.1, q[3:]])
    tree = Tree(merged, list(dynamic[-1].transforms))
    gripper_at_m = tree.pose(PREFIX + 'tool0_base_axes')
    np.testing.assert_allclose(gripper_at_m.rotation, np.eye(3), rtol=0, atol=POSE_TOLERANCE)
    np.testing.assert_allclose(gripper_at_m.translation, tree.pose(PREFIX + 'tool0').translation,
                               rtol=0, atol=POSE_TOLERANCE)


#: A pose of the ur5e away from every singularity and zero (rad).
KNOWN_POSE = (0.4, -1.1, 1.3, -0.7, 1.2, -0.3)
STAMP_NS = 1_797_000_000 * 10**9


def pinocchio_rotations(robot: Any, q: Any) -> tuple[np.ndarray, np.ndarray]:
    """Return Pinocchio's ``R_i`` of every joint frame and ``R_M``, by framesForwardKinematics."""
    arm = build(robot)
    pin.framesForwardKinematics(arm.model, arm.data, np.asarray(q, dtype=float))
    links = np.array([arm.data.oMi[i + 1].rotation for i in range(robot.dof)])
    return links, arm.data.oMf[arm.gripper_frame].rotation


@pytest.mark.parametrize('seed', range(5))
def test_the_frames_rotations_are_pinocchios_for_random_chains(seed):
    robot = random_chain(seed)  # revolute and prismatic joints, random placements and axes
    q = np.random.default_rng(seed).uniform(-2.0, 2.0, robot.dof)
    links, gripper = link_rotations(robot, q)
    want_links, want_gripper = pinocchio_rotations(robot, q)
    np.testing.assert_allclose(links, want_links, rtol=0, atol=POSE_TOLERANCE)
    np.testing.assert_allclose(gripper, want_gripper, rtol=0, atol=POSE_TOLERANCE)


def tf_node(ros: Any, tf_message: Any) -> tuple[Any, list[Any], Any]:
    """Return a ur5e node with every base-axes frame, what /tf receives, and a driver."""
    node = ros.kinematics_node(description='ur5e', wrench_frame='base')
    assert node.frame_publisher is not None
    dynamic: list[Any] = []
    ros.node('tf_listener').create_subscription(tf_message, '/tf', dynamic.append, TF_QOS)
    publisher = ros.node('driver').create_publisher(JointState, 'joint_states', 10)
    assert ros.wait_for(lambda: publisher.get_subscription_count() >= 1)
    return node, dynamic, publisher


def test_the_frames_published_at_a_known_pose_are_pinocchios(ros, tf2_msgs):
    node, dynamic, publisher = tf_node(ros, tf2_msgs)
    robot = node.robot
    publisher.publish(joint_state(list(robot.joint_names), STAMP_NS, list(KNOWN_POSE)))
    assert ros.wait_for(lambda: len(dynamic) == 1)
    links, gripper = pinocchio_rotations(robot, KNOWN_POSE)
    # R^T in the frame whose origin it shares: the gripper's, and each joint's link's
    want = {robot.gripper.name: gripper.T}
    want |= {joint.link.name: links[i].T for i, joint in enumerate(robot.joints)}
    transforms = dynamic[0].transforms
    assert sorted(t.header.frame_id for t in transforms) == sorted(want)
    for t in transforms:
        assert t.child_frame_id == t.header.frame_id + BASE_AXES_SUFFIX
        assert stamp_ns(t.header.stamp) == STAMP_NS
        np.testing.assert_allclose(vector(t.transform.translation), np.zeros(3),
                                   rtol=0, atol=POSE_TOLERANCE)
        np.testing.assert_allclose(rotation_of(t.transform.rotation), want[t.header.frame_id],
                                   rtol=0, atol=POSE_TOLERANCE, err_msg=t.header.frame_id)


def test_the_node_reads_joint_states_once_with_its_frames_on_tf(ros, tf2_msgs):
    node, _, _ = tf_node(ros, tf2_msgs)
    topic = node.resolve_topic_name('joint_states')
    assert [s.topic_name for s in node.subscriptions].count(topic) == 1
    assert [p.topic_name for p in node.publishers].count('/tf') == 1


@pytest.mark.parametrize('bad, reason', [
    ({'position': [0.1, float('nan'), 0.3, 0.4, 0.5, 0.6]}, 'non_finite'),
    ({'position': [0.1, 0.2, 0.3]}, 'length_mismatch'),
    ({'position': [1e5] * 6}, 'absurd_magnitude'),
    ({'velocity': [float('inf')] * 6}, 'non_finite'),
])
def test_an_input_the_node_declines_publishes_no_frame(ros, tf2_msgs, bad, reason):
    node, dynamic, publisher = tf_node(ros, tf2_msgs)
    names = list(node.robot.joint_names)
    good = [joint_state(names, STAMP_NS + k * 3 * PUBLISH_PERIOD_NS, list(KNOWN_POSE))
            for k in range(2)]
    declined = joint_state(names, STAMP_NS + PUBLISH_PERIOD_NS, list(KNOWN_POSE))
    for field, values in bad.items():
        setattr(declined, field, values)
    ros.feed(node, publisher, [good[0], declined, good[1]])
    assert node.stream_stats().rejected[reason] == 1
    assert ros.wait_for(lambda: len(dynamic) == 2)  # the good ones', none at the declined stamp
    assert [stamp_ns(m.transforms[0].header.stamp) for m in dynamic] == [
        stamp_ns(m.header.stamp) for m in good]
    assert node.frame_publisher.published == 2


def test_undecodable_bytes_publish_no_frame(ros, tf2_msgs):
    node, dynamic, _ = tf_node(ros, tf2_msgs)
    names = list(node.robot.joint_names)
    raw = ros.node('raw_driver').create_publisher(JointState, 'joint_states', 10)
    assert ros.wait_for(lambda: raw.get_subscription_count() >= 1)
    good = [serialize_message(joint_state(names, STAMP_NS + k * 3 * PUBLISH_PERIOD_NS,
                                          list(KNOWN_POSE))) for k in range(2)]
    ros.feed(node, raw, [good[0], good[1][:40], good[1]])  # cut short: not a JointState
    assert node.stream_stats().rejected['undecodable'] == 1
    assert ros.wait_for(lambda: len(dynamic) == 2)
    assert node.frame_publisher.published == 2
