"""
record_outputs: raw subscriptions into an MCAP rosbag2 (real rclpy + DDS, private Context).

Then process_bag and the report on the recording.
"""

from __future__ import annotations

import math
from pathlib import Path

from conftest import help_text
import numpy as np
import pytest
import yaml

pytest.importorskip('rosbags', reason='the offline extra (rosbags) is not installed')
rclpy = pytest.importorskip('rclpy')

from manip_kinematics.method.outputs import WrenchFrame  # noqa: E402, I100
from manip_kinematics.model.description import load_description  # noqa: E402
from manip_kinematics.tools.bag.writer import RawBagWriter  # noqa: E402
from manip_kinematics.tools.common import EXIT_BAD_INPUT  # noqa: E402
from manip_kinematics.tools.record import (  # noqa: E402
    main,
    make_recorder,
    message_class,
    recorded_topics,
)
from manip_kinematics.wire import output_table as contract  # noqa: E402, I100 - after the skip
from rclpy.qos import QoSProfile, ReliabilityPolicy  # noqa: E402
from rclpy.serialization import deserialize_message  # noqa: E402
from rosbags.highlevel import AnyReader  # noqa: E402
from rosbags.typesys import get_typestore, Stores  # noqa: E402

pytestmark = pytest.mark.ros
STORE = get_typestore(Stores.ROS2_JAZZY)
NS = 1_000_000_000


def read_raw(path: Path) -> dict[str, list[bytes]]:
    out: dict[str, list[bytes]] = {}
    with AnyReader([path], default_typestore=STORE) as reader:
        for connection, _, raw in reader.messages():
            out.setdefault(connection.topic, []).append(bytes(raw))
    return out


def test_recorded_topics_are_the_contract_plus_the_input_under_the_namespace():
    robot = load_description('angular_3dof')
    topics = recorded_topics('angular_3dof', WrenchFrame.BASE, '/cell_1')
    assert topics[0].name == '/cell_1/joint_states'
    assert [t.name for t in topics[1:]] == [
        '/cell_1/' + t.name for t in contract.output_topics(robot, WrenchFrame.BASE)
    ]
    assert (
        recorded_topics('angular_3dof', WrenchFrame.LINK, '/', with_input=False)[0].name
        == '/gripper/twist'
    )


def test_raw_recording_keeps_the_published_messages_and_the_offered_qos(ros, tmp_path):
    from conftest import joint_state

    topics = [t for t in recorded_topics('angular_3dof', WrenchFrame.LINK, ros.namespace)
              if t.type in (contract.JOINT_STATE_TYPE, contract.WRENCH_STAMPED_TYPE)][:2]
    peer = ros.node('publisher')
    best_effort = QoSProfile(depth=7, reliability=ReliabilityPolicy.BEST_EFFORT)
    publishers = {
        topics[0].name: peer.create_publisher(message_class(topics[0].type), topics[0].name, 10),
        topics[1].name: peer.create_publisher(
            message_class(topics[1].type), topics[1].name, best_effort
        ),
    }
    sent: dict[str, list] = {t.name: [] for t in topics}
    bag_dir = tmp_path / 'rec'
    bag = RawBagWriter(bag_dir)
    bag.open()
    recorder = ros.add(make_recorder(bag, topics, ros.context))
    assert ros.wait_for(
        lambda: not recorder.missing()
    ), f'no subscription for {recorder.missing()}'
    assert ros.wait_for(lambda: all(p.get_subscription_count() > 0 for p in publishers.values()))
    wrench_type = message_class(topics[1].type)
    for k in range(20):
        states = joint_state(
            ['phi', 'theta1', 'theta2'], 10 * NS + k, [0.1 * k, 0.2, math.pi], [1.0, 2.0, 3.0]
        )
        wrench = wrench_type()
        wrench.header.frame_id = 'upper_arm'
        wrench.header.stamp.sec = k
        wrench.wrench.force.x, wrench.wrench.torque.z = 1.5 * k, -0.25 * k
        for name, message in ((topics[0].name, states), (topics[1].name, wrench)):
            publishers[name].publish(message)
            sent[name].append(message)
            count = len(sent[name])
            assert ros.wait_for(
                lambda name=name, count=count: recorder.counts[name] >= count
            ), f'{name} not recorded'
    bag.close()
    recorded = read_raw(bag_dir)
    for topic in topics:
        messages = [
            deserialize_message(raw, message_class(topic.type)) for raw in recorded[topic.name]
        ]
        assert messages == sent[topic.name]
    info = yaml.safe_load((bag_dir / 'metadata.yaml').read_text())['rosbag2_bagfile_information']
    assert info['version'] == 9 and info['storage_identifier'] == 'mcap'
    offered = {
        e['topic_metadata']['name']: e['topic_metadata']['offered_qos_profiles']
        for e in info['topics_with_message_count']
    }
    (reliable,) = offered[topics[0].name]
    (lossy,) = offered[topics[1].name]
    # what discovery reports, as rosbag2 stores it (DDS does not carry history and depth)
    discovered = {
        name: recorder.get_publishers_info_by_topic(name)[0].qos_profile for name in publishers
    }
    assert (reliable['reliability'], reliable['durability']) == ('reliable', 'volatile')
    assert (lossy['reliability'], lossy['durability']) == ('best_effort', 'volatile')
    assert reliable['depth'] == discovered[topics[0].name].depth
    assert (
        reliable['deadline']['sec'] * NS + reliable['deadline']['nsec']
        == discovered[topics[0].name].deadline.nanoseconds
    )
    assert {e['message_count'] for e in info['topics_with_message_count']} == {20}


def test_recording_of_the_live_node_feeds_process_bag_and_the_report(ros, tmp_path):
    pytest.importorskip('manip_kinematics.ros.node', reason='the live node is not available')
    from conftest import ConstantAcceleration

    from manip_kinematics.tools.process_bag import process_bag
    from manip_kinematics.tools.report.recorded import report_from_outputs_bag

    node = ros.kinematics_node(description='angular_3dof')
    robot = node.robot
    topics = recorded_topics('angular_3dof', WrenchFrame.LINK, ros.namespace)
    bag_dir = tmp_path / 'rec'
    bag = RawBagWriter(bag_dir)
    bag.open()
    recorder = ros.add(make_recorder(bag, topics, ros.context))
    feeder = ros.node('feeder').create_publisher(
        message_class(contract.JOINT_STATE_TYPE), contract.INPUT_TOPIC, 10
    )
    assert ros.wait_for(
        lambda: not recorder.missing()
    ), f'no publisher seen for {recorder.missing()}'
    motion = ConstantAcceleration([0.1, 0.5, -0.4], [0.3, -0.2, 0.6], [0.8, -0.5, 0.7])
    messages, _ = motion.messages(list(robot.joint_names), 200.0, 60)
    ros.feed(node, feeder, messages)
    processed = node.stream_stats().processed
    assert processed > 0
    assert ros.wait_for(lambda: all(recorder.counts[t.name] >= processed for t in topics[1:]))
    assert ros.wait_for(lambda: recorder.counts[topics[0].name] >= len(messages))
    bag.close()
    report = report_from_outputs_bag(
        bag_dir, tmp_path / 'report', namespace=ros.namespace, progress=False
    )
    assert report.samples == processed
    offline = process_bag(
        bag_dir, tmp_path / 'offline', topic=f'{ros.namespace}/joint_states', progress=False,
        csv=True,
    )
    assert offline.samples == len(messages)
    # efforts are exact on this motion in both: the recorded live peak equals the offline value at
    # the same stamp (the live node starts publishing when its window is full)
    live_peaks = {j.name: j.peak_effort for j in report.joints}
    csv = np.genfromtxt(tmp_path / 'offline' / 'loads.csv', delimiter=',', skip_header=1)
    header = (tmp_path / 'offline' / 'loads.csv').read_text().splitlines()[0].split(',')
    stamps = np.loadtxt(
        tmp_path / 'offline' / 'loads.csv', delimiter=',', skiprows=1, usecols=1, dtype=np.int64
    )
    for name, peak in live_peaks.items():
        row = int(np.flatnonzero(stamps == peak.stamp_ns)[0])
        assert csv[row, header.index(f'{name}.effort [N m]')] == pytest.approx(
            peak.value, abs=1e-7
        )


def test_nothing_recorded_is_an_error_and_leaves_no_bag(tmp_path, capsys):
    out = tmp_path / 'rec'
    code = main(['-o', str(out), '--duration', '0.3', '--wait', '0.5',
                 '--namespace', '/nobody_publishes_here_%d' % id(out)])
    err = capsys.readouterr().err
    assert code == EXIT_BAD_INPUT
    assert 'record_outputs: error: nothing recorded in 0.3 s' in err and 'Traceback' not in err
    assert 'no message within the 0.5 s wait for the first one' in err
    assert list(tmp_path.iterdir()) == []


def test_the_duration_counts_from_the_first_message_not_from_the_start(ros, tmp_path):
    """
    The first message comes well after ``--duration`` has passed since the start.

    As with slow discovery under load: the recording still gets it, and those after it.
    """
    import threading
    import time

    from conftest import joint_state

    from manip_kinematics.tools.record import record_outputs

    duration = 0.3
    result: dict[str, object] = {}

    def run() -> None:
        try:
            result['counts'] = record_outputs(
                tmp_path / 'rec', duration=duration, wait=60.0, namespace=ros.namespace,
                description='angular_3dof')
        except Exception as error:  # noqa: BLE001 - reported by the assertion below
            result['error'] = error

    publisher = ros.node('late_feeder').create_publisher(
        message_class(contract.JOINT_STATE_TYPE), contract.INPUT_TOPIC, 10)
    started = time.monotonic()
    recorder = threading.Thread(target=run)
    recorder.start()
    try:
        # nothing is published until twice the duration has passed since the start
        ros.wait_for(lambda: time.monotonic() > started + 2 * duration)
        k = 0
        while recorder.is_alive() and time.monotonic() < started + 60.0:
            publisher.publish(
                joint_state(['phi', 'theta1', 'theta2'], 10 * NS + k, [0.1, 0.2, 0.3])
            )
            k += 1
            ros.wait_for(lambda: not recorder.is_alive(), timeout=0.01)
    finally:
        recorder.join(timeout=90.0)
    assert 'error' not in result, result.get('error')
    counts = result['counts']
    assert isinstance(counts, dict) and counts[f'{ros.namespace}/joint_states'] > 0
    recorded = read_raw(tmp_path / 'rec')
    assert (
        len(recorded[f'{ros.namespace}/joint_states']) == counts[f'{ros.namespace}/joint_states']
    )


def test_a_report_that_would_replace_the_recording_is_refused_before_recording(tmp_path, capsys):
    out = tmp_path / 'rec'
    for report in (out, tmp_path):
        code = main(['-o', str(out), '--report', str(report), '--force', '--duration', '0.1'])
        err = capsys.readouterr().err
        assert (
            code == EXIT_BAD_INPUT
            and '--report: output directory' in err
            and 'recording' not in err
        )
    assert list(tmp_path.iterdir()) == []


def test_force_never_replaces_the_current_directory(tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    (tmp_path / 'mine.txt').write_text('keep')
    assert main(['-o', '.', '--force', '--duration', '0.1']) == EXIT_BAD_INPUT
    assert 'is the current directory' in capsys.readouterr().err
    assert [p.name for p in tmp_path.iterdir()] == ['mine.txt']


def test_force_keeps_a_file_the_manifest_does_not_list_and_refuses_before_recording(
        tmp_path, capsys):
    from manip_kinematics.tools.common import MANIFEST

    out = tmp_path / 'rec'
    out.mkdir()
    (out / 'metadata.yaml').write_text('old recording\n')
    (out / MANIFEST).write_text('# written by record_outputs\nmetadata.yaml\n')
    (out / 'notes.txt').write_text('mine')
    code = main(['-o', str(out), '--force', '--duration', '0.1',
                 '--namespace', '/nobody_publishes_here_%d' % id(out)])
    err = capsys.readouterr().err
    assert code == EXIT_BAD_INPUT and 'holds files these tools did not write (notes.txt)' in err
    assert 'recording' not in err
    assert sorted(p.name for p in out.iterdir()) == sorted(
        ['metadata.yaml', MANIFEST, 'notes.txt']
    )
    assert (out / 'notes.txt').read_text() == 'mine'


def test_help_says_what_it_may_overwrite(capsys):
    text = help_text(main, capsys)
    assert (
        'only one these tools wrote' in text
        and 'never an input' in text
        and '(for -o and --report)' in text
    )


def test_offline_frame_prefix_gives_the_frame_ids_the_live_node_publishes(ros, tmp_path):
    """
    record_outputs keeps the node's bytes (frame ids included, it writes none of its own).

    Process_bag --frame-prefix on the recorded input writes the same frame id on every topic.
    """
    pytest.importorskip('manip_kinematics.ros.node', reason='the live node is not available')
    from conftest import ConstantAcceleration

    from manip_kinematics.tools.process_bag import process_bag

    node = ros.kinematics_node(description='angular_3dof', frame_prefix='robot1/',
                               wrench_frame='link')
    topics = recorded_topics('angular_3dof', WrenchFrame.LINK, ros.namespace)
    bag_dir = tmp_path / 'rec'
    bag = RawBagWriter(bag_dir)
    bag.open()
    recorder = ros.add(make_recorder(bag, topics, ros.context))
    feeder = ros.node('feeder').create_publisher(
        message_class(contract.JOINT_STATE_TYPE), contract.INPUT_TOPIC, 10)
    assert ros.wait_for(
        lambda: not recorder.missing()
    ), f'no publisher seen for {recorder.missing()}'
    motion = ConstantAcceleration([0.1, 0.5, -0.4], [0.3, -0.2, 0.6], [0.8, -0.5, 0.7])
    messages, _ = motion.messages(list(node.robot.joint_names), 200.0, 40)
    ros.feed(node, feeder, messages)
    processed = node.stream_stats().processed
    assert processed > 0
    assert ros.wait_for(lambda: all(recorder.counts[t.name] >= processed for t in topics[1:]))
    bag.close()
    process_bag(bag_dir, tmp_path / 'offline', topic=f'{ros.namespace}/joint_states',
                progress=False, plots=False, csv=False, frame_prefix='robot1/')

    def frame_ids(path: Path, prefix: str) -> dict[str, set[str]]:
        found: dict[str, set[str]] = {}
        with AnyReader([path], default_typestore=STORE) as reader:
            for connection, _, raw in reader.messages():
                message = STORE.deserialize_cdr(bytes(raw), connection.msgtype)
                header = getattr(message, 'header', None)
                if header is not None and connection.topic.startswith(prefix):
                    name = connection.topic[len(prefix):].lstrip('/')
                    found.setdefault(name, set()).add(header.frame_id)
        return found

    live = frame_ids(bag_dir, ros.namespace)
    live.pop('joint_states', None)  # the input, the feeder's frame id
    offline = frame_ids(tmp_path / 'offline' / 'outputs_bag', '/')
    assert live == offline
    stamped = [t for t in contract.output_topics(node.robot, WrenchFrame.LINK) if t.frame_id]
    assert len(live) == len(stamped) == 8
    assert all(i.startswith('robot1/') for ids in live.values() for i in ids)
