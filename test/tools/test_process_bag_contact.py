"""
process_bag --contact: the contact intervals of a recording, by the momentum observer.

The recording is the contact simulator's (:mod:`support.contact_sim`: Pinocchio's forward
dynamics of the UR5e with a known force at the gripper, the issue's sensor noise), written as a
JointState bag with positions, velocities and efforts.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

rosbags = pytest.importorskip('rosbags', reason='the offline extra (rosbags) is not installed')

from manip_kinematics.model.description import load_description  # noqa: E402, I100
from manip_kinematics.tools.common import EXIT_BAD_INPUT  # noqa: E402
from manip_kinematics.tools.process_bag import (  # noqa: E402
    ContactOptions,
    main,
    process_bag,
)
from manip_kinematics.wire import output_table as contract  # noqa: E402
from rosbags.rosbag2 import StoragePlugin, Writer  # noqa: E402
from rosbags.typesys import get_typestore, Stores  # noqa: E402
from support.contact_sim import ContactEvent, Recording, simulate, UR5E_HOME  # noqa: E402

STORE = get_typestore(Stores.ROS2_JAZZY)
NS = 1_000_000_000
START_NS = 1_700_000_000 * NS
CONTACT = ContactEvent(2.5, 3.2, (-12.0, 6.0, -14.0))
"""About 20 N at the gripper, after the 2 s calibration window."""
SAMPLE_PERIOD_NS = 2_000_000
"""500 Hz."""
DETECTION_DELAY = 0.020
"""The 20 N target of issue 22, s."""
RELEASE_WITHIN = 0.2
"""The contact interval ends this soon after the force, s."""
SETTLE = 0.1
"""s after the onset: five time constants 1/K_O at the default K_O = 50 1/s."""
TORQUE_RMS_TOLERANCE = 0.5
"""joint_external_torques against the simulator's tau_ext during the steady contact, rms per
joint, N m (docs/contact.md; as test/ros/test_node_contact.py)."""


def write_bag(path: Path, recording: Recording, names: tuple[str, ...]) -> Path:
    types = STORE.types
    writer = Writer(path, version=9, storage_plugin=StoragePlugin.MCAP)
    writer.open()
    connection = writer.add_connection('/joint_states', contract.JOINT_STATE_TYPE, typestore=STORE)
    for k, stamp in enumerate((START_NS + recording.stamps).tolist()):
        header = types['std_msgs/msg/Header'](
            stamp=types['builtin_interfaces/msg/Time'](sec=stamp // NS, nanosec=stamp % NS),
            frame_id='')
        message = types[contract.JOINT_STATE_TYPE](
            header=header, name=list(names), position=recording.q[k], velocity=recording.qd[k],
            effort=recording.effort[k])
        writer.write(connection, stamp + 250_000,
                     bytes(STORE.serialize_cdr(message, contract.JOINT_STATE_TYPE)))
    writer.close()
    return path


@pytest.fixture(scope='module')
def contact_recording() -> Recording:
    return simulate(load_description('ur5e'), 4.0, [CONTACT], seed=2, centre=UR5E_HOME,
                    integrator='euler')


@pytest.fixture(scope='module')
def contact_bag(tmp_path_factory: pytest.TempPathFactory, contact_recording: Recording) -> Path:
    return write_bag(tmp_path_factory.mktemp('contact') / 'bag', contact_recording,
                     load_description('ur5e').joint_names)


def test_the_summary_reports_the_contact_interval(contact_bag: Path, tmp_path: Path) -> None:
    summary = process_bag(contact_bag, tmp_path / 'out', description='ur5e', plots=False,
                          progress=False, contact=ContactOptions())
    notes = summary.notes
    assert notes['contacts'] == 1
    (interval,) = notes['contact intervals']
    span = interval.split(' s ')[0]
    start, end = (float(x) for x in span.split('-'))
    assert CONTACT.start <= start <= CONTACT.start + DETECTION_DELAY
    assert CONTACT.end - 0.002 <= end <= CONTACT.end + RELEASE_WITHIN
    assert 'shoulder_lift_joint' in interval
    assert notes['external estimator'].startswith('momentum_observer (K_O 50, ')
    assert '8 x rms of the first 2 s' in notes['contact thresholds']
    assert (tmp_path / 'out' / 'summary.json').read_text(encoding='utf-8').count(
        'contact intervals') == 1


def test_thresholds_by_hand_above_the_contact_report_none(contact_bag: Path,
                                                          tmp_path: Path) -> None:
    summary = process_bag(contact_bag, tmp_path / 'out', description='ur5e', plots=False,
                          progress=False, contact=ContactOptions(threshold=(100.0,)))
    assert summary.notes['contacts'] == 0
    assert summary.notes['contact intervals'] == ['none']
    assert summary.notes['contact thresholds'].startswith('100, 100, 100, 100, 100, 100 (given)')


def test_a_floor_above_the_calibrated_thresholds_is_every_threshold(
    contact_bag: Path, tmp_path: Path,
) -> None:
    floor = 100.0  # above 8 x rms of any joint's free-motion residual and the contact's torque
    summary = process_bag(contact_bag, tmp_path / 'out', description='ur5e', plots=False,
                          progress=False, contact=ContactOptions(floor=floor))
    assert summary.notes['contacts'] == 0
    assert summary.notes['contact thresholds'] == (
        '100, 100, 100, 100, 100, 100 (8 x rms of the first 2 s, at least 100)')


def test_a_bad_observer_gain_is_refused_naming_the_option(contact_bag: Path, tmp_path: Path,
                                                          capsys: pytest.CaptureFixture[str],
                                                          ) -> None:
    code = main([str(contact_bag), '-o', str(tmp_path / 'out'), '--description', 'ur5e',
                 '--contact', '--observer-gain', '50', '50', '0', '50', '50', '50', '--quiet'])
    assert code == EXIT_BAD_INPUT
    assert '--observer-gain[2] must be a number in (0, 10000]' in capsys.readouterr().err
    assert not (tmp_path / 'out').exists()


def test_contact_options_name_each_bad_option() -> None:
    problems = ContactOptions(gain=(50.0, 50.0), threshold=(1.0, -1.0), factor=0.0,
                              floor=-1.0).problems(6)
    paths = [p.path for p in problems]
    assert paths == ['observer_gain', 'contact_threshold', 'contact_threshold[1]',
                     'contact_factor', 'contact_floor']
    assert all(p.message for p in problems)


def read_outputs(path: Path) -> dict[str, list[tuple[int, object]]]:
    """Every message of a bag by topic: ``(bag time, message)``, in bag order."""
    from rosbags.highlevel import AnyReader

    read: dict[str, list[tuple[int, object]]] = {}
    with AnyReader([path], default_typestore=STORE) as reader:
        for connection, timestamp, raw in reader.messages():
            read.setdefault(connection.topic, []).append(
                (timestamp, STORE.deserialize_cdr(bytes(raw), connection.msgtype)))
    return read


def test_the_outputs_bag_has_a_contact_bool_per_sample_at_its_stamp(
    contact_bag: Path, contact_recording: Recording, tmp_path: Path,
) -> None:
    robot = load_description('ur5e')
    names = list(robot.joint_names)
    process_bag(contact_bag, tmp_path / 'out', description='ur5e', plots=False, csv=False,
                progress=False, contact=ContactOptions(), frame_prefix='arm/')
    read = read_outputs(tmp_path / 'out' / 'outputs_bag')
    stamps = (START_NS + contact_recording.stamps).tolist()
    flags = read['/gripper/contact']
    assert [timestamp for timestamp, _ in flags] == stamps  # one per sample, at its stamp
    contact = np.array([m.data for _, m in flags])
    t = contact_recording.times
    onset, release = int(np.argmax(t >= CONTACT.start)), int(np.argmax(t >= CONTACT.end))
    assert not contact[:onset].any()
    first = int(np.argmax(contact))
    assert 0 <= (first - onset) * SAMPLE_PERIOD_NS <= DETECTION_DELAY * NS
    assert contact[first:release].all()
    exceeding = np.array([[m.data for _, m in read[f'/contact/{j}']] for j in names]).T
    assert [timestamp for timestamp, _ in read['/contact/elbow_joint']] == stamps
    np.testing.assert_array_equal(contact, exceeding.any(axis=1))
    assert exceeding[first:release, names.index('shoulder_lift_joint')].any()
    # joint_external_torques: every sample but the first (the integral starts there)
    torques = read['/joint_external_torques']
    assert [m.header.stamp.sec * NS + m.header.stamp.nanosec for _, m in torques] == stamps[1:]
    assert [timestamp for timestamp, _ in torques] == [s + 250_000 for s in stamps[1:]]
    assert all(m.header.frame_id == 'arm/base' and list(m.name) == names for _, m in torques)
    effort = np.array([m.effort for _, m in torques])
    assert np.isfinite(effort).all()
    steady = np.flatnonzero((t >= CONTACT.start + SETTLE) & (t < CONTACT.end))
    error = effort[steady - 1] - contact_recording.external_torque[steady]
    assert (np.sqrt((error**2).mean(axis=0)) <= TORQUE_RMS_TOLERANCE).all()
    assert np.abs(contact_recording.external_torque[steady]).max() > 5 * TORQUE_RMS_TOLERANCE
    np.testing.assert_array_equal(torques[-1][1].position, contact_recording.q[-1])


def test_without_contact_the_outputs_bag_has_no_observer_topics(
    contact_bag: Path, tmp_path: Path,
) -> None:
    process_bag(contact_bag, tmp_path / 'out', description='ur5e', plots=False, csv=False,
                progress=False)
    topics = set(read_outputs(tmp_path / 'out' / 'outputs_bag'))
    assert '/gripper/external_wrench' in topics
    assert not topics & {'/gripper/contact', '/joint_external_torques', '/contact/elbow_joint'}


def test_report_only_reads_the_contact_interval_back_from_the_outputs_bag(
    contact_bag: Path, tmp_path: Path,
) -> None:
    from manip_kinematics.tools.report.recorded import report_from_outputs_bag

    process_bag(contact_bag, tmp_path / 'out', description='ur5e', plots=False, csv=False,
                progress=False, contact=ContactOptions())
    report = report_from_outputs_bag(tmp_path / 'out' / 'outputs_bag', tmp_path / 'report',
                                     description='ur5e', plots=False, csv=False,
                                     progress=False)
    notes = report.notes
    assert notes['contact samples (gripper/contact messages)'] == 2000
    assert notes['contacts'] == 1
    (interval,) = notes['contact intervals']
    start, end = (float(x) for x in interval.split(' s ')[0].split('-'))
    assert CONTACT.start <= start <= CONTACT.start + DETECTION_DELAY  # bag times: the stamps
    assert CONTACT.end - 0.002 <= end <= CONTACT.end + RELEASE_WITHIN
    assert interval.endswith('shoulder_lift_joint') or 'shoulder_lift_joint, ' in interval
    assert notes['joint_external_torques messages'] == 1999
    peak = notes['peak |tau_ext| per joint [N m or N]']
    assert len(peak) == 6 and max(peak) > 5.0


def test_record_outputs_records_the_observer_topics_on_request() -> None:
    from manip_kinematics.method.outputs import WrenchFrame
    from manip_kinematics.tools.record import recorded_topics

    robot = load_description('angular_3dof')
    plain = recorded_topics('angular_3dof', WrenchFrame.LINK, '/cell')
    topics = recorded_topics('angular_3dof', WrenchFrame.LINK, '/cell', contact=True)
    assert topics[:len(plain)] == plain
    assert [(t.name, t.type) for t in topics[len(plain):]] == [
        ('/cell/joint_external_torques', contract.JOINT_STATE_TYPE),
        ('/cell/gripper/contact', contract.BOOL_TYPE),
        *((f'/cell/contact/{j}', contract.BOOL_TYPE) for j in robot.joint_names)]


#: ``k_t G`` of every joint of the current-reporting description (N m per A at the joint).
TORQUE_PER_AMPERE = 0.125 * 100.0
#: Currents times ``k_t G`` back to torques, then the observer's sums: float rounding only.
CURRENT_ROUND_TRIP = 1e-9


def test_currents_are_made_joint_torques_before_the_observer(
    contact_bag: Path, contact_recording: Recording, tmp_path: Path,
) -> None:
    from dataclasses import replace

    from manip_kinematics.model.description import bundled_descriptions

    names = load_description('ur5e').joint_names
    text = bundled_descriptions()['ur5e'].read_text(encoding='utf-8')
    current_yaml = tmp_path / 'ur5e_current.yaml'
    current_yaml.write_text(text.replace(
        'base_frame: base\n', 'base_frame: base\ndrive: {effort_meaning: current, '
        'torque_constant: 0.125, gear_ratio: 100}\n'), encoding='utf-8')
    currents = replace(contact_recording, effort=contact_recording.effort / TORQUE_PER_AMPERE)
    current_bag = write_bag(tmp_path / 'currents', currents, names)
    runs = {}
    for name, bag, description in (('torque', contact_bag, 'ur5e'),
                                   ('current', current_bag, str(current_yaml))):
        summary = process_bag(bag, tmp_path / name, description=description, plots=False,
                              progress=False, contact=ContactOptions())
        torques = read_outputs(tmp_path / name / 'outputs_bag')['/joint_external_torques']
        runs[name] = summary.notes, np.array([m.effort for _, m in torques])
    (torque_notes, from_torques), (current_notes, from_currents) = runs['torque'], runs['current']
    assert current_notes['contacts'] == torque_notes['contacts'] == 1
    assert current_notes['contact intervals'] == torque_notes['contact intervals']
    np.testing.assert_allclose(from_currents, from_torques, rtol=0, atol=CURRENT_ROUND_TRIP)
    # read as torques, the currents are 12.5 times too small: the observer's tau_ext is wrong
    misread = process_bag(current_bag, tmp_path / 'misread', description='ur5e', plots=False,
                          progress=False, contact=ContactOptions(threshold=(5.0,)))
    assert misread.notes['contact intervals'] != torque_notes['contact intervals']
