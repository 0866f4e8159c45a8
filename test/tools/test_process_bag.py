"""
process_bag: bags made here (rosbags Writer, sqlite3 and mcap) of known motions.

The output bag read back through rosbags and rclpy, peaks against closed forms, bad input,
chunking, and the live node against the offline tool.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

from conftest import help_text
import numpy as np
import pytest
import yaml

rosbags = pytest.importorskip('rosbags', reason='the offline extra (rosbags) is not installed')

from manip_kinematics.method.outputs import WrenchFrame  # noqa: E402, I100
from manip_kinematics.model.description import (  # noqa: E402
    load_description,
    load_description_text,
)
from manip_kinematics.tools.common import EXIT_BAD_INPUT  # noqa: E402
from manip_kinematics.tools.process_bag import (  # noqa: E402
    Differentiator,
    main,
    OUTPUT_BAG,
    process_bag,
)
from manip_kinematics.tools.report.recorded import report_from_outputs_bag  # noqa: E402
from manip_kinematics.wire import output_table as contract  # noqa: E402, I100 - after the skip
from manip_kinematics.wire.output_table import output_topics  # noqa: E402
from rosbags.rosbag2 import StoragePlugin, Writer  # noqa: E402
from rosbags.typesys import get_typestore, Stores  # noqa: E402
from support.joint_state_bags import (  # noqa: E402
    BAG_DELAY_NS,
    cubic_motion,
    NS,
    PINOCCHIO_TOLERANCE,
    RATE_HZ,
    read_bag,
    run_main,
    sample_stamps,
    seconds,
    START_NS,
    STORE,
    write_joint_state_bag,
)
from support.small_arms import (  # noqa: E402
    GRAVITY,
    PENDULUM,
    PENDULUM_COM,
    PENDULUM_MASS,
    TURNTABLE,
    TURNTABLE_RADIUS,
)

#: savgol of order 3 reproduces cubics; what is left is float rounding of the fit.
EXACT_TOLERANCE = 1e-9
#: Live against offline where both estimators are exact: both keep times as float seconds after
#: an integer epoch second, but they fit over different windows, so their float rounding differs.
LIVE_TIME_ROUNDING_TOLERANCE = 1e-9
#: Relative error of a centred order-3 fit of a 0.5 Hz sinusoid at 1 kHz (leading term ~(w h)^4).
SINUSOID_RELATIVE_TOLERANCE = 1e-6
STORAGES = ['sqlite3', 'mcap']
#: Alignment padding in one of our output messages: before the doubles and, in JointState, before
#: each float64 sequence (at most 7 bytes each).
MAX_PADDING_BYTES = 7 * 4


# --- helpers ---------------------------------------------------------------------------------


def write_description(tmp_path: Path, text: str, name: str) -> str:
    path = tmp_path / f'{name}.yaml'
    path.write_text(text, encoding='utf-8')
    return str(path)


# --- reading both storages, peaks against closed forms --------------------------------------


@pytest.mark.parametrize('storage', STORAGES)
def test_turntable_sinusoid_peaks_match_closed_forms_in_both_storages(tmp_path, storage):
    # q = A sin(w t) on a turntable of radius R: |v_M| = R |qd| peaks at t = 0 with R A w;
    # |a_M| = R sqrt(qdd^2 + qd^4) peaks (A < 1) where qd = 0: t = pi / (2 w), value R A w^2.
    amplitude, omega = 0.5, math.pi
    stamps = sample_stamps(2001)
    t = seconds(stamps)
    q = (amplitude * np.sin(omega * t))[:, None]
    qd = (amplitude * omega * np.cos(omega * t))[:, None]
    bag = write_joint_state_bag(tmp_path / 'in', storage, ['turn'], stamps, q, qd)
    summary = process_bag(
        bag,
        tmp_path / 'out',
        description=write_description(tmp_path, TURNTABLE, 'turntable'),
        progress=False,
        plots=False,
    )
    assert summary.samples == len(stamps)
    assert summary.peak_speed.value == pytest.approx(
        TURNTABLE_RADIUS * amplitude * omega, rel=1e-12
    )
    assert summary.peak_speed.time_s == 0.0
    assert summary.peak_acceleration.value == pytest.approx(
        TURNTABLE_RADIUS * amplitude * omega**2, rel=SINUSOID_RELATIVE_TOLERANCE)
    assert summary.peak_acceleration.time_s == pytest.approx(
        math.pi / (2 * omega), abs=0.5 / RATE_HZ
    )
    assert summary.peak_acceleration.stamp_ns == START_NS + 500_000_000
    assert summary.settings['velocity source'] == 'measured'


def test_static_pendulum_peak_effort_is_the_weight_moment(tmp_path):
    # at rest at angle q0 about the horizontal y axis: |F| = m g, effort = -m g c sin(q0)
    q0 = 0.7
    stamps = sample_stamps(50)
    q = np.full((50, 1), q0)
    bag = write_joint_state_bag(tmp_path / 'in', 'mcap', ['swing'], stamps, q, np.zeros((50, 1)))
    summary = process_bag(
        bag,
        tmp_path / 'out',
        description=write_description(tmp_path, PENDULUM, 'pendulum'),
        progress=False,
        plots=False,
    )
    (joint,) = summary.joints
    assert joint.peak_effort.value == pytest.approx(
        -PENDULUM_MASS * GRAVITY * PENDULUM_COM * math.sin(q0), rel=1e-12
    )
    assert joint.peak_effort.unit == 'N m'
    assert joint.peak_force.value == pytest.approx(PENDULUM_MASS * GRAVITY, rel=1e-12)
    assert summary.peak_speed.value == 0.0


def test_positions_only_are_differentiated_twice(tmp_path):
    stamps, q, qd, qdd = cubic_motion(400)
    bag = write_joint_state_bag(tmp_path / 'in', 'sqlite3', ['phi', 'theta1', 'theta2'], stamps, q)
    process_bag(bag, tmp_path / 'out', progress=False, plots=False, csv=True)
    data = np.genfromtxt(tmp_path / 'out' / 'loads.csv', delimiter=',', skip_header=1)
    header = (tmp_path / 'out' / 'loads.csv').read_text().splitlines()[0].split(',')
    assert header[:5] == [
        'time [s]',
        'stamp [ns]',
        'phi.q [rad]',
        'phi.qd [rad/s]',
        'phi.qdd [rad/s^2]',
    ]
    np.testing.assert_allclose(
        data[:, header.index('theta1.qd [rad/s]')], qd[:, 1], rtol=0, atol=EXACT_TOLERANCE
    )
    np.testing.assert_allclose(
        data[:, header.index('theta2.qdd [rad/s^2]')], qdd[:, 2], rtol=0, atol=1e-6
    )
    summary = json.loads((tmp_path / 'out' / 'summary.json').read_text())
    assert summary['settings']['velocity source'] == 'differentiated positions'


def test_joint_states_serialized_by_the_middleware_with_end_padding_are_read(tmp_path):
    stamps, q, qd, _ = cubic_motion(60)
    names = ['phi', 'theta1', 'theta2']
    bag = write_joint_state_bag(tmp_path / 'in', 'mcap', names, stamps, q, qd, serializer='rclpy')
    raw = read_bag(bag)['/joint_states'][0][1]
    assert len(raw) % 8 == 4  # 4-byte encapsulation header, then data padded to 8 bytes (and more)
    process_bag(bag, tmp_path / 'out', progress=False, plots=False, csv=True)
    csv = tmp_path / 'out' / 'loads.csv'
    np.testing.assert_array_equal(
        np.loadtxt(csv, delimiter=',', skiprows=1, usecols=1, dtype=np.int64), stamps
    )
    got = np.loadtxt(csv, delimiter=',', skiprows=1, usecols=(2, 3))
    np.testing.assert_allclose(got, np.column_stack([q[:, 0], qd[:, 0]]), rtol=1e-9)


def test_big_endian_messages_are_read_through_rosbags(tmp_path):
    stamps, q, qd, _ = cubic_motion(60)
    types = STORE.types
    writer = Writer(tmp_path / 'in', version=9, storage_plugin=StoragePlugin.SQLITE3)
    writer.open()
    connection = writer.add_connection('/joint_states', contract.JOINT_STATE_TYPE, typestore=STORE)
    for k, stamp in enumerate(stamps.tolist()):
        header = types['std_msgs/msg/Header'](
            stamp=types['builtin_interfaces/msg/Time'](sec=stamp // NS, nanosec=stamp % NS),
            frame_id='',
        )
        message = types[contract.JOINT_STATE_TYPE](
            header=header,
            name=['phi', 'theta1', 'theta2'],
            position=q[k],
            velocity=qd[k],
            effort=np.array([]),
        )
        little = k % 2 == 0  # alternate, so both decoders and the batching switch are used
        writer.write(
            connection,
            stamp,
            bytes(STORE.serialize_cdr(message, contract.JOINT_STATE_TYPE, little_endian=little)),
        )
    writer.close()
    process_bag(tmp_path / 'in', tmp_path / 'out', progress=False, plots=False, csv=True)
    csv = tmp_path / 'out' / 'loads.csv'
    np.testing.assert_array_equal(
        np.loadtxt(csv, delimiter=',', skiprows=1, usecols=1, dtype=np.int64), stamps
    )
    got = np.loadtxt(csv, delimiter=',', skiprows=1, usecols=(2, 3))
    np.testing.assert_allclose(got, np.column_stack([q[:, 0], qd[:, 0]]), rtol=1e-9)


# --- the output bag ------------------------------------------------------------------------


@pytest.fixture
def cubic_run(tmp_path):
    stamps, q, qd, qdd = cubic_motion(300)
    bag = write_joint_state_bag(
        tmp_path / 'in',
        'mcap',
        ['theta2', 'phi', 'extra', 'theta1'],
        stamps,
        np.column_stack([q[:, 2], q[:, 0], np.zeros(len(q)), q[:, 1]]),
    )
    process_bag(bag, tmp_path / 'out', progress=False, plots=False, csv=True)
    return tmp_path / 'out', stamps, q, qd, qdd


def test_output_bag_carries_the_node_topic_contract_and_input_stamps(cubic_run):
    out, stamps, *_ = cubic_run
    robot = load_description('angular_3dof')
    topics = output_topics(robot, WrenchFrame.LINK)
    recorded = read_bag(out / OUTPUT_BAG)
    assert set(recorded) == {'/' + t.name for t in topics}
    for topic in topics:
        entries = recorded['/' + topic.name]
        assert {e[2] for e in entries} == {topic.type}
        assert [e[0] for e in entries] == (stamps + BAG_DELAY_NS).tolist()
        if topic.frame_id is not None:
            messages = [STORE.deserialize_cdr(e[1], topic.type) for e in entries]
            assert {m.header.frame_id for m in messages} == {topic.frame_id}
            assert [
                m.header.stamp.sec * NS + m.header.stamp.nanosec for m in messages
            ] == stamps.tolist()


def test_output_bag_values_match_pinocchio_through_rosbags_and_rclpy(cubic_run):
    from support.reference_pinocchio import build, reference

    rclpy_serialization = pytest.importorskip('rclpy.serialization')
    from manip_kinematics.ros.messages import MESSAGE_TYPES

    out, stamps, q, qd, qdd = cubic_run
    robot = load_description('angular_3dof')
    arm = build(robot)
    recorded = read_bag(out / OUTPUT_BAG)
    picks = [0, 7, 150, len(stamps) - 1]  # ends included: the shifted windows are exact too
    for k in picks:
        ref = reference(arm, q[k], qd[k], qdd[k])
        expected = {
            contract.TWIST_STAMPED_TOPIC: (ref.velocity, ref.omega),
            contract.ACCEL_TOPIC: (ref.acceleration, ref.epsilon),
            contract.ACCEL_LOCAL_STAMPED_TOPIC: (ref.acceleration_local, ref.epsilon_local),
            contract.REACTIONS_PREFIX + 'theta1': (ref.force_local[1], ref.moment_local[1]),
        }
        for name, (linear, angular) in expected.items():
            raw, msgtype = recorded['/' + name][k][1], recorded['/' + name][k][2]
            for message in (STORE.deserialize_cdr(raw, msgtype),
                            rclpy_serialization.deserialize_message(raw, MESSAGE_TYPES[msgtype])):
                body = (
                    getattr(message, 'twist', None)
                    or getattr(message, 'accel', None)
                    or getattr(message, 'wrench', None)
                    or message
                )
                first, second = (
                    (body.force, body.torque)
                    if hasattr(body, 'force')
                    else (body.linear, body.angular)
                )
                np.testing.assert_allclose(
                    [first.x, first.y, first.z],
                    linear,
                    rtol=0,
                    atol=PINOCCHIO_TOLERANCE,
                    err_msg=name,
                )
                np.testing.assert_allclose(
                    [second.x, second.y, second.z],
                    angular,
                    rtol=0,
                    atol=PINOCCHIO_TOLERANCE,
                    err_msg=name,
                )
        efforts = rclpy_serialization.deserialize_message(
            recorded['/' + contract.EFFORTS_TOPIC][k][1], MESSAGE_TYPES[contract.JOINT_STATE_TYPE]
        )
        assert list(efforts.name) == list(robot.joint_names)
        np.testing.assert_allclose(efforts.position, q[k], rtol=0, atol=1e-15)
        np.testing.assert_allclose(efforts.effort, ref.effort, rtol=0, atol=PINOCCHIO_TOLERANCE)


def independent_messages(robot, outputs, q, qd, k: int, stamp: int, wrench_frame) -> dict:
    """
    Return every output topic's message of sample ``k`` as rosbags message objects.

    Filled by hand from docs/outputs.md, field by field from the numpy core's ``outputs``,
    without the output table or its fill plan: ``(type, message)`` by topic name.
    """
    types = STORE.types
    vector3 = types['geometry_msgs/msg/Vector3']

    def vec(values) -> object:
        x, y, z = (float(v) for v in values)
        return vector3(x=x, y=y, z=z)

    def header(frame_id: str) -> object:
        return types['std_msgs/msg/Header'](
            stamp=types['builtin_interfaces/msg/Time'](sec=stamp // NS, nanosec=stamp % NS),
            frame_id=frame_id)

    g, r = outputs.gripper, outputs.reactions
    twist = {'': (g.velocity[k], g.omega[k]), '_local': (g.velocity_local[k], g.omega_local[k])}
    accel = {'': (g.acceleration[k], g.epsilon[k]),
             '_local': (g.acceleration_local[k], g.epsilon_local[k])}
    # docs/frames.md: base-axes vectors of M in the frame at M with the base's axes
    frames = {'': robot.gripper.name + '_base_axes', '_local': robot.gripper.name}
    bare = {}
    for axes in ('', '_local'):
        bare[f'twist{axes}'] = types['geometry_msgs/msg/Twist'](linear=vec(twist[axes][0]),
                                                                angular=vec(twist[axes][1]))
        bare[f'accel{axes}'] = types['geometry_msgs/msg/Accel'](linear=vec(accel[axes][0]),
                                                                angular=vec(accel[axes][1]))
    messages = {f'gripper/{name}': (f'geometry_msgs/msg/{name[:5].title()}', message)
                for name, message in bare.items()}
    for name, message in bare.items():
        kind = name[:5]  # twist or accel
        msgtype = f'geometry_msgs/msg/{kind.title()}Stamped'
        frame = frames['_local' if name.endswith('_local') else '']
        messages[f'gripper/{name}_stamped'] = (
            msgtype, types[msgtype](header=header(frame), **{kind: message}))
    in_link_axes = wrench_frame is WrenchFrame.LINK
    for i, joint in enumerate(robot.joints):
        force, moment = ((r.force_local[k, i], r.moment_local[k, i]) if in_link_axes
                         else (r.force[k, i], r.moment[k, i]))
        wrench = types['geometry_msgs/msg/Wrench'](force=vec(force), torque=vec(moment))
        frame = joint.link.name + ('' if in_link_axes else '_base_axes')  # at O_i
        messages[f'reactions/{joint.name}'] = ('geometry_msgs/msg/WrenchStamped', types[
            'geometry_msgs/msg/WrenchStamped'](header=header(frame), wrench=wrench))
    messages['joint_efforts'] = ('sensor_msgs/msg/JointState', types['sensor_msgs/msg/JointState'](
        header=header(robot.base_frame), name=list(robot.joint_names),
        position=np.array(q[k], dtype=np.float64), velocity=np.array(qd[k], dtype=np.float64),
        effort=np.array(r.effort[k], dtype=np.float64)))
    return messages


def pinocchio_values(message) -> np.ndarray:
    """Return the floats of a rosbags output message, in a fixed order (to hold to Pinocchio)."""
    body = getattr(message, 'twist', None) or getattr(message, 'accel', None) or message
    body = getattr(message, 'wrench', None) or body
    if hasattr(body, 'effort'):
        return np.asarray(body.effort, dtype=float)
    first, second = (body.force, body.torque) if hasattr(body, 'force') else (
        body.linear, body.angular)
    return np.array([first.x, first.y, first.z, second.x, second.y, second.z])


@pytest.mark.parametrize('wrench_frame', list(WrenchFrame))
def test_output_bytes_equal_rosbags_serialising_independently_filled_messages(
    wrench_frame, tmp_path
):
    """
    The bag writer's and the node's bytes are rosbags' serialization of messages filled by hand.

    The values are the numpy core's (so every byte can be equal), put into each message field by
    field as docs/outputs.md says, with no use of the output table; the same values are held to
    Pinocchio first, so a wrong-source field fails on both sides.
    """
    rclpy_serialization = pytest.importorskip('rclpy.serialization')
    from manip_kinematics.method.outputs import compute_outputs
    from manip_kinematics.ros.messages import (
        MESSAGE_TYPES,
        OutputMessages,
        SerializedOutputMessages,
        stamp_message,
    )
    from manip_kinematics.tools import bag as bagio
    from support.reference_pinocchio import build, reference

    robot = load_description('ur5e')
    arm = build(robot)
    rng = np.random.default_rng(11)
    q, qd, qdd = (rng.normal(size=(5, robot.dof)) for _ in range(3))
    stamps = sample_stamps(5) + rng.integers(0, 1000, 5)  # sub-microsecond digits too
    outputs = compute_outputs(robot, q, qd, qdd)
    topics = output_topics(robot, wrench_frame)
    node_messages = OutputMessages(robot.joint_names, topics, wrench_frame)
    node_bytes = SerializedOutputMessages(robot.joint_names, topics, wrench_frame)
    writer = bagio.OutputBagWriter(tmp_path / 'bag', robot, wrench_frame)
    encoded = dict(
        zip((t.name for t in topics), writer.encode(outputs, q, qd, stamps), strict=True)
    )
    for k in range(len(stamps)):
        expected = independent_messages(robot, outputs, q, qd, k, int(stamps[k]), wrench_frame)
        assert [t.name for t in topics] == list(expected)  # every topic, in publication order
        ref = reference(arm, q[k], qd[k], qdd[k])
        link = wrench_frame is WrenchFrame.LINK
        truth = {
            'gripper/twist': [*ref.velocity, *ref.omega],
            'gripper/accel': [*ref.acceleration, *ref.epsilon],
            'gripper/twist_local': [*ref.velocity_local, *ref.omega_local],
            'gripper/accel_local': [*ref.acceleration_local, *ref.epsilon_local],
            'joint_efforts': ref.effort,
        }
        for name in list(truth)[:4]:
            truth[name + '_stamped'] = truth[name]
        for i, joint in enumerate(robot.joints):
            truth[f'reactions/{joint.name}'] = (
                [*ref.force_local[i], *ref.moment_local[i]] if link
                else [*ref.force[i], *ref.moment[i]])
        node_bytes.fill(outputs, stamp_message(int(stamps[k])), q[k], qd[k], sample=k)
        node_messages.fill(outputs, stamp_message(int(stamps[k])), q[k], qd[k], sample=k)
        payloads = dict(zip((t.name for t in topics), node_bytes.payloads(), strict=True))
        objects = dict(node_messages.messages())
        for topic in topics:
            msgtype, message = expected[topic.name]
            assert topic.type == msgtype, topic.name
            np.testing.assert_allclose(pinocchio_values(message), truth[topic.name], rtol=0,
                                       atol=PINOCCHIO_TOLERANCE, err_msg=topic.name)
            theirs = bytes(STORE.serialize_cdr(message, msgtype))  # rosbags zeroes the padding
            assert encoded[topic.name][k].tobytes() == theirs, f'bag writer: {topic.name}'
            assert payloads[topic.name] == theirs, f'node bytes: {topic.name}'
            assert objects[topic.name] == rclpy_serialization.deserialize_message(
                theirs, MESSAGE_TYPES[msgtype]), f'node message objects: {topic.name}'


def test_output_metadata_is_rosbag2_version_9_mcap(cubic_run):
    out, stamps, *_ = cubic_run
    info = yaml.safe_load((out / OUTPUT_BAG / 'metadata.yaml').read_text())[
        'rosbag2_bagfile_information'
    ]
    assert info['version'] == 9
    assert info['storage_identifier'] == 'mcap'
    (relative,) = info['relative_file_paths']
    assert (out / OUTPUT_BAG / relative).is_file()
    assert info['starting_time']['nanoseconds_since_epoch'] == int(stamps[0]) + BAG_DELAY_NS
    assert info['duration']['nanoseconds'] == int(stamps[-1] - stamps[0])
    robot = load_description('angular_3dof')
    topics = info['topics_with_message_count']
    assert len(topics) == len(output_topics(robot))
    assert info['message_count'] == len(topics) * len(stamps)
    for entry in topics:
        meta = entry['topic_metadata']
        assert meta['serialization_format'] == 'cdr'
        assert meta['type_description_hash'].startswith('RIHS01_')
        (qos,) = meta['offered_qos_profiles']
        assert (qos['reliability'], qos['durability'], qos['history'], qos['depth']) == (
            'reliable',
            'volatile',
            'keep_last',
            10,
        )


def test_batch_mcap_writer_writes_the_same_file_as_rosbags_write(tmp_path):
    """Hold OutputBagWriter's batches to a plain rosbags Writer fed one message at a time."""
    from manip_kinematics.method.outputs import compute_outputs
    from manip_kinematics.tools import bag as bagio

    robot = load_description('angular_3dof')
    rng = np.random.default_rng(3)
    count = 9001  # several 1 MiB MCAP chunks, batches that end mid-chunk
    q, qd, qdd = (rng.normal(size=(count, 3)) for _ in range(3))
    stamps = sample_stamps(count)
    (tmp_path / 'batch').mkdir()
    (tmp_path / 'single').mkdir()
    batch, single = tmp_path / 'batch' / 'bag', tmp_path / 'single' / 'bag'
    with bagio.OutputBagWriter(batch, robot) as writer:
        for a in range(0, count, 2345):
            part = slice(a, a + 2345)
            writer.write(compute_outputs(robot, q[part], qd[part], qdd[part]), q[part], qd[part],
                         stamps[part], stamps[part] + 1)
    store = get_typestore(Stores.ROS2_JAZZY)
    topics = contract.output_topics(robot)
    outputs = compute_outputs(robot, q, qd, qdd)
    wrench_frame = contract.WrenchFrame.LINK
    rows = bagio.OutputBagWriter(tmp_path / 'unused', robot, wrench_frame).encode(
        outputs, q, qd, stamps
    )
    plain = Writer(single, version=9, storage_plugin=StoragePlugin.MCAP)
    plain.open()
    connections = [plain.add_connection('/' + t.name, t.type, typestore=store,
                                        offered_qos_profiles=[bagio.qos_profile()])
                   for t in topics]
    for i in range(count):
        for connection, data in zip(connections, rows):
            plain.write(connection, int(stamps[i]) + 1, data[i].tobytes())
    plain.close()
    assert (batch / 'bag.mcap').read_bytes() == (single / 'bag.mcap').read_bytes()
    assert (batch / 'metadata.yaml').read_text() == (single / 'metadata.yaml').read_text()


# --- chunking --------------------------------------------------------------------------------


@pytest.mark.parametrize(('method', 'tolerance'), [('savgol', 0.0), ('central', 1e-9)])
def test_chunked_processing_equals_unchunked(tmp_path, method, tolerance):
    count = 700
    stamps = sample_stamps(count) + np.random.default_rng(5).integers(
        0, 300_000, count
    )  # jittered
    t = seconds(stamps)[:, None]
    q = np.sin(np.array([1.0, 2.0, 3.0]) * t) + 0.1 * t
    bag = write_joint_state_bag(tmp_path / 'in', 'mcap', ['phi', 'theta1', 'theta2'], stamps, q)
    results = []
    for chunk in (count + 1, 97, 16):
        out = tmp_path / f'out{chunk}'
        summary = process_bag(
            bag,
            out,
            differentiator=Differentiator(method),
            chunk=chunk,
            progress=False,
            plots=False,
            csv=True,
        )
        csv = np.genfromtxt(out / 'loads.csv', delimiter=',', skip_header=1)
        raw = [e[1] for e in read_bag(out / OUTPUT_BAG)['/' + contract.ACCEL_STAMPED_TOPIC]]
        results.append((summary, csv, raw))
    whole_summary, whole_csv, whole_raw = results[0]
    for summary, csv, raw in results[1:]:
        assert len(csv) == count
        if tolerance == 0.0:
            assert raw == whole_raw
            assert summary.joints == whole_summary.joints
        np.testing.assert_allclose(csv, whole_csv, rtol=tolerance, atol=tolerance)


# --- bad input ---------------------------------------------------------------------------------


def make_good_bag(
    tmp_path: Path,
    storage: str = 'mcap',
    names: tuple[str, ...] = ('phi', 'theta1', 'theta2'),
    topic: str = '/joint_states',
    count: int = 40,
) -> Path:
    stamps, q, _, _ = cubic_motion(count)
    return write_joint_state_bag(
        tmp_path / f'in_{storage}', storage, list(names), stamps, q, topic=topic
    )


def corrupt_storage_file(bag: Path, how: str) -> None:
    (data,) = [p for p in bag.iterdir() if p.suffix in ('.mcap', '.db3')]
    content = data.read_bytes()
    data.write_bytes(b'\x00garbage' * 64 if how == 'garbage' else content[: len(content) // 2])


BAD_INPUTS = {
    'missing topic': (lambda p: make_good_bag(p, topic='/other'), "has no topic '/joint_states'"),
    'unknown storage': (
        lambda p: _with_storage_id(make_good_bag(p), 'parquet'),
        "unknown storage format 'parquet'",
    ),
    'garbage sqlite3': (
        lambda p: _corrupted(make_good_bag(p, 'sqlite3'), 'garbage'),
        '(sqlite3; corrupt file?)',
    ),
    'garbage mcap': (
        lambda p: _corrupted(make_good_bag(p, 'mcap'), 'garbage'),
        '(mcap; corrupt file?)',
    ),
    'truncated mcap': (
        lambda p: _corrupted(make_good_bag(p, 'mcap'), 'truncate'),
        '(mcap; corrupt file?)',
    ),
    'damaged mcap chunk': (
        lambda p: _damaged(make_good_bag(p, 'mcap', count=3000)),
        '(corrupt file?)',
    ),
    'other joints': (
        lambda p: make_good_bag(p, names=('a', 'b', 'c')),
        'joints do not match the description',
    ),
    'not a bag': (lambda p: p, 'not a rosbag2 directory'),
}


def _with_storage_id(bag: Path, storage: str) -> Path:
    meta = bag / 'metadata.yaml'
    meta.write_text(
        meta.read_text().replace('storage_identifier: mcap', f'storage_identifier: {storage}')
    )
    return bag


def _damaged(bag: Path) -> Path:
    """64 bytes of 0xff in the middle of the storage file: inside a chunk, past the header."""
    (data,) = [p for p in bag.iterdir() if p.suffix == '.mcap']
    content = bytearray(data.read_bytes())
    middle = len(content) // 2
    content[middle:middle + 64] = b'\xff' * 64
    data.write_bytes(bytes(content))
    return bag


def _corrupted(bag: Path, how: str) -> Path:
    corrupt_storage_file(bag, how)
    return bag


@pytest.mark.parametrize('case', sorted(BAD_INPUTS))
def test_bad_input_stops_with_one_message_and_leaves_nothing(tmp_path, capsys, case):
    make, expected = BAD_INPUTS[case]
    source = tmp_path / 'src'
    source.mkdir()
    bag = make(source)
    results = tmp_path / 'results'
    results.mkdir()
    out = results / 'out'
    code, err = run_main(capsys, [bag, '-o', out])
    assert code == EXIT_BAD_INPUT
    lines = [line for line in err.splitlines() if line.strip()]
    assert len(lines) == 1, err
    assert lines[0].startswith('process_bag: error: ')
    assert expected in lines[0]
    assert 'Traceback' not in err
    assert list(results.iterdir()) == []  # neither OUT_DIR nor a partial directory


def test_existing_output_directory_is_not_overwritten(tmp_path, capsys):
    bag = make_good_bag(tmp_path)
    out = tmp_path / 'out'
    out.mkdir()
    (out / 'keep.txt').write_text('mine')
    code, err = run_main(capsys, [bag, '-o', out])
    assert code == EXIT_BAD_INPUT and 'exists and is not empty' in err
    assert (out / 'keep.txt').read_text() == 'mine'
    code, err = run_main(capsys, [bag, '-o', out, '--force', '--no-plots'])
    assert (
        code == EXIT_BAD_INPUT and 'was not written by these tools' in err
    )  # --force keeps user files
    assert sorted(p.name for p in out.iterdir()) == ['keep.txt']
    written = tmp_path / 'written'
    assert run_main(capsys, [bag, '-o', written, '--no-plots'])[0] == 0
    code, _ = run_main(capsys, [bag, '-o', written, '--force', '--no-plots', '--no-csv'])
    assert (
        code == 0 and (written / 'summary.json').is_file() and not (written / 'loads.csv').exists()
    )


def test_failure_midway_removes_the_partial_directory(tmp_path, capsys):
    # the first 40 messages are fine, then a message without the description's joints
    stamps, q, _, _ = cubic_motion(80)
    bag_path = tmp_path / 'in'
    writer = Writer(bag_path, version=9, storage_plugin=StoragePlugin.MCAP)
    writer.open()
    connection = writer.add_connection('/joint_states', contract.JOINT_STATE_TYPE, typestore=STORE)
    types = STORE.types
    for k, stamp in enumerate(stamps.tolist()):
        names = ['phi', 'theta1', 'theta2'] if k < 40 else ['phi', 'theta1', 'wrist']
        header = types['std_msgs/msg/Header'](
            stamp=types['builtin_interfaces/msg/Time'](sec=stamp // NS, nanosec=stamp % NS),
            frame_id='',
        )
        message = types[contract.JOINT_STATE_TYPE](
            header=header, name=names, position=q[k], velocity=np.array([]), effort=np.array([])
        )
        writer.write(
            connection, stamp, bytes(STORE.serialize_cdr(message, contract.JOINT_STATE_TYPE))
        )
    writer.close()
    results = tmp_path / 'results'
    results.mkdir()
    code, err = run_main(capsys, [bag_path, '-o', results / 'out', '--chunk', '10'])
    assert code == EXIT_BAD_INPUT and "missing ['theta2']" in err
    assert list(results.iterdir()) == []


def test_bad_differentiator_settings_are_named(tmp_path, capsys):
    bag = make_good_bag(tmp_path)
    code, err = run_main(capsys, [bag, '-o', tmp_path / 'out', '--window', '4'])
    assert code == EXIT_BAD_INPUT and '--window must be odd' in err
    code, err = run_main(capsys, [bag, '-o', tmp_path / 'out', '--window', '41'])
    assert code == EXIT_BAD_INPUT and 'needs at least window = 41 samples, got 40' in err
    assert not (tmp_path / 'out').exists()


def test_differentiator_problems_are_keyed_by_option():
    assert [p.path for p in Differentiator('savgol', window=4, order=1).problems()] == [
        'order', 'window']
    assert [p.path for p in Differentiator('spline').problems()] == ['differentiator']
    assert Differentiator().problems() == []

# --- report from an outputs bag ------------------------------------------------------------------


def test_report_from_the_output_bag_reproduces_the_peaks(tmp_path):
    stamps, q, qd, _ = cubic_motion(500)
    bag = write_joint_state_bag(
        tmp_path / 'in', 'mcap', ['phi', 'theta1', 'theta2'], stamps, q, qd
    )
    first = process_bag(bag, tmp_path / 'out', progress=False, plots=False, csv=True)
    again = report_from_outputs_bag(
        tmp_path / 'out' / OUTPUT_BAG, tmp_path / 'report', progress=False
    )
    assert again.samples == first.samples
    assert again.peak_speed.value == pytest.approx(first.peak_speed.value, rel=1e-15)
    assert again.peak_acceleration.stamp_ns == first.peak_acceleration.stamp_ns
    for a, b in zip(again.joints, first.joints):
        assert a.peak_effort.value == pytest.approx(b.peak_effort.value, rel=1e-15)
        assert a.peak_moment.time_s == b.peak_moment.time_s
    assert {p.name for p in (tmp_path / 'report').iterdir()} >= {
        'summary.md',
        'summary.json',
        'loads.csv',
        'gripper.png',
    }


# --- live node against the offline tool (written last) -------------------------------------


def _live_outputs(ros, description: str, messages: list, robot) -> dict[int, dict[str, object]]:
    from conftest import output_collector, stamp_ns

    node = ros.kinematics_node(description=description)
    collector = output_collector(ros, robot)
    publisher = ros.node('feeder').create_publisher(type(messages[0]), contract.INPUT_TOPIC, 10)
    assert ros.wait_for(lambda: publisher.get_subscription_count() > 0), 'node never subscribed'
    assert ros.wait_for(collector.connected), 'outputs never matched'
    ros.feed(node, publisher, messages)
    processed = node.stream_stats().processed
    assert ros.wait_for(lambda: all(len(v) >= processed for v in collector.messages.values()))
    by_stamp: dict[int, dict[str, object]] = {}
    for name, received in collector.messages.items():
        for message in received:
            if hasattr(message, 'header'):
                by_stamp.setdefault(stamp_ns(message.header.stamp), {})[name] = message
    return by_stamp


def _offline_outputs(bag_dir: Path) -> dict[int, dict[str, object]]:
    from manip_kinematics.ros.messages import MESSAGE_TYPES
    from rclpy.serialization import deserialize_message

    by_stamp: dict[int, dict[str, object]] = {}
    for topic, entries in read_bag(bag_dir).items():
        for _, raw, msgtype in entries:
            message = deserialize_message(raw, MESSAGE_TYPES[msgtype])
            if hasattr(message, 'header'):
                stamp = message.header.stamp.sec * NS + message.header.stamp.nanosec
                by_stamp.setdefault(stamp, {})[topic.lstrip('/')] = message
    return by_stamp


def _values(message) -> np.ndarray:
    from conftest import message_values

    got = message_values(message)
    return np.concatenate(got) if isinstance(got, tuple) else np.asarray(got)


@pytest.mark.ros
@pytest.mark.parametrize('method', ['savgol', 'central'])
def test_live_node_and_process_bag_agree_exactly_under_constant_acceleration(
    ros, tmp_path, method
):
    pytest.importorskip('manip_kinematics.ros.node', reason='the live node is not available')
    from conftest import ConstantAcceleration, expected_outputs

    robot = load_description('angular_3dof')
    motion = ConstantAcceleration([0.1, 0.5, -0.4], [0.3, -0.2, 0.6], [0.8, -0.5, 0.7])
    messages, _ = motion.messages(list(robot.joint_names), 200.0, 60)
    live = _live_outputs(ros, 'angular_3dof', messages, robot)
    stamps = np.array(
        [m.header.stamp.sec * NS + m.header.stamp.nanosec for m in messages], dtype=np.int64
    )
    positions = np.array([m.position for m in messages])
    velocities = np.array([m.velocity for m in messages])
    bag = write_joint_state_bag(
        tmp_path / 'in', 'mcap', list(robot.joint_names), stamps, positions, velocities
    )
    process_bag(
        bag, tmp_path / 'out', differentiator=Differentiator(method), progress=False, plots=False
    )
    offline = _offline_outputs(tmp_path / 'out' / OUTPUT_BAG)
    assert set(live) <= set(offline), 'a live output stamp is not an input stamp'
    common = sorted(live)
    assert len(common) >= len(messages) // 2, 'the live node published too few samples'
    for stamp in common:
        for name, message in live[stamp].items():
            np.testing.assert_allclose(
                _values(offline[stamp][name]),
                _values(message),
                rtol=0,
                atol=LIVE_TIME_ROUNDING_TOLERANCE,
                err_msg=f'{name} at {stamp}',
            )
    # and the offline side is exact against Pinocchio at the analytic q, qd, qdd
    for stamp in (common[0], common[len(common) // 2], common[-1]):
        expected = expected_outputs(robot, *motion.at(stamp))
        for name in offline[stamp]:  # the stamped topics and joint_efforts
            want = expected[name]
            got = _values(offline[stamp][name])
            np.testing.assert_allclose(
                got,
                np.concatenate(want) if isinstance(want, tuple) else want,
                rtol=0,
                atol=EXACT_TOLERANCE,
                err_msg=f'offline {name} at {stamp}',
            )


def _fit_slope_error_constant(window: int, order: int) -> float:
    """
    Return |slope at the window's end| of a least-squares polynomial fit.

    The polynomial of ``order`` fitted to ``t^(order+1) / (order+1)!`` at unit spacing
    (np.polyfit, independent of the package's estimator). A fit's leading error for
    ``qdd = d qd/dt`` at a window end is this times ``max|d^(order+1) qd / dt^(order+1)|
    dt^order``: the live causal fit (order 2) always, the offline centred fit (order 3) at the
    first and last samples, where its window is shifted.
    """
    t = np.arange(-(window - 1), 1, dtype=np.float64)
    target = t ** (order + 1) / math.factorial(order + 1)
    return abs(float(np.polyfit(t, target, order)[-2]))  # coefficient of t: the slope at t = 0


#: Margin over the leading error terms (the next terms of the series are a few % here).
ESTIMATOR_BOUND_MARGIN = 1.5


@pytest.mark.ros
def test_live_node_and_process_bag_agree_within_the_estimator_difference(ros, tmp_path):
    pytest.importorskip('manip_kinematics.ros.node', reason='the live node is not available')
    from conftest import joint_state, stamps as wall_stamps

    # turntable, qd = A w cos(w t) measured: the outputs differ only through qdd, whose two
    # estimates differ by at most the fits' leading error terms (_fit_slope_error_constant)
    description = write_description(tmp_path, TURNTABLE, 'turntable')
    robot = load_description_text(TURNTABLE)
    amplitude, omega, rate, count, window = 0.5, 2.0 * math.pi, 1000.0, 150, 15
    times = wall_stamps(rate, count)
    t = (np.array(times) - times[0]) / NS
    q, qd = amplitude * np.sin(omega * t), amplitude * omega * np.cos(omega * t)
    messages = [joint_state(['turn'], s, [q[k]], [qd[k]]) for k, s in enumerate(times)]
    live = _live_outputs(ros, description, messages, robot)
    bag = write_joint_state_bag(
        tmp_path / 'in',
        'sqlite3',
        ['turn'],
        np.array(times, dtype=np.int64),
        q[:, None],
        qd[:, None],
    )
    process_bag(bag, tmp_path / 'out', description=description, progress=False, plots=False,
                csv=True)
    offline = _offline_outputs(tmp_path / 'out' / OUTPUT_BAG)
    dt = 1.0 / rate
    live_error = (
        _fit_slope_error_constant(window, 2) * amplitude * omega**4 * dt**2
    )  # max|d3 qd/dt3| = A w^4
    offline_error = (
        _fit_slope_error_constant(window, 3) * amplitude * omega**5 * dt**3
    )  # max|d4 qd/dt4| = A w^5
    # accel_stamped = (a_M, epsilon): a_M differs by R dqdd (tangential), epsilon_z by dqdd itself
    bound = max(1.0, TURNTABLE_RADIUS) * (live_error + offline_error) * ESTIMATOR_BOUND_MARGIN
    assert set(live) <= set(offline), 'a live output stamp is not an input stamp'
    common = sorted(live)
    assert len(common) >= count // 2
    worst = 0.0
    for stamp in common:
        name = contract.ACCEL_STAMPED_TOPIC
        difference = np.abs(_values(offline[stamp][name]) - _values(live[stamp][name])).max()
        worst = max(worst, difference)
        # the twist uses the measured velocity in both: identical
        np.testing.assert_allclose(
            _values(offline[stamp][contract.TWIST_STAMPED_TOPIC]),
            _values(live[stamp][contract.TWIST_STAMPED_TOPIC]),
            rtol=0,
            atol=EXACT_TOLERANCE,
        )
    assert (
        worst <= bound
    ), f'live - offline gripper acceleration {worst:.3g} > documented bound {bound:.3g}'
    assert worst > 0.0  # the estimators do differ on a sinusoid: the test can fail the other way


# --- hardening: --force never loses a user's file, SIGTERM, one bad sample, bad descriptions


def _tree(folder: Path) -> dict[str, bytes]:
    """Every file under ``folder`` with its bytes (what must survive a refused run)."""
    return {
        p.relative_to(folder).as_posix(): p.read_bytes()
        for p in sorted(folder.rglob('*'))
        if p.is_file()
    }


@pytest.mark.parametrize('target', ['cwd', 'bag', 'inside_bag'])
def test_force_never_removes_the_input_its_folder_or_the_current_directory(
    tmp_path, capsys, monkeypatch, target
):
    work = tmp_path / 'work'
    work.mkdir()
    bag = make_good_bag(work)
    (work / 'notes.txt').write_text('my notes')
    monkeypatch.chdir(work)
    out = {'cwd': Path('.'), 'bag': bag, 'inside_bag': bag / 'sub'}[target]
    before = _tree(tmp_path)
    code, err = run_main(capsys, [bag, '-o', out, '--force', '--no-plots'])
    assert code == EXIT_BAD_INPUT
    expected = {
        'cwd': 'is the current directory',
        'bag': 'is the input',
        'inside_bag': 'is inside the input',
    }[target]
    assert expected in err and 'Traceback' not in err
    assert _tree(tmp_path) == before
    assert not list(tmp_path.rglob('.*partial-*'))


def test_force_refuses_a_parent_of_the_input_from_elsewhere(tmp_path, capsys, monkeypatch):
    work = tmp_path / 'work'
    work.mkdir()
    bag = make_good_bag(work)
    monkeypatch.chdir(tmp_path)
    code, err = run_main(capsys, [bag, '-o', work, '--force'])
    assert code == EXIT_BAD_INPUT and 'contains the input' in err
    assert (bag / 'metadata.yaml').is_file()


def test_force_keeps_files_the_tool_did_not_write_in_its_own_output(tmp_path, capsys):
    bag = make_good_bag(tmp_path)
    out = tmp_path / 'out'
    assert run_main(capsys, [bag, '-o', out, '--no-plots'])[0] == 0
    (out / 'my_analysis.ipynb').write_text('{}')
    code, err = run_main(capsys, [bag, '-o', out, '--force', '--no-plots'])
    assert (
        code == EXIT_BAD_INPUT
        and 'holds files these tools did not write (my_analysis.ipynb)' in err
    )
    assert (out / 'my_analysis.ipynb').read_text() == '{}' and (out / 'loads.csv').is_file()


def test_force_refuses_a_file_and_a_symbolic_link(tmp_path, capsys):
    bag = make_good_bag(tmp_path)
    a_file = tmp_path / 'results'
    a_file.write_text('keep')
    link = tmp_path / 'link'
    link.symlink_to(tmp_path / 'elsewhere', target_is_directory=True)
    code, err = run_main(capsys, [bag, '-o', a_file, '--force'])
    assert (
        code == EXIT_BAD_INPUT
        and 'exists and is not a directory' in err
        and a_file.read_text() == 'keep'
    )
    code, err = run_main(capsys, [bag, '-o', link, '--force'])
    assert code == EXIT_BAD_INPUT and 'is a symbolic link' in err and link.is_symlink()


def test_help_says_what_it_may_overwrite(capsys):
    text = help_text(main, capsys)
    assert (
        'only one these tools wrote' in text
        and 'never an input' in text
        and 'current directory' in text
    )


def test_sigterm_removes_the_partial_directory_like_sigint(tmp_path):
    """
    The child sends itself SIGTERM while the output bag is being written.

    A deterministic moment inside the run, with the hidden .partial-* directory present.
    """
    import subprocess
    import sys

    bag = make_good_bag(tmp_path)
    out = tmp_path / 'out'
    code = (
        'import os, signal, sys\n'
        'from manip_kinematics.tools import bag as bagio, process_bag\n'
        'original = bagio.OutputBagWriter.write\n'
        'def write(self, *args):\n'
        '    original(self, *args)\n'
        "    assert [p for p in os.listdir(sys.argv[2]) if '.partial-' in p]\n"
        '    os.kill(os.getpid(), signal.SIGTERM)\n'
        'bagio.OutputBagWriter.write = write\n'
        "sys.exit(process_bag.main([sys.argv[1], '-o', sys.argv[3], '--quiet', "
        "'--chunk', '10']))\n"
    )
    result = subprocess.run([sys.executable, '-c', code, str(bag), str(tmp_path), str(out)],
                            capture_output=True, text=True, timeout=300)
    assert result.returncode == 143, result.stderr
    assert 'process_bag: terminated' in result.stderr and 'Traceback' not in result.stderr
    assert not out.exists()
    assert not [p for p in tmp_path.iterdir() if '.partial-' in p.name]


def test_one_absurd_sample_is_skipped_counted_and_located_and_the_run_finishes(tmp_path, capsys):
    stamps, q, qd, qdd = cubic_motion(2001)
    velocity = qd.copy()
    velocity[1000, 1] = 1e200  # at t = 1.000 s: message 1001
    bag = write_joint_state_bag(
        tmp_path / 'in', 'mcap', ['phi', 'theta1', 'theta2'], stamps, q, velocity
    )
    out = tmp_path / 'out'
    code, err = run_main(capsys, [bag, '-o', out, '--no-plots'])
    assert code == 0, err
    summary = json.loads((out / 'summary.json').read_text())
    assert summary['samples'] == 2000
    notes = summary['notes']
    assert notes['skipped']['absurd_magnitude'] == 1
    sec, nanosec = divmod(int(stamps[1000]), NS)
    where = (
        f'message 1001, stamp {sec}.{nanosec:09d} s: absurd_magnitude: '
        "|velocity| of joint 'theta1' = 1e+200"
        ' > 10000'
    )
    assert notes['skipped samples (first ones)'] == [where]
    assert where in err and where in (out / 'summary.md').read_text()
    efforts = read_bag(out / OUTPUT_BAG)['/joint_efforts']
    assert len(efforts) == 2000
    assert stamps[1000] + BAG_DELAY_NS not in {t for t, _, _ in efforts}


def test_non_finite_and_absurd_positions_are_skipped_as_the_node_rejects_them(tmp_path, capsys):
    stamps, q, _, _ = cubic_motion(400)
    q[100, 0], q[200, 2], q[300, 1] = np.nan, -2e4, np.inf
    bag = write_joint_state_bag(tmp_path / 'in', 'mcap', ['phi', 'theta1', 'theta2'], stamps, q)
    code, err = run_main(capsys, [bag, '-o', tmp_path / 'out', '--no-plots'])
    assert code == 0, err
    notes = json.loads((tmp_path / 'out' / 'summary.json').read_text())['notes']
    assert notes['skipped']['non_finite'] == 2 and notes['skipped']['absurd_magnitude'] == 1
    located = notes['skipped samples (first ones)']
    assert [w.split(',')[0] for w in located] == ['message 101', 'message 201', 'message 301']
    assert (
        "position of joint 'phi' is nan" in located[0]
        and "|position| of joint 'theta2' = 20000 > 10000" in located[1]
    )


def test_a_hostile_description_exits_2_with_a_message_in_bounded_memory(tmp_path):
    from support.bounded_run import run_bounded
    import sys

    bag = make_good_bag(tmp_path)
    bomb = tmp_path / 'bomb.yaml'
    bomb.write_text(
        'a: &a ['
        + ', '.join(['0'] * 9)
        + ']\n'
        + ''.join(
            f'{c}: &{c} [' + ', '.join([f'*{p}'] * 9) + ']\n'
            for p, c in zip('abcdefghi', 'bcdefghij')
        ),
        encoding='utf-8',
    )
    deep = tmp_path / 'deep.yaml'
    deep.write_text('joints: ' + '[' * 3000 + ']' * 3000 + '\n', encoding='utf-8')
    # libyaml's scanner may refuse the deep one first ("exceeded maximum nesting depth"): either
    # way a message
    for description, message in ((bomb, 'nodes with aliases expanded'), (deep, 'nest')):
        result = run_bounded(
            [
                sys.executable,
                '-m',
                'manip_kinematics.tools.process_bag',
                str(bag),
                '-o',
                str(tmp_path / 'out'),
                '--description',
                str(description),
                '--quiet',
            ]
        )
        assert result.returncode == EXIT_BAD_INPUT, result.stderr[-2000:]
        assert message in result.stderr and 'Traceback' not in result.stderr


@pytest.mark.parametrize(
    'text, message',
    [
        (
            'rosbag2_bagfile_information: ' + '[' * 900 + ']' * 900 + '\n',
            'nested deeper than 64 levels',
        ),
        (
            'rosbag2_bagfile_information: {storage_identifier: mcap}\n'
            'rosbag2_bagfile_information: {}\n',
            'duplicate key',
        ),
    ],
)
def test_a_hostile_metadata_yaml_is_refused_with_a_message(tmp_path, capsys, text, message):
    bag = make_good_bag(tmp_path)
    (bag / 'metadata.yaml').write_text(text, encoding='utf-8')
    code, err = run_main(capsys, [bag, '-o', tmp_path / 'out'])
    assert code == EXIT_BAD_INPUT and 'unreadable metadata.yaml' in err and message in err


def test_awkward_joint_names_go_through_the_output_bag_and_the_report(tmp_path):
    """
    Joints named ``twist`` and ``joint-1`` (a report key and a name that is no topic token).

    Reactions/twist and reactions/joint_1 in the output bag, plots named by token, the report of
    that bag equal to the first.
    """
    names = ['twist', 'joint-1', 'efforts']
    text = (Path(__file__).parents[2] / 'config' / 'robots' /
            'angular_3dof.yaml').read_text(encoding='utf-8')
    for old, new in zip(['phi', 'theta1', 'theta2'], names):
        text = text.replace(f'name: {old}\n', f"name: '{new}'\n")
    description = write_description(tmp_path, text, 'awkward')
    assert load_description(description).joint_names == tuple(names)
    stamps, q, qd, _ = cubic_motion(300)
    bag = write_joint_state_bag(tmp_path / 'in', 'mcap', names, stamps, q, qd)
    first = process_bag(
        bag, tmp_path / 'out', description=description, progress=False, plots=True, csv=False
    )
    topics = read_bag(tmp_path / 'out' / OUTPUT_BAG)
    assert {'/reactions/twist', '/reactions/joint_1', '/reactions/efforts'} <= set(topics)
    assert (tmp_path / 'out' / 'joint_joint_1.png').is_file()
    again = report_from_outputs_bag(
        tmp_path / 'out' / OUTPUT_BAG,
        tmp_path / 'report',
        description=description,
        progress=False,
        plots=False,
    )
    assert again.samples == first.samples
    for a, b in zip(again.joints, first.joints):
        assert a.name == b.name and a.peak_force.value == pytest.approx(
            b.peak_force.value, rel=1e-15
        )


def test_the_magnitude_limits_follow_the_node_parameters_given(tmp_path, capsys):
    stamps, q, _, _ = cubic_motion(300)
    q[150, 1] = 50.0  # within the node's default 1e4, beyond a limit of 10 rad
    bag = write_joint_state_bag(tmp_path / 'in', 'mcap', ['phi', 'theta1', 'theta2'], stamps, q)
    assert run_main(capsys, [bag, '-o', tmp_path / 'a', '--no-plots'])[0] == 0
    assert json.loads((tmp_path / 'a' / 'summary.json').read_text())['samples'] == 300
    code, err = run_main(
        capsys, [bag, '-o', tmp_path / 'b', '--no-plots', '--max-abs-position', '10']
    )
    assert code == 0 and "|position| of joint 'theta1' = 50 > 10" in err
    assert json.loads((tmp_path / 'b' / 'summary.json').read_text())['samples'] == 299
    code, err = run_main(capsys, [bag, '-o', tmp_path / 'c', '--max-abs-velocity', '-1'])
    assert code == EXIT_BAD_INPUT and '--max-abs-velocity must be a finite number > 0' in err


# --- joint_state_broadcaster's NaN convention, as in the live node ------------------------------

JOINTS = ['phi', 'theta1', 'theta2']


def csv_columns(out: Path, suffix: str) -> np.ndarray:
    """Return the ``<joint>.<suffix>`` columns of loads.csv, in JOINTS order."""
    header = (out / 'loads.csv').read_text().splitlines()[0].split(',')
    data = np.genfromtxt(out / 'loads.csv', delimiter=',', skip_header=1)
    return np.column_stack([data[:, [h.split(' ')[0] for h in header].index(f'{j}.{suffix}')]
                            for j in JOINTS])


def test_position_only_broadcaster_bag_is_differentiated_not_skipped(tmp_path):
    """A position-only joint_state_broadcaster sends NaN in every velocity and effort slot."""
    stamps, q, qd, qdd = cubic_motion(400)
    nan = np.full(q.shape, np.nan)
    bag = write_joint_state_bag(tmp_path / 'in', 'mcap', JOINTS, stamps, q, nan, efforts=nan)
    summary = process_bag(bag, tmp_path / 'out', progress=False, plots=False, csv=True)
    assert summary.samples == 400
    notes = json.loads((tmp_path / 'out' / 'summary.json').read_text())
    assert sum(notes['notes']['skipped'].values()) == 0
    assert notes['settings']['velocity source'] == 'differentiated positions'
    np.testing.assert_allclose(
        csv_columns(tmp_path / 'out', 'qd'), qd, rtol=0, atol=EXACT_TOLERANCE
    )
    np.testing.assert_allclose(csv_columns(tmp_path / 'out', 'qdd'), qdd, rtol=0, atol=1e-6)


@pytest.mark.parametrize('serializer', ['rosbags', 'rclpy'])
def test_mixed_broadcaster_bag_uses_measured_velocities_and_positions_joint_by_joint(
    tmp_path, serializer
):
    """
    Velocities measured for some joints only (joint_state_broadcaster's NaN), against Pinocchio.

    theta1 has no velocity interface (NaN); phi's measured velocity is deliberately off by
    0.01 rad/s so that its use is visible; efforts are NaN.
    """
    from support.reference_pinocchio import build, reference

    stamps, q, qd, qdd = cubic_motion(300)
    measured = qd.copy()
    measured[:, 0] += 0.01
    measured[:, 1] = np.nan
    bag = write_joint_state_bag(tmp_path / 'in', 'mcap', JOINTS, stamps, q, measured,
                                serializer=serializer, efforts=np.full(q.shape, np.nan))
    out = tmp_path / 'out'
    process_bag(bag, out, progress=False, plots=False, csv=True)
    settings = json.loads((out / 'summary.json').read_text())['settings']
    assert settings['velocity source'] == ('phi: measured; theta1: differentiated positions; '
                                           'theta2: measured')
    want_qd = np.column_stack([qd[:, 0] + 0.01, qd[:, 1], qd[:, 2]])
    np.testing.assert_allclose(csv_columns(out, 'qd'), want_qd, rtol=0, atol=EXACT_TOLERANCE)
    np.testing.assert_allclose(csv_columns(out, 'qdd'), qdd, rtol=0, atol=1e-6)
    arm, recorded = build(load_description('angular_3dof')), read_bag(out / OUTPUT_BAG)
    for k in (0, 9, 150, len(stamps) - 1):
        ref = reference(arm, q[k], want_qd[k], qdd[k])
        twist = STORE.deserialize_cdr(recorded['/' + contract.TWIST_STAMPED_TOPIC][k][1],
                                      contract.TWIST_STAMPED_TYPE).twist
        np.testing.assert_allclose([twist.linear.x, twist.linear.y, twist.linear.z], ref.velocity,
                                   rtol=0, atol=PINOCCHIO_TOLERANCE)
        efforts = STORE.deserialize_cdr(recorded['/' + contract.EFFORTS_TOPIC][k][1],
                                        contract.JOINT_STATE_TYPE)
        np.testing.assert_allclose(efforts.effort, ref.effort, rtol=0, atol=1e-6)


def test_a_velocity_nan_in_some_messages_takes_the_position_derivative_there(tmp_path):
    """
    Per sample and joint: phi's qd is the position derivative exactly where it is NaN.

    phi's velocity is NaN in messages 101..120 only, and measured (off by 0.01) elsewhere.
    """
    stamps, q, qd, qdd = cubic_motion(300)
    measured = qd.copy()
    measured[:, 0] += 0.01
    measured[100:120, 0] = np.nan
    bag = write_joint_state_bag(tmp_path / 'in', 'sqlite3', JOINTS, stamps, q, measured)
    process_bag(bag, tmp_path / 'out', progress=False, plots=False, chunk=37, csv=True)
    got = csv_columns(tmp_path / 'out', 'qd')[:, 0]
    want = qd[:, 0] + 0.01
    want[100:120] = qd[100:120, 0]
    np.testing.assert_allclose(got, want, rtol=0, atol=EXACT_TOLERANCE)
    settings = json.loads((tmp_path / 'out' / 'summary.json').read_text())['settings']
    assert settings['velocity source'].startswith(
        'phi: differentiated positions where NaN (20 of 300 samples); theta1: measured')


def _node_reason(stamp: int, names, position, velocity, effort) -> str:
    """Return the live node's rule for one message: a fresh JointStream's rejection, or ""."""
    from manip_kinematics.errors import JointStateError
    from manip_kinematics.stream.joint_stream import JointStream

    try:
        JointStream(JOINTS).push(stamp, stamp + BAG_DELAY_NS, names, position, velocity, effort)
    except JointStateError as error:
        return error.reason
    return ''


def test_skipped_samples_are_those_the_live_node_rejects(tmp_path):
    """
    Random faults (NaN, inf, absurd values in each field, negative stamps) through a real bag.

    Each message is skipped, for the reason, exactly when the live node's stream rejects it.
    """
    stamps, q, qd, _ = cubic_motion(600)
    velocity, effort = qd.copy(), np.zeros(q.shape)
    rng = np.random.default_rng(7)
    faults = [np.nan, np.inf, -np.inf, 3e4, 2e7]
    fields = {'position': q, 'velocity': velocity, 'effort': effort}
    rows = rng.choice(np.arange(20, 580), size=120, replace=False)
    for row in rows:
        field_values = fields[rng.choice(list(fields))]
        field_values[row, rng.integers(3)] = faults[rng.integers(len(faults))]
    bag_ns = stamps + BAG_DELAY_NS
    stamps[rows[:5]] = -stamps[rows[:5]]
    bag = write_joint_state_bag(
        tmp_path / 'in', 'mcap', JOINTS, stamps, q, velocity, efforts=effort, bag_ns=bag_ns
    )
    summary = process_bag(bag, tmp_path / 'out', progress=False, plots=False, csv=True)
    want: dict[str, int] = {}
    for k in range(len(stamps)):
        reason = _node_reason(int(stamps[k]), JOINTS, q[k].tolist(), velocity[k].tolist(),
                              effort[k].tolist())
        want[reason] = want.get(reason, 0) + 1
    notes = json.loads((tmp_path / 'out' / 'summary.json').read_text())['notes']
    got = {reason: count for reason, count in notes['skipped'].items() if count}
    usable = want.pop('')
    assert got == want and summary.samples == usable
    assert want.keys() >= {'negative_stamp', 'non_finite', 'absurd_magnitude'}
    assert 'only NaN marks an absent interface' in ' '.join(notes['skipped samples (first ones)'])


def test_skip_notes_use_the_live_node_words(tmp_path):
    stamps, q, qd, _ = cubic_motion(200)
    velocity, effort = qd.copy(), np.full(q.shape, np.nan)
    velocity[50, 1], effort[60, 2] = np.inf, -np.inf
    bag = write_joint_state_bag(
        tmp_path / 'in', 'mcap', JOINTS, stamps, q, velocity, efforts=effort
    )
    process_bag(bag, tmp_path / 'out', progress=False, plots=False, csv=True)
    located = json.loads((tmp_path / 'out' / 'summary.json').read_text())['notes'][
        'skipped samples (first ones)']
    assert [w.split(': ', 1)[1] for w in located] == [
        "non_finite: velocity of joint 'theta1' is inf (only NaN marks an absent interface)",
        "non_finite: effort of joint 'theta2' is -inf (only NaN marks an absent interface)",
    ]


@pytest.mark.parametrize('wrench_frame', ['link', 'base'])
def test_frame_prefix_is_prepended_to_every_frame_id_of_the_output_bag(
    tmp_path, capsys, wrench_frame
):
    """
    ``--frame-prefix``: the node's frame_prefix rule.

    A plain concatenation, as robot_state_publisher's.
    """
    stamps, q, qd, _ = cubic_motion(60)
    bag = write_joint_state_bag(tmp_path / 'in', 'mcap', JOINTS, stamps, q, qd)
    out = tmp_path / 'out'
    code, err = run_main(capsys, [bag, '-o', out, '--no-plots', '--wrench-frame', wrench_frame,
                                  '--frame-prefix', 'robot1/'])
    assert code == 0, err
    robot = load_description('angular_3dof')
    recorded = read_bag(out / OUTPUT_BAG)
    links = {j: 'robot1/' + joint.link.name for j, joint in zip(robot.joint_names, robot.joints)}
    base = 'robot1/' + robot.base_frame
    at_m = 'robot1/' + robot.gripper.name + '_base_axes'  # docs/frames.md
    want = {contract.TWIST_STAMPED_TOPIC: at_m, contract.ACCEL_STAMPED_TOPIC: at_m,
            contract.TWIST_LOCAL_STAMPED_TOPIC: 'robot1/' + robot.gripper.name,
            contract.ACCEL_LOCAL_STAMPED_TOPIC: 'robot1/' + robot.gripper.name,
            contract.EFFORTS_TOPIC: base}
    for joint in robot.joint_names:
        want[contract.REACTIONS_PREFIX + joint] = (
            links[joint] if wrench_frame == 'link' else links[joint] + '_base_axes')
    for name, frame in want.items():
        entries = recorded['/' + name]
        assert {STORE.deserialize_cdr(e[1], e[2]).header.frame_id for e in entries} == {
            frame
        }, name
        assert len(entries) == 60
