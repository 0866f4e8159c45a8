"""
Throughput of process_bag in samples per CPU-second, against the tree before, interleaved.

The recording of issue 24: ur5e, 1 kHz, positions, velocities and efforts in every message (as
joint_state_broadcaster sends them), so the external wrench estimate is on. Every run is a
fresh ``python -m manip_kinematics.tools.process_bag`` process, timed by its CPU time (user +
system, from ``os.wait4``; interpreter start and imports included, as a user pays them); the
runs are interleaved round by round and the median of the rounds is printed, with the ratio to
the baseline tree's run of the same kind in the same rounds.

    python bench/bench_process_bag.py [--samples 200000] [--rounds 3] [--baseline /work/before]
                                      [--stages]

``--baseline DIR``: a checkout with its own ``.venv`` (the tree before this change), run on
the same bag with its defaults (output bag + CSV + plots) and with ``--no-csv``. ``--stages``:
one in-process run of ``--format parquet`` and one of ``--format both`` with a CPU timer around
each stage's per-chunk calls (a profiler's per-call cost would distort the per-message stages),
as a table of the stages' shares.
"""

from __future__ import annotations

import argparse
import inspect
import os
from pathlib import Path
import statistics
import subprocess
import sys
import tempfile
import time
from typing import Any

from manip_kinematics.model.description import load_description
import numpy as np
from rosbags.rosbag2 import StoragePlugin, Writer
from rosbags.typesys import get_typestore, Stores

NS = 1_000_000_000
REPO = Path(__file__).resolve().parent.parent
#: 100 arms recording 8 h a day at 1 kHz.
FLEET_SAMPLES_PER_DAY = 100 * 8 * 3600 * 1000


def make_bag(path: Path, samples: int, description: str = 'ur5e') -> None:
    """Write the recording: positions, velocities and efforts of every joint, 1 kHz, mcap."""
    store = get_typestore(Stores.ROS2_JAZZY)
    types = store.types
    robot = load_description(description)
    n = robot.dof
    writer = Writer(path, version=9, storage_plugin=StoragePlugin.MCAP)
    writer.open()
    connection = writer.add_connection('/joint_states', 'sensor_msgs/msg/JointState',
                                       typestore=store)
    start = 1_700_000_000 * NS
    k = np.arange(n)
    rng = np.random.default_rng(24)
    for i in range(samples):
        stamp, t = start + i * 1_000_000, i * 1e-3
        w = 0.5 + 0.1 * k
        q = 0.8 * np.sin(w * t + k)
        qd = 0.8 * w * np.cos(w * t + k)
        effort = 10.0 * np.sin(w * t) + rng.normal(0.0, 0.5, n)
        header = types['std_msgs/msg/Header'](
            stamp=types['builtin_interfaces/msg/Time'](sec=stamp // NS, nanosec=stamp % NS),
            frame_id='')
        message = types['sensor_msgs/msg/JointState'](
            header=header, name=list(robot.joint_names), position=q, velocity=qd, effort=effort)
        writer.write(connection, stamp + 250_000,
                     store.serialize_cdr(message, 'sensor_msgs/msg/JointState'))
    writer.close()


def cpu_seconds(command: list[str], cwd: Path) -> float:
    """Run ``command`` and return its CPU time (user + system, children included)."""
    process = subprocess.Popen(command, cwd=cwd, stdout=subprocess.DEVNULL)
    _, status, usage = os.wait4(process.pid, 0)
    if os.waitstatus_to_exitcode(status) != 0:
        raise SystemExit(f'failed: {" ".join(command)}')
    return usage.ru_utime + usage.ru_stime


def _timed(table: dict[str, float], stage: str, function: Any) -> Any:
    """Wrap ``function`` (or a generator function) to add its CPU time to ``table[stage]``."""
    if inspect.isgeneratorfunction(function):
        def generator(*args: Any, **kwargs: Any) -> Any:
            iterator = function(*args, **kwargs)
            while True:
                begin = time.process_time()
                try:
                    item = next(iterator)
                except StopIteration:
                    table[stage] = table.get(stage, 0.0) + time.process_time() - begin
                    return
                table[stage] = table.get(stage, 0.0) + time.process_time() - begin
                yield item
        return generator

    def plain(*args: Any, **kwargs: Any) -> Any:
        begin = time.process_time()
        try:
            return function(*args, **kwargs)
        finally:
            table[stage] = table.get(stage, 0.0) + time.process_time() - begin
    return plain


def stage_table(bag: Path, work: Path, output_format: str) -> None:
    """Print the CPU time of each stage of one in-process run (per-chunk timers, no profiler)."""
    from manip_kinematics.compiled import kernel
    from manip_kinematics.tools import external_io, parquet_output, process_bag as tool
    from manip_kinematics.tools.bag import reader, writer
    from manip_kinematics.tools.report import duty, load_report

    table: dict[str, float] = {}
    patches = [
        (reader.JointStateBag, 'chunks', 'read + decode'),
        (tool.Differentiator, 'derivatives', 'differentiate (savgol)'),
        (tool, 'compute_outputs', 'kinematics + kinetostatics'),
        (kernel.Kernel, 'outputs', 'kinematics + kinetostatics'),
        (external_io.OfflineExternal, 'apply', 'external estimate'),
        (parquet_output.ParquetOutputWriter, 'write', 'Parquet'),
        (writer.OutputBagWriter, 'write', 'MCAP bag'),
        (load_report.LoadReport, 'add', 'report, peaks, duty'),
        (duty.DutyTracker, 'add', 'report, peaks, duty'),
        (tool, 'load_series', 'report, peaks, duty'),
        (tool, 'write_plots', 'plots'),
    ]
    saved = [(owner, name, getattr(owner, name)) for owner, name, _ in patches]
    for owner, name, stage in patches:
        setattr(owner, name, _timed(table, stage, getattr(owner, name)))
    try:
        begin = time.process_time()
        tool.process_bag(bag, work / f'stages-{output_format}', description='ur5e',
                         progress=False, output_format=output_format)
        total = time.process_time() - begin
    finally:
        for owner, name, original in saved:
            setattr(owner, name, original)
    print(f'\nstages of --format {output_format} (in-process CPU time {total:.2f} s, '
          f'imports excluded):')
    print('| stage | CPU s | share |\n|---|---|---|')
    for stage, seconds in sorted(table.items(), key=lambda item: -item[1]):
        print(f'| {stage} | {seconds:.2f} | {100 * seconds / total:.1f} % |')
    rest = total - sum(table.values())
    print(f'| rest (set-up, summary, staging) | {rest:.2f} | {100 * rest / total:.1f} % |')


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[1])
    parser.add_argument('--samples', type=int, default=200_000)
    parser.add_argument('--rounds', type=int, default=3)
    parser.add_argument('--baseline', type=Path, help='the tree before, with its .venv')
    parser.add_argument('--stages', action='store_true')
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        work = Path(tmp)
        bag = work / 'bag'
        make_bag(bag, args.samples)
        tool = ['-m', 'manip_kinematics.tools.process_bag', str(bag), '--description', 'ur5e',
                '--quiet']
        runs: list[tuple[str, Path, list[str]]] = [
            ('--format parquet', REPO, [sys.executable, *tool, '--format', 'parquet']),
            ('--format parquet --no-plots', REPO,
             [sys.executable, *tool, '--format', 'parquet', '--no-plots']),
            ('--format both', REPO, [sys.executable, *tool, '--format', 'both']),
        ]
        if args.baseline is not None:
            python = str(args.baseline / '.venv' / 'bin' / 'python')
            runs += [('before: bag + CSV + plots (its default)', args.baseline, [python, *tool]),
                     ('before: bag + plots (--no-csv)', args.baseline,
                      [python, *tool, '--no-csv'])]
        times: dict[str, list[float]] = {label: [] for label, _, _ in runs}
        for round_ in range(args.rounds):
            for k, (label, cwd, command) in enumerate(runs):
                out = work / f'out-{round_}-{k}'
                times[label].append(cpu_seconds(command + ['-o', str(out)], cwd))
        rates = {label: args.samples / statistics.median(t) for label, t in times.items()}
        base = rates.get('before: bag + CSV + plots (its default)')
        print(f'{args.samples} samples (ur5e, 1 kHz, positions + velocities + efforts), '
              f'median of {args.rounds} interleaved rounds, CPU time per process:')
        print('| run | samples / CPU-s | vs. before (its default) | core-h / day, 100 arms x '
              '8 h x 1 kHz |\n|---|---|---|---|')
        for label, rate in rates.items():
            ratio = f'{rate / base:.2f} x' if base else '-'
            print(f'| {label} | {rate:,.0f} | {ratio} | {FLEET_SAMPLES_PER_DAY / rate / 3600:.0f}'
                  ' |')
        if args.stages:
            stage_table(bag, work, 'parquet')
            stage_table(bag, work, 'both')


if __name__ == '__main__':
    main()
