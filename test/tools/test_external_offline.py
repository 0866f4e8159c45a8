"""
Loads from outside the arm offline.

``process_bag`` with a constant tool wrench or a WrenchStamped topic of the bag, the external
wrench estimate and the residuals it writes when the bag has efforts, and ``trajectory_loads`` with
a constant tool wrench.

Bags are real rosbag2 files written and read through rosbags; expected values come from Pinocchio
(``rnea(q, v, a, fext)``, ``data.f``, its own force transport), as in test_node_external.
"""

from __future__ import annotations

import csv
import json
from pathlib import Path

from manip_kinematics.model.description import load_description
from manip_kinematics.tools.common import EXIT_BAD_INPUT
from manip_kinematics.tools.external_io import MAX_ABS_WRENCH, ToolWrenchOptions
from manip_kinematics.tools.process_bag import main as process_bag_main
from manip_kinematics.tools.trajectory_loads import main as trajectory_main
from manip_kinematics.wire import output_table as contract
from manip_kinematics.wire.cdr import CDR_LITTLE_ENDIAN
import numpy as np
import pinocchio as pin
import pyarrow.parquet as pq
import pytest
from rosbags.highlevel import AnyReader
from rosbags.rosbag2 import StoragePlugin, Writer
from rosbags.typesys import get_typestore, Stores
from support.external_pinocchio import pin_efforts, pin_expected, pin_fext, WRENCH
from support.reference_pinocchio import build
import support.tool_wrench_timeline as timeline
import yaml

STORE = get_typestore(Stores.ROS2_JAZZY)
NS = 1_000_000_000
MS = 1_000_000
START_NS = 1_700_000_000 * NS
RATE_HZ = 200.0
COUNT = 80
TOLERANCE = 1e-6  # N, N m: savgol of order 3 is exact on the cubic motion
ROBOT = load_description('ur5e')


def cubic_motion(count: int = COUNT):
    """Stamps and ``q, qd, qdd`` of cubic joint motions about a regular ur5e pose."""
    stamps = START_NS + np.round(np.arange(count) * NS / RATE_HZ).astype(np.int64)
    t = ((stamps - stamps[0]) / NS)[:, None]
    c0 = np.array([0.3, -1.2, 1.4, -0.8, 1.1, 0.2])
    c1, c2, c3 = (
        np.array(v)
        for v in (
            [0.2, -0.1, 0.15, 0.1, -0.2, 0.3],
            [-0.3, 0.2, 0.1, -0.2, 0.25, 0.1],
            [0.1, -0.15, 0.2, 0.1, -0.1, 0.2],
        )
    )
    return (
        stamps,
        c0 + c1 * t + c2 * t**2 + c3 * t**3,
        c1 + 2 * c2 * t + 3 * c3 * t**2,
        2 * c2 + 6 * c3 * t,
    )


def header(stamp: int, frame_id: str = ''):
    types = STORE.types
    return types['std_msgs/msg/Header'](
        stamp=types['builtin_interfaces/msg/Time'](sec=stamp // NS, nanosec=stamp % NS),
        frame_id=frame_id,
    )


def write_bag(path: Path, stamps, q, qd, effort=None, wrenches=(), first_raw=None) -> Path:
    """
    Write a bag of JointState (measured velocities, efforts or none).

    For ``wrenches`` ``[(stamp, frame_id, values)]``, a /tool_wrench WrenchStamped topic; bag times
    0.25 ms after the stamps. ``first_raw``: bytes of a first /joint_states message before all.
    """
    types = STORE.types
    writer = Writer(path, version=9, storage_plugin=StoragePlugin.MCAP)
    writer.open()
    joints = writer.add_connection('/joint_states', contract.JOINT_STATE_TYPE, typestore=STORE)
    tool = (
        writer.add_connection('/tool_wrench', contract.WRENCH_STAMPED_TYPE, typestore=STORE)
        if wrenches
        else None
    )
    if first_raw is not None:
        writer.write(joints, int(stamps[0]) - MS, first_raw)
    events = [(int(s), 0, k) for k, s in enumerate(stamps)] + [
        (int(w[0]), 1, k) for k, w in enumerate(wrenches)
    ]
    for stamp, kind, k in sorted(events):
        if kind == 0:
            message = types[contract.JOINT_STATE_TYPE](
                header=header(stamp),
                name=list(ROBOT.joint_names),
                position=q[k],
                velocity=qd[k],
                effort=np.array([], dtype=np.float64) if effort is None else effort[k],
            )
            writer.write(
                joints,
                stamp + 250_000,
                bytes(STORE.serialize_cdr(message, contract.JOINT_STATE_TYPE)),
            )
        else:
            w_stamp, frame, values = wrenches[k]
            vector = types['geometry_msgs/msg/Vector3']
            message = types[contract.WRENCH_STAMPED_TYPE](
                header=header(w_stamp, frame),
                wrench=types['geometry_msgs/msg/Wrench'](
                    force=vector(*values[:3]), torque=vector(*values[3:])
                ),
            )
            writer.write(
                tool,
                w_stamp + 250_000,
                bytes(STORE.serialize_cdr(message, contract.WRENCH_STAMPED_TYPE)),
            )
    writer.close()
    return path


def read_topic(bag: Path, topic: str) -> dict[int, object]:
    """``{header stamp: message}`` of ``topic`` in a bag."""
    out = {}
    with AnyReader([bag], default_typestore=STORE) as reader:
        connections = [c for c in reader.connections if c.topic == topic]
        if not connections:  # (an empty list would read every topic)
            return out
        for connection, _, raw in reader.messages(connections=connections):
            message = reader.deserialize(raw, connection.msgtype)
            out[message.header.stamp.sec * NS + message.header.stamp.nanosec] = message
    return out


def run(capsys, bag: Path, out: Path, *extra) -> tuple[int, str]:
    code = process_bag_main(
        [
            str(bag),
            '-o',
            str(out),
            '--description',
            'ur5e',
            '--no-plots',
            '--quiet',
            *map(str, extra),
        ]
    )
    return code, capsys.readouterr().err


def wrench_of(message) -> np.ndarray:
    w = message.wrench
    return np.array([w.force.x, w.force.y, w.force.z, w.torque.x, w.torque.y, w.torque.z])


def motion_at(stamps, q, qd, qdd, stamp):
    k = int(np.flatnonzero(stamps == stamp)[0])
    return q[k], qd[k], qdd[k]


# --- the estimate from efforts ------------------------------------------------------------------


def test_process_bag_writes_the_estimate_and_residuals_when_the_bag_has_efforts(tmp_path, capsys):
    stamps, q, qd, qdd = cubic_motion()
    effort = np.array([pin_efforts(ROBOT, q[k], qd[k], qdd[k], WRENCH) for k in range(COUNT)])
    bag = write_bag(tmp_path / 'in', stamps, q, qd, effort)
    code, err = run(capsys, bag, tmp_path / 'out')
    assert code == 0, err
    out = tmp_path / 'out' / 'outputs_bag'
    wrenches = read_topic(out, '/' + contract.EXTERNAL_WRENCH_TOPIC)
    residuals = read_topic(out, '/' + contract.EFFORT_RESIDUAL_TOPIC)
    assert sorted(wrenches) == stamps.tolist() and sorted(residuals) == stamps.tolist()
    arm = build(ROBOT)
    for stamp in stamps[::7].tolist():
        qk, qdk, qddk = motion_at(stamps, q, qd, qdd, stamp)
        assert wrenches[stamp].header.frame_id == ROBOT.gripper.name
        np.testing.assert_allclose(wrench_of(wrenches[stamp]), WRENCH, rtol=0, atol=TOLERANCE)
        plain = pin.rnea(arm.model, arm.data, qk, qdk, qddk)
        want = pin_efforts(ROBOT, qk, qdk, qddk, WRENCH) - plain
        assert list(residuals[stamp].name) == list(ROBOT.joint_names)
        np.testing.assert_allclose(residuals[stamp].effort, want, rtol=0, atol=TOLERANCE)
    notes = json.loads((tmp_path / 'out' / 'summary.json').read_text())['notes']
    assert notes['external wrench estimates'] == COUNT


def test_a_first_joint_state_without_efforts_does_not_decide_for_the_bag(tmp_path, capsys):
    stamps, q, qd, qdd = cubic_motion()
    effort = [pin_efforts(ROBOT, q[k], qd[k], qdd[k], WRENCH) for k in range(COUNT)]
    effort[0] = np.array([], dtype=np.float64)
    bag = write_bag(tmp_path / 'in', stamps, q, qd, effort)
    code, err = run(capsys, bag, tmp_path / 'out')
    assert code == 0, err
    wrenches = read_topic(tmp_path / 'out' / 'outputs_bag', '/' + contract.EXTERNAL_WRENCH_TOPIC)
    assert sorted(wrenches) == stamps.tolist()[1:]
    for stamp in stamps.tolist()[1::9]:
        np.testing.assert_allclose(wrench_of(wrenches[stamp]), WRENCH, rtol=0, atol=TOLERANCE)


def test_a_corrupt_first_joint_state_is_reported_by_its_place_not_a_traceback(tmp_path, capsys):
    stamps, q, qd, qdd = cubic_motion(30)
    effort = np.array([pin_efforts(ROBOT, q[k], qd[k], qdd[k], WRENCH) for k in range(30)])
    raw = bytes(CDR_LITTLE_ENDIAN) + b'\xff' * 40  # a name count far past the end
    bag = write_bag(tmp_path / 'in', stamps, q, qd, effort, first_raw=raw)
    code, err = run(capsys, bag, tmp_path / 'out')
    assert code == EXIT_BAD_INPUT, err
    assert 'message 1 on /joint_states' in err and 'cannot be deserialised' in err
    assert 'Traceback' not in err and not (tmp_path / 'out').exists()


def test_a_bag_whose_every_sample_is_refused_says_why(tmp_path, capsys):
    stamps, q, qd, _ = cubic_motion(30)
    bag = write_bag(tmp_path / 'in', stamps, q, qd, np.full((30, 6), 1e12))
    code, err = run(capsys, bag, tmp_path / 'out')
    assert code == EXIT_BAD_INPUT, err
    assert 'no usable JointState samples: 30 message(s), skipped 30 absurd_magnitude' in err, err
    assert 'message 1, stamp' in err and not (tmp_path / 'out').exists()


def test_no_estimate_topics_for_a_bag_without_efforts(tmp_path, capsys):
    stamps, q, qd, _ = cubic_motion()
    bag = write_bag(tmp_path / 'in', stamps, q, qd)
    code, err = run(capsys, bag, tmp_path / 'out')
    assert code == 0, err
    out = tmp_path / 'out' / 'outputs_bag'
    assert read_topic(out, '/' + contract.EFFORTS_TOPIC)  # positive control: the outputs are there
    assert read_topic(out, '/' + contract.EXTERNAL_WRENCH_TOPIC) == {}
    notes = json.loads((tmp_path / 'out' / 'summary.json').read_text())['notes']
    assert notes['external wrench estimates'].startswith('none')


# --- tool wrench --------------------------------------------------------------------------------


def assert_efforts_match(out: Path, stamps, q, qd, qdd, frame_of_stamp) -> None:
    """
    joint_efforts and base-axes-free checks.

    Efforts of each sample against Pinocchio with the wrench ``frame_of_stamp(stamp)`` names
    (``None``: no wrench).
    """
    efforts = read_topic(out / 'outputs_bag', '/' + contract.EFFORTS_TOPIC)
    assert sorted(efforts) == stamps.tolist()
    for stamp in stamps.tolist():
        qk, qdk, qddk = motion_at(stamps, q, qd, qdd, stamp)
        frame = frame_of_stamp(stamp)
        fext = None if frame is None else pin_fext(build(ROBOT), qk, frame, ROBOT, WRENCH)
        want = pin_expected(ROBOT, qk, qdk, qddk, fext)[contract.EFFORTS_TOPIC]
        np.testing.assert_allclose(
            efforts[stamp].effort, want, rtol=0, atol=TOLERANCE, err_msg=f'{stamp}'
        )


@pytest.mark.parametrize('frame_kind', ['base', 'link', 'gripper'])
def test_constant_tool_wrench_gives_pinocchio_rnea_with_fext(tmp_path, capsys, frame_kind):
    frame = {'base': ROBOT.base_frame, 'link': ROBOT.link_names[3], 'gripper': ROBOT.gripper.name}[
        frame_kind
    ]
    stamps, q, qd, qdd = cubic_motion(40)
    bag = write_bag(tmp_path / 'in', stamps, q, qd)
    code, err = run(
        capsys,
        bag,
        tmp_path / 'out',
        '--tool-wrench',
        *(-WRENCH),
        '--tool-wrench-frame',
        frame,
        '--tool-wrench-convention',
        'by_gripper',
    )
    assert code == 0, err
    assert_efforts_match(tmp_path / 'out', stamps, q, qd, qdd, lambda _: frame)
    reactions = read_topic(
        tmp_path / 'out' / 'outputs_bag', '/' + contract.REACTIONS_PREFIX + ROBOT.joint_names[1]
    )
    stamp = int(stamps[17])
    qk, qdk, qddk = motion_at(stamps, q, qd, qdd, stamp)
    want = pin_expected(ROBOT, qk, qdk, qddk, pin_fext(build(ROBOT), qk, frame, ROBOT, WRENCH))
    force, _ = want[contract.REACTIONS_PREFIX + ROBOT.joint_names[1]]
    # reactions go out in link axes by default: compare magnitudes (axes-free)
    got = reactions[stamp].wrench.force
    assert np.linalg.norm([got.x, got.y, got.z]) == pytest.approx(
        np.linalg.norm(force), abs=TOLERANCE
    )


def test_tool_wrench_topic_uses_the_newest_fresh_wrench_and_counts_the_rest(tmp_path, capsys):
    stamps, q, qd, qdd = cubic_motion()
    gripper, link = ROBOT.gripper.name, ROBOT.link_names[2]
    wrenches = [
        (int(stamps[0]) - 2 * MS, gripper, WRENCH),  # used by samples 0..19 (0.1 s at 200 Hz)
        (int(stamps[30]) - 1 * MS, 'sensor_link', WRENCH),  # unknown frame: refused
        (int(stamps[40]) - 1 * MS, link, WRENCH),  # used by samples 40..59
        (
            int(stamps[60]) - 1 * MS,
            link,
            [np.nan, 0, 0, 0, 0, 0],
        ),  # refused; the link one goes stale
    ]
    bag = write_bag(tmp_path / 'in', stamps, q, qd, wrenches=wrenches)
    code, err = run(capsys, bag, tmp_path / 'out', '--tool-wrench-topic', '/tool_wrench')
    assert code == 0, err
    index = {int(s): k for k, s in enumerate(stamps)}

    def frame_of(stamp):
        k = index[stamp]
        age = {gripper: stamp - wrenches[0][0], link: stamp - wrenches[2][0]}
        if k >= 40 and age[link] <= 100 * MS:
            return link
        if k < 40 and age[gripper] <= 100 * MS:
            return gripper
        return None

    assert_efforts_match(tmp_path / 'out', stamps, q, qd, qdd, frame_of)
    used = sum(frame_of(int(s)) is not None for s in stamps)
    assert 0 < used < COUNT
    notes = json.loads((tmp_path / 'out' / 'summary.json').read_text())['notes']
    assert notes['samples with a tool wrench'] == used
    assert notes['tool wrench refused']['unknown_frame'] == 1
    assert notes['tool wrench refused']['non_finite'] == 1
    assert notes['samples without a tool wrench']['stale'] == COUNT - used


def write_timeline_bag(path: Path) -> Path:
    """
    Write support.tool_wrench_timeline as a bag: its arrival order is the bag order.

    Sample ``k`` at bag time ``stamp + 0.25 ms``; the wrenches that arrive before it from
    ``stamp - 0.5 ms`` on, 1 us apart.
    """
    types = STORE.types
    vector = types['geometry_msgs/msg/Vector3']
    writer = Writer(path, version=9, storage_plugin=StoragePlugin.MCAP)
    writer.open()
    joints = writer.add_connection('/joint_states', contract.JOINT_STATE_TYPE, typestore=STORE)
    tool = writer.add_connection('/tool_wrench', contract.WRENCH_STAMPED_TYPE, typestore=STORE)
    for k, wrenches in timeline.timeline():
        stamp = timeline.sample_stamp(k)
        for j, w in enumerate(wrenches):
            message = types[contract.WRENCH_STAMPED_TYPE](
                header=header(w.stamp, timeline.frame_name(ROBOT, w.frame_kind)),
                wrench=types['geometry_msgs/msg/Wrench'](
                    force=vector(*WRENCH[:3]), torque=vector(*WRENCH[3:])),
            )
            writer.write(tool, stamp - 500_000 + 1000 * j,
                         bytes(STORE.serialize_cdr(message, contract.WRENCH_STAMPED_TYPE)))
        message = types[contract.JOINT_STATE_TYPE](
            header=header(stamp), name=list(ROBOT.joint_names),
            position=np.array(timeline.POSE), velocity=np.zeros(6),
            effort=np.array([], dtype=np.float64),
        )
        writer.write(joints, stamp + 250_000,
                     bytes(STORE.serialize_cdr(message, contract.JOINT_STATE_TYPE)))
    writer.close()
    return path


def test_wrenches_an_hour_ahead_lock_nothing_out_and_the_choice_is_the_nodes(tmp_path, capsys):
    """The timeline test_node_external runs through the node, here through process_bag."""
    bag = write_timeline_bag(tmp_path / 'in')
    code, err = run(capsys, bag, tmp_path / 'out', '--tool-wrench-topic', '/tool_wrench')
    assert code == 0, err
    efforts = read_topic(tmp_path / 'out' / 'outputs_bag', '/' + contract.EFFORTS_TOPIC)
    expected = timeline.expected_frame_kinds()
    assert sorted(efforts) == sorted(expected)
    q = np.array(timeline.POSE)
    for stamp, kind in expected.items():
        fext = (None if kind is None
                else pin_fext(build(ROBOT), q, timeline.frame_name(ROBOT, kind), ROBOT, WRENCH))
        want = pin_expected(ROBOT, q, np.zeros(6), np.zeros(6), fext)[contract.EFFORTS_TOPIC]
        np.testing.assert_allclose(efforts[stamp].effort, want, rtol=0, atol=TOLERANCE,
                                   err_msg=f'sample at {stamp}: expected wrench {kind}')
    notes = json.loads((tmp_path / 'out' / 'summary.json').read_text())['notes']
    used = sum(kind is not None for kind in expected.values())
    assert notes['samples with a tool wrench'] == used
    assert notes['samples without a tool wrench']['stale'] == timeline.COUNT - used
    assert notes['tool wrench refused']['future'] > 0
    assert notes['tool wrench messages'] == 2 * timeline.FLOOD + 4


@pytest.mark.parametrize(
    ('args', 'says'),
    [
        (['--tool-wrench', 1, 2, 3, 4, 5, 6, '--tool-wrench-frame', 'nowhere'], "'nowhere'"),
        (['--tool-wrench', 1, 2, 3, 4, 5, 6, '--tool-wrench-topic', '/tool_wrench'], 'not both'),
        (['--tool-wrench', 'nan', 2, 3, 4, 5, 6], '--tool-wrench must be 6 finite numbers'),
        (['--tool-wrench', 2 * MAX_ABS_WRENCH, 2, 3, 4, 5, 6], 'a component above'),
        (['--tool-wrench-topic', '/missing'], '/missing'),
        (['--tool-wrench-topic', ''], "--tool-wrench-topic '' names no topic"),
        (['--tool-wrench-topic', '/tool_wrench', '--tool-wrench-max-age', '1e308'],
         '--tool-wrench-max-age must be a number of seconds in (0, 1e+10], got 1e+308'),
        (['--tool-wrench-topic', '/tool_wrench', '--tool-wrench-max-age', 'inf'],
         '--tool-wrench-max-age must be a number of seconds'),
        (['--tool-wrench-topic', '/tool_wrench', '--tool-wrench-frame', 'base'],
         '--tool-wrench-frame needs --tool-wrench (a --tool-wrench-topic message names its frame'),
    ],
)
def test_bad_tool_wrench_options_stop_with_a_message_and_leave_nothing(
    tmp_path, capsys, args, says
):
    stamps, q, qd, _ = cubic_motion(30)
    bag = write_bag(tmp_path / 'in', stamps, q, qd)
    code, err = run(capsys, bag, tmp_path / 'out', *args)
    assert code == EXIT_BAD_INPUT
    assert says in err and 'Traceback' not in err
    assert not (tmp_path / 'out').exists()


def test_tool_wrench_option_problems_are_keyed_by_option():
    bad = ToolWrenchOptions(values=(float('nan'),) + (0.0,) * 5, frame='nowhere', max_age_s=0.0)
    assert [p.path for p in bad.problems(ROBOT)] == [
        'tool_wrench', 'tool_wrench_frame', 'tool_wrench_max_age']
    assert ToolWrenchOptions(values=(0.0,) * 6).problems(ROBOT) == []


def test_trajectory_loads_with_a_constant_tool_wrench(tmp_path, capsys):
    trajectory = {
        'joint_names': list(ROBOT.joint_names),
        'points': [
            {
                'positions': [0.3, -1.2, 1.4, -0.8, 1.1, 0.2],
                'velocities': [0.0] * 6,
                'accelerations': [0.0] * 6,
                'time_from_start': {'sec': 0, 'nanosec': 0},
            },
            {
                'positions': [0.5, -1.0, 1.2, -0.6, 1.3, 0.4],
                'velocities': [0.1] * 6,
                'accelerations': [0.2] * 6,
                'time_from_start': {'sec': 1, 'nanosec': 0},
            },
        ],
    }
    path = tmp_path / 'traj.yaml'
    path.write_text(yaml.safe_dump(trajectory), encoding='utf-8')
    frame = ROBOT.link_names[4]
    code = trajectory_main(
        [
            str(path),
            '-o',
            str(tmp_path / 'out'),
            '--description',
            'ur5e',
            '--no-plots',
            '--tool-wrench',
            *map(str, WRENCH),
            '--tool-wrench-frame',
            frame,
        ]
    )
    assert code == 0, capsys.readouterr().err
    refused = trajectory_main([
        str(path), '-o', str(tmp_path / 'refused'), '--description', 'ur5e',
        '--tool-wrench', *map(str, WRENCH), '--tool-wrench-frame', 'nowhere'])
    err = capsys.readouterr().err
    assert refused == EXIT_BAD_INPUT
    assert "--tool-wrench-frame names an unknown frame 'nowhere'" in err
    assert 'Traceback' not in err and not (tmp_path / 'refused').exists()
    with (tmp_path / 'out' / 'points.csv').open(encoding='utf-8') as file:
        rows = list(csv.DictReader(file))
    for row, point in zip(rows, trajectory['points']):
        qk, qdk, qddk = (
            np.array(point[key]) for key in ('positions', 'velocities', 'accelerations')
        )
        want = pin_expected(ROBOT, qk, qdk, qddk, pin_fext(build(ROBOT), qk, frame, ROBOT, WRENCH))
        got = [float(row[f'{j}.effort [N m]']) for j in ROBOT.joint_names]
        np.testing.assert_allclose(got, want[contract.EFFORTS_TOPIC], rtol=0, atol=1e-6)


#: The compiled kernel's frames against numpy's chain, through the fit (condition ~10 here).
KERNEL_AGREEMENT = 1e-12


def test_the_estimate_on_the_kernels_frames_is_the_estimate_on_numpys(tmp_path, capsys):
    stamps, q, qd, qdd = cubic_motion()
    effort = np.array([pin_efforts(ROBOT, q[k], qd[k], qdd[k], WRENCH) for k in range(COUNT)])
    bag = write_bag(tmp_path / 'in', stamps, q, qd, effort)
    tables = {}
    for path in ('numpy', 'compiled'):
        code, err = run(capsys, bag, tmp_path / path, '--kernel', path, '--format', 'parquet',
                        '--tool-wrench', *WRENCH, '--tool-wrench-frame', ROBOT.link_names[3])
        assert code == 0, err
        tables[path] = pq.read_table(tmp_path / path / 'outputs.parquet')
    names = tables['numpy'].column_names
    assert any(n.startswith('external_force.') for n in names)
    for name in names:
        want = tables['numpy'].column(name).to_numpy()
        got = tables['compiled'].column(name).to_numpy()
        scale = max(1.0, float(np.abs(want).max()))
        np.testing.assert_allclose(got, want, rtol=0, atol=KERNEL_AGREEMENT * scale, err_msg=name)
