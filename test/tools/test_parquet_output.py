"""
process_bag's Parquet file (``--format``), read back with pyarrow.

Checked against what rosbags reads back from the MCAP bag of the same run, against Pinocchio
for the same joint state, and against the file's own encoding metadata.
"""

from __future__ import annotations

import hashlib

import manip_kinematics
from manip_kinematics.compiled.kernel import kernel_available
from manip_kinematics.method.outputs import WrenchFrame
from manip_kinematics.model.description import bundled_descriptions, load_description
from manip_kinematics.tools.common import ToolError
from manip_kinematics.tools.parquet_output import PARQUET_NAME
from manip_kinematics.tools.process_bag import OUTPUT_BAG, process_bag
from manip_kinematics.wire import output_table as contract
import numpy as np
import pyarrow.parquet as pq
import pytest
from support.joint_state_bags import (
    BAG_DELAY_NS,
    cubic_motion,
    PINOCCHIO_TOLERANCE,
    read_bag,
    run_main,
    STORE,
    write_joint_state_bag,
)
from support.reference_pinocchio import build, reference

JOINTS = ['phi', 'theta1', 'theta2']
SAMPLES = 300
#: Floats the bag carries and the Parquet file carries are the same float64 numbers.
SAME_FLOAT = 0.0
#: The compiled kernel against the numpy core, relative to the column's scale (the two sum the
#: reactions differently: test/compiled/test_kernel.py's CORE_TOLERANCE).
KERNEL_AGREEMENT = 1e-12


@pytest.fixture(scope='module')
def both_run(tmp_path_factory):
    tmp = tmp_path_factory.mktemp('parquet')
    stamps, q, qd, qdd = cubic_motion(SAMPLES)
    bag = write_joint_state_bag(tmp / 'in', 'mcap', JOINTS, stamps, q, qd)
    process_bag(bag, tmp / 'out', progress=False, plots=False, output_format='both', chunk=97)
    return tmp / 'out', stamps, q, qd, qdd


def vector(table, name: str) -> np.ndarray:
    return np.column_stack([table.column(f'{name}.{a}').to_numpy() for a in 'xyz'])


def test_one_row_per_sample_with_int64_stamps_and_bag_times(both_run):
    out, stamps, *_ = both_run
    table = pq.read_table(out / PARQUET_NAME)
    assert table.num_rows == SAMPLES
    assert str(table.schema.field('stamp_ns').type) == 'int64'
    assert str(table.schema.field('bag_ns').type) == 'int64'
    np.testing.assert_array_equal(table.column('stamp_ns').to_numpy(), stamps)
    np.testing.assert_array_equal(table.column('bag_ns').to_numpy(), stamps + BAG_DELAY_NS)


def test_columns_hold_the_numbers_of_the_output_bag_topics(both_run):
    out, stamps, *_ = both_run
    table = pq.read_table(out / PARQUET_NAME)
    recorded = read_bag(out / OUTPUT_BAG)

    def messages(topic: str):
        return [STORE.deserialize_cdr(e[1], e[2]) for e in recorded['/' + topic]]

    twist = messages(contract.TWIST_LOCAL_STAMPED_TOPIC)
    got = np.array([[m.twist.linear.x, m.twist.linear.y, m.twist.linear.z] for m in twist])
    np.testing.assert_allclose(vector(table, 'velocity_local'), got, rtol=0, atol=SAME_FLOAT)
    accel = messages(contract.ACCEL_TOPIC)
    got = np.array([[m.angular.x, m.angular.y, m.angular.z] for m in accel])
    np.testing.assert_allclose(vector(table, 'epsilon'), got, rtol=0, atol=SAME_FLOAT)
    for joint in JOINTS:  # wrench_frame link: reactions/<joint> carry the link-axes wrench
        wrench = messages(contract.REACTIONS_PREFIX + joint)
        force = np.array([[m.wrench.force.x, m.wrench.force.y, m.wrench.force.z]
                          for m in wrench])
        torque = np.array([[m.wrench.torque.x, m.wrench.torque.y, m.wrench.torque.z]
                           for m in wrench])
        np.testing.assert_allclose(vector(table, f'force_local.{joint}'), force, rtol=0,
                                   atol=SAME_FLOAT)
        np.testing.assert_allclose(vector(table, f'moment_local.{joint}'), torque, rtol=0,
                                   atol=SAME_FLOAT)
    efforts = messages(contract.EFFORTS_TOPIC)
    for i, joint in enumerate(JOINTS):
        for value, field in (('q', 'position'), ('qd', 'velocity'), ('effort', 'effort')):
            np.testing.assert_array_equal(
                table.column(f'{value}.{joint}').to_numpy(),
                [getattr(m, field)[i] for m in efforts], err_msg=f'{value}.{joint}')


def test_columns_match_pinocchio_for_the_same_joint_state(both_run):
    out, stamps, q, qd, qdd = both_run
    table = pq.read_table(out / PARQUET_NAME)
    arm = build(load_description('angular_3dof'))
    for k in (0, 96, 97, 150, SAMPLES - 1):  # across the chunk boundary and at both ends
        ref = reference(arm, q[k], qd[k], qdd[k])
        row = table.slice(k, 1)
        for name, expected in (('velocity', ref.velocity), ('acceleration', ref.acceleration),
                               ('omega_local', ref.omega_local),
                               ('force.theta1', ref.force[1]), ('moment.phi', ref.moment[0]),
                               ('force_local.theta2', ref.force_local[2])):
            np.testing.assert_allclose(vector(row, name)[0], expected, rtol=0,
                                       atol=PINOCCHIO_TOLERANCE, err_msg=name)
        for i, joint in enumerate(JOINTS):
            assert row.column(f'effort.{joint}')[0].as_py() == pytest.approx(
                ref.effort[i], abs=PINOCCHIO_TOLERANCE)
            assert row.column(f'qdd.{joint}')[0].as_py() == pytest.approx(qdd[k, i], abs=1e-9)


def test_floats_are_zstd_byte_stream_split_without_dictionary(both_run):
    out, *_ = both_run
    metadata = pq.ParquetFile(out / PARQUET_NAME).metadata
    assert metadata.num_row_groups >= 2  # chunk=97: one row group per chunk
    for group in range(metadata.num_row_groups):
        for c in range(metadata.num_columns):
            column = metadata.row_group(group).column(c)
            assert column.compression == 'ZSTD'
            assert not column.has_dictionary_page
            assert not {'PLAIN_DICTIONARY', 'RLE_DICTIONARY'} & set(column.encodings)
            if column.physical_type == 'DOUBLE':
                assert 'BYTE_STREAM_SPLIT' in column.encodings, column.path_in_schema
            else:
                assert column.path_in_schema in ('stamp_ns', 'bag_ns')
                assert column.physical_type == 'INT64'


def test_file_metadata_names_the_robot_description_hash_and_tool_version(both_run):
    out, *_ = both_run
    meta = {k.decode(): v.decode()
            for k, v in pq.read_schema(out / PARQUET_NAME).metadata.items()}
    digest = hashlib.sha256(bundled_descriptions()['angular_3dof'].read_bytes()).hexdigest()
    assert meta['robot'] == 'angular_3dof'
    assert meta['description_sha256'] == digest
    assert meta['tool'] == 'process_bag'
    assert meta['tool_version'] == manip_kinematics.__version__
    assert meta['wrench_frame'] == WrenchFrame.LINK.value


def test_column_meanings_come_from_the_output_table(both_run):
    out, *_ = both_run
    schema = pq.read_schema(out / PARQUET_NAME)
    field = schema.field('force_local.theta1.y')
    assert field.metadata[b'meaning'].decode() == contract.SOURCES['force_local'].meaning


@pytest.mark.parametrize(('output_format', 'parquet', 'bag'),
                         [('parquet', True, False), ('bag', False, True)])
def test_format_writes_only_what_it_names(tmp_path, capsys, output_format, parquet, bag):
    stamps, q, qd, _ = cubic_motion(60)
    source = write_joint_state_bag(tmp_path / 'in', 'mcap', JOINTS, stamps, q, qd)
    code, _ = run_main(capsys, [source, '-o', tmp_path / 'out', '--no-plots', '--format',
                                output_format])
    assert code == 0
    assert (tmp_path / 'out' / PARQUET_NAME).is_file() == parquet
    assert (tmp_path / 'out' / OUTPUT_BAG).is_dir() == bag


def test_an_unknown_format_is_refused_with_its_option(tmp_path):
    stamps, q, qd, _ = cubic_motion(60)
    source = write_joint_state_bag(tmp_path / 'in', 'mcap', JOINTS, stamps, q, qd)
    with pytest.raises(ToolError, match='--format must be one of parquet, bag, both'):
        process_bag(source, tmp_path / 'out', output_format='csv', progress=False)
    assert not (tmp_path / 'out').exists()


def test_the_csv_is_written_only_on_request(tmp_path, capsys):
    stamps, q, qd, _ = cubic_motion(60)
    source = write_joint_state_bag(tmp_path / 'in', 'mcap', JOINTS, stamps, q, qd)
    process_bag(source, tmp_path / 'plain', progress=False, plots=False)
    assert not (tmp_path / 'plain' / 'loads.csv').exists()
    process_bag(source, tmp_path / 'csv', progress=False, plots=False, csv=True)
    assert (tmp_path / 'csv' / 'loads.csv').is_file()


def test_estimate_columns_hold_the_bags_external_wrench_and_are_null_without_efforts(tmp_path):
    robot = load_description('ur5e')
    count, n = 80, robot.dof
    stamps = cubic_motion(count)[0]
    t = ((stamps - stamps[0]) / 1e9)[:, None]
    q = np.array([0.3, -1.2, 1.4, -0.8, 1.1, 0.2]) + 0.2 * np.sin(t * np.arange(1, n + 1))
    effort = np.random.default_rng(7).normal(0.0, 20.0, (count, n))  # any measured efforts
    effort[10:20] = np.nan  # no effort interface: no estimate for these samples
    bag = write_joint_state_bag(tmp_path / 'in', 'mcap', list(robot.joint_names), stamps, q,
                                efforts=effort)
    process_bag(bag, tmp_path / 'out', description='ur5e', progress=False, plots=False,
                output_format='both')
    table = pq.read_table(tmp_path / 'out' / PARQUET_NAME)
    recorded = read_bag(tmp_path / 'out' / OUTPUT_BAG)
    estimates = {}
    for _, raw, msgtype in recorded['/' + contract.EXTERNAL_WRENCH_TOPIC]:
        m = STORE.deserialize_cdr(raw, msgtype)
        w = m.wrench
        estimates[m.header.stamp.sec * 1_000_000_000 + m.header.stamp.nanosec] = [
            w.force.x, w.force.y, w.force.z, w.torque.x, w.torque.y, w.torque.z]
    force, moment = vector(table, 'external_force'), vector(table, 'external_moment')
    estimated = ~np.isnan(force).any(axis=1)
    assert table.column('external_force.x').null_count == 10
    assert not estimated[10:20].any()
    assert sorted(estimates) == stamps[estimated].tolist()
    for k in np.flatnonzero(estimated):
        np.testing.assert_array_equal(np.concatenate([force[k], moment[k]]),
                                      estimates[int(stamps[k])])


def test_the_compiled_batch_path_writes_the_numbers_of_the_numpy_path(tmp_path):
    assert kernel_available(), 'CI builds the kernel (test/compiled/test_kernel.py)'
    robot = load_description('ur5e')
    stamps = cubic_motion(200)[0]
    t = ((stamps - stamps[0]) / 1e9)[:, None]
    q = np.array([0.3, -1.2, 1.4, -0.8, 1.1, 0.2]) + 0.4 * np.sin(3 * t * np.arange(1, 7))
    q[:40, 4] = 0.02 * t[:40, 0]  # wrist 2 through 0: the wrist singularity, the fit damped
    efforts = 10.0 * np.sin(2 * t + np.arange(6)) + 1.0  # with the estimate (the wrench fit)
    bag = write_joint_state_bag(tmp_path / 'in', 'mcap', list(robot.joint_names), stamps, q,
                                efforts=efforts)
    tables = {}
    for path in ('numpy', 'compiled'):
        summary = process_bag(bag, tmp_path / path, description='ur5e', progress=False,
                              plots=False, output_format='parquet', kernel=path)
        assert summary.settings['batch path'] == path
        assert summary.notes['wrench fit'].startswith(path)
        assert summary.notes['external wrench estimates'] == len(stamps)
        assert summary.notes['estimates damped (near a singularity)'] > 0
        tables[path] = pq.read_table(tmp_path / path / PARQUET_NAME)
    for column in tables['numpy'].column_names:
        want = tables['numpy'].column(column).to_numpy()
        scale = max(1.0, float(np.abs(want).max()))
        np.testing.assert_allclose(tables['compiled'].column(column).to_numpy(), want, rtol=0,
                                   atol=KERNEL_AGREEMENT * scale, err_msg=column)
