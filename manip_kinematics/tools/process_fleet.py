"""
``process_fleet``: many JointState recordings, in parallel, into one Parquet dataset.

    process_fleet ROOT -o OUT_DIR [--description NAME_OR_PATH] [--workers N]
    process_fleet --manifest recordings.csv -o OUT_DIR [--scheduler tcp://HOST:8786]

Each recording is :func:`~manip_kinematics.tools.process_bag.process_bag` (Parquet, no plots)
with the same settings, run on a :class:`concurrent.futures.Executor`: a local process pool by
default (no server), or Dask distributed (``--scheduler tcp://HOST:8786``, or, from Python, any
``dask.distributed.Client``'s ``get_executor()``). A task takes paths and names only
(:class:`RecordingTask`), never a model or a kernel, so any engine can ship it; workers on other
machines must see ``OUT_DIR`` and the recordings at the same paths (a shared file system).

**Recordings**: the rosbag2 directories under ROOT (folders holding a ``metadata.yaml``); the
robot is the first folder below ROOT (``ROOT/<robot>/...``; a bag directly in ROOT: the
description's robot name), the date is the UTC day of the bag's first message and the
recording's name its path below ROOT (``arm07_shift1``). Or a manifest,
a CSV with the columns ``path,robot,description,date`` (``description`` and ``date`` may be
empty: ``--description`` and the bag's day), paths relative to the manifest.

**Output** (``OUT_DIR``):

- ``dataset/robot=<robot>/date=<YYYY-MM-DD>/<recording>.parquet``: the outputs of every sample
  (tools/parquet_output.py), partitioned by robot and date (hive partitioning: pyarrow.dataset,
  DuckDB, Spark and pandas read the partition columns from the paths);
- ``recordings/<recording>/``: that recording's ``summary.json``/``summary.md`` and
  ``done.json`` (the inputs hash; written last);
- ``fleet.parquet``: one row per recording and joint: the recording, its robot, date, status
  (``ok``, ``skipped`` = done before with the same inputs, ``failed`` with the error), samples,
  duration and the drive duty (tools/report/duty.py).

**Resumable**: a recording whose ``done.json`` holds the same inputs hash (the bag's
metadata.yaml, the names, sizes and first and last MiB of its files, the description file, the
settings and the tool version) is skipped. A failed recording is reported and the others go on
(exit status 1 when any failed). SIGINT or SIGTERM cancels what has not started, waits for the
running ones to stop and removes every partial output: what remains is complete recordings, which
the next run skips.
"""

from __future__ import annotations

import argparse
from collections.abc import Callable, Iterable, Sequence
from concurrent.futures import as_completed, Executor, Future, ProcessPoolExecutor
import csv
from dataclasses import asdict, dataclass, replace
import datetime
import hashlib
import json
import multiprocessing
import os
from pathlib import Path
import re
import shutil
import sys
import tempfile
import time
from typing import Any, TextIO

from manip_kinematics import __version__
from manip_kinematics.errors import ManipKinematicsError
from manip_kinematics.model.bounded_input import (
    InputError,
    load_yaml,
    METADATA_BYTES,
    METADATA_NODES,
    read_bounded,
)
from manip_kinematics.model.description import bundled_descriptions, load_description
from manip_kinematics.stream.estimation import OFFLINE_METHODS
from manip_kinematics.tools.bag.common import DEFAULT_CHUNK, DEFAULT_DESCRIPTION
from manip_kinematics.tools.common import require, run_tool, ToolError
from manip_kinematics.tools.parquet_output import PARQUET_NAME
from manip_kinematics.tools.process_bag import DEFAULT_TOPIC, Differentiator, process_bag
from manip_kinematics.tools.report.duty import DEFAULT_LIMIT_FRACTION, JointDuty
from manip_kinematics.tools.report.load_report import SUMMARY_JSON, SUMMARY_MD

DATASET = 'dataset'
RECORDINGS = 'recordings'
FLEET_TABLE = 'fleet.parquet'
DONE = 'done.json'
#: Work folder of the running tasks inside OUT_DIR; removed at the end and after an interrupt.
WORK = '.partial'
MANIFEST_COLUMNS = ('path', 'robot', 'description', 'date')
#: Bytes hashed at each end of every file of a bag (with its name and size) for the inputs hash.
HASHED_BYTES = 1 << 20
#: A robot name or a recording name: one path component, as a hive partition value.
NAME = re.compile(r'[A-Za-z0-9_][A-Za-z0-9_.-]{0,127}')
DATE = re.compile(r'\d{4}-\d{2}-\d{2}')
#: Exit status when some recording failed (the others are complete).
EXIT_SOME_FAILED = 1
DUTY_FIELDS = tuple(f for f in JointDuty.__dataclass_fields__ if f != 'joint')


@dataclass(frozen=True)
class Settings:
    """The process_bag settings every recording of a run shares (all plain values)."""

    topic: str = DEFAULT_TOPIC
    differentiator: str = 'savgol'
    window: int = 15
    order: int = 3
    chunk: int = DEFAULT_CHUNK
    effort_limits: str = ''  # a URDF path, or '' for none
    limit_fraction: float = DEFAULT_LIMIT_FRACTION


@dataclass(frozen=True)
class RecordingTask:
    """One recording to process: paths and names only (picklable for any executor)."""

    bag: str
    robot: str
    description: str
    date: str
    name: str
    out_dir: str
    settings: Settings


@dataclass(frozen=True)
class RecordingResult:
    """What one task did: ``status`` ok, skipped or failed (``error`` says why)."""

    name: str
    robot: str
    date: str
    bag: str
    description: str
    status: str
    error: str = ''
    samples: int = 0
    duration_s: float = 0.0
    duty: tuple[dict[str, Any], ...] = ()
    seconds: float = 0.0


# --- recordings ---------------------------------------------------------------------------------


def _bag_day(bag: Path) -> str:
    """Return the UTC day of the bag's first message (metadata.yaml ``starting_time``)."""
    try:
        data = load_yaml(read_bounded(bag / 'metadata.yaml', METADATA_BYTES, 'metadata.yaml'),
                         '', METADATA_NODES)
        ns = int(data['rosbag2_bagfile_information']['starting_time']['nanoseconds_since_epoch'])
    except (InputError, KeyError, TypeError, ValueError) as error:
        raise ToolError(f'bag {str(bag)!r}: no starting_time in metadata.yaml ({error}); give '
                        'the date in a manifest') from None
    return datetime.datetime.fromtimestamp(ns / 1e9, datetime.timezone.utc).date().isoformat()


def _checked(value: str, pattern: re.Pattern[str], what: str, where: str) -> str:
    if not pattern.fullmatch(value):
        raise ToolError(f'{where}: {what} {value!r} must match {pattern.pattern}')
    if pattern is DATE:
        try:
            datetime.date.fromisoformat(value)
        except ValueError:
            raise ToolError(f'{where}: {what} {value!r} is not a date') from None
    return value


def _recording_name(bag: Path, taken: set[str], label: str = '') -> str:
    """Return a unique file-name-safe name: ``label`` or the bag's name, a path hash if taken."""
    stem = re.sub(r'[^A-Za-z0-9_.-]', '_', label or bag.name).lstrip('.-') or 'bag'
    name = stem[:100]
    if name in taken:
        name = f'{stem[:90]}-{hashlib.sha256(str(bag).encode()).hexdigest()[:8]}'
    taken.add(name)
    return name


def find_recordings(root: Path, description: str, out_dir: Path,
                    settings: Settings) -> list[RecordingTask]:
    """Return the tasks for the rosbag2 directories under ``root`` (module doc), sorted."""
    if not root.is_dir():
        raise ToolError(f'recordings folder {str(root)!r} is not a directory')
    bags = sorted({p.parent for p in root.rglob('metadata.yaml')
                   if not any(part.startswith('.') for part in p.relative_to(root).parts)})
    bags = [b for b in bags if not any(other in b.parents for other in bags)]
    if not bags:
        raise ToolError(f'no rosbag2 directory (a folder with metadata.yaml) under {str(root)!r}')
    default_robot = load_description(description).name
    taken: set[str] = set()
    tasks = []
    for bag in bags:
        relative = bag.relative_to(root).parts
        robot = relative[0] if len(relative) > 1 else default_robot
        _checked(robot, NAME, 'robot (the first folder below ROOT)', str(bag))
        tasks.append(RecordingTask(str(bag), robot, description, _bag_day(bag),
                                   _recording_name(bag, taken, '_'.join(relative)),
                                   str(out_dir), settings))
    return tasks


def read_manifest(path: Path, description: str, out_dir: Path,
                  settings: Settings) -> list[RecordingTask]:
    """Return the tasks of a manifest CSV (``path,robot,description,date``; module doc)."""
    try:
        with path.open(encoding='utf-8', newline='') as file:
            rows = list(csv.DictReader(file))
            header = rows[0].keys() if rows else []
    except (OSError, UnicodeDecodeError, csv.Error) as error:
        raise ToolError(f'manifest {str(path)!r}: {error}') from None
    missing = [c for c in ('path', 'robot') if c not in header]
    if not rows or missing:
        raise ToolError(f'manifest {str(path)!r}: needs a header with the columns '
                        f"{', '.join(MANIFEST_COLUMNS)} and one row per recording"
                        + (f" (missing: {', '.join(missing)})" if missing and rows else ''))
    taken: set[str] = set()
    tasks = []
    for line, row in enumerate(rows, start=2):
        where = f'manifest {str(path)!r} line {line}'
        if not (row.get('path') or '').strip():
            raise ToolError(f'{where}: path is empty')
        bag = (path.parent / row['path'].strip()).resolve()
        if not (bag / 'metadata.yaml').is_file():
            raise ToolError(f'{where}: path {row["path"]!r}: no rosbag2 directory there')
        robot = _checked((row.get('robot') or '').strip(), NAME, 'robot', where)
        given = (row.get('description') or '').strip()
        if given and given not in bundled_descriptions():
            given = str((path.parent / given).resolve())
        date = (row.get('date') or '').strip() or _bag_day(bag)
        tasks.append(RecordingTask(str(bag), robot, given or description,
                                   _checked(date, DATE, 'date', where),
                                   _recording_name(bag, taken), str(out_dir), settings))
    return tasks


# --- one recording (runs in a worker) -----------------------------------------------------------


def _file_digest(digest: Any, path: Path) -> None:
    size = path.stat().st_size
    digest.update(f'{path.name}\0{size}\0'.encode())
    with path.open('rb') as file:
        digest.update(file.read(HASHED_BYTES))
        if size > 2 * HASHED_BYTES:
            file.seek(size - HASHED_BYTES)
        digest.update(file.read(HASHED_BYTES))


def inputs_hash(task: RecordingTask) -> str:
    """Return the SHA-256 of what a recording's outputs depend on (module doc)."""
    digest = hashlib.sha256()
    bag = Path(task.bag)
    for path in sorted(p for p in bag.iterdir() if p.is_file()):
        _file_digest(digest, path)
    description = bundled_descriptions().get(task.description, Path(task.description))
    _file_digest(digest, description)
    if task.settings.effort_limits:
        _file_digest(digest, Path(task.settings.effort_limits))
    identity = {'robot': task.robot, 'date': task.date, 'name': task.name,
                'settings': asdict(task.settings), 'version': __version__}
    digest.update(json.dumps(identity, sort_keys=True).encode())
    return digest.hexdigest()


def dataset_file(task: RecordingTask) -> Path:
    return (Path(task.out_dir) / DATASET / f'robot={task.robot}' / f'date={task.date}'
            / f'{task.name}.parquet')


def _done(task: RecordingTask) -> dict[str, Any] | None:
    """Return the recording's ``done.json`` if its outputs are complete for these inputs."""
    marker = Path(task.out_dir) / RECORDINGS / task.name / DONE
    try:
        done = json.loads(marker.read_text(encoding='utf-8'))
    except (OSError, ValueError):
        return None
    if done.get('inputs') != inputs_hash(task) or not dataset_file(task).is_file():
        return None
    return dict(done)


def _result(task: RecordingTask, status: str, summary: dict[str, Any], error: str = '',
            seconds: float = 0.0) -> RecordingResult:
    return RecordingResult(task.name, task.robot, task.date, task.bag, task.description, status,
                           error, int(summary.get('samples', 0)),
                           float(summary.get('duration_s', 0.0)),
                           tuple(summary.get('duty', ())), seconds)


def process_recording(task: RecordingTask) -> RecordingResult:
    """
    Process one recording (in a worker): skip it when done, else process_bag into place.

    Never raises for the recording's own problems: they come back as a failed result.
    """
    begin = time.monotonic()
    done = _done(task)
    if done is not None:
        return _result(task, 'skipped', done['summary'])
    out = Path(task.out_dir)
    work = out / WORK
    try:
        work.mkdir(parents=True, exist_ok=True)
        stage = Path(tempfile.mkdtemp(prefix=f'{task.name}.', dir=work))
    except OSError as error:
        return _result(task, 'failed', {}, f'cannot create a work folder in {str(work)!r}: '
                       f'{error}')
    try:
        s = task.settings
        summary = process_bag(
            task.bag, stage / 'out', topic=s.topic, description=task.description,
            differentiator=Differentiator(s.differentiator, s.window, s.order), chunk=s.chunk,
            plots=False, csv=False, progress=False, output_format='parquet',
            effort_limits=s.effort_limits or None, limit_fraction=s.limit_fraction,
        ).to_dict()
        recording = out / RECORDINGS / task.name
        target = dataset_file(task)
        target.parent.mkdir(parents=True, exist_ok=True)
        shutil.rmtree(recording, ignore_errors=True)  # an older, incomplete or stale one
        recording.mkdir(parents=True)
        for name in (SUMMARY_JSON, SUMMARY_MD):
            os.replace(stage / 'out' / name, recording / name)
        os.replace(stage / 'out' / PARQUET_NAME, target)
        kept = {k: summary[k] for k in ('samples', 'duration_s', 'duty', 'robot')}
        marker = stage / DONE
        marker.write_text(json.dumps({'inputs': inputs_hash(task), 'summary': kept}, indent=1),
                          encoding='utf-8')
        os.replace(marker, recording / DONE)  # last: the recording is complete from here on
        return _result(task, 'ok', kept, seconds=time.monotonic() - begin)
    except (ManipKinematicsError, OSError) as error:
        return _result(task, 'failed', {}, str(error).splitlines()[0] if str(error) else
                       type(error).__name__, time.monotonic() - begin)
    finally:
        shutil.rmtree(stage, ignore_errors=True)


# --- the fleet ----------------------------------------------------------------------------------


def local_executor(workers: int | None = None) -> ProcessPoolExecutor:
    """Return the default engine: a local process pool (spawned workers, one per core)."""
    return ProcessPoolExecutor(max_workers=workers,
                               mp_context=multiprocessing.get_context('spawn'))


def dask_executor(scheduler: str) -> tuple[Executor, Callable[[], None]]:
    """Return the executor of a Dask scheduler at ``scheduler`` and what closes its client."""
    distributed = require('dask.distributed', 'fleet')
    try:
        client = distributed.Client(scheduler, timeout='30s')
    except (OSError, TimeoutError) as error:
        raise ToolError(f'--scheduler {scheduler}: cannot connect ({error})') from None
    return client.get_executor(), client.close


def _remove_incomplete(out_dir: Path) -> None:
    """
    Remove what an interrupted task left behind.

    The work folder, and the summaries and dataset file of every recording without ``done.json``.
    """
    shutil.rmtree(out_dir / WORK, ignore_errors=True)
    recordings = out_dir / RECORDINGS
    for folder in recordings.iterdir() if recordings.is_dir() else []:
        if not (folder / DONE).is_file():
            shutil.rmtree(folder, ignore_errors=True)
    dataset = out_dir / DATASET
    for path in dataset.rglob('*.parquet') if dataset.is_dir() else []:
        if not (recordings / path.stem / DONE).is_file():
            path.unlink(missing_ok=True)


def fleet_table(results: Iterable[RecordingResult]) -> Any:
    """Return the fleet table (module doc) as a pyarrow Table, one row per recording and joint."""
    pa = require('pyarrow', 'fleet')
    rows: list[dict[str, Any]] = []
    for r in sorted(results, key=lambda r: (r.robot, r.date, r.name)):
        base = {'recording': r.name, 'robot': r.robot, 'date': r.date, 'bag': r.bag,
                'description': r.description, 'status': r.status, 'error': r.error,
                'samples': r.samples, 'duration_s': r.duration_s}
        for duty in r.duty or ({},):
            rows.append({**base, 'joint': duty.get('joint'),
                         **{f: duty.get(f) for f in DUTY_FIELDS}})
    schema = pa.schema(
        [('recording', pa.string()), ('robot', pa.string()), ('date', pa.date32()),
         ('bag', pa.string()), ('description', pa.string()), ('status', pa.string()),
         ('error', pa.string()), ('samples', pa.int64()), ('duration_s', pa.float64()),
         ('joint', pa.string())] + [(f, pa.float64()) for f in DUTY_FIELDS],
        metadata={'tool': 'process_fleet', 'tool_version': __version__})
    for row in rows:
        row['date'] = datetime.date.fromisoformat(row['date'])
    return pa.Table.from_pylist(rows, schema=schema)


def process_fleet(
    tasks: Sequence[RecordingTask],
    out_dir: Path | str,
    executor: Executor | None = None,
    workers: int | None = None,
    stream: TextIO | None = None,
) -> list[RecordingResult]:
    """
    Process ``tasks`` on ``executor`` (default: a local process pool of ``workers``).

    Writes the dataset, the recordings' summaries and the fleet table into ``out_dir`` (module
    doc); returns the results in the order of ``tasks``. Progress goes to ``stream`` (stderr).
    """
    out = Path(out_dir)
    stream = stream if stream is not None else sys.stderr
    if len({t.name for t in tasks}) != len(tasks):
        raise ToolError('two recordings have the same name')
    if out.exists() and not out.is_dir():
        raise ToolError(f'output {str(out)!r} exists and is not a directory')
    out.mkdir(parents=True, exist_ok=True)
    tasks = [replace(t, out_dir=str(out.resolve())) for t in tasks]
    _remove_incomplete(out)
    own = executor is None
    engine = local_executor(workers) if executor is None else executor
    results: dict[str, RecordingResult] = {}
    futures: dict[Future[RecordingResult], RecordingTask] = {}
    begin = time.monotonic()
    try:
        futures = {engine.submit(process_recording, task): task for task in tasks}
        for future in as_completed(futures):
            task = futures[future]
            try:
                result = future.result()
            except Exception as error:  # the worker died, the engine lost it
                result = _result(task, 'failed', {}, f'{type(error).__name__}: {error}')
            results[task.name] = result
            _report(stream, len(results), len(tasks), result, time.monotonic() - begin)
    except BaseException:
        for future in futures:
            future.cancel()
        if own:
            engine.shutdown(wait=True, cancel_futures=True)
        _remove_incomplete(out)
        raise
    if own:
        engine.shutdown(wait=True)
    _remove_incomplete(out)
    ordered = [results[t.name] for t in tasks]
    pq = require('pyarrow.parquet', 'fleet')
    partial = out / f'.{FLEET_TABLE}.partial'
    pq.write_table(fleet_table(ordered), partial, compression='zstd')
    os.replace(partial, out / FLEET_TABLE)
    return ordered


def _report(stream: TextIO, done: int, total: int, result: RecordingResult,
            elapsed: float) -> None:
    what = {'ok': f'{result.samples} samples in {result.seconds:.1f} s',
            'skipped': 'done before with the same inputs',
            'failed': f'FAILED: {result.error}'}[result.status]
    stream.write(f'process_fleet [{done}/{total}, {elapsed:.0f} s] {result.robot}/{result.date}/'
                 f'{result.name}: {what}\n')
    stream.flush()


# --- command line -------------------------------------------------------------------------------


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog='process_fleet',
        description='Process many JointState recordings in parallel (a local process pool, or '
                    'a Dask cluster) into one Parquet dataset partitioned by robot and date, '
                    'and one fleet table of per-recording results and drive duty.')
    parser.add_argument('root', type=Path, nargs='?',
                        help='folder of recordings: every rosbag2 directory below it '
                             '(ROOT/<robot>/...)')
    parser.add_argument('--manifest', type=Path,
                        help='CSV with the columns path,robot,description,date instead of ROOT')
    parser.add_argument('-o', '--output', type=Path, required=True,
                        help='output directory (created; complete recordings in it are skipped '
                             'on a new run with the same inputs)')
    parser.add_argument('--description', default=DEFAULT_DESCRIPTION,
                        help='bundled description name or YAML path of the recordings (with '
                             '--manifest: of those whose row gives none; default '
                             f'{DEFAULT_DESCRIPTION})')
    parser.add_argument('--scheduler', help='a Dask scheduler, e.g. tcp://HOST:8786 (default: a '
                                            'local process pool)')
    parser.add_argument('--workers', type=int, help='local processes (default: one per core)')
    parser.add_argument('--topic', default=DEFAULT_TOPIC,
                        help=f'JointState topic (default {DEFAULT_TOPIC})')
    parser.add_argument('--differentiator', default='savgol', choices=OFFLINE_METHODS,
                        help='derivative estimator (default savgol, as process_bag; savgol and '
                             'central are non-causal, kalman is the causal filter)')
    parser.add_argument('--window', type=int, default=15, help='savgol window, odd (default 15)')
    parser.add_argument('--order', type=int, default=3,
                        help='savgol polynomial order (default 3)')
    parser.add_argument('--effort-limits', type=Path, metavar='URDF',
                        help="a URDF whose joints' <limit effort> the drive duty compares with")
    parser.add_argument('--limit-fraction', type=float, default=DEFAULT_LIMIT_FRACTION,
                        help='the drive duty counts the time above this fraction of the effort '
                             f'limit (default {DEFAULT_LIMIT_FRACTION:g})')
    return parser


def _main(argv: Sequence[str] | None) -> int:
    args = build_parser().parse_args(argv)
    if (args.root is None) == (args.manifest is None):
        raise ToolError('give either a folder of recordings (ROOT) or --manifest, not both')
    if args.workers is not None and args.workers < 1:
        raise ToolError(f'--workers must be >= 1, got {args.workers}')
    if args.scheduler and args.workers:
        raise ToolError('--workers is for the local pool; a Dask cluster has its own workers')
    settings = Settings(args.topic, args.differentiator, args.window, args.order,
                        effort_limits=str(args.effort_limits.resolve())
                        if args.effort_limits else '', limit_fraction=args.limit_fraction)
    out = args.output
    tasks = (read_manifest(args.manifest, args.description, out, settings) if args.manifest
             else find_recordings(args.root, args.description, out, settings))
    executor, close = (dask_executor(args.scheduler) if args.scheduler
                       else (None, lambda: None))
    try:
        results = process_fleet(tasks, out, executor, args.workers)
    finally:
        close()
    failed = [r for r in results if r.status == 'failed']
    counts = {s: sum(r.status == s for r in results) for s in ('ok', 'skipped', 'failed')}
    print(f"process_fleet: {counts['ok']} processed, {counts['skipped']} skipped, "
          f"{counts['failed']} failed -> {out / FLEET_TABLE}", file=sys.stderr)
    return EXIT_SOME_FAILED if failed else 0


def main(argv: Sequence[str] | None = None) -> int:
    return run_tool('process_fleet', _main, argv)


if __name__ == '__main__':
    sys.exit(main())
