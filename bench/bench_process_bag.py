"""
Throughput of process_bag in samples per CPU-second, against a baseline, interleaved.

The recording of issue 24: ur5e, 1 kHz, positions, velocities and efforts in every message (as
joint_state_broadcaster sends them), so the external wrench estimate is on. Every run is a
fresh ``python -m manip_kinematics.tools.process_bag`` process, timed by its CPU time (user +
system, from ``os.wait4``; interpreter start and imports included, as a user pays them); the
runs are interleaved round by round and the median of the rounds is printed, with the ratio to
the baseline's run of the same kind in the same rounds.

    python bench/bench_process_bag.py [--samples 200000] [--rounds 3] [--baseline [DIR]]
                                      [--stages] [--bag DIR]

``--baseline``: this tree with the output bag written as before the MCAP writer of
``tools/bag/mcap.py``, one rosbags ``Writer.write`` per message (:class:`RosbagsRawBagWriter`,
the old ``RawBagWriter``, swapped in for the run), on ``--format both``. ``--baseline DIR``: a
checkout with its own ``.venv`` (the tree before a change, one that has ``--format``), run on the
same bag with the same three kinds of run, round by round beside this tree's. ``--stages``: one
in-process run of ``--format parquet`` and one of ``--format both`` (and, with ``--baseline``,
one of ``--format both`` with the rosbags writer; with ``--baseline DIR``, the same two in a
process of DIR's ``.venv``) with a CPU timer around each stage's per-chunk calls (a profiler's
per-call cost would distort the per-message stages), as a table of the stages' shares.
``--bag DIR``: an existing recording (made by an earlier run of this bench, kept with
``--keep-bag DIR``) instead of writing one. The load average of the machine is printed at the
start and the end (the rates move with it; the ratios of interleaved rounds less).
"""

from __future__ import annotations

import argparse
import inspect
import os
from pathlib import Path
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from typing import Any

from manip_kinematics.model.description import load_description
from manip_kinematics.tools.bag.common import BAG_VERSION, BagError, first_line, typestore
import numpy as np
from rosbags.rosbag2 import StoragePlugin, Writer
from rosbags.typesys import get_typestore, Stores

NS = 1_000_000_000
REPO = Path(__file__).resolve().parent.parent
#: 100 arms recording 8 h a day at 1 kHz.
FLEET_SAMPLES_PER_DAY = 100 * 8 * 3600 * 1000
#: ``--baseline`` without a directory: this tree with the rosbags per-message bag writer.
ROSBAGS_WRITER = Path('rosbags-writer')
ROSBAGS_LABEL = 'baseline: --format both, bag by rosbags Writer.write per message'


class RosbagsRawBagWriter:
    """
    The ``RawBagWriter`` before ``tools/bag/mcap.py``: rosbags' ``Writer.write`` per message.

    The baseline of the bag writer, same interface (``store``, ``add_topic``, ``write``,
    ``write_batch``, ``close``, ``abort``, a context manager).
    """

    def __init__(self, path: Path | str) -> None:
        self.path = Path(path)
        self.store = typestore()
        self.writer = Writer(self.path, version=BAG_VERSION, storage_plugin=StoragePlugin.MCAP)
        self.connections: dict[str, Any] = {}
        self.opened = False

    def __enter__(self) -> RosbagsRawBagWriter:
        self.open()
        return self

    def __exit__(self, exc_type: object, exc: object, tb: object) -> None:
        if exc_type is None:
            self.close()
        else:
            self.abort()

    def open(self) -> None:  # noqa: A003 - as rosbags' Writer names it
        try:
            self.writer.open()
        except Exception as error:
            raise BagError(f'cannot create bag {str(self.path)!r}: {first_line(error)}') from None
        self.opened = True

    def add_topic(self, name: str, msgtype: str, qos: Any = ()) -> Any:
        if name not in self.connections:
            self.connections[name] = self.writer.add_connection(
                name, msgtype, typestore=self.store, offered_qos_profiles=list(qos))
        return self.connections[name]

    def write(self, connection: Any, timestamp_ns: int, data: bytes | memoryview) -> None:
        self.writer.write(connection, int(timestamp_ns), data)

    def write_batch(self, connections: Any, rows: Any, timestamps: Any) -> None:
        views = [memoryview(np.ascontiguousarray(r).tobytes()) for r in rows]
        widths = [int(r.shape[1]) for r in rows]
        pairs = list(zip(connections, views, widths))
        write = self.writer.write
        for i, timestamp in enumerate(timestamps.tolist()):
            for connection, view, width in pairs:
                write(connection, timestamp, view[i * width:(i + 1) * width])

    def close(self) -> None:
        if self.opened:
            self.opened = False
            self.writer.close()

    def abort(self) -> None:
        if self.opened:
            self.opened = False
            self.writer.abort()


def use_rosbags_writer() -> None:
    """Make the output bag's writer :class:`RosbagsRawBagWriter` (OutputBagWriter looks it up)."""
    from manip_kinematics.tools.bag import writer
    writer.RawBagWriter = RosbagsRawBagWriter  # type: ignore[misc, assignment]


def run_with_rosbags_writer(arguments: list[str]) -> None:
    """Run process_bag's ``main`` with ``arguments``, the bag written by rosbags per message."""
    use_rosbags_writer()
    from manip_kinematics.tools import process_bag
    sys.argv = ['process_bag', *arguments]
    process_bag.main()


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


def stage_table(bag: Path, work: Path, output_format: str, rosbags_writer: bool = False) -> None:
    """
    Print the CPU time of each stage of one in-process run (per-chunk timers, no profiler).

    ``rosbags_writer``: the bag written by :class:`RosbagsRawBagWriter` (the baseline). The tree
    is the one ``manip_kinematics`` is imported from (a baseline's, run by its ``.venv``).
    """
    import manip_kinematics
    from manip_kinematics.compiled import kernel
    from manip_kinematics.tools import external_io, parquet_output, process_bag as tool
    from manip_kinematics.tools.bag import reader, writer
    from manip_kinematics.tools.report import duty, load_report

    tree = Path(manip_kinematics.__file__).resolve().parent.parent
    table: dict[str, float] = {}
    patches = [
        (reader.JointStateBag, 'chunks', 'read + decode'),
        (tool.Differentiator, 'derivatives', 'differentiate (savgol)'),
        (tool, 'compute_outputs', 'kinematics + kinetostatics'),
        (kernel.Kernel, 'outputs', 'kinematics + kinetostatics'),
        (kernel.Kernel, 'outputs_and_frames', 'kinematics + kinetostatics'),
        (external_io.OfflineExternal, 'apply', 'external estimate'),
        (parquet_output.ParquetOutputWriter, 'write', 'Parquet'),
        (writer.OutputBagWriter, 'write', 'MCAP bag'),
        (load_report.LoadReport, 'add', 'report, peaks, duty'),
        (duty.DutyTracker, 'add', 'report, peaks, duty'),
        (tool, 'load_series', 'report, peaks, duty'),
        (tool, 'write_plots', 'plots'),
    ]
    if rosbags_writer:
        patches.append((writer, 'RawBagWriter', ''))
    saved = [(owner, name, getattr(owner, name)) for owner, name, _ in patches]
    if rosbags_writer:
        patches.pop()
        use_rosbags_writer()
    for owner, name, stage in patches:
        setattr(owner, name, _timed(table, stage, getattr(owner, name)))
    try:
        begin = time.process_time()
        tool.process_bag(bag, work / f'stages-{output_format}-{rosbags_writer}',
                         description='ur5e', progress=False, output_format=output_format)
        total = time.process_time() - begin
    finally:
        for owner, name, original in saved:
            setattr(owner, name, original)
    writer_name = 'rosbags Writer.write per message' if rosbags_writer else 'tools/bag/mcap.py'
    print(f'\nstages of --format {output_format}, bag by {writer_name}, tree {tree} '
          f'(in-process CPU time {total:.2f} s, imports excluded):')
    print('| stage | CPU s | share |\n|---|---|---|')
    for stage, seconds in sorted(table.items(), key=lambda item: -item[1]):
        print(f'| {stage} | {seconds:.2f} | {100 * seconds / total:.1f} % |')
    rest = total - sum(table.values())
    print(f'| rest (set-up, summary, staging) | {rest:.2f} | {100 * rest / total:.1f} % |')


def same_bags(one: Path, other: Path) -> bool:
    """Return whether the output directories ``one`` and ``other`` hold the same bag files."""
    files = sorted(p.relative_to(one) for p in one.rglob('*') if p.suffix in ('.mcap', '.yaml'))
    others = sorted(p.relative_to(other) for p in other.rglob('*')
                    if p.suffix in ('.mcap', '.yaml'))
    return bool(files) and files == others and all(
        (one / f).read_bytes() == (other / f).read_bytes() for f in files)


def main() -> None:
    if sys.argv[1:2] == ['--run-with-rosbags-writer']:  # one baseline process (see runs below)
        run_with_rosbags_writer(sys.argv[2:])
        return
    if sys.argv[1:2] == ['--stages-in-this-process']:  # a baseline's stages, in its .venv
        bag, work = Path(sys.argv[2]), Path(sys.argv[3])
        for output_format in sys.argv[4:]:
            stage_table(bag, work, output_format)
        return
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[1])
    parser.add_argument('--samples', type=int, default=200_000)
    parser.add_argument('--rounds', type=int, default=3)
    parser.add_argument('--baseline', type=Path, nargs='?', const=ROSBAGS_WRITER,
                        help='alone: the rosbags per-message bag writer in this tree; DIR: the '
                        'tree before, with its .venv')
    parser.add_argument('--stages', action='store_true')
    parser.add_argument('--bag', type=Path, help='an existing recording (of --samples samples)')
    parser.add_argument('--keep-bag', type=Path, help='keep the recording made here at this path')
    args = parser.parse_args()
    print(f'load average at the start: {os.getloadavg()[0]:.2f} (1 min), {os.cpu_count()} cores')
    with tempfile.TemporaryDirectory() as tmp:
        work = Path(tmp)
        bag = work / 'bag' if args.bag is None else args.bag
        if args.bag is None:
            make_bag(bag, args.samples)
        if args.keep_bag is not None:
            shutil.copytree(bag, args.keep_bag)
        arguments = [str(bag), '--description', 'ur5e', '--quiet']
        tool = ['-m', 'manip_kinematics.tools.process_bag', *arguments]
        kinds = [['--format', 'parquet'], ['--format', 'parquet', '--no-plots'],
                 ['--format', 'both']]
        # (label, working directory, command, the label of its baseline)
        runs: list[tuple[str, Path, list[str], str]] = []
        for kind in kinds:
            label = ' '.join(kind)
            if args.baseline == ROSBAGS_WRITER:
                baseline = ROSBAGS_LABEL if kind[-1] == 'both' else '-'
            else:
                baseline = f'before: {label}' if args.baseline is not None else '-'
            runs.append((label, REPO, [sys.executable, *tool, *kind], baseline))
        if args.baseline == ROSBAGS_WRITER:
            runs.append((ROSBAGS_LABEL, REPO, [sys.executable, str(Path(__file__).resolve()),
                                               '--run-with-rosbags-writer', *arguments,
                                               '--format', 'both'], ROSBAGS_LABEL))
        elif args.baseline is not None:
            python = str(args.baseline / '.venv' / 'bin' / 'python')
            for kind in kinds:
                label = f"before: {' '.join(kind)}"
                runs.append((label, args.baseline, [python, *tool, *kind], label))
        times: dict[str, list[float]] = {label: [] for label, _, _, _ in runs}
        for round_ in range(args.rounds):
            for k, (label, cwd, command, _) in enumerate(runs):
                out = work / f'out-{round_}-{k}'
                times[label].append(cpu_seconds(command + ['-o', str(out)], cwd))
        rates = {label: args.samples / statistics.median(t) for label, t in times.items()}
        print(f'{args.samples} samples (ur5e, 1 kHz, positions + velocities + efforts), '
              f'median of {args.rounds} interleaved rounds, CPU time per process:')
        print('| run | samples / CPU-s | vs. its baseline | core-h / day, 100 arms x 8 h x 1 kHz '
              '|\n|---|---|---|---|')
        for label, _, _, baseline in runs:
            rate = rates[label]
            ratio = f'{rate / rates[baseline]:.2f} x' if baseline in rates else '-'
            print(f'| {label} | {rate:,.0f} | {ratio} | {FLEET_SAMPLES_PER_DAY / rate / 3600:.0f}'
                  ' |')
        print('\nCPU s of each round: ' + '; '.join(
            f"{label}: {', '.join(f'{t:.2f}' for t in times[label])}" for label, *_ in runs))
        if args.stages:
            stage_table(bag, work, 'parquet')
            stage_table(bag, work, 'both')
            if args.baseline not in (None, ROSBAGS_WRITER):
                baseline_python = str(args.baseline / '.venv' / 'bin' / 'python')
                (work / 'before').mkdir()
                subprocess.run([baseline_python, str(Path(__file__).resolve()),
                                '--stages-in-this-process', str(bag), str(work / 'before'),
                                'parquet', 'both'], cwd=args.baseline, check=True)
            if args.baseline == ROSBAGS_WRITER:
                stage_table(bag, work, 'both', rosbags_writer=True)
                print('\nthe two --format both runs wrote the same bag (mcap and metadata.yaml): '
                      f'{same_bags(work / "stages-both-False", work / "stages-both-True")}')
    print(f'load average at the end: {os.getloadavg()[0]:.2f} (1 min)')


if __name__ == '__main__':
    main()
