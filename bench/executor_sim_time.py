"""
A 1 s ROS-time timer under ``use_sim_time`` on each executor: when it fires.

    .venv/bin/python bench/executor_sim_time.py [--seconds 3]

One process: a node with ``use_sim_time`` and a 1 s timer, and a /clock publisher advancing the
simulated time by 0.1 s per step (one step every ~5 ms of wall time), both spun by the executor
under test with ``spin_once``. A correct executor fires once per simulated second, at whole
seconds after the start; the script prints the fire count against the simulated seconds and the
spread of the intervals between fires. Here (rclpy Jazzy wheels, 2026-12-14) the
SingleThreadedExecutor fired 55 times in 54.4 simulated seconds, 1.0 s apart after the first;
the EventsExecutor 63 times in 57.3 s, 0.2 to 15.6 s apart. That is why the node warns when
``executor:=events`` meets ``use_sim_time``.
"""

from __future__ import annotations

import argparse
import os
import random
import sys
import time

STEP_S = 0.1  # simulated time per /clock message
PERIOD_S = 1.0  # the timer's period


def fire_times(executor_name: str, seconds: float) -> tuple[list[float], float]:
    """Return the simulated times (s) at which the timer fired, and the simulated time covered."""
    import rclpy
    from builtin_interfaces.msg import Time
    from rclpy.parameter import Parameter
    from rosgraph_msgs.msg import Clock

    from manip_kinematics.ros.runner import make_executor

    context = rclpy.Context()
    rclpy.init(args=sys.argv[:1], context=context)
    timed = rclpy.create_node(
        'timed', context=context, parameter_overrides=[Parameter('use_sim_time', value=True)]
    )
    clock_node = rclpy.create_node('clock_publisher', context=context)
    fired: list[float] = []
    timed.create_timer(PERIOD_S, lambda: fired.append(timed.get_clock().now().nanoseconds * 1e-9))
    publisher = clock_node.create_publisher(Clock, '/clock', 10)
    executor = make_executor(executor_name, context=context)
    executor.add_node(timed)
    executor.add_node(clock_node)
    start = simulated = 100.0
    try:
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            simulated += STEP_S
            whole, fraction = divmod(round(simulated * 1e9), 1_000_000_000)
            publisher.publish(Clock(clock=Time(sec=whole, nanosec=fraction)))
            executor.spin_once(timeout_sec=0.01)
            time.sleep(0.005)
    finally:
        executor.shutdown()
        timed.destroy_node()
        clock_node.destroy_node()
        rclpy.try_shutdown(context=context)
    return fired, simulated - start


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument(
        '--seconds', type=float, default=3.0, help='wall-clock seconds per executor'
    )
    args = parser.parse_args(argv)
    os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    os.environ.setdefault('ROS_DOMAIN_ID', str(random.randint(1, 100)))
    print('| executor | simulated s | fires | interval min / max (simulated s) |\n'
          '|---|---|---|---|')
    for name in ('single', 'events'):
        fired, covered = fire_times(name, args.seconds)
        gaps = [b - a for a, b in zip(fired, fired[1:])] or [float('nan')]
        print(f'| {name} | {covered:.1f} | {len(fired)} | {min(gaps):.2f} / {max(gaps):.2f} |')
    return 0


if __name__ == '__main__':
    sys.exit(main())
