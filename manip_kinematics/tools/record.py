"""
``record_outputs``: record the node's topics into a rosbag2 where there is no ``ros2 bag``.

For pip-installed ROS; then, optionally, the report and plots from the recording.

    record_outputs -o BAG_DIR [--duration 5] [--wait 10] [--description NAME_OR_PATH]
                   [--wrench-frame link] [--namespace /] [--report REPORT_DIR] [--no-input]
                   [--contact]

``--duration`` counts from the first message received (waited for ``--wait`` s at most), so
that the time discovery takes is not taken from the recording.

Topics: every topic of :func:`manip_kinematics.method.outputs.output_topics` plus the input
``joint_states`` (so ``process_bag`` can run on the same bag), resolved under ``--namespace``;
with ``--contact`` the momentum observer's as well (the ``contact`` rows of the output table:
``joint_external_torques``, ``gripper/contact``, ``contact/<joint>``; the node publishes them
with ``external_estimator momentum_observer``).
Each topic is subscribed *raw* (``raw=True``: the callback gets the CDR bytes DDS carried,
written to the bag untouched) once a publisher of it is discovered, with a QoS that matches every
publisher (reliable only if all publishers are, transient-local only if all are), as rosbag2
does; the publishers' offered QoS profiles go into the bag's metadata. Bag timestamps are the
receive times. The bag is an MCAP rosbag2 (version 9) written by ``rosbags`` with the ROS 2 Jazzy
typestore's message definitions; it is written next to BAG_DIR and renamed when complete.

On a full ROS install ``ros2 bag record`` does the same:
``ros2 bag record -s mcap /joint_states /gripper/twist ...`` (``docs/offline.md``).
"""

from __future__ import annotations

import argparse
from collections.abc import Sequence
from dataclasses import dataclass
import importlib
import os
from pathlib import Path
import sys
import time
from typing import Any

from manip_kinematics.method.outputs import WrenchFrame
from manip_kinematics.model.description import load_description
from manip_kinematics.tools.bag.common import absolute_topic
from manip_kinematics.tools.bag.writer import qos_profile, RawBagWriter
from manip_kinematics.tools.common import (
    FORCE_HELP,
    input_paths,
    OUTPUT_HELP,
    output_problem,
    run_tool,
    staged_directory,
    ToolError,
)
from manip_kinematics.wire import output_table as contract
from manip_kinematics.wire.output_table import contact_topics, output_topics

DEFAULT_DURATION_S = 5.0
#: Longest wait for the first message (s); the recording's clock starts at it.
FIRST_MESSAGE_WAIT_S = 10.0
#: Queue depth of the recording subscriptions (deep, so a burst is not dropped).
RECORD_DEPTH = 1000
#: Seconds between looks for publishers of topics not yet subscribed.
DISCOVERY_PERIOD_S = 0.1
SPIN_STEP_S = 0.01


@dataclass(frozen=True)
class RecordedTopic:
    name: str  # absolute
    type: str  # noqa: A003 - the ROS type name, e.g. geometry_msgs/msg/Twist


def recorded_topics(
    description: str, wrench_frame: WrenchFrame, namespace: str = '/', with_input: bool = True,
    contact: bool = False,
) -> list[RecordedTopic]:
    """
    Return the node's topics as absolute names under ``namespace``.

    The input comes first when ``with_input``; the momentum observer's topics last when
    ``contact``.
    """
    robot = load_description(description)
    topics = (
        [RecordedTopic(absolute_topic(contract.INPUT_TOPIC, namespace), contract.JOINT_STATE_TYPE)]
        if with_input
        else []
    )
    topics += [
        RecordedTopic(absolute_topic(t.name, namespace), t.type)
        for t in output_topics(robot, wrench_frame)
    ]
    if contact:
        topics += [RecordedTopic(absolute_topic(t.name, namespace), t.type)
                   for t in contact_topics(robot)]
    return topics


def message_class(type_name: str) -> type:
    """Return the rclpy message class of ``pkg/msg/Name``."""
    package, _, name = type_name.split('/')
    return getattr(importlib.import_module(f'{package}.msg'), name)  # type: ignore[no-any-return]


def _bag_qos(profile: Any) -> Any:
    """Return a publisher's rclpy QoSProfile as the rosbags Qos rosbag2 stores in the metadata."""
    from rclpy.qos import DurabilityPolicy, HistoryPolicy, LivelinessPolicy, ReliabilityPolicy

    history = {HistoryPolicy.KEEP_LAST: 'keep_last', HistoryPolicy.KEEP_ALL: 'keep_all',
               HistoryPolicy.SYSTEM_DEFAULT: 'system_default'}.get(profile.history, 'unknown')
    return qos_profile(
        history=history,
        reliable=profile.reliability == ReliabilityPolicy.RELIABLE,
        transient_local=profile.durability == DurabilityPolicy.TRANSIENT_LOCAL,
        depth=int(profile.depth),
        deadline_ns=profile.deadline.nanoseconds,
        lifespan_ns=profile.lifespan.nanoseconds,
        lease_ns=profile.liveliness_lease_duration.nanoseconds,
        liveliness_manual=profile.liveliness == LivelinessPolicy.MANUAL_BY_TOPIC,
    )


def make_recorder(
    bag: RawBagWriter,
    topics: Sequence[RecordedTopic],
    context: Any = None,
    node_name: str = 'record_outputs',
) -> Any:
    """
    Return an rclpy node that records ``topics`` raw into ``bag`` (already open).

    Its ``counts`` maps topic to messages written; ``missing()`` lists topics without a
    subscription yet.
    """
    from rclpy.node import Node
    from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy

    class OutputRecorder(Node):

        def __init__(self) -> None:
            super().__init__(node_name, context=context, start_parameter_services=False)
            self.bag = bag
            self.wanted = list(topics)
            self.counts: dict[str, int] = {t.name: 0 for t in topics}
            self.type_mismatch: dict[str, str] = {}
            self.first_message: float | None = None  # time.monotonic() of the first one
            self._recording: dict[str, Any] = {}
            self.create_timer(DISCOVERY_PERIOD_S, self.discover)
            self.discover()

        def missing(self) -> list[str]:
            return [t.name for t in self.wanted if t.name not in self._recording]

        def discover(self) -> None:
            for topic in self.wanted:
                if topic.name in self._recording:
                    continue
                publishers = self.get_publishers_info_by_topic(topic.name)
                if not publishers:
                    continue
                types = {p.topic_type for p in publishers}
                if types != {topic.type}:
                    self.type_mismatch[topic.name] = ', '.join(sorted(types))
                    continue
                profiles = [p.qos_profile for p in publishers]
                reliable = all(p.reliability == ReliabilityPolicy.RELIABLE for p in profiles)
                latched = all(p.durability == DurabilityPolicy.TRANSIENT_LOCAL for p in profiles)
                qos = QoSProfile(
                    depth=RECORD_DEPTH,
                    reliability=(
                        ReliabilityPolicy.RELIABLE if reliable else ReliabilityPolicy.BEST_EFFORT
                    ),
                    durability=(
                        DurabilityPolicy.TRANSIENT_LOCAL if latched else DurabilityPolicy.VOLATILE
                    ),
                )
                connection = self.bag.add_topic(
                    topic.name, topic.type, [_bag_qos(p) for p in profiles]
                )
                self._recording[topic.name] = self.create_subscription(
                    message_class(topic.type),
                    topic.name,
                    self._writer(topic.name, connection),
                    qos,
                    raw=True,
                )

        def _writer(self, name: str, connection: Any) -> Any:
            clock = self.get_clock()

            def write(raw: bytes) -> None:
                self.bag.write(connection, clock.now().nanoseconds, raw)
                self.counts[name] += 1
                if self.first_message is None:
                    self.first_message = time.monotonic()

            return write

    return OutputRecorder()


def record_outputs(
    out_dir: Path | str,
    *,
    duration: float = DEFAULT_DURATION_S,
    description: str = 'angular_3dof',
    wrench_frame: WrenchFrame = WrenchFrame.LINK,
    namespace: str = '/',
    with_input: bool = True,
    force: bool = False,
    args: Sequence[str] | None = None,
    wait: float = FIRST_MESSAGE_WAIT_S,
    contact: bool = False,
) -> dict[str, int]:
    """
    Record for ``duration`` s from the first message (until Ctrl-C when ``duration <= 0``).

    Returns messages per topic.

    The clock starts when the first message arrives, not before discovery: on a loaded machine
    finding the node's publishers can take longer than a short recording. The first message is
    waited for at most ``wait`` s. An interrupted recording (Ctrl-C, external shutdown) is
    closed and kept: it is complete up to that moment. Nothing recorded at all is an error (and
    no bag is left).
    """
    if not wait > 0:
        raise ToolError(f'--wait must be > 0 s, got {wait:g}')
    import rclpy
    from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor

    out_dir = Path(out_dir)
    topics = recorded_topics(description, wrench_frame, namespace, with_input, contact)
    restore = _stop_on_sigterm()
    context = rclpy.context.Context()
    rclpy.init(args=list(args) if args is not None else None, context=context)
    recorder = None
    executor = SingleThreadedExecutor(context=context)
    try:
        with staged_directory(out_dir, force, input_paths(description), 'record_outputs') as stage:
            with RawBagWriter(stage / out_dir.name) as bag:
                recorder = make_recorder(bag, topics, context)
                executor.add_node(recorder)
                length = (
                    'ever (Ctrl-C to stop)'
                    if duration <= 0
                    else f'{duration:g} s from the first message (waiting up to {wait:g} s for it)'
                )
                print(f'record_outputs: recording {len(topics)} topics for {length} -> {out_dir}',
                      file=sys.stderr)
                give_up = time.monotonic() + wait
                try:
                    while context.ok():
                        executor.spin_once(timeout_sec=SPIN_STEP_S)
                        if duration <= 0:
                            continue
                        first = recorder.first_message
                        if time.monotonic() >= (give_up if first is None else first + duration):
                            break
                except (KeyboardInterrupt, ExternalShutdownException):
                    print('record_outputs: stopped, closing the bag', file=sys.stderr)
                counts = dict(recorder.counts)
                for name, types in recorder.type_mismatch.items():
                    print(
                        f'record_outputs: warning: {name} carries {types}, not the expected '
                        'type; not recorded',
                        file=sys.stderr,
                    )
                silent = [name for name, count in counts.items() if count == 0]
                if silent:
                    print(
                        f"record_outputs: warning: no message on {', '.join(silent)}",
                        file=sys.stderr,
                    )
                if not any(counts.values()):
                    domain = os.environ.get('ROS_DOMAIN_ID', '0')
                    raise ToolError(
                        f'nothing recorded in {duration:g} s: no message within the {wait:g} s '
                        f'wait for the first one on {len(topics)} topics under namespace '
                        f'{namespace!r} (is the node running, with the same ROS_DOMAIN_ID = '
                        f'{domain}?)')
            _flatten(stage, out_dir.name)
    finally:
        if recorder is not None:
            executor.remove_node(recorder)
            recorder.destroy_node()
        executor.shutdown()
        context.try_shutdown()
        restore()
    return counts


def _stop_on_sigterm() -> Any:
    """
    Make SIGTERM stop a recording like Ctrl-C (a private Context installs no rclpy handler).

    Returns the function that restores the previous handler.
    """
    import signal
    import threading

    if threading.current_thread() is not threading.main_thread():
        return lambda: None

    def stop(signum: int, frame: object) -> None:
        raise KeyboardInterrupt

    previous = signal.signal(signal.SIGTERM, stop)
    return lambda: signal.signal(signal.SIGTERM, previous)


def _flatten(stage: Path, name: str) -> None:
    """Move the bag's files from ``stage/name`` up into ``stage`` (which becomes the bag)."""
    inner = stage / name
    for item in inner.iterdir():
        item.rename(stage / item.name)
    inner.rmdir()


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog='record_outputs',
        description="Record the kinematics node's topics (raw CDR) into an MCAP rosbag2 "
        'without the ros2 CLI.',
    )
    parser.add_argument(
        '-o', '--output', type=Path, required=True, help='bag directory to create; ' + OUTPUT_HELP
    )
    parser.add_argument('--duration', type=float, default=DEFAULT_DURATION_S,
                        help='seconds to record from the first message (<= 0: until Ctrl-C; '
                             f'default {DEFAULT_DURATION_S:g})')
    parser.add_argument('--wait', type=float, default=FIRST_MESSAGE_WAIT_S,
                        help='seconds to wait for the first message before giving up '
                             f'(default {FIRST_MESSAGE_WAIT_S:g})')
    parser.add_argument(
        '--description',
        default='angular_3dof',
        help="the node's description (topic names per joint; default angular_3dof)",
    )
    parser.add_argument('--wrench-frame', choices=[f.value for f in WrenchFrame], default='link',
                        help="the node's wrench_frame (frame ids of reactions/<joint>; "
                             'default link)')
    parser.add_argument('--namespace', default='/',
                        help='namespace the node runs in (default /)')
    parser.add_argument('--no-input', action='store_true', help='do not record joint_states')
    parser.add_argument('--contact', action='store_true',
                        help="also record the momentum observer's topics (joint_external_torques, "
                             'gripper/contact, contact/<joint>; docs/contact.md)')
    parser.add_argument(
        '--report',
        type=Path,
        default=None,
        help='then write report, CSV and plots into this directory (the same rules as -o)',
    )
    parser.add_argument('--force', action='store_true', help=FORCE_HELP + ' (for -o and --report)')
    return parser


def _main(argv: Sequence[str] | None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    split = argv.index('--ros-args') if '--ros-args' in argv else len(argv)
    args = build_parser().parse_args(argv[:split])  # ROS arguments (remapping, ...) go to rclpy
    ros_args = ['record_outputs'] + argv[split:]
    frame = WrenchFrame(args.wrench_frame)
    if args.report is not None:  # before recording: the report must not replace the recording
        problem = output_problem(args.report, args.force, [args.output])
        if problem:
            raise ToolError(f'--report: {problem}')
    counts = record_outputs(
        args.output, duration=args.duration, description=args.description, wrench_frame=frame,
        namespace=args.namespace, with_input=not args.no_input, force=args.force, args=ros_args,
        wait=args.wait, contact=args.contact,
    )
    print(f'record_outputs: {sum(counts.values())} messages -> {args.output}', file=sys.stderr)
    if args.report is not None:
        from manip_kinematics.tools.report.recorded import report_from_outputs_bag

        summary = report_from_outputs_bag(
            args.output, args.report, description=args.description, wrench_frame=frame,
            namespace=args.namespace, force=args.force,
        )
        print(
            f'record_outputs: report of {summary.samples} samples -> {args.report}',
            file=sys.stderr,
        )
    return 0


def main(argv: Sequence[str] | None = None) -> int:
    return run_tool('record_outputs', _main, argv)


if __name__ == '__main__':
    sys.exit(main())
