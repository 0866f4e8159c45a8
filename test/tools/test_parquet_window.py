"""
A window of a recording as a bag, from the Parquet file: the bytes process_bag's bag has.

The recording (ur5e, 500 Hz, positions, velocities and efforts) is processed once into both
formats; the window bag written from the Parquet file is compared with the outputs bag: the whole
recording byte for byte, and a window with the bag that rosbags' own writer makes of the outputs
bag's messages of that window, read from the MCAP file in the order they were written
(:mod:`support.mcap_records`).
"""

from __future__ import annotations

from pathlib import Path

from manip_kinematics.model.description import load_description
from manip_kinematics.tools.common import EXIT_BAD_INPUT, ToolError
from manip_kinematics.tools.parquet_output import PARQUET_NAME
from manip_kinematics.tools.process_bag import (
    main,
    OUTPUT_BAG,
    process_bag,
    window_from_parquet,
)
from manip_kinematics.wire import output_table as contract
import numpy as np
import pytest
from rosbags.rosbag2 import Reader, StoragePlugin, Writer
from rosbags.typesys import get_typestore, Stores
from support.mcap_records import read_mcap

STORE = get_typestore(Stores.ROS2_JAZZY)
NS = 1_000_000_000
START_NS = 1_700_000_000 * NS
PERIOD_NS = 2_000_000
SAMPLES = 400
#: The input bag time of a sample is its stamp plus this (a middleware's delay).
ARRIVAL_NS = 250_000
#: A chunk that does not divide the recording, so that row groups differ in length.
CHUNK = 97
WINDOW_S = (0.3, 0.5)


def write_recording(path: Path, names: tuple[str, ...]) -> tuple[np.ndarray, Path]:
    """Write the JointState recording; return its stamps."""
    stamps = START_NS + PERIOD_NS * np.arange(SAMPLES, dtype=np.int64)
    t = (stamps - START_NS)[:, None] / NS
    k = np.arange(len(names))
    q = 0.4 * np.sin((1.0 + 0.3 * k) * t + k)
    qd = 0.4 * (1.0 + 0.3 * k) * np.cos((1.0 + 0.3 * k) * t + k)
    effort = 5.0 * np.cos(t + k) + 0.1 * k
    effort[40:50] = np.nan  # no estimate for these samples
    writer = Writer(path, version=9, storage_plugin=StoragePlugin.MCAP)
    writer.open()
    connection = writer.add_connection('/joint_states', contract.JOINT_STATE_TYPE, typestore=STORE)
    types = STORE.types
    for i, stamp in enumerate(stamps.tolist()):
        header = types['std_msgs/msg/Header'](
            stamp=types['builtin_interfaces/msg/Time'](sec=stamp // NS, nanosec=stamp % NS),
            frame_id='')
        message = types[contract.JOINT_STATE_TYPE](
            header=header, name=list(names), position=q[i], velocity=qd[i], effort=effort[i])
        writer.write(connection, stamp + ARRIVAL_NS,
                     bytes(STORE.serialize_cdr(message, contract.JOINT_STATE_TYPE)))
    writer.close()
    return stamps, path


@pytest.fixture(scope='module')
def processed(tmp_path_factory: pytest.TempPathFactory) -> tuple[np.ndarray, Path]:
    tmp = tmp_path_factory.mktemp('window')
    stamps, bag = write_recording(tmp / 'in', load_description('ur5e').joint_names)
    process_bag(bag, tmp / 'out', description='ur5e', plots=False, progress=False,
                output_format='both', chunk=CHUNK, frame_prefix='arm/')
    return stamps, tmp / 'out'


def bag_files(bag: Path) -> dict[str, bytes]:
    return {p.name: p.read_bytes() for p in sorted(bag.iterdir())}


def test_the_whole_recording_from_parquet_is_the_outputs_bag_byte_for_byte(processed, tmp_path):
    stamps, out = processed
    duration = (stamps[-1] - stamps[0]) / NS
    window = window_from_parquet(out / PARQUET_NAME, tmp_path / 'all', 0.0, duration,
                                 frame_prefix='arm/')
    assert window.samples == SAMPLES
    assert window.estimates == SAMPLES - 10
    assert bag_files(tmp_path / 'all' / OUTPUT_BAG) == bag_files(out / OUTPUT_BAG)


def rewrite_window(source: Path, target: Path, bag_times: set[int]) -> None:
    """Write the messages of ``source`` at ``bag_times`` into ``target``, by rosbags' writer."""
    mcap = next(source.glob('*.mcap'))
    channels, messages = read_mcap(mcap)
    reader = Reader(source)
    reader.open()
    by_topic = {c.topic: c for c in reader.connections}
    reader.close()
    writer = Writer(target, version=9, storage_plugin=StoragePlugin.MCAP)
    writer.open()
    connections = {}
    for channel, topic in sorted(channels.items()):
        c = by_topic[topic]
        connections[channel] = writer.add_connection(
            topic, c.msgtype, typestore=STORE, offered_qos_profiles=c.ext.offered_qos_profiles)
    for message in messages:
        if message.log_time in bag_times:
            writer.write(connections[message.channel], message.log_time, message.data)
    writer.close()


def test_a_window_from_parquet_is_that_window_of_the_outputs_bag(processed, tmp_path):
    stamps, out = processed
    window = window_from_parquet(out / PARQUET_NAME, tmp_path / 'win', *WINDOW_S,
                                 frame_prefix='arm/')
    t = (stamps - stamps[0]) / NS
    inside = (t >= WINDOW_S[0] - 1e-12) & (t <= WINDOW_S[1] + 1e-12)
    assert window.samples == int(inside.sum()) == 101
    first, last = stamps[inside][0], stamps[inside][-1]
    assert (window.first_stamp_ns, window.last_stamp_ns) == (first, last)
    rewrite_window(out / OUTPUT_BAG, tmp_path / 'reference' / OUTPUT_BAG,
                   set((stamps[inside] + ARRIVAL_NS).tolist()))
    assert bag_files(tmp_path / 'win' / OUTPUT_BAG) == bag_files(
        tmp_path / 'reference' / OUTPUT_BAG)


def test_the_command_line_writes_the_window(processed, tmp_path, capsys):
    _, out = processed
    code = main(['--from-parquet', str(out / PARQUET_NAME), '--time-window', '0.3', '0.5', '-o',
                 str(tmp_path / 'win'), '--frame-prefix', 'arm/'])
    assert code == 0
    assert 'process_bag: 101 samples (101 with estimates)' in capsys.readouterr().err
    assert (tmp_path / 'win' / OUTPUT_BAG / 'metadata.yaml').is_file()


def test_a_window_without_samples_is_refused_and_nothing_is_left(processed, tmp_path):
    _, out = processed
    with pytest.raises(ToolError, match=r'--time-window 5 6: no samples of .* in it'):
        window_from_parquet(out / PARQUET_NAME, tmp_path / 'win', 5.0, 6.0)
    assert not (tmp_path / 'win').exists()


@pytest.mark.parametrize('start, end', [(0.5, 0.3), (-1.0, 0.2), (0.0, float('nan'))])
def test_a_bad_window_is_refused_naming_the_option(processed, tmp_path, start, end):
    _, out = processed
    with pytest.raises(ToolError, match='--time-window must be two finite seconds 0 <= START'):
        window_from_parquet(out / PARQUET_NAME, tmp_path / 'win', start, end)


def test_another_description_than_the_files_is_refused(processed, tmp_path):
    _, out = processed
    with pytest.raises(ToolError, match="--description 'angular_3dof' is not the description"):
        window_from_parquet(out / PARQUET_NAME, tmp_path / 'win', *WINDOW_S,
                            description='angular_3dof')


def test_from_parquet_without_a_window_is_a_usage_error(processed, tmp_path, capsys):
    _, out = processed
    with pytest.raises(SystemExit) as stop:
        main(['--from-parquet', str(out / PARQUET_NAME), '-o', str(tmp_path / 'win')])
    assert stop.value.code == EXIT_BAD_INPUT
    assert ('--from-parquet PARQUET and --time-window START END go together'
            in capsys.readouterr().err)
