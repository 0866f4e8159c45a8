"""
Before/after check of the core and the node callback against a git ref, in one run.

    .venv/bin/python bench/ab_core.py [REF] [--rounds 6]     # REF: default HEAD~1

The tree of REF goes to a temporary folder (``git archive``); then old and new take turns, one
process each per round, each on its own tree (``PYTHONPATH``), so both see the same machine
load. Every process measures CPU time of its thread (``time.thread_time``: time the scheduler
gives to others does not count, which makes the figures usable on a shared machine) for:

- ``one sample``: ``compute_outputs`` of one ur5e / 7-joint sample as the node calls it (with a
  kept workspace where the tree has ``make_workspace``, else with the robot);
- ``backlog of 4``: four ur5e samples in one call (the node's backlog draining);
- ``batch``: 20 000 ur5e samples in one call (the tools' chunks), in samples per second;
- ``node callback``: ``KinematicsNode._on_joint_state`` on serialized ur5e JointStates as in
  ``bench_callback.py`` (15 topics, nobody subscribed).

Printed: per figure the median over rounds of each process's median, and new / old.
"""

from __future__ import annotations

import argparse
import json
import os
from pathlib import Path
import statistics
import subprocess
import sys
import tempfile

ROOT = Path(__file__).resolve().parents[1]

MEASURE = r"""
import json, statistics, sys, time
root = sys.argv[1]
sys.path[:0] = [root + "/test", root + "/bench"]
from support.random_chains import random_states, seven_joint_chain
from manip_kinematics.model.description import load_description
from manip_kinematics.method import outputs as o

def cpu(function, calls):
    start = time.thread_time()
    for k in range(calls):
        function(k)
    return (time.thread_time() - start) / calls

def median_us(function, calls, blocks):
    cpu(function, max(1, calls // 2))  # warm up
    return statistics.median(cpu(function, calls) for _ in range(blocks)) * 1e6

result = {}
for name, robot in (("ur5e", load_description("ur5e")), ("7-joint", seven_joint_chain())):
    model = o.make_workspace(robot) if hasattr(o, "make_workspace") else robot
    s = random_states(robot, seed=1, samples=64)
    result[f"one sample, {name} (us)"] = median_us(
        lambda k: o.compute_outputs(model, s.q[k % 64], s.qd[k % 64], s.qdd[k % 64]), 200, 15)
    if name == "ur5e":
        result["backlog of 4, ur5e (us)"] = median_us(
            lambda k: o.compute_outputs(model, s.q[:4], s.qd[:4], s.qdd[:4]), 200, 9)
        big = random_states(robot, seed=3, samples=20000)
        seconds = median_us(lambda k: o.compute_outputs(model, big.q, big.qd, big.qdd), 1, 5)
        result["batch, ur5e (samples/s)"] = 20000 / (seconds * 1e-6)

import rclpy
from rclpy.parameter import Parameter
from bench_callback import joint_states
from manip_kinematics.ros.node import KinematicsNode
context = rclpy.Context()
rclpy.init(context=context)
try:
    node = KinematicsNode(context=context, parameter_overrides=[
        Parameter("description", value="ur5e"), Parameter("diagnostics_period", value=0.0)])
    messages = joint_states(list(node.robot.joint_names), 200 + 16 * 600, time.time_ns())
    for message in messages[:200]:
        node._on_joint_state(message)
    per_block = []
    for b in range(16):  # each block of inputs once: stamps only go forward
        per_block.append(cpu(lambda k: node._on_joint_state(messages[200 + b * 600 + k]), 600))
    result["node callback (us)"] = statistics.median(per_block) * 1e6
    node.destroy_node()
finally:
    rclpy.try_shutdown(context=context)
print(json.dumps(result))
"""


def measure(tree: Path) -> dict[str, float]:
    run = subprocess.run(
        [sys.executable, '-c', MEASURE, str(tree)], cwd=tree, capture_output=True, text=True,
        env={**os.environ, 'PYTHONPATH': str(tree)},
    )
    if run.returncode != 0:
        raise SystemExit(f'ab_core: measuring {tree} failed:\n{run.stderr}')
    return dict(json.loads(run.stdout.strip().splitlines()[-1]))


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('ref', nargs='?', default='HEAD~1', help="the 'before' git ref")
    parser.add_argument('--rounds', type=int, default=6, help='old/new process pairs')
    args = parser.parse_args(argv)
    with tempfile.TemporaryDirectory(prefix='ab_core_') as folder:
        old = Path(folder)
        archive = subprocess.run(['git', 'archive', args.ref], cwd=ROOT, capture_output=True,
                                 check=True).stdout
        subprocess.run(['tar', '-x', '-C', str(old)], input=archive, check=True)
        results: dict[str, list[dict[str, float]]] = {'old': [], 'new': []}
        for _ in range(args.rounds):
            results['old'].append(measure(old))
            results['new'].append(measure(ROOT))
    print(f'# ab_core: {args.ref} (old) against the working tree (new), {args.rounds} rounds, '
          'CPU time per process, median over rounds\n')
    print('| figure | old | new | new / old |\n|---|---|---|---|')
    for key in results['old'][0]:
        before = statistics.median(r[key] for r in results['old'])
        after = statistics.median(r[key] for r in results['new'])
        print(f'| {key} | {before:,.1f} | {after:,.1f} | {after / before:.3f} |')
    return 0


if __name__ == '__main__':
    sys.exit(main())
