"""
Soak test: the kinematics node as its own process, fed at a fixed rate by another process.

Three processes on one DDS domain (``ROS_DOMAIN_ID`` from the environment, discovery limited to
this host with ``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST``):

- the node: ``python -m manip_kinematics.ros.node`` (or ``--node-command``), default parameters;
- a publisher (this script with ``--role publisher``): ``joint_states`` at ``--rate`` on an
  absolute schedule, stamps ``EPOCH_SEC + seq / rate`` so each output names its input ``seq``;
  positions and velocities of a smooth sinusoidal motion of every joint;
- this process: subscribes to the node's ``gripper/accel_stamped`` and samples the node's RSS
  (``VmRSS`` in ``/proc/<pid>/status``) and CPU time (``/proc/<pid>/stat``).

Reported: inputs sent, outputs received, **drops** (input seqs after the estimator's warm-up with
no output), duplicates, the node's **RSS growth** from the end of ``--settle`` to the end, and
its CPU use. Targets: 0 drops, growth < ``--rss-limit-mb`` (5 MB). Exit status 1 when a target
is missed, 2 when the run could not start.

Run: ``.venv/bin/python bench/soak.py --duration 20`` (default 600 s).
"""

from __future__ import annotations

import argparse
import json
import math
import os
from pathlib import Path
import random
import signal
import subprocess
import sys
import tempfile
import time

EPOCH_SEC = 1_700_000_000  # integer seconds: stamp = EPOCH_SEC + seq / rate, exact in nanoseconds
OUTPUT_TOPIC = 'gripper/accel_stamped'
INPUT_TOPIC = 'joint_states'
MATCH_TIMEOUT = 60.0  # s to wait for the node and the subscriptions to appear
DRAIN_TIMEOUT = 3.0  # s after the publisher ends with no new output before stopping
STOP_TIMEOUT = 10.0  # s for a process to exit after SIGINT
RSS_PERIOD = 1.0  # s between RSS samples
MOTION_FREQUENCY = 0.5  # Hz
MOTION_AMPLITUDE = 0.8  # rad (or m for prismatic joints, scaled by PRISMATIC_SCALE)
PRISMATIC_SCALE = 0.1
WARMUP_MARGIN = 0  # extra input samples allowed to be held back beyond the estimator window


def ros_environment() -> dict[str, str]:
    env = dict(os.environ)
    env.setdefault('ROS_DOMAIN_ID', str(random.randint(10, 99)))
    env['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
    env.setdefault('PYTHONUNBUFFERED', '1')
    return env


# -- publisher process ---------------------------------------------------------------------------


def run_publisher(args: argparse.Namespace) -> int:
    import rclpy
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from sensor_msgs.msg import JointState

    from manip_kinematics.model.description import JointType, load_description

    robot = load_description(args.description)
    names = [j.name for j in robot.joints]
    scales = [PRISMATIC_SCALE if j.type is JointType.PRISMATIC else 1.0 for j in robot.joints]
    context = rclpy.context.Context()
    # not our argv: "NAME:=VALUE" would read as a remap
    rclpy.init(args=sys.argv[:1], context=context)
    node = rclpy.create_node('soak_publisher', context=context)
    try:
        publisher = node.create_publisher(
            JointState, INPUT_TOPIC,
            QoSProfile(depth=args.depth, reliability=ReliabilityPolicy.RELIABLE),
        )
        deadline = time.monotonic() + MATCH_TIMEOUT
        while publisher.get_subscription_count() < 1:
            if time.monotonic() > deadline:
                print(json.dumps({'error': 'no subscriber on joint_states'}), flush=True)
                return 2
            time.sleep(0.05)
        time.sleep(0.5)  # let the match settle on both sides
        count = int(args.duration * args.rate)
        omega = 2.0 * math.pi * MOTION_FREQUENCY
        step_ns = round(1e9 / args.rate)
        message = JointState()
        message.name = names
        late = 0
        start = time.perf_counter()
        for seq in range(count):
            target = start + seq / args.rate
            wait = target - time.perf_counter()
            if wait > 0:
                time.sleep(wait)
            elif wait < -0.01:
                late += 1
            local = seq / args.rate
            phases = [omega * local + 0.7 * i for i in range(len(names))]
            message.header.stamp.sec = EPOCH_SEC + (seq * step_ns) // 1_000_000_000
            message.header.stamp.nanosec = (seq * step_ns) % 1_000_000_000
            message.position = [MOTION_AMPLITUDE * s * math.sin(p) for s, p in zip(scales, phases)]
            message.velocity = [
                MOTION_AMPLITUDE * s * omega * math.cos(p) for s, p in zip(scales, phases)
            ]
            publisher.publish(message)
        elapsed = time.perf_counter() - start
        print(json.dumps({'sent': count, 'elapsed': elapsed, 'late_over_10ms': late,
                          'step_ns': step_ns}), flush=True)
        time.sleep(1.0)  # keep the writer alive while reliable samples drain
        return 0
    finally:
        node.destroy_node()
        context.try_shutdown()


# -- node probes ---------------------------------------------------------------------------------


def rss_kib(pid: int) -> int | None:
    try:
        for line in Path(f'/proc/{pid}/status').read_text().splitlines():
            if line.startswith('VmRSS:'):
                return int(line.split()[1])
    except OSError:
        return None
    return None


def cpu_seconds(pid: int) -> float | None:
    try:
        fields = Path(f'/proc/{pid}/stat').read_text().rsplit(')', 1)[1].split()
    except OSError:
        return None
    ticks = os.sysconf('SC_CLK_TCK')
    return (int(fields[11]) + int(fields[12])) / ticks  # utime + stime


def stop(process: subprocess.Popen) -> None:
    if process.poll() is None:
        process.send_signal(signal.SIGINT)
        try:
            process.wait(STOP_TIMEOUT)
        except subprocess.TimeoutExpired:
            process.kill()
            process.wait()


# -- supervisor (this process) -------------------------------------------------------------------


def run_soak(args: argparse.Namespace) -> int:
    env = ros_environment()
    os.environ.update({k: env[k] for k in ('ROS_DOMAIN_ID', 'ROS_AUTOMATIC_DISCOVERY_RANGE')})
    import rclpy
    from diagnostic_msgs.msg import DiagnosticArray
    from geometry_msgs.msg import AccelStamped
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.qos import QoSProfile, ReliabilityPolicy

    from manip_kinematics.stream.joint_stream import StreamConfig

    warmup = StreamConfig().window - 1 + WARMUP_MARGIN
    step_ns = round(1e9 / args.rate)
    received: list[int] = []

    def on_output(message: AccelStamped) -> None:
        stamp_ns = (
            (message.header.stamp.sec - EPOCH_SEC) * 1_000_000_000 + message.header.stamp.nanosec
        )
        received.append(round(stamp_ns / step_ns))

    diagnostics: dict[str, str] = {}
    compute_means: list[float] = []  # ms, one per diagnostics period with outputs

    def on_diagnostics(message: DiagnosticArray) -> None:
        for status in message.status:
            if status.name.endswith(': joint_states'):
                diagnostics.update({kv.key: kv.value for kv in status.values})
                try:
                    mean = float(diagnostics.get('compute time mean (ms)', '0'))
                except ValueError:
                    mean = 0.0
                if mean > 0.0:
                    compute_means.append(mean)

    context = rclpy.context.Context()
    # not our argv: "NAME:=VALUE" would read as a remap
    rclpy.init(args=sys.argv[:1], context=context)
    receiver = rclpy.create_node('soak_receiver', context=context)
    receiver.create_subscription(DiagnosticArray, '/diagnostics', on_diagnostics, 10)
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(receiver)
    receiver.create_subscription(
        AccelStamped, OUTPUT_TOPIC, on_output,
        QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE),
    )
    node_cmd = (
        args.node_command.split() if args.node_command
        else [sys.executable, '-m', 'manip_kinematics.ros.node']
    )
    node_cmd += ['--ros-args', '-p', f'description:={args.description}']
    for parameter in args.node_parameter:
        node_cmd += ['-p', parameter]
    log = tempfile.TemporaryFile(mode='w+')  # a file, not a pipe: a full pipe would stall the node
    node = subprocess.Popen(node_cmd, env=env, stdout=log, stderr=subprocess.STDOUT, text=True)
    publisher: subprocess.Popen | None = None
    try:
        deadline = time.monotonic() + MATCH_TIMEOUT
        while receiver.count_publishers('/' + OUTPUT_TOPIC) < 1:
            executor.spin_once(timeout_sec=0.05)
            if node.poll() is not None or time.monotonic() > deadline:
                log.seek(0)
                print(f'the node did not start (exit status {node.poll()}):\n{log.read()[-4000:]}')
                return 2
        publisher = subprocess.Popen(
            [sys.executable, __file__, '--role', 'publisher', '--rate', str(args.rate),
             '--duration', str(args.duration),
             '--description', args.description, '--depth', str(args.depth)],
            env=env, stdout=subprocess.PIPE, text=True,
        )
        started = time.monotonic()
        start_cpu = cpu_seconds(node.pid)
        baseline_rss = None
        peak_rss = 0
        baseline_cpu = None
        baseline_time = None
        next_probe = started
        last_count, last_change = 0, time.monotonic()
        while True:
            executor.spin_once(timeout_sec=0.01)
            now = time.monotonic()
            if now >= next_probe:
                next_probe = now + RSS_PERIOD
                rss = rss_kib(node.pid)
                if rss is not None:
                    peak_rss = max(peak_rss, rss)
                    if baseline_rss is None and now - started >= args.settle:
                        baseline_rss, baseline_cpu, baseline_time = rss, cpu_seconds(node.pid), now
            if len(received) != last_count:
                last_count, last_change = len(received), now
            if publisher.poll() is not None and now - last_change > DRAIN_TIMEOUT:
                break
            if node.poll() is not None:
                print(f'the node exited during the run (status {node.returncode})')
                break
        final_rss = rss_kib(node.pid)
        final_cpu, final_time = cpu_seconds(node.pid), time.monotonic()
        report_line = publisher.stdout.read().strip().splitlines() if publisher.stdout else []
        sent_info = json.loads(report_line[-1]) if report_line else {}
    finally:
        if publisher is not None:
            stop(publisher)
        stop(node)
        log.seek(0)
        node_log = log.read()
        log.close()
        receiver.destroy_node()
        executor.shutdown()
        context.try_shutdown()

    sent = int(sent_info.get('sent', 0))
    expected = set(range(warmup, sent))
    got = set(received)
    drops = len(expected - got)
    duplicates = len(received) - len(got)
    growth_mb = (final_rss - baseline_rss) / 1024 if final_rss and baseline_rss else math.nan
    cpu_share = (
        (final_cpu - baseline_cpu) / (final_time - baseline_time)
        if final_cpu is not None and baseline_cpu is not None and baseline_time
        and final_time > baseline_time
        else math.nan
    )
    print(f"domain {env['ROS_DOMAIN_ID']}, rate {args.rate:g} Hz, duration {args.duration:g} s, "
          f'robot {args.description}')
    print(f"publisher: sent {sent} in {sent_info.get('elapsed', math.nan):.2f} s, "
          f"late by > 10 ms: {sent_info.get('late_over_10ms')}")
    print(f'outputs received {len(received)} (expected {len(expected)} after a warm-up of '
          f'{warmup}); drops {drops}; duplicates {duplicates}')
    node_received = int(diagnostics.get('messages received', -1))
    node_published = int(diagnostics.get('outputs published', -1))
    median_compute = sorted(compute_means)[len(compute_means) // 2] if compute_means else math.nan
    print(f'node diagnostics (last): received {node_received}, published {node_published}; '
          'callback time '
          f"(median of the periods' means) {median_compute:.3f} ms; lost before the node's "
          f'callback {sent - node_received}, between node and receiver '
          f'{node_published - len(received)}')
    print(f'node RSS: {baseline_rss} KiB after {args.settle:g} s settle, {final_rss} KiB at the '
          f'end, peak {peak_rss} KiB; '
          f'growth {growth_mb:.2f} MB (limit {args.rss_limit_mb:g} MB)')
    per_message = (
        (final_cpu - start_cpu) / max(node_received, 1) * 1e3
        if final_cpu and start_cpu is not None else math.nan
    )
    print(f'node CPU: {100 * cpu_share:.0f} % of one core after the settle; '
          f'~{per_message:.2f} ms CPU per message '
          f'the node received (whole run, all threads)')
    warnings = [line for line in node_log.splitlines() if 'WARN' in line or 'ERROR' in line]
    print(f'node log: {len(warnings)} warning/error lines'
          + (f'; first: {warnings[0]}' if warnings else ''))
    passed = drops == 0 and sent > 0 and growth_mb < args.rss_limit_mb
    print('PASS' if passed else 'FAIL')
    return 0 if passed else 1


def main() -> int:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument(
        '--role', choices=('soak', 'publisher'), default='soak', help=argparse.SUPPRESS
    )
    parser.add_argument('--duration', type=float, default=600.0, help='s of publishing')
    parser.add_argument('--rate', type=float, default=1000.0, help='Hz')
    parser.add_argument('--description', default='angular_3dof',
                        help='bundled description or YAML path')
    parser.add_argument('--settle', type=float, default=None,
                        help='s before the RSS baseline (default: 10 %% of the duration, >= 2 s)')
    parser.add_argument('--rss-limit-mb', type=float, default=5.0)
    parser.add_argument('--depth', type=int, default=100, help='publisher queue depth (reliable)')
    parser.add_argument('--node-parameter', action='append', default=[], metavar='NAME:=VALUE',
                        help='extra node parameter, repeatable (e.g. executor:=events)')
    parser.add_argument('--node-command', default='',
                        help='command that starts the node (default: python -m '
                             'manip_kinematics.ros.node)')
    args = parser.parse_args()
    if args.settle is None:
        args.settle = max(2.0, 0.1 * args.duration)
    if args.role == 'publisher':
        return run_publisher(args)
    return run_soak(args)


if __name__ == '__main__':
    sys.exit(main())
