"""
process_fleet on 1 and on 2 workers: wall time, CPU time, and the 100-arm plant's core-hours.

Makes ``--recordings`` recordings of ``--samples`` samples each (bench_process_bag.py's
recording: ur5e, 1 kHz, positions, velocities and efforts), then processes them with the local
process pool of 1 and of 2 workers (and, with ``--dask``, a 2-worker Dask LocalCluster on
127.0.0.1), each into a fresh output directory, interleaved over ``--rounds`` rounds (median).
CPU time is this process's and its children's (the pool's workers, reaped at shutdown; the
cluster's nannies and their workers). The plant: 100 arms x 8 h x 1 kHz = 2.88e9 samples a day.

    python bench/bench_fleet.py [--recordings 4] [--samples 50000] [--rounds 3] [--dask]
"""

from __future__ import annotations

import argparse
from pathlib import Path
import resource
import statistics
import sys
import tempfile
import time

from bench_process_bag import FLEET_SAMPLES_PER_DAY, make_bag
from manip_kinematics.tools.process_fleet import (
    find_recordings,
    local_executor,
    process_fleet,
    Settings,
)


def cpu_now() -> float:
    own = resource.getrusage(resource.RUSAGE_SELF)
    children = resource.getrusage(resource.RUSAGE_CHILDREN)
    return own.ru_utime + own.ru_stime + children.ru_utime + children.ru_stime


def run_pool(root: Path, out: Path, workers: int) -> tuple[float, float]:
    tasks = find_recordings(root, 'ur5e', out, Settings())
    cpu, wall = cpu_now(), time.perf_counter()
    with local_executor(workers) as pool:
        results = process_fleet(tasks, out, pool, stream=open('/dev/null', 'w'))
    assert {r.status for r in results} == {'ok'}, results
    return time.perf_counter() - wall, cpu_now() - cpu


def run_dask(root: Path, out: Path) -> tuple[float, float]:
    from dask.distributed import Client, LocalCluster

    tasks = find_recordings(root, 'ur5e', out, Settings())
    cpu, wall = cpu_now(), time.perf_counter()
    with LocalCluster(n_workers=2, threads_per_worker=1, processes=True, host='127.0.0.1',
                      dashboard_address=None) as cluster, Client(cluster) as client:
        results = process_fleet(tasks, out, client.get_executor(),
                                stream=open('/dev/null', 'w'))
    assert {r.status for r in results} == {'ok'}, results
    return time.perf_counter() - wall, cpu_now() - cpu


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[1])
    parser.add_argument('--recordings', type=int, default=4)
    parser.add_argument('--samples', type=int, default=50_000)
    parser.add_argument('--rounds', type=int, default=3)
    parser.add_argument('--dask', action='store_true')
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        root = Path(tmp) / 'recordings'
        for k in range(args.recordings):
            make_bag(root / f'arm{k}' / 'shift', args.samples)
        runs = {'process pool, 1 worker': lambda out: run_pool(root, out, 1),
                'process pool, 2 workers': lambda out: run_pool(root, out, 2)}
        if args.dask:
            runs['Dask LocalCluster, 2 workers'] = lambda out: run_dask(root, out)
        measured: dict[str, list[tuple[float, float]]] = {label: [] for label in runs}
        for round_ in range(args.rounds):
            for k, (label, run) in enumerate(runs.items()):
                measured[label].append(run(Path(tmp) / f'out-{round_}-{k}'))
        total = args.recordings * args.samples
        print(f'{args.recordings} recordings x {args.samples} samples (ur5e, 1 kHz, with '
              f'efforts), median of {args.rounds} interleaved rounds, {sys.platform}:')
        print('| engine | wall [s] | CPU [s] | samples / wall-s | samples / CPU-s | '
              'core-h / day, 100 arms |\n|---|---|---|---|---|---|')
        for label, values in measured.items():
            wall = statistics.median(v[0] for v in values)
            cpu = statistics.median(v[1] for v in values)
            print(f'| {label} | {wall:.1f} | {cpu:.1f} | {total / wall:,.0f} | '
                  f'{total / cpu:,.0f} | {FLEET_SAMPLES_PER_DAY / (total / cpu) / 3600:.0f} |')


if __name__ == '__main__':
    main()
