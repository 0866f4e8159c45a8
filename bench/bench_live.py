"""
Live benchmark: the node as its own process, fed by a separate publisher process.

    .venv/bin/python bench/bench_live.py [--quick] [--json results.json] [--profile-dir DIR]
    .venv/bin/python bench/bench_live.py --window 10 --repeat 3 \
        --only node/default/default relay/events/default node/single/default

Three processes per run: the *target* (``python -m manip_kinematics.ros.node``, or the null relay
``bench/null_relay.py``, or either spun by another executor), the *driver* (this script with
``--role drive``: publishes ``joint_states`` for the ur5e at a fixed rate, with the wall-clock time
in ``header.stamp``, and subscribes to the last topic the target publishes per input), and this
orchestrator. Per run the driver reports:

- drops: inputs published in the measurement window whose output never arrived;
- latency: output arrival time minus the input stamp carried in the output header, p50/p90/p99/max;
- CPU of the target process (utime + stime from ``/proc/<pid>/stat``) per input and in percent.

Configurations: target node or null relay, each run through its own main() and publishing
serialized messages as deployed (``node-objects`` / ``relay-objects``: message objects, with
``-p publish_serialized:=false``, for the base executors and default topics); executor
``single`` (SingleThreadedExecutor, ``-p executor:=single``) or ``events``
(``rclpy.experimental.EventsExecutor`` in a ``spin_once`` loop, ``-p executor:=events``), each
as deployed (one incompatible-QoS warning per endpoint), ``*-loud`` (rclpy's default QoS event
handlers, as before) or ``*-bare`` (no handlers), see :func:`patch_event_handlers`; topics
``default`` (all flags on: 8 gripper topics + one wrench per joint + efforts) or ``minimal``
(``*_stamped`` base-frame twist and accel and ``joint_efforts``). Every configuration runs at
1 kHz; the highest sustained rate (no drops and the requested rate actually published) is
searched for the default topics. The ratios node/relay are taken between runs of the same
executor and topics.

Set ``ROS_DOMAIN_ID`` and ``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST`` (``bench/run_all.sh`` does);
otherwise this script picks a random domain and LOCALHOST itself.
"""

from __future__ import annotations

import argparse
from dataclasses import asdict, dataclass, field
import json
import math
import os
from pathlib import Path
import random
import signal
import subprocess
import sys
import time
from typing import Any

ROOT = Path(__file__).resolve().parents[1]
ROBOT = 'ur5e'
TARGETS = ('node', 'relay')
"""As deployed: both publish serialized messages (``publish_serialized`` true, the default)."""
OBJECT_TARGETS = ('node-objects', 'relay-objects')
"""The same two with ``-p publish_serialized:=false``: message objects, rclpy's usual
publishing."""
EXECUTORS = ('single', 'events', 'single-nobatch', 'events-nobatch', 'single-loud', 'events-loud',
             'single-bare', 'events-bare', 'default')
"""``single`` / ``events``: the target's main() with ``-p executor:=single|events``, as deployed
(one incompatible-QoS warning per publisher and subscription). ``*-loud``: with rclpy's default
QoS event handlers instead (as before the speed work); ``*-bare``: with no event handler at all.
``*-nobatch``: the node with ``BACKLOG_BATCH = 1``, one input per callback (the relay
unchanged). ``default``: no ``executor`` parameter at all, the target's own default (``--only``
runs)."""
TOPIC_SETS: dict[str, dict[str, bool]] = {
    'default': {'publish_unstamped': True, 'publish_local': True, 'publish_stamped': True,
                'publish_reactions': True, 'publish_efforts': True},
    'minimal': {'publish_unstamped': False, 'publish_local': False, 'publish_stamped': True,
                'publish_reactions': False, 'publish_efforts': True},
}
OBSERVER_TOPICS = 'observer'
"""``--only`` topic set (not in the full sweep): ``minimal`` plus ``external_estimator:=
momentum_observer`` with its default topics (external wrench, residual, drive efforts,
``joint_external_torques``, ``gripper/contact``, ``contact/<joint>``); the driver then sends
efforts, and the latency is that of ``joint_external_torques``, the observer's last stamped
topic. The null relay of this set publishes the same 14 messages per input (``-p
external_estimator:=momentum_observer``, bench/null_relay.py)."""
OBSERVER_PARAMETERS = {'external_estimator': 'momentum_observer'}
OBSERVER_MEASURED = ('joint_external_torques', 'sensor_msgs/msg/JointState')
DISCOVERY_TIMEOUT_S = 30.0
SHUTDOWN_TIMEOUT_S = 10.0
SUSTAINED_RATE_FRACTION = 0.97
"""A rate counts as sustained when the driver published at least this fraction of it..."""
SUSTAINED_DROP_FRACTION = 0.0
"""...and at most this fraction of its inputs were dropped."""
SEARCH_RATES_HZ = (1000, 1500, 2000, 3000, 4000, 6000)
LIVE_TARGETS = {'drops_vs_relay': '<=', 'p99_ratio': 1.25, 'cost_ratio': 1.25, 'p99_ms': 2.0}


def _ros_environment() -> dict[str, str]:
    env = dict(os.environ)
    env.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    env.setdefault('ROS_DOMAIN_ID', str(random.randint(1, 100)))
    env['PYTHONUNBUFFERED'] = '1'
    return env


# --- target process (role serve): the node or the relay on a chosen executor -------------------


def patch_event_handlers(handlers: str) -> None:
    """
    Patch every publisher and subscription the target creates (for measurement only).

    ``loud`` gives them rclpy's default QoS event handlers (incompatible QoS and incompatible type,
    two waitables each: what the node and the relay had before), ``bare`` no handler at all (not
    even the node's one incompatible-QoS warning).
    """
    from rclpy.event_handler import PublisherEventCallbacks, SubscriptionEventCallbacks
    from rclpy.node import Node

    create_publisher, create_subscription = Node.create_publisher, Node.create_subscription

    def publisher(self: Node, *args: Any, **kwargs: Any) -> Any:
        kwargs['event_callbacks'] = (
            None if handlers == 'loud' else PublisherEventCallbacks(use_default_callbacks=False)
        )
        return create_publisher(self, *args, **kwargs)

    def subscription(self: Node, *args: Any, **kwargs: Any) -> Any:
        kwargs['event_callbacks'] = (
            None if handlers == 'loud'
            else SubscriptionEventCallbacks(use_default_callbacks=False)
        )
        return create_subscription(self, *args, **kwargs)

    Node.create_publisher = publisher  # type: ignore[method-assign]
    Node.create_subscription = subscription  # type: ignore[method-assign]


def serve(target: str, executor_name: str, profile: str | None, ros_args: list[str]) -> int:
    """
    Run the target's own main() (``-p executor:=...`` is in ``ros_args``).

    After the event-handler patch of ``*-loud`` / ``*-bare`` and under cProfile with ``profile``.
    """
    variant = executor_name.split('-', 1)[1] if '-' in executor_name else ''
    if variant in ('loud', 'bare'):
        patch_event_handlers(variant)
    elif variant == 'nobatch':  # the node without draining a backlog into one compute_outputs
        import manip_kinematics.ros.node

        manip_kinematics.ros.node.BACKLOG_BATCH = 1
    if target.startswith('node'):
        from manip_kinematics.ros.node import main as target_main
    else:
        sys.path.insert(0, str(ROOT / 'bench'))
        from null_relay import main as target_main
    if not profile:
        return int(target_main(['serve', *ros_args]))
    import cProfile

    profiler = cProfile.Profile()
    profiler.enable()
    try:
        return int(target_main(['serve', *ros_args]))
    finally:
        profiler.disable()
        profiler.dump_stats(profile)


# --- driver process (role drive): publisher and latency probe ------------------------------------


def _cpu_seconds(pid: int) -> float:
    fields = Path(f'/proc/{pid}/stat').read_text().rsplit(')', 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf('SC_CLK_TCK')  # utime, stime


def drive(args: argparse.Namespace) -> int:
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from sensor_msgs.msg import JointState

    from manip_kinematics.model.description import load_description
    from manip_kinematics.ros.messages import MESSAGE_TYPES

    robot = load_description(ROBOT)
    names = list(robot.joint_names)
    context = rclpy.context.Context()
    rclpy.init(context=context)
    node = rclpy.create_node('bench_driver', context=context)
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(node)
    sent: dict[int, int] = {}  # stamp ns -> publish monotonic ns, measurement window only
    arrivals: list[tuple[int, int]] = []  # (stamp ns, arrival wall ns)

    def on_output(message: Any) -> None:
        stamp = message.header.stamp
        arrivals.append((stamp.sec * 1_000_000_000 + stamp.nanosec, time.time_ns()))

    node.create_subscription(MESSAGE_TYPES[args.measure_type], args.measure_topic, on_output, 100)
    publisher = node.create_publisher(JointState, 'joint_states',
                                      QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE))
    message = JointState(name=names, position=[0.0] * robot.dof, velocity=[0.0] * robot.dof,
                         effort=[1.0] * robot.dof if args.efforts else [])
    deadline = time.monotonic() + DISCOVERY_TIMEOUT_S
    probe_stamp = 0
    while time.monotonic() < deadline:  # discovery, then a few probe messages until outputs flow
        executor.spin_once(timeout_sec=0.02)
        if (publisher.get_subscription_count() > 0
                and node.count_publishers(args.measure_topic) > 0):
            probe_stamp = time.time_ns()
            message.header.stamp.sec, message.header.stamp.nanosec = divmod(
                probe_stamp, 1_000_000_000
            )
            publisher.publish(message)
            if arrivals:
                break
    if not arrivals:
        print(json.dumps({'error': 'target never answered'}))
        return 1

    period_ns = round(1e9 / args.rate)
    start = time.monotonic_ns()
    warm_end = start + round(args.warmup * 1e9)
    end = warm_end + round(args.duration * 1e9)
    next_due = start
    published = 0
    cpu_start = cpu_end = 0.0
    measuring = False
    window_start_wall = 0
    while True:
        now = time.monotonic_ns()
        if now >= end:
            break
        if now >= next_due:
            if not measuring and now >= warm_end:
                measuring = True
                cpu_start = _cpu_seconds(args.target_pid)
                window_start_wall = time.monotonic_ns()
            t = now * 1e-9
            message.position = [0.5 * math.sin(1.3 * t + k) for k in range(robot.dof)]
            message.velocity = [0.65 * math.cos(1.3 * t + k) for k in range(robot.dof)]
            if args.efforts:  # of the order of the UR5e's gravity torques, changing
                message.effort = [10.0 * math.sin(0.7 * t + k) for k in range(robot.dof)]
            stamp = time.time_ns()
            message.header.stamp.sec, message.header.stamp.nanosec = divmod(stamp, 1_000_000_000)
            publisher.publish(message)
            if measuring:
                sent[stamp] = now
                published += 1
            next_due += period_ns
            if now - next_due > 50 * period_ns:  # hopelessly behind: do not burst to catch up
                next_due = now + period_ns
        else:
            executor.spin_once(timeout_sec=min((next_due - now) * 1e-9, 0.001))
    window_s = (time.monotonic_ns() - window_start_wall) * 1e-9
    cpu_end = _cpu_seconds(args.target_pid)
    drain_end = time.monotonic() + args.drain
    while time.monotonic() < drain_end:
        executor.spin_once(timeout_sec=0.01)
    latencies = sorted((arrival - stamp) * 1e-6 for stamp, arrival in arrivals if stamp in sent)
    received = len(latencies)
    cpu = cpu_end - cpu_start

    def percentile(p: float) -> float:
        if not latencies:
            return math.nan
        return latencies[min(len(latencies) - 1, int(round(p / 100.0 * (len(latencies) - 1))))]

    print(json.dumps({
        'requested_hz': args.rate, 'published': published, 'published_hz': published / window_s,
        'received': received, 'drops': published - received,
        'p50_ms': percentile(50), 'p90_ms': percentile(90), 'p99_ms': percentile(99),
        'max_ms': latencies[-1] if latencies else math.nan,
        'cpu_s': cpu, 'cpu_percent': 100.0 * cpu / window_s,
        'cpu_ms_per_input': 1e3 * cpu / published if published else math.nan,
        'cpu_ms_per_output': 1e3 * cpu / received if received else math.nan,
    }))
    executor.shutdown()
    node.destroy_node()
    context.try_shutdown()
    return 0


# --- orchestrator -------------------------------------------------------------------------------


@dataclass
class Run:
    target: str
    executor: str
    topics: str
    requested_hz: int
    outputs_per_input: int
    result: dict[str, Any] = field(default_factory=dict)


def _measured_topic(topic_set: str) -> tuple[str, str, int]:
    """
    Return the last topic published per input, its type, and the number of topics.

    The last topic's arrival ends the input's work.
    """
    from manip_kinematics.ros.node import selected_topics
    from manip_kinematics.model.description import load_description
    from manip_kinematics.wire.output_table import contact_topics, external_topics, output_topics

    robot = load_description(ROBOT)
    if topic_set == OBSERVER_TOPICS:
        topics = selected_topics(output_topics(robot), TOPIC_SETS['minimal'])
        everything = {gate.name: True for t in [*external_topics(robot), *contact_topics(robot)]
                      if t.row is not None for gate in t.row.gates}
        count = (len(topics) + len(selected_topics(external_topics(robot), everything))
                 + len(selected_topics(contact_topics(robot), everything)))
        return OBSERVER_MEASURED[0], OBSERVER_MEASURED[1], count
    topics = selected_topics(output_topics(robot), TOPIC_SETS[topic_set])
    stamped = [t for t in topics if t.frame_id is not None]
    return stamped[-1].name, stamped[-1].type, len(topics)


def _target_command(target: str, executor: str, topic_set: str, profile: str | None) -> list[str]:
    python = sys.executable
    ros_args = ['--ros-args', '-p', f'description:={ROBOT}']
    flags = TOPIC_SETS['minimal' if topic_set == OBSERVER_TOPICS else topic_set]
    ros_args += [arg for name, value in flags.items()
                 for arg in ('-p', f'{name}:={str(value).lower()}')]
    if topic_set == OBSERVER_TOPICS:  # the relay then publishes the observer's topics too
        ros_args += [arg for name, value in OBSERVER_PARAMETERS.items()
                     for arg in ('-p', f'{name}:={value}')]
    if target.startswith('node'):
        ros_args += ['-p', 'diagnostics_period:=1.0']
    if target.endswith('-objects'):
        ros_args += ['-p', 'publish_serialized:=false']
    if target == 'node-numpy':  # the numpy core instead of the compiled kernel (--only runs)
        ros_args += ['-p', 'compute_path:=numpy']
    if executor != 'default':
        ros_args += ['-p', f"executor:={executor.split('-', 1)[0]}"]
    if '-' not in executor and not profile:
        entry = (
            ['-m', 'manip_kinematics.ros.node'] if target.startswith('node')
            else [str(ROOT / 'bench' / 'null_relay.py')]
        )
        return [python, *entry, *ros_args]
    command = [python, str(Path(__file__).resolve()), '--role', 'serve',
               '--target', target.split('-')[0], '--executor', executor]
    if profile:
        command += ['--profile', profile]
    return command + ['--', *ros_args]


def _stop(process: subprocess.Popen[bytes]) -> None:
    if process.poll() is None:
        process.send_signal(signal.SIGINT)
        try:
            process.wait(timeout=SHUTDOWN_TIMEOUT_S)
        except subprocess.TimeoutExpired:
            process.kill()
            process.wait()


def run_one(run: Run, warmup: float, duration: float, drain: float, env: dict[str, str],
            profile: str | None = None) -> Run:
    topic, type_name, count = _measured_topic(run.topics)
    run.outputs_per_input = count
    target = subprocess.Popen(_target_command(run.target, run.executor, run.topics, profile),
                              env=env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
                              cwd=ROOT)
    try:
        driver = subprocess.run(
            [sys.executable, str(Path(__file__).resolve()), '--role', 'drive',
             '--rate', str(run.requested_hz),
             '--warmup', str(warmup), '--duration', str(duration), '--drain', str(drain),
             '--target-pid', str(target.pid), '--measure-topic', topic,
             '--measure-type', type_name,
             *(['--efforts'] if run.topics == OBSERVER_TOPICS else [])],
            env=env, capture_output=True, text=True, cwd=ROOT,
            timeout=DISCOVERY_TIMEOUT_S + warmup + duration + drain + 30,
        )
        lines = [line for line in driver.stdout.splitlines() if line.startswith('{')]
        run.result = json.loads(lines[-1]) if lines else {'error': driver.stderr[-500:]}
    except subprocess.TimeoutExpired:
        run.result = {'error': 'driver timed out'}
    finally:
        _stop(target)
        if target.stderr is not None:
            target.stderr.close()
    return run


def _row(run: Run) -> str:
    r = run.result
    if 'error' in r:
        return (f'| {run.target} | {run.executor} | {run.topics} ({run.outputs_per_input}) | '
                f"{run.requested_hz} | error: {r['error'][:60]} |||||")
    return (f'| {run.target} | {run.executor} | {run.topics} ({run.outputs_per_input}) | '
            f'{run.requested_hz} | '
            f"{r['published_hz']:.0f} | {r['drops']} / {r['published']} | "
            f"{r['p50_ms']:.2f} / {r['p90_ms']:.2f} / "
            f"{r['p99_ms']:.2f} / {r['max_ms']:.1f} | {r['cpu_percent']:.0f} | "
            f"{r['cpu_ms_per_output']:.3f} |")


HEADER = ('| target | executor | topics (msgs/input) | requested Hz | published Hz | '
          'drops / inputs | '
          'latency p50 / p90 / p99 / max (ms) | CPU % | CPU ms / processed input |\n'
          '|---|---|---|---|---|---|---|---|---|')


def sustained(run: Run) -> bool:
    r = run.result
    return ('error' not in r and r['published_hz'] >= SUSTAINED_RATE_FRACTION * run.requested_hz
            and r['drops'] <= SUSTAINED_DROP_FRACTION * r['published'])


def _repeat_summary(runs: list[Run], specs: list[str]) -> str:
    """Per configuration of ``--only`` run several times: drops, every p99 and their median."""
    lines = ['\n## per configuration, over the repeats\n',
             '| configuration | runs | drops (sum) | p99 of each run (ms) | median p99 (ms) | '
             'runs with p99 <= %.0f ms and 0 drops |' % LIVE_TARGETS['p99_ms'],
             '|---|---|---|---|---|---|']
    for spec in specs:
        target, executor, topics = spec.split('/')
        results = [r.result for r in runs if (r.target, r.executor, r.topics)
                   == (target, executor, topics) and 'error' not in r.result]
        if not results:
            lines.append(f'| {spec} | 0 | | | | |')
            continue
        p99 = sorted(r['p99_ms'] for r in results)
        met = sum(1 for r in results
                  if r['drops'] == 0 and r['p99_ms'] <= float(LIVE_TARGETS['p99_ms']))
        lines.append(f"| {spec} | {len(results)} | {sum(r['drops'] for r in results)} | "
                     + ', '.join(f"{r['p99_ms']:.2f}" for r in results)
                     + f' | {p99[len(p99) // 2]:.2f} | {met} of {len(results)} |')
    return '\n'.join(lines)


def orchestrate(args: argparse.Namespace) -> int:
    env = _ros_environment()
    warmup, duration, drain = (1.0, 2.0, 0.5) if args.quick else (2.0, 6.0, 1.0)
    if args.window is not None:
        duration = args.window
    print(f"# live benchmark  {time.strftime('%Y-%m-%d %H:%M %Z')}  robot {ROBOT}, ROS_DOMAIN_ID "
          f"{env['ROS_DOMAIN_ID']}, window {duration:.0f} s after {warmup:.0f} s warm-up")
    print('load average before: %.2f %.2f %.2f' % os.getloadavg())
    executors = ('single', 'events') if args.quick else EXECUTORS
    topic_sets = ('default',) if args.quick else tuple(TOPIC_SETS)
    runs: list[Run] = []
    if args.only:
        print('\n## 1 kHz, selected configurations\n\n' + HEADER, flush=True)
        for spec in list(args.only) * args.repeat:
            target, executor, topics = spec.split('/')
            run = run_one(
                Run(target, executor, topics, args.rate_hz, 0), warmup, duration, drain, env
            )
            runs.append(run)
            print(_row(run), flush=True)
        if args.repeat > 1:
            print(_repeat_summary(runs, args.only))
        print('\nload average after: %.2f %.2f %.2f' % os.getloadavg())
        return 0
    print('\n## 1 kHz\n\n' + HEADER, flush=True)
    for topics in topic_sets:
        for executor in executors:
            objects = (
                OBJECT_TARGETS if topics == 'default' and executor in ('single', 'events') else ()
            )
            for target in TARGETS + objects:
                run = run_one(Run(target, executor, topics, 1000, 0), warmup, duration, drain, env)
                runs.append(run)
                print(_row(run), flush=True)

    print('\n## highest sustained rate (default topics)\n\n' + HEADER, flush=True)
    best: dict[tuple[str, str], int] = {}
    search = SEARCH_RATES_HZ[:3] if args.quick else SEARCH_RATES_HZ
    for executor in ('single', 'events'):
        for target in TARGETS:
            best[(target, executor)] = 0
            for rate in search:
                run = run_one(
                    Run(target, executor, 'default', rate, 0), warmup, duration, drain, env
                )
                runs.append(run)
                print(_row(run), flush=True)
                if not sustained(run):
                    break
                best[(target, executor)] = rate
    print('\nhighest sustained rate (Hz, of ' + ', '.join(map(str, search)) + '): '
          + ', '.join(f"{t}/{e} {r or '<' + str(search[0])}" for (t, e), r in best.items()))

    print('\n## node / relay at 1 kHz (same executor and topics)\n')
    print('node vs relay: both serialized (like for like, what the math adds); '
          'node-objects vs relay-objects: '
          'both message objects; node vs relay-objects: the node as deployed against '
          "rclpy's usual publishing.\n")
    print('| executor | topics | node / relay | drops | p99 (ms) | p99 ratio | CPU/input ratio |')
    print('|---|---|---|---|---|---|---|')
    at_1k = {(r.target, r.executor, r.topics): r.result for r in runs
             if r.requested_hz == 1000 and 'error' not in r.result}
    pairs = (('node', 'relay'), ('node-objects', 'relay-objects'), ('node', 'relay-objects'))
    for topics in topic_sets:
        for executor in executors:
            for node_target, relay_target in pairs:
                node, relay = (at_1k.get((node_target, executor, topics)),
                               at_1k.get((relay_target, executor, topics)))
                if node and relay:
                    print(f'| {executor} | {topics} | {node_target} / {relay_target} | '
                          f"{node['drops']} / {relay['drops']} | "
                          f"{node['p99_ms']:.2f} / {relay['p99_ms']:.2f} | "
                          f"{node['p99_ms'] / relay['p99_ms']:.2f} | "
                          f"{node['cpu_ms_per_output'] / relay['cpu_ms_per_output']:.2f} |")
    print('\nload average after: %.2f %.2f %.2f' % os.getloadavg())

    if args.profile_dir:
        args.profile_dir.mkdir(parents=True, exist_ok=True)
        import pstats

        for executor in ('single', 'events'):
            for target in TARGETS:
                path = str(args.profile_dir / f'{target}_{executor}_1khz.prof')
                run_one(Run(target, executor, 'default', 1000, 0), warmup, duration, drain, env,
                        profile=path)
                print(f'\n## cProfile of the {target} (executor {executor}, 1 kHz, default '
                      'topics): top by tottime\n')
                stats = pstats.Stats(path)
                stats.sort_stats('tottime').print_stats(18)
    if args.json:
        args.json.write_text(json.dumps([asdict(r) for r in runs], indent=2))
    return 0


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    ros_args: list[str] = []
    if '--' in argv:
        split = argv.index('--')
        argv, ros_args = argv[:split], argv[split + 1:]
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--role', choices=('orchestrate', 'serve', 'drive'), default='orchestrate')
    parser.add_argument('--quick', action='store_true', help='short windows, fewer configurations')
    parser.add_argument('--json', type=Path, help="write every run's figures here")
    parser.add_argument('--profile-dir', type=Path,
                        help='also profile node and relay with cProfile into DIR')
    parser.add_argument('--target', choices=TARGETS, default='node')
    parser.add_argument('--executor', choices=EXECUTORS, default='single')
    parser.add_argument('--only', nargs='+', metavar='TARGET/EXECUTOR/TOPICS',
                        help='run just these 1 kHz configurations, e.g. node/events-loud/default')
    parser.add_argument('--rate-hz', type=int, default=1000,
                        help='with --only: the rate of those runs')
    parser.add_argument('--window', type=float,
                        help='measurement window of each run (s); default 6, 2 with --quick')
    parser.add_argument('--repeat', type=int, default=1,
                        help='with --only: run the whole list this many times, interleaved')
    parser.add_argument('--profile', help='serve: write a cProfile of the spin to this file')
    parser.add_argument('--rate', type=float, default=1000.0)
    parser.add_argument('--warmup', type=float, default=2.0)
    parser.add_argument('--duration', type=float, default=5.0)
    parser.add_argument('--drain', type=float, default=1.0)
    parser.add_argument('--target-pid', type=int, default=0)
    parser.add_argument('--measure-topic', default='joint_efforts')
    parser.add_argument('--measure-type', default='sensor_msgs/msg/JointState')
    parser.add_argument('--efforts', action='store_true', help='drive: send efforts too')
    args = parser.parse_args(argv)
    if args.role == 'serve':
        return serve(args.target, args.executor, args.profile, ros_args)
    if args.role == 'drive':
        return drive(args)
    return orchestrate(args)


if __name__ == '__main__':
    sys.exit(main())
