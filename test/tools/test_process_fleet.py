"""
process_fleet: 8 small recordings on a 2-worker Dask LocalCluster and on the process pool.

Each recording's dataset rows and duty must equal what process_bag writes for that recording
alone (to 1e-12); resumability, a failing recording, and the manifest's errors.
"""

from __future__ import annotations

import csv
from dataclasses import replace
import json
import os
from pathlib import Path
import signal
import subprocess
import sys
import time

from manip_kinematics.tools.common import ToolError
from manip_kinematics.tools.parquet_output import PARQUET_NAME
from manip_kinematics.tools.process_bag import process_bag
from manip_kinematics.tools.process_fleet import (
    DATASET,
    find_recordings,
    FLEET_TABLE,
    local_executor,
    main,
    process_fleet,
    read_manifest,
    RECORDINGS,
    Settings,
    WORK,
)
import numpy as np
import pyarrow.compute as pc
import pyarrow.dataset as ds
import pyarrow.parquet as pq
import pytest
from support.joint_state_bags import sample_stamps, write_joint_state_bag

JOINTS = ['phi', 'theta1', 'theta2']
RECORDINGS_COUNT = 8
SAMPLES = 120
#: Whatever the engine and the number of workers: the same numbers as process_bag alone.
SAME_AS_PROCESS_BAG = 1e-12
NS = 1_000_000_000
DAY = 86_400 * NS
REPO = Path(__file__).resolve().parents[2]


def make_fleet(root: Path) -> list[Path]:
    """8 recordings of 2 robots over 2 days: ``root/<robot>/<name>``, different motions."""
    bags = []
    for k in range(RECORDINGS_COUNT):
        robot, day = f'arm{k % 2}', k // 4
        stamps = sample_stamps(SAMPLES) + day * DAY + k * 10 * NS  # no two share a stamp
        t = ((stamps - stamps[0]) / 1e9)[:, None]
        w = 1.0 + 0.3 * k
        q = np.array([0.1 * k, 0.4, -0.3]) + 0.5 * np.sin(w * t * np.array([1.0, 2.0, 3.0]))
        qd = 0.5 * w * np.array([1.0, 2.0, 3.0]) * np.cos(w * t * np.array([1.0, 2.0, 3.0]))
        bags.append(write_joint_state_bag(root / robot / f'run{k}', 'mcap', JOINTS, stamps, q, qd))
    return bags


@pytest.fixture(scope='module')
def fleet(tmp_path_factory):
    root = tmp_path_factory.mktemp('fleet')
    bags = make_fleet(root / 'recordings')
    single = {}
    for bag in bags:
        out = root / 'single' / bag.name
        process_bag(bag, out, progress=False, plots=False, output_format='parquet')
        name = f'{bag.parent.name}_{bag.name}'  # the recording's path below ROOT
        single[name] = (pq.read_table(out / PARQUET_NAME),
                        json.loads((out / 'summary.json').read_text()))
    return root, bags, single


def assert_equal_to_process_bag(out: Path, single) -> None:
    dataset = ds.dataset(out / DATASET, format='parquet', partitioning='hive')
    assert dataset.count_rows() == RECORDINGS_COUNT * SAMPLES
    for name, (alone, summary) in single.items():
        robot = name.split('_')[0]  # the recording's name is its path below ROOT
        part = dataset.to_table(filter=(pc.field('robot') == robot)
                                & (pc.field('stamp_ns') >= alone['stamp_ns'][0])
                                & (pc.field('stamp_ns') <= alone['stamp_ns'][-1]))
        part = part.sort_by('stamp_ns')
        for column in alone.column_names:
            got, want = part.column(column).to_numpy(), alone.column(column).to_numpy()
            if column.endswith('_ns'):
                np.testing.assert_array_equal(got, want)
            else:
                np.testing.assert_allclose(got, want, rtol=0, atol=SAME_AS_PROCESS_BAG,
                                           err_msg=f'{name}: {column}')
        fleet = pq.read_table(out / FLEET_TABLE).to_pylist()
        rows = {r['joint']: r for r in fleet if r['recording'] == name}
        assert set(rows) == set(JOINTS)
        for duty in summary['duty']:
            row = rows[duty['joint']]
            assert row['status'] == 'ok' and row['samples'] == SAMPLES
            for key in ('peak_effort', 'rms_effort', 'cubic_mean_effort', 'mean_abs_speed',
                        'peak_axial_force', 'peak_radial_force', 'peak_tilting_moment'):
                assert abs(row[key] - duty[key]) <= SAME_AS_PROCESS_BAG, (name, key)


def test_dask_local_cluster_of_two_workers_gives_the_results_of_process_bag(fleet, tmp_path):
    distributed = pytest.importorskip('dask.distributed')
    root, bags, single = fleet
    tasks = find_recordings(root / 'recordings', 'angular_3dof', tmp_path / 'out', Settings())
    assert {t.robot for t in tasks} == {'arm0', 'arm1'} and len(tasks) == RECORDINGS_COUNT
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                  host='127.0.0.1', dashboard_address=None) as cluster, \
            distributed.Client(cluster) as client:
        results = process_fleet(tasks, tmp_path / 'out', client.get_executor())
        assert {r.status for r in results} == {'ok'}
        assert len(client.scheduler_info()['workers']) == 2
    assert_equal_to_process_bag(tmp_path / 'out', single)
    partitions = sorted(p.relative_to(tmp_path / 'out' / DATASET).parent.as_posix()
                        for p in (tmp_path / 'out' / DATASET).rglob('*.parquet'))
    day0, day1 = tasks[0].date, tasks[-1].date
    assert day0 != day1
    assert partitions == sorted(f'robot=arm{k % 2}/date={day0 if k < 4 else day1}'
                                for k in range(RECORDINGS_COUNT))


def test_the_process_pool_gives_the_same_results_and_a_rerun_skips_them(fleet, tmp_path, capsys):
    root, bags, single = fleet
    code = main([str(root / 'recordings'), '-o', str(tmp_path / 'out'), '--workers', '2'])
    assert code == 0
    assert_equal_to_process_bag(tmp_path / 'out', single)
    err = capsys.readouterr().err
    assert f'[{RECORDINGS_COUNT}/{RECORDINGS_COUNT}' in err and '8 processed' in err
    before = {p: p.stat().st_mtime_ns for p in (tmp_path / 'out' / DATASET).rglob('*.parquet')}
    assert main([str(root / 'recordings'), '-o', str(tmp_path / 'out'), '--workers', '1']) == 0
    assert '0 processed, 8 skipped' in capsys.readouterr().err
    assert {p: p.stat().st_mtime_ns for p in before} == before  # not rewritten
    statuses = pq.read_table(tmp_path / 'out' / FLEET_TABLE).column('status').to_pylist()
    assert set(statuses) == {'skipped'}


def test_a_changed_recording_is_processed_again(fleet, tmp_path):
    root, bags, single = fleet
    tasks = find_recordings(root / 'recordings', 'angular_3dof', tmp_path / 'out', Settings())
    with local_executor(1) as pool:
        process_fleet(tasks[:2], tmp_path / 'out', pool)
    changed = [replace(t, settings=Settings(window=11)) for t in tasks[:2]]
    with local_executor(1) as pool:
        results = process_fleet(changed, tmp_path / 'out', pool)
    assert [r.status for r in results] == ['ok', 'ok']


def test_a_failing_recording_is_reported_and_the_others_go_on(fleet, tmp_path, capsys):
    root, bags, single = fleet
    manifest = tmp_path / 'recordings.csv'
    broken = tmp_path / 'broken'
    broken.mkdir()
    (broken / 'metadata.yaml').write_text('rosbag2_bagfile_information: {storage_identifier: '
                                          'mcap, starting_time: {nanoseconds_since_epoch: 0}}\n')
    with manifest.open('w', newline='') as file:
        writer = csv.writer(file)
        writer.writerow(['path', 'robot', 'description', 'date'])
        writer.writerow([str(bags[0]), 'arm0', 'angular_3dof', '2026-01-05'])
        writer.writerow(['broken', 'arm9', '', '2026-01-05'])
        writer.writerow([str(bags[1]), 'arm1', '', ''])
    code = main(['--manifest', str(manifest), '-o', str(tmp_path / 'out'), '--workers', '2'])
    assert code == 1
    err = capsys.readouterr().err
    assert 'arm9/2026-01-05/broken: FAILED: ' in err and '2 processed' in err
    table = pq.read_table(tmp_path / 'out' / FLEET_TABLE).to_pylist()
    failed = [r for r in table if r['status'] == 'failed']
    assert len(failed) == 1 and failed[0]['recording'] == 'broken' and failed[0]['error']
    assert not (tmp_path / 'out' / RECORDINGS / 'broken').exists()
    assert not (tmp_path / 'out' / WORK).exists()


@pytest.mark.parametrize(('rows', 'message'), [
    ([['where', 'robot']], 'missing: path'),
    ([['path', 'robot'], ['nowhere', 'arm0']], "line 2: path 'nowhere': no rosbag2 directory"),
    ([['path', 'robot', 'date'], ['BAG', 'arm/0', '']], "line 2: robot 'arm/0' must match"),
    ([['path', 'robot', 'date'], ['BAG', 'arm0', '2026-13-01']], "date '2026-13-01' is not a"),
])
def test_manifest_errors_name_the_line_and_column(fleet, tmp_path, rows, message):
    root, bags, single = fleet
    manifest = tmp_path / 'm.csv'
    with manifest.open('w', newline='') as file:
        csv.writer(file).writerows([[str(bags[0]) if c == 'BAG' else c for c in row]
                                    for row in rows] + ([['x', 'y']] if len(rows) == 1 else []))
    with pytest.raises(ToolError, match=message):
        read_manifest(manifest, 'angular_3dof', tmp_path / 'out', Settings())


def test_sigint_leaves_only_complete_recordings(fleet, tmp_path):
    root, bags, single = fleet
    out = tmp_path / 'out'
    command = [sys.executable, '-m', 'manip_kinematics.tools.process_fleet',
               str(root / 'recordings'), '-o', str(out), '--workers', '2']
    child = subprocess.Popen(command, cwd=REPO, stderr=subprocess.PIPE, text=True,
                             start_new_session=True)
    deadline = time.monotonic() + 60
    while not (out / WORK).is_dir() and time.monotonic() < deadline and child.poll() is None:
        time.sleep(0.01)
    os.killpg(child.pid, signal.SIGINT)  # as Ctrl-C: the tool and its workers
    _, err = child.communicate(timeout=60)
    assert child.returncode == 130, err
    assert not (out / WORK).exists()
    assert not (out / FLEET_TABLE).exists()
    complete = {p.name for p in (out / RECORDINGS).iterdir()} if (out / RECORDINGS).is_dir() \
        else set()
    assert all((out / RECORDINGS / name / 'done.json').is_file() for name in complete)
    files = {p.stem for p in (out / DATASET).rglob('*')
             if p.is_file()} if (out / DATASET).is_dir() else set()
    assert files == complete
