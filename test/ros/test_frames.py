"""
Frames that a TF tree has.

The frame_prefix on every frame_id (as robot_state_publisher prefixes its frames), and a gripper
frame that is the tip link's only when it is that frame.
"""

from __future__ import annotations

from pathlib import Path
import re
import xml.etree.ElementTree as ET

from conftest import ConstantAcceleration, run_node_process, wait_for_outputs
from manip_kinematics.errors import DescriptionError
from manip_kinematics.method.outputs import WrenchFrame
from manip_kinematics.model.description import load_description, load_description_text
from manip_kinematics.model.transforms import rpy_matrix, transform
from manip_kinematics.model.urdf import GRIPPER_SUFFIX, robot_from_urdf, robot_from_urdf_file
from manip_kinematics.ros.messages import MESSAGE_TYPES
from manip_kinematics.ros.params import ParameterError
from manip_kinematics.ros.robot_source import gripper_frame_hint
from manip_kinematics.wire.output_table import (
    BASE_AXES_SUFFIX,
    Frame,
    frame_rows,
    introduced_frames,
    Output,
    output_topics,
    REACTIONS,
    REACTIONS_TOPIC,
    STAMPED,
    TABLE,
    table_problems,
    TWIST_STAMPED_TOPIC,
    TWIST_STAMPED_TYPE,
    WRENCH_STAMPED_TYPE,
)
import numpy as np
import pytest
from sensor_msgs.msg import JointState

ROOT = Path(__file__).resolve().parents[2]
FEATURES = ROOT / 'test' / 'data' / 'urdf' / 'features.urdf'  # ... link3 -fixed 0.1 z-> tool
UR5E_URDF = ROOT / 'urdf' / 'ur5e.urdf'
BUNDLED = ('angular_3dof', 'spherical_3dof', 'cylindrical_3dof', 'cartesian_3dof', 'ur5e')
OFFSET = (0.0, 0.0, 0.1, 0.0, 0.0, 0.5)
#: m and rotation entries: the gripper frame hint prints each number with %g (6 digits).
HINT_TOLERANCE = 1e-5
pytestmark = pytest.mark.filterwarnings('ignore::manip_kinematics.model.urdf.UrdfWarning')


def links_of(path: Path) -> set[str]:
    return {link.attrib['name'] for link in ET.parse(path).getroot().findall('link')}


def features(**kw):
    kw.setdefault('off_chain_links', 'ignore')
    return robot_from_urdf_file(FEATURES, 'base', kw.pop('tip_link', 'tool'), **kw)


# --- frame_prefix -----------------------------------------------------------------------------


@pytest.mark.parametrize('name', BUNDLED)
@pytest.mark.parametrize('wrench_frame', list(WrenchFrame))
def test_frame_prefix_is_prepended_to_every_frame_id_without_a_separator(name, wrench_frame):
    robot = load_description(name)
    plain = output_topics(robot, wrench_frame)
    for prefix in ('arm1/', 'left_', 'x'):
        prefixed = output_topics(robot, wrench_frame, prefix)
        assert [t.name for t in prefixed] == [t.name for t in plain]
        for a, b in zip(plain, prefixed):
            assert b.frame_id == (None if a.frame_id is None else prefix + a.frame_id), b.name
    frames = {t.frame_id for t in plain if t.frame_id}
    assert frames >= {robot.base_frame, robot.gripper.name}
    if wrench_frame is WrenchFrame.LINK:
        assert frames >= set(robot.link_names)


@pytest.mark.parametrize(('serialized', 'compute_path'),
                         [(True, 'compiled'), (False, 'compiled'), (True, 'numpy')])
def test_node_publishes_prefixed_frame_ids_on_every_stamped_topic(ros, serialized, compute_path):
    prefix = 'arm1/'
    node = ros.kinematics_node(description='ur5e', frame_prefix=prefix,
                               publish_serialized=serialized, compute_path=compute_path)
    assert node.publishes_serialized is serialized and node.compute_path == compute_path
    robot = node.robot
    topics = [t for t in output_topics(robot, WrenchFrame.LINK) if t.frame_id is not None]
    collector = ros.collector([(t.name, MESSAGE_TYPES[t.type]) for t in topics])
    publisher = ros.node('driver').create_publisher(JointState, 'joint_states', 10)
    assert ros.wait_for(lambda: publisher.get_subscription_count() > 0 and collector.connected())
    messages, _ = ConstantAcceleration([0.1] * 6, [0.2] * 6, [0.3] * 6).messages(
        list(robot.joint_names), 500.0, 20
    )
    ros.feed(node, publisher, messages)
    assert wait_for_outputs(ros, node, collector)
    tf_frames = {
        prefix + link for link in links_of(UR5E_URDF)
    }  # what robot_state_publisher publishes, and the node (test_tf.py)
    tf_frames |= {f.name for f in introduced_frames(output_topics(robot, WrenchFrame.LINK, prefix),
                                                    robot, prefix)}
    for topic in topics:
        received = {m.header.frame_id for m in collector.messages[topic.name]}
        assert received == {prefix + topic.frame_id}, topic.name
        assert received <= tf_frames, topic.name


# --- the gripper frame's name -----------------------------------------------------------------


def test_gripper_frame_with_zero_offset_is_the_tip_link():
    assert features().gripper.name == 'tool'  # a link fixed below the last moving link
    assert features(tip_link='link3').gripper.name == 'link3'  # the last moving link itself
    assert features(gripper_frame='tool').gripper.name == 'tool'


def test_gripper_frame_with_an_offset_is_a_frame_of_its_own():
    robot = features(tip_offset=OFFSET)
    assert robot.gripper.name == 'tool' + GRIPPER_SUFFIX
    assert robot.gripper.name not in links_of(FEATURES)
    assert features(tip_offset=OFFSET, gripper_frame='tcp').gripper.name == 'tcp'
    assert features(tip_link='link3', tip_offset=OFFSET).gripper.name == 'link3' + GRIPPER_SUFFIX


@pytest.mark.parametrize('name', ['tool', 'link2', 'base', 'world', 'sensor', 'finger'])
def test_gripper_frame_with_an_offset_may_not_be_the_name_of_a_link(name):
    """Every link of the URDF, on the chain or not (robot_state_publisher publishes them all)."""
    with pytest.raises(DescriptionError, match=rf"gripper_frame: '{name}' is a link of the URDF"):
        features(tip_offset=OFFSET, gripper_frame=name)


def test_gripper_frame_with_zero_offset_may_not_be_another_link():
    with pytest.raises(DescriptionError, match=r"gripper_frame: 'link2' is a link of the URDF"):
        features(gripper_frame='link2')


def test_default_gripper_frame_name_that_a_link_has_is_refused():
    text = FEATURES.read_text().replace(
        '</robot>',
        '<link name="tool_gripper"/><joint name="tg" type="fixed">'
        '<parent link="base"/><child link="tool_gripper"/></joint></robot>',
    )
    with pytest.raises(
        DescriptionError,
        match=r"gripper_frame: 'tool_gripper' is a link of the URDF.*Set gripper_frame",
    ):
        robot_from_urdf(text, 'base', 'tool', tip_offset=OFFSET, off_chain_links='ignore')
    assert (
        robot_from_urdf(
            text, 'base', 'tool', tip_offset=OFFSET, off_chain_links='ignore', gripper_frame='tcp'
        ).gripper.name
        == 'tcp'
    )


def test_yaml_gripper_name_of_the_last_link_with_an_origin_is_refused():
    text = (
        (ROOT / 'config' / 'robots' / 'angular_3dof.yaml')
        .read_text()
        .replace('name: gripper', 'name: forearm')
    )
    with pytest.raises(
        DescriptionError, match=r"duplicate frame name 'forearm' \(also gripper\.name\)"
    ):
        load_description_text(text)
    zero = text.replace(
        'origin: {xyz: [0.0, 0.0, 0.3], rpy: [0.0, 0.0, 0.0]}', 'origin: {xyz: [0.0, 0.0, 0.0]}'
    )
    assert load_description_text(zero).gripper.name == 'forearm'  # the same frame: allowed


def test_gripper_frame_hint_gives_the_transform_from_the_tip_link():
    """
    The gripper frame hint in the log gives the transform from the tip link.

    The static_transform_publisher command in the log puts the gripper frame where the node
    has it: tip link frame (from the URDF) times the offset, in URDF roll-pitch-yaw.
    """
    offset = (0.01, -0.02, 0.1, 0.3, -0.2, 0.5)
    robot = features(tip_offset=offset)
    hint = gripper_frame_hint('p/', 'tool', robot.gripper.name, offset)
    values = {k: float(v) for k, v in re.findall(r'--(x|y|z|roll|pitch|yaw) (\S+)', hint)}
    assert re.search(r'--frame-id p/tool --child-frame-id p/tool_gripper$', hint)
    tip = transform(None, [0.0, 0.0, 0.1])  # tool in link3 (features.urdf)
    published = transform(
        rpy_matrix([values['roll'], values['pitch'], values['yaw']]),
        [values['x'], values['y'], values['z']],
    )
    np.testing.assert_allclose(tip @ published, robot.gripper.origin, rtol=0, atol=HINT_TOLERANCE)


def test_node_with_urdf_and_offset_publishes_its_own_gripper_frame(ros):
    node = ros.kinematics_node(
        urdf_path=str(UR5E_URDF),
        base_link='base',
        tip_link='tool0',
        tip_offset=list(OFFSET),
        frame_prefix='arm1/',
    )
    frames = {t.name: t.frame_id for t in node.published_topics}
    gripper = 'arm1/tool0' + GRIPPER_SUFFIX
    assert frames['gripper/twist_local_stamped'] == gripper
    assert frames['gripper/twist_stamped'] == gripper + BASE_AXES_SUFFIX  # at M, base axes
    assert frames['reactions/wrist_3_joint'] == 'arm1/wrist_3_link'
    tf_frames = {'arm1/' + link for link in links_of(UR5E_URDF)}
    assert {f for f in frames.values() if f} - tf_frames == {gripper, gripper + BASE_AXES_SUFFIX}
    # the node publishes both (test_tf.py): the gripper frame fixed in the tip link
    assert [(f.parent, f.child) for f in node.static_frames] == [
        ('tool0', 'tool0' + GRIPPER_SUFFIX)]


@pytest.mark.parametrize('wrench_frame', ['link', 'base'])
def test_node_with_urdf_and_no_offset_names_links_and_their_base_axes_twins(ros, wrench_frame):
    node = ros.kinematics_node(
        urdf_path=str(UR5E_URDF),
        base_link='base',
        tip_link='tool0',
        wrench_frame=wrench_frame,
        frame_prefix='arm1/',
    )
    frames = {t.frame_id for t in node.published_topics if t.frame_id}
    links = {'arm1/' + link for link in links_of(UR5E_URDF)}
    twins = {link + BASE_AXES_SUFFIX for link in links}  # at a link's origin, base axes
    assert frames <= links | twins
    assert 'arm1/tool0' in frames and 'arm1/base' in frames
    assert ('arm1/wrist_3_link' + BASE_AXES_SUFFIX in frames) is (wrench_frame == 'base')
    assert node.static_frames == []  # no frame of its own to publish


def test_node_refuses_a_gripper_frame_that_is_a_link_when_offset(ros):
    with pytest.raises(
        ParameterError, match=r"gripper_frame: 'wrist_3_link' is a link of the URDF"
    ):
        ros.kinematics_node(
            urdf_path=str(UR5E_URDF),
            base_link='base',
            tip_link='tool0',
            tip_offset=list(OFFSET),
            gripper_frame='wrist_3_link',
        )


def test_executable_exits_2_on_a_gripper_frame_collision():
    code, output = run_node_process(
        '-p', f'urdf_path:={UR5E_URDF}', '-p', 'base_link:=base', '-p', 'tip_link:=tool0', '-p',
        'tip_offset:=[0.0, 0.0, 0.1, 0.0, 0.0, 0.0]', '-p', 'gripper_frame:=tool0')
    assert code == 2, output
    assert "gripper_frame: 'tool0' is a link of the URDF" in output and 'Traceback' not in output


# --- docs/frames.md -----------------------------------------------------------------------------


def test_the_frame_table_of_the_docs_is_the_output_tables():
    lines = (ROOT / 'docs' / 'frames.md').read_text().splitlines()
    start = lines.index('| --- | --- | --- | --- | --- |')
    documented = []
    for line in lines[start + 1:]:
        if not line.startswith('|'):
            break
        cells = [c.strip().strip('`') for c in line.strip('|').split('|')]
        documented.append(tuple('' if c == 'any' else c for c in cells))
    assert documented == [tuple(row) for row in frame_rows()]


@pytest.mark.parametrize(('row', 'why'), [
    (Output(TWIST_STAMPED_TOPIC, TWIST_STAMPED_TYPE, Frame.BASE, ('velocity', 'omega'),
            (STAMPED,)), 'velocity is at M in base axes; frame base is not'),
    (Output(TWIST_STAMPED_TOPIC, TWIST_STAMPED_TYPE, Frame.GRIPPER, ('velocity', 'omega'),
            (STAMPED,)), 'velocity is at M in base axes; frame gripper is not'),
    (Output(REACTIONS_TOPIC, WRENCH_STAMPED_TYPE, Frame.LINK, ('force', 'moment'),
            (REACTIONS,)), 'force is at O_i in base axes; frame link is not'),
    (Output(REACTIONS_TOPIC, WRENCH_STAMPED_TYPE, Frame.LINK_BASE_AXES,
            ('force_local', 'moment_local'), (REACTIONS,)), 'force_local is at O_i in link axes'),
])
def test_a_row_whose_frame_is_not_where_its_numbers_act_is_refused(row, why):
    others = tuple(r for r in TABLE if r.topic != row.topic)
    assert table_problems(others) == []
    assert any(why in problem for problem in table_problems((*others, row)))
