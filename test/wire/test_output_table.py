"""
The output table: its rows, what derives from it, and the worked example of docs/outputs.md.

What derives from it is held to the contract as documented; the worked example (one row added
to a copy of the table) flows through the live fill, the serialized bytes, the selection, the
parameters and a bag.
"""

from __future__ import annotations

from dataclasses import replace
import itertools

from manip_kinematics.method.outputs import compute_outputs, WrenchFrame
from manip_kinematics.model.description import load_description
from manip_kinematics.wire import output_table as table
from manip_kinematics.wire.output_table import (
    BOOL_TYPE,
    contact_topics,
    external_topics,
    Frame,
    Gate,
    gates,
    JOINT,
    Output,
    output_topics,
    selected_topics,
    TABLE,
    table_problems,
    WRENCH_STAMPED_TYPE,
)
import numpy as np
import pytest
from support.rosbags_serializer import rosbags_bytes

FLAGS = ('publish_unstamped', 'publish_local', 'publish_stamped', 'publish_reactions',
         'publish_efforts')


def test_every_row_of_the_table_is_consistent() -> None:
    assert table_problems(TABLE) == []


@pytest.mark.parametrize(('row', 'problem'), [
    (Output('a', 'geometry_msgs/msg/Twist', Frame.BASE, ('velocity', 'omega'), (table.STAMPED,)),
     'a: frame base for a type without a header'),
    (Output('b', WRENCH_STAMPED_TYPE, Frame.LINK, ('velocity', 'omega'), (table.STAMPED,)),
     'b: frame link needs a per-joint topic (<joint>)'),
    (Output('c', WRENCH_STAMPED_TYPE, Frame.GRIPPER_BASE_AXES, ('velocity',), (table.STAMPED,)),
     'c: 1 values for the 2 fields wrench.force, wrench.torque'),
    (Output('d', WRENCH_STAMPED_TYPE, Frame.GRIPPER_BASE_AXES, ('velocity', 'speed'),
            (table.STAMPED,)),
     "d: 'speed' is not a value of SOURCES"),
    (Output('e', WRENCH_STAMPED_TYPE, Frame.GRIPPER_BASE_AXES, ('force', 'omega'),
            (table.STAMPED,)),
     'e: force (joint_vectors) cannot fill wrench.force'),
    (Output('f', 'sensor_msgs/msg/JointState', Frame.BASE, ('q', 'qd', 'velocity'),
            (table.EFFORTS,)), 'f: velocity (vector) cannot fill effort'),
    (Output('g', 'geometry_msgs/msg/Pose', Frame.NONE, ('q',), (table.EFFORTS,)),
     'g: no MessageShape for geometry_msgs/msg/Pose in MESSAGES'),
    (Output('h', WRENCH_STAMPED_TYPE, Frame.GRIPPER_BASE_AXES, ('velocity', 'omega'), ()),
     'h: no gate'),
    (Output(table.TWIST_TOPIC, 'geometry_msgs/msg/Twist', Frame.NONE, ('velocity', 'omega'),
            (table.UNSTAMPED,)), 'gripper/twist: a second row of the same topic'),
    (Output('i', BOOL_TYPE, Frame.NONE, ('q',), (table.CONTACT,), estimate=True),
     'i: q (joints) cannot fill data'),
    (Output('j', BOOL_TYPE, Frame.NONE, ('contact_joints',), (table.CONTACT,), estimate=True),
     'j: contact_joints (joint_flags) cannot fill data'),
    (Output('k', WRENCH_STAMPED_TYPE, Frame.GRIPPER_BASE_AXES, ('contact', 'omega'),
            (table.STAMPED,)),
     'k: contact (flag) cannot fill wrench.force'),
    (Output('l', BOOL_TYPE, Frame.NONE, ('contact',), (table.CONTACT,), contact=True),
     'l: a contact row must be an estimate row'),
])
def test_a_bad_row_is_named_with_what_is_wrong(row, problem) -> None:
    assert table_problems((*TABLE, row)) == [problem]


def test_the_topics_are_the_documented_contract() -> None:
    """Match README's topic table, written out here by hand: names, types and frames."""
    robot = load_description('ur5e')
    links = [j.link.name for j in robot.joints]
    twist, accel = 'geometry_msgs/msg/Twist', 'geometry_msgs/msg/Accel'
    expected = [
        ('gripper/twist', twist, None), ('gripper/accel', accel, None),
        ('gripper/twist_local', twist, None), ('gripper/accel_local', accel, None),
        ('gripper/twist_stamped', twist + 'Stamped', 'p/tool0_base_axes'),
        ('gripper/accel_stamped', accel + 'Stamped', 'p/tool0_base_axes'),
        ('gripper/twist_local_stamped', twist + 'Stamped', 'p/tool0'),
        ('gripper/accel_local_stamped', accel + 'Stamped', 'p/tool0'),
        *((f'reactions/{j}', WRENCH_STAMPED_TYPE, f'p/{link}')
          for j, link in zip(robot.joint_names, links)),
        ('joint_efforts', 'sensor_msgs/msg/JointState', 'p/base'),
    ]
    got = [(t.name, t.type, t.frame_id) for t in output_topics(robot, WrenchFrame.LINK, 'p/')]
    assert got == expected
    in_base = [t.frame_id for t in output_topics(robot, WrenchFrame.BASE, 'p/')
               if t.name.startswith('reactions/')]
    assert in_base == [f'p/{link}_base_axes' for link in links]
    assert [(t.name, t.type, t.frame_id) for t in external_topics(robot, 'p/')] == [
        ('gripper/external_wrench', WRENCH_STAMPED_TYPE, 'p/tool0'),
        ('joint_efforts_residual', 'sensor_msgs/msg/JointState', 'p/base'),
        ('joint_efforts_drive', 'sensor_msgs/msg/JointState', 'p/base')]
    assert [(t.name, t.type, t.frame_id) for t in contact_topics(robot, 'p/')] == [
        ('joint_external_torques', 'sensor_msgs/msg/JointState', 'p/base'),
        ('gripper/contact', 'std_msgs/msg/Bool', None),
        *((f'contact/{j}', 'std_msgs/msg/Bool', None) for j in robot.joint_names)]


def test_the_selection_follows_the_documented_flags() -> None:
    """
    Every combination of the five flags keeps the topics the documentation says.

    publish_unstamped gates Twist/Accel, publish_stamped their stamped twins, publish_local (with
    those) the gripper-axes forms, publish_reactions reactions/*, publish_efforts joint_efforts.
    """
    robot = load_description('angular_3dof')
    topics = output_topics(robot)
    for values in itertools.product((False, True), repeat=len(FLAGS)):
        flags = dict(zip(FLAGS, values))

        def wanted(name: str, stamped: bool) -> bool:
            if name.startswith('reactions/'):
                return flags['publish_reactions']
            if name == 'joint_efforts':
                return flags['publish_efforts']
            on = flags['publish_stamped'] if stamped else flags['publish_unstamped']
            return on and ('_local' not in name or flags['publish_local'])

        expected = [t.name for t in topics if wanted(t.name, t.frame_id is not None)]
        assert [t.name for t in selected_topics(topics, flags)] == expected, flags


def test_the_gates_are_the_publish_parameters_in_order() -> None:
    assert [g.name for g in gates()] == list(FLAGS)
    assert [g.name for g in gates(estimate=True)] == [
        'publish_external_wrench', 'publish_effort_residual', 'publish_drive_efforts',
        'publish_external_torques', 'publish_contact', 'publish_contact_joints']
    assert all(g.default is True for g in gates() + gates(estimate=True))


def test_two_gates_of_one_name_must_be_the_same_gate() -> None:
    other = replace(table.EFFORTS, default=False)
    row = Output('x', WRENCH_STAMPED_TYPE, Frame.BASE, ('velocity', 'omega'), (other,))
    with pytest.raises(ValueError, match='gate publish_efforts: two different definitions'):
        gates((*TABLE, row))


def test_gripper_fields_pair_each_gripper_topic_with_its_motion_fields() -> None:
    assert table.GRIPPER_FIELDS['gripper/accel_local_stamped'] == ('acceleration_local',
                                                                   'epsilon_local')
    assert table.GRIPPER_FIELDS['gripper/twist'] == ('velocity', 'omega')
    assert len(table.GRIPPER_FIELDS) == 8


# --- the worked example of docs/outputs.md ------------------------------------------------------

REACTIONS_BASE = Gate('publish_reactions_base', False,
                      'Publish reactions_base/<joint>: the reactions in base axes, whatever '
                      'wrench_frame says.')
NEW_ROW = Output('reactions_base/' + JOINT, WRENCH_STAMPED_TYPE, Frame.LINK_BASE_AXES,
                 ('force', 'moment'), (REACTIONS_BASE,))
EXTENDED = (*TABLE, NEW_ROW)  # the table with one row added, nothing else


def test_a_row_added_to_the_table_is_a_topic_selected_by_its_own_parameter() -> None:
    from manip_kinematics.ros.params import gate_specs, ParameterSpec

    robot = load_description('ur5e')
    topics = output_topics(robot, WrenchFrame.LINK, 'p/', table=EXTENDED)
    added = [t for t in topics if t.row is NEW_ROW]
    assert [(t.name, t.frame_id) for t in added] == [
        (f'reactions_base/{j}', f'p/{joint.link.name}_base_axes')
        for j, joint in zip(robot.joint_names, robot.joints)]
    flags = {**dict.fromkeys(FLAGS, True), 'publish_reactions_base': False}
    assert selected_topics(topics, flags) == output_topics(robot, WrenchFrame.LINK, 'p/')
    assert selected_topics(topics, {**flags, 'publish_reactions_base': True}) == topics
    specs = gate_specs(EXTENDED)
    assert specs[-1] == ParameterSpec('publish_reactions_base', False, REACTIONS_BASE.description)
    assert specs[:-1] == gate_specs()
    descriptor = specs[-1].descriptor()
    assert descriptor.read_only and descriptor.description == REACTIONS_BASE.description


def _vector(v) -> list[float]:
    return [v.x, v.y, v.z]


@pytest.mark.parametrize('serialized', [False, True], ids=['objects', 'serialized'])
def test_a_row_added_to_the_table_is_filled_live(serialized) -> None:
    """
    Both live forms fill the new topics with the base-axes reactions.

    reactions/<joint> keeps the link axes (wrench_frame link); the bytes read back as rclpy's
    messages and equal rosbags' serialization of them.
    """
    pytest.importorskip('rclpy')
    from rclpy.serialization import deserialize_message, serialize_message

    from manip_kinematics.ros.messages import (
        MESSAGE_TYPES,
        OutputMessages,
        SerializedOutputMessages,
        stamp_message,
    )

    robot = load_description('ur5e')
    topics = output_topics(robot, WrenchFrame.LINK, table=EXTENDED)
    rows = [r for r in EXTENDED if not r.estimate]
    kind = SerializedOutputMessages if serialized else OutputMessages
    messages = kind(robot.joint_names, topics, WrenchFrame.LINK, rows=rows)
    rng = np.random.default_rng(8)
    q, qd, qdd = rng.normal(size=(3, robot.dof))
    outputs = compute_outputs(robot, q, qd, qdd)
    assert messages.fill_finite(outputs, stamp_message(1_797_000_000_000_000_042), q, qd)
    got = dict(zip((t.name for t in topics), messages.payloads(), strict=True))
    for j, name in enumerate(robot.joint_names):
        new, old = got[f'reactions_base/{name}'], got[f'reactions/{name}']
        if serialized:
            new_bytes = new
            new = deserialize_message(new, MESSAGE_TYPES[WRENCH_STAMPED_TYPE])
            old = deserialize_message(old, MESSAGE_TYPES[WRENCH_STAMPED_TYPE])
            assert new_bytes == rosbags_bytes(new, WRENCH_STAMPED_TYPE)
        else:
            assert bytes(serialize_message(new))  # an ordinary message
        np.testing.assert_array_equal(_vector(new.wrench.force), outputs.reactions.force[0, j])
        np.testing.assert_array_equal(_vector(new.wrench.torque), outputs.reactions.moment[0, j])
        np.testing.assert_array_equal(_vector(old.wrench.force),
                                      outputs.reactions.force_local[0, j])
        assert new.header.frame_id == robot.joints[j].link.name + '_base_axes'  # at O_i
        assert (new.header.stamp.sec, new.header.stamp.nanosec) == (1_797_000_000, 42)


def test_a_row_added_to_the_table_goes_into_a_bag(tmp_path) -> None:
    pytest.importorskip('rosbags')
    from rosbags.highlevel import AnyReader

    from manip_kinematics.tools.bag.common import typestore
    from manip_kinematics.tools.bag.writer import OutputBagWriter

    robot = load_description('angular_3dof')
    topics = output_topics(robot, WrenchFrame.LINK, table=EXTENDED)
    rng = np.random.default_rng(9)
    q, qd, qdd = rng.normal(size=(3, 4, robot.dof))
    outputs = compute_outputs(robot, q, qd, qdd)
    stamps = np.array([5_000_000_001, 5_001_000_001, 5_002_000_001, 5_003_000_001])
    with OutputBagWriter(tmp_path / 'bag', robot, WrenchFrame.LINK, topics=topics) as writer:
        writer.write(outputs, q, qd, stamps, stamps)
    store = typestore()
    read: dict[str, list] = {}
    with AnyReader([tmp_path / 'bag'], default_typestore=store) as reader:
        for connection, _, raw in reader.messages():
            read.setdefault(connection.topic, []).append(
                store.deserialize_cdr(bytes(raw), connection.msgtype))
    assert sorted(read) == sorted('/' + t.name for t in topics)
    for j, name in enumerate(robot.joint_names):
        messages = read[f'/reactions_base/{name}']
        assert [m.header.stamp.sec * 10**9 + m.header.stamp.nanosec for m in messages] == \
            stamps.tolist()
        for k, m in enumerate(messages):
            np.testing.assert_array_equal(_vector(m.wrench.force), outputs.reactions.force[k, j])
            np.testing.assert_array_equal(_vector(m.wrench.torque),
                                          outputs.reactions.moment[k, j])
            assert m.header.frame_id == robot.joints[j].link.name + '_base_axes'


# --- the boolean rows: gripper/contact and contact/<joint> (issue 22) --------------------------


def test_a_per_joint_bool_row_takes_its_joints_flag_and_a_single_one_the_arms() -> None:
    from manip_kinematics.wire.fill_plan import FillPlan

    robot = load_description('ur5e')
    topics = contact_topics(robot)
    plan = FillPlan([r for r in TABLE if r.contact], topics, robot.dof)
    assert plan.given == ('q', 'qd', 'external_torque', 'contact', 'contact_joints')
    contact, joints = plan.offsets['contact'], plan.offsets['contact_joints']
    assert plan.flag_pick.tolist() == [contact, *range(joints, joints + robot.dof)]
    assert plan.slot_counts == [3 * robot.dof] + [0] * (1 + robot.dof)
    assert plan.flag_counts == [0] + [1] * (1 + robot.dof)
    assert plan.sentinel_message(3, robot.joint_names, 0.5, (0, 0), true_flag=0) == \
        {'data': True}
    assert plan.sentinel_message(3, robot.joint_names, 0.5, (0, 0)) == {'data': False}


@pytest.mark.parametrize('serialized', [False, True], ids=['objects', 'serialized'])
def test_the_contact_rows_fill_live_as_rclpy_and_rosbags_write_them(serialized) -> None:
    """
    Random values, set on rclpy's own messages, serialize to the bytes of the live fill.

    The flags: rclpy's serialization of each Bool, its end padding zero; the JointState equal
    to rosbags' byte for byte.
    """
    pytest.importorskip('rclpy')
    from rclpy.serialization import deserialize_message, serialize_message
    from sensor_msgs.msg import JointState
    from std_msgs.msg import Bool

    from manip_kinematics.ros.messages import ContactOutputMessages, stamp_message

    robot = load_description('ur5e')
    topics = contact_topics(robot, 'p/')
    messages = ContactOutputMessages(robot.joint_names, topics, serialized)
    rng = np.random.default_rng(21)
    for _ in range(4):
        q, qd, torque = rng.normal(size=(3, robot.dof))
        exceeding = rng.integers(0, 2, size=robot.dof).astype(bool)
        contact = bool(exceeding.any())
        messages.fill(stamp_message(1_797_000_000_000_000_077), q, qd, torque, contact,
                      exceeding)
        expected = [JointState(name=list(robot.joint_names), position=q.tolist(),
                               velocity=qd.tolist(), effort=torque.tolist())]
        expected[0].header.stamp.sec, expected[0].header.stamp.nanosec = 1_797_000_000, 77
        expected[0].header.frame_id = 'p/base'
        expected += [Bool(data=contact)] + [Bool(data=bool(x)) for x in exceeding]
        for topic, payload, want in zip(topics, messages.payloads(), expected, strict=True):
            if not serialized:
                assert payload == want, topic.name
                continue
            assert deserialize_message(payload, type(want)) == want, topic.name
            theirs = rosbags_bytes(want, topic.type)
            if topic.type == BOOL_TYPE:  # Fast CDR pads a Bool to 8 bytes
                ours = bytes(serialize_message(want))
                assert payload == theirs + bytes(len(ours) - len(theirs)), topic.name
            else:
                assert payload == theirs, topic.name


def test_the_contact_rows_go_into_a_bag_as_rosbags_writes_them(tmp_path) -> None:
    pytest.importorskip('rosbags')
    from manip_kinematics.tools.bag.common import typestore
    from manip_kinematics.tools.bag.writer import bag_buffer
    from manip_kinematics.wire.fill_plan import FillPlan

    robot = load_description('angular_3dof')
    topics = contact_topics(robot)
    plan = FillPlan([r for r in TABLE if r.contact], topics, robot.dof)
    store = typestore()
    buffer = bag_buffer(store, plan, robot.joint_names)
    rng = np.random.default_rng(22)
    q, qd, torque = rng.normal(size=(3, 5, robot.dof))
    exceeding = rng.integers(0, 2, size=(5, robot.dof)).astype(float)
    contact = exceeding.any(axis=1).astype(float)
    extended = plan.extended(np.zeros((5, 0)), {'q': q, 'qd': qd, 'external_torque': torque,
                                                'contact': contact, 'contact_joints': exceeding})
    stamps = np.arange(5) * 2_000_000 + 7_000_000_000
    encoded = buffer.encode(extended[:, plan.pick], stamps, extended[:, plan.flag_pick] != 0)
    types = store.types
    for k in range(5):
        header = types['std_msgs/msg/Header'](
            stamp=types['builtin_interfaces/msg/Time'](sec=7, nanosec=2_000_000 * k),
            frame_id=robot.base_frame)
        want = [types['sensor_msgs/msg/JointState'](
            header=header, name=list(robot.joint_names), position=q[k], velocity=qd[k],
            effort=torque[k])]
        want += [types[BOOL_TYPE](data=bool(v)) for v in (contact[k], *exceeding[k])]
        for topic, rows, message in zip(topics, encoded, want, strict=True):
            assert rows[k].tobytes() == bytes(store.serialize_cdr(message, topic.type)), \
                topic.name
