"""
The kinematics node on real JointState streams, in-process over real DDS.

A seeded fuzz of valid and malformed messages, merging of several drivers, stamps that jump back
and forth, a replayed clock (use_sim_time), and realistic rates with jitter. Stamps are wall-clock
epoch times (or a recorded epoch time base under sim time), as real drivers send them.
"""

from __future__ import annotations

from collections import Counter
from collections.abc import Iterator, Sequence
import dataclasses
from dataclasses import dataclass
import math
from typing import Any

from conftest import (
    Collector,
    ConstantAcceleration,
    joint_state,
    message_values,
    output_collector,
    stamp_ns,
    WAIT_TIMEOUT_S,
    wall_clock_ns,
)
from manip_kinematics.ros.node import KinematicsNode
from manip_kinematics.ros.runner import make_executor
from manip_kinematics.stream.joint_stream import StreamConfig
from manip_kinematics.stream.rules import REJECTION_REASONS
from manip_kinematics.wire import output_table as contract
from manip_kinematics.wire.cdr import MAX_END_PADDING
import numpy as np
import pytest
from rclpy.parameter import Parameter
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from support.compute_paths import COMPUTE_PATHS
from support.stream_drivers import (
    assert_exact,
    connect,
    DEFAULTS,
    Diagnostics,
    driver,
    EXACT_TOLERANCE,
    jittered_stamps,
    motion_from,
    NS_PER_S,
    output_errors,
    output_stamps,
    outputs_complete,
    Published,
    published_value,
    reliable,
    send,
    Truth,
    WINDOW,
)

pytestmark = pytest.mark.ros

#: Smooth (sinusoidal) motion: every published value within this fraction of its topic's
#: amplitude along the true motion (the issue's accuracy target: 1 % of the amplitude).
SMOOTH_FRACTION = 0.01
#: Fuzz: message count, seed, and the run-time budget it is expected to stay well within.
FUZZ_MESSAGES = 10_000
FUZZ_SEED = 20261213
#: Resolution of an age printed in diagnostics' "waiting" text (3 significant digits of ~0.1 s).
PRINTED_AGE_RESOLUTION_S = 1e-3
#: (q0, qd0, qdd) of the constant-acceleration motion used on angular_3dof (rad, rad/s, rad/s^2).
ARM_MOTION = ([0.3, 0.4, -0.6], [0.5, -0.3, 0.8], [1.5, 2.0, -1.0])


# --- helpers -------------------------------------------------------------------------------------


def send_each(ros, node, publisher, message: JointState) -> bool:
    """Publish one message, wait until the node took it; True when it produced a sample."""
    before = node.stream_stats()
    publisher.publish(message)
    assert ros.wait_for(
        lambda: node.stream_stats().received > before.received
    ), 'node got no message'
    return node.stream_stats().processed > before.processed


def numbers_of(message: Any) -> list[float]:
    """Every float an output message carries."""
    if isinstance(message, JointState):
        return [*message.position, *message.velocity, *message.effort]
    linear, angular = message_values(message)
    return [*linear, *angular]


def since(collector: Collector, start: int) -> Published:
    return Published(
        {name: list(messages[start:]) for name, messages in collector.messages.items()}
    )


def motion_messages(
    motion: ConstantAcceleration,
    names: Sequence[str],
    stamps: Sequence[int],
    truth: Truth,
    with_velocity: bool = True,
) -> list[JointState]:
    """
    Return JointStates of ``motion`` at ``stamps`` (motion time 0 = ``motion.start_ns``).

    The true state of each stamp goes into ``truth``.
    """
    messages = []
    for s in stamps:
        q, qd, qdd = motion.at(s)
        truth.add(s, q, qd, qdd)
        messages.append(joint_state(list(names), s, q, qd if with_velocity else None))
    return messages


@dataclass
class Rig:
    """A node, a collector on its outputs, its JointState drivers and (optionally) diagnostics."""

    node: Any
    collector: Collector
    drivers: list[Any]
    diagnostics: Diagnostics | None

    @property
    def robot(self) -> Any:
        """Return the node's robot."""
        return self.node.robot


def rig(ros, *drivers: str, description: str = 'angular_3dof', diagnostics: bool = False,
        **parameters: Any) -> Rig:
    """
    Start a node, a collector and one driver per name (default one), all matched.

    With ``compute_path`` among the parameters, the node must run that path.
    """
    node = ros.kinematics_node(description=description, **parameters)
    assert node.compute_path == parameters.get('compute_path', node.compute_path)
    collector = output_collector(ros, node.robot)
    watched = Diagnostics(ros, node) if diagnostics else None
    publishers = [driver(ros, name) for name in drivers or ('driver',)]
    connect(ros, publishers, collector)
    return Rig(node, collector, publishers, watched)


# --- 1. fuzz -------------------------------------------------------------------------------------

@dataclass
class FuzzMessage:
    message: JointState | bytes
    reason: str | None  # expected rejection reason; None = accepted
    zero_stamp: bool


def expected_reason(stamp_nanoseconds: int, names: Sequence[str], position: Sequence[float],
                    velocity: Sequence[float], effort: Sequence[float], configured: set[str],
                    limits: StreamConfig) -> str | None:
    """
    Return the rejection reason by the documented rules and precedence.

    The rules are docs/estimation.md's (Rejection rules): negative_stamp, empty,
    length_mismatch, duplicate_name, non_finite, absurd_magnitude, missing_joints. Only
    configured joints' values are checked; other names are ignored with their values. A NaN
    velocity or effort is an absent interface (joint_state_broadcaster), not a fault; +-inf is.
    """
    if stamp_nanoseconds < 0:
        return 'negative_stamp'
    count = len(names)
    if count == 0:
        return 'empty'
    if len(position) != count or len(velocity) not in (0, count) or len(effort) not in (0, count):
        return 'length_mismatch'
    if len(set(names)) != count:
        return 'duplicate_name'
    rows = [k for k, name in enumerate(names) if name in configured]
    fields = [(position, limits.max_abs_position, False),  # (values, limit, NaN means absent)
              (velocity, limits.max_abs_velocity, True), (effort, limits.max_abs_effort, True)]
    checked = [(values[k], limit, absent)
               for values, limit, absent in fields if len(values) for k in rows]
    if any(not math.isfinite(v) and not (absent and math.isnan(v)) for v, _, absent in checked):
        return 'non_finite'
    if any(abs(v) > limit for v, limit, _ in checked):
        return 'absurd_magnitude'
    if not rows:
        return 'missing_joints'
    return None


class Fuzzer:
    """
    Seeded random JointStates, valid and malformed, each with its expected rejection reason.

    Valid messages follow a smooth motion at about 1 kHz with realistic stamp events: zero,
    duplicate, backwards (small and large), gaps, 1-ns steps, a foreign clock; partial messages,
    extra (unconfigured) names carrying anything, shuffled order, legal-but-huge values, changes of
    velocity source, the broadcaster's NaN for absent velocities and efforts. Malformed ones carry
    one or several faults (so the precedence is exercised); some stamps are before 1970 and some
    messages are bytes that are no JointState (a serialized one, truncated).
    """

    UNKNOWN = ('finger_left', 'finger_right', 'gripper_joint', '')
    SPECIAL = (math.nan, math.inf, -math.inf)

    def __init__(self, names: Sequence[str], seed: int, config: StreamConfig = DEFAULTS) -> None:
        self.rng = np.random.default_rng(seed)
        self.names = list(names)
        self.configured = set(names)
        self.config = config
        self.stamp = wall_clock_ns() - 60 * NS_PER_S
        self.with_velocity = True
        self.injected: Counter[tuple[str, str]] = (
            Counter()
        )  # (fault, field) of each fault injected

    # values
    def smooth(self, count: int) -> list[float]:
        t = self.stamp * 1e-9
        return [math.sin(0.7 * t + k) for k in range(count)]

    def anything(self) -> float:
        rng = self.rng
        choice = rng.integers(5)
        if choice == 0:
            return float(self.SPECIAL[rng.integers(3)])
        if choice == 1:
            return float(rng.choice([1e300, -1e300, 5e-324, 1e20]))
        return float(rng.normal(scale=3.0))

    def absurd(self, limit: float) -> float:
        rng = self.rng
        value = float(rng.choice([limit * (1 + 1e-9), limit * 10.0, 1e300, np.finfo(float).max]))
        return value if rng.random() < 0.5 else -value

    def legal_huge(self, limit: float) -> float:
        return float(self.rng.choice([limit, -limit, 0.999 * limit]))

    # stamps
    def next_stamp(self) -> tuple[int, bool]:
        """Return the next stamp (ns) and whether it is the zero stamp."""
        rng = self.rng
        event = rng.random()
        if event < 0.03:
            return 0, True
        if event < 0.035:
            return -int(rng.integers(1, 10 * NS_PER_S)), False  # before 1970
        if event < 0.07:
            return self.stamp, False  # duplicate
        if event < 0.08:
            self.stamp -= (
                int(rng.integers(1, 50)) * 1_000_000
            )  # small step back (a driver's clock)
        elif event < 0.085:
            self.stamp -= int(rng.integers(1, 3600)) * NS_PER_S  # a bag loops
        elif event < 0.09:
            self.stamp += int(rng.uniform(0.3, 5.0) * NS_PER_S)  # gap > reset_gap
        elif event < 0.095:
            self.stamp += int(rng.integers(1, 3))  # 1-2 ns step
        elif event < 0.097:
            return (
                int(rng.integers(1, 100)) * NS_PER_S + int(rng.integers(NS_PER_S)),
                False,
            )  # sim-time clock
        else:
            self.stamp += int(round(1e6 * (1 + rng.uniform(-0.3, 0.3))))
        return self.stamp, False

    # messages
    def valid(self) -> tuple[list[str], list[float], list[float], list[float]]:
        rng = self.rng
        if rng.random() < 0.01:
            self.with_velocity = not self.with_velocity
        names = list(self.names)
        if rng.random() < 0.1:  # partial: a driver with a subset of the joints
            names = list(rng.choice(names, size=int(rng.integers(1, len(names))), replace=False))
        position = self.smooth(len(names))
        velocity = self.smooth(len(names)) if self.with_velocity ^ (rng.random() < 0.02) else []
        effort = [float(rng.normal(scale=10.0)) for _ in names] if rng.random() < 0.3 else []
        if velocity and rng.random() < 0.1:  # the broadcaster: some joints without velocity
            count = int(rng.integers(1, len(names) + 1))
            for k in rng.choice(len(names), size=count, replace=False):
                velocity[k] = math.nan
        if effort and rng.random() < 0.5:  # ... and no effort interface
            effort = [math.nan] * len(names)
        if rng.random() < 0.02:
            k = int(rng.integers(len(names)))
            position[k] = self.legal_huge(self.config.max_abs_position)
            if velocity:
                velocity[k] = self.legal_huge(self.config.max_abs_velocity)
            if effort:
                effort[k] = self.legal_huge(self.config.max_abs_effort)
        if rng.random() < 0.2:  # extra joints the node does not know, values arbitrary
            for extra in rng.choice(self.UNKNOWN, size=int(rng.integers(1, 3)), replace=False):
                names.append(str(extra))
                position.append(self.anything())
                if velocity:
                    velocity.append(self.anything())
                if effort:
                    effort.append(self.anything())
        order = rng.permutation(len(names))
        pick = lambda values: [values[k] for k in order] if values else []  # noqa: E731
        return [names[k] for k in order], pick(position), pick(velocity), pick(effort)

    def malformed(self) -> tuple[list[str], list[float], list[float], list[float]]:
        rng = self.rng
        names, position, velocity, effort = self.valid()
        faults = rng.choice(['empty', 'length', 'duplicate', 'non_finite', 'absurd', 'missing'],
                            size=int(rng.choice([1, 1, 1, 2, 3])), replace=False)
        for fault in faults:
            if fault == 'empty':
                names = []
                if rng.random() < 0.5:
                    position, velocity, effort = [], [], []
            elif fault == 'length':
                field = int(rng.integers(3))
                target = [position, velocity, effort][field]
                self.injected['length', ('position', 'velocity', 'effort')[field]] += 1
                if target is velocity or target is effort:
                    if not target:
                        target.extend(self.smooth(len(names)))
                delta = int(rng.choice([-2, -1, 1, 2]))
                if delta < 0:
                    del target[:min(-delta, len(target))]
                else:
                    target.extend(self.smooth(delta))
                if target is not position and not target:
                    target.append(0.5)  # a non-empty wrong length
            elif fault == 'duplicate' and names:
                k = int(rng.integers(len(names)))
                names.append(names[k])
                for values in (position, velocity, effort):
                    if values:
                        values.append(0.25)
            elif fault in ('non_finite', 'absurd'):
                rows = [k for k, n in enumerate(names) if n in self.configured]
                fields = [('position', position, self.config.max_abs_position)]
                fields += [
                    (key, v, lim)
                    for key, v, lim in (
                        ('velocity', velocity, self.config.max_abs_velocity),
                        ('effort', effort, self.config.max_abs_effort),
                    )
                    if v
                ]
                key, values, limit = fields[int(rng.integers(len(fields)))]
                k = (
                    int(rng.choice(rows))
                    if rows and rng.random() < 0.9
                    else int(rng.integers(max(len(values), 1)))
                )
                special = self.SPECIAL if key == 'position' else self.SPECIAL[1:]  # NaN: absent
                if k < len(values):
                    if fault == 'non_finite':
                        values[k] = float(special[rng.integers(len(special))])
                    else:
                        values[k] = self.absurd(limit)
                    if k in rows:
                        self.injected[str(fault), key] += 1
            elif fault == 'missing':
                keep = [k for k, n in enumerate(names) if n not in self.configured]
                extras = [
                    str(x)
                    for x in rng.choice(self.UNKNOWN, size=int(rng.integers(1, 3)), replace=False)
                ]
                names = [names[k] for k in keep] + [x for x in extras if x not in names]
                count = len(names)
                position = [self.anything() for _ in range(count)]
                velocity = [self.anything() for _ in range(count)] if velocity else []
                effort = [self.anything() for _ in range(count)] if effort else []
        return names, position, velocity, effort

    def messages(self, count: int) -> Iterator[FuzzMessage]:
        from rclpy.serialization import serialize_message

        for _ in range(count):
            stamp, zero = self.next_stamp()
            fields = self.malformed() if self.rng.random() < 0.35 else self.valid()
            reason = expected_reason(stamp, *fields, self.configured, self.config)
            message = joint_state(fields[0], stamp, fields[1], fields[2] or None,
                                  fields[3] or None)
            if self.rng.random() < 0.01:  # cut before the end padding: real data is missing
                raw = bytes(serialize_message(message))
                cut = int(self.rng.integers(4, max(len(raw) - MAX_END_PADDING, 5)))
                yield FuzzMessage(raw[:cut], 'undecodable', False)
                continue
            yield FuzzMessage(message, reason, zero and reason is None)


def test_fuzzed_stream_never_crashes_never_publishes_non_finite_and_counts_each_rejection(ros):
    wired = rig(ros, diagnostics=True, diagnostics_period=0.2)
    node, robot, collector, diagnostics, (pub,) = (
        wired.node, wired.robot, wired.collector, wired.diagnostics, wired.drivers)
    names = list(robot.joint_names)

    fuzzer = Fuzzer(names, FUZZ_SEED)
    fuzz = list(fuzzer.messages(FUZZ_MESSAGES))
    expected = dict.fromkeys(REJECTION_REASONS, 0)
    for item in fuzz:
        if item.reason is not None:
            expected[item.reason] += 1
    assert all(
        expected[r] > 0 for r in REJECTION_REASONS
    ), expected  # the generator covers every rule
    for fault in ('length', 'non_finite', 'absurd'):
        for field in ('position', 'velocity', 'effort'):
            assert fuzzer.injected[fault, field] > 0, (fault, field)  # ... in every field
    accepted = FUZZ_MESSAGES - sum(expected.values())
    assert accepted > FUZZ_MESSAGES // 2

    send(ros, node, pub, [item.message for item in fuzz], collector)

    stats = node.stream_stats()
    assert stats.received == FUZZ_MESSAGES
    assert stats.rejected == expected
    assert stats.zero_stamps == sum(item.zero_stamp for item in fuzz)
    assert node.faults == {'internal_error': 0, 'non_finite_output': 0}
    assert stats.processed > 0 and all(
        len(v) == stats.processed for v in collector.messages.values()
    )
    for name, messages in collector.messages.items():
        bad = [
            k for k, m in enumerate(messages) if not all(math.isfinite(x) for x in numbers_of(m))
        ]
        assert not bad, f'{name}: non-finite values in {len(bad)} messages, first #{bad[0]}'

    # Still alive and right: a clean constant-acceleration stream afterwards matches Pinocchio.
    fuzzed_outputs = stats.processed
    truth = Truth(robot)
    start = max(wall_clock_ns(), fuzzer.stamp) + NS_PER_S  # after a gap > reset_gap: a fresh start
    motion = motion_from(start, *ARM_MOTION)
    clean = motion_messages(
        motion, names, [start + k * 1_000_000 for k in range(WINDOW + 5)], truth
    )
    processed_before = node.stream_stats().processed
    send(ros, node, pub, clean, collector)
    assert node.stream_stats().processed - processed_before == len(clean) - (
        WINDOW - 1
    )  # held back after the reset
    assert_exact(since(collector, fuzzed_outputs), truth)

    total = FUZZ_MESSAGES + len(clean)
    status = diagnostics.wait(ros, lambda s: s.get('messages received') == str(total))
    for reason in REJECTION_REASONS:
        assert status[f'rejected: {reason}'] == str(expected[reason]), reason
    assert status['fault: internal_error'] == '0' and status['fault: non_finite_output'] == '0'


# --- 2. merging ----------------------------------------------------------------------------------

@pytest.mark.parametrize('compute_path', COMPUTE_PATHS)
def test_two_drivers_merge_by_name_publish_only_when_all_fresh_and_a_stale_one_stops_outputs(
    ros, compute_path
):
    wired = rig(ros, 'arm_driver', 'gripper_driver', diagnostics=True, diagnostics_period=0.1,
                compute_path=compute_path)
    node, robot, collector, diagnostics, (arm, gripper) = (
        wired.node, wired.robot, wired.collector, wired.diagnostics, wired.drivers)
    arm_names, gripper_names = ['phi', 'theta1'], ['theta2']
    index = {name: i for i, name in enumerate(robot.joint_names)}
    truth = Truth(robot)
    start = wall_clock_ns() - 10 * NS_PER_S
    motion = motion_from(start, *ARM_MOTION)
    period = 1_000_000  # 1 kHz, both drivers stamp from the same hardware clock tick

    def part(names, s):
        q, qd, _ = motion.at(s)
        cols = [index[n] for n in names]
        extra = ['finger_left'] if names is gripper_names else []  # a joint the node does not know
        return joint_state(
            names + extra,
            s,
            list(q[cols]) + [0.01] * len(extra),
            list(qd[cols]) + [0.0] * len(extra),
        )

    newest = np.full(len(index), np.nan)
    expected_positions: list[np.ndarray] = []  # merged q of each published sample, in order
    complete: list[bool] = (
        []
    )  # whether that sample followed the gripper's part (both at one stamp)

    def push(publisher, names, s):
        message = part(names, s)
        for name, value in zip(message.name, message.position):
            if name in index:
                newest[index[name]] = value
        if send_each(ros, node, publisher, message):
            expected_positions.append(newest.copy())
            complete.append(names is gripper_names)

    # The arm alone: nothing is published, and diagnostics name the missing joint.
    tick = 0
    for _ in range(WINDOW + 5):
        push(arm, arm_names, start + tick * period)
        tick += 1
    assert node.stream_stats().processed == 0
    status = diagnostics.wait(ros, lambda s: s.get('messages received') == str(WINDOW + 5))
    assert status['waiting'] == 'missing joints: theta2' and 'theta2' in status['message']
    # Nothing so far; an output of this phase arriving late would break the exact count of
    # outputs below, once both drivers publish (the positive control), so no quiet wait here.
    assert collector.count() == 0

    # Both: outputs once all joints are there and the estimator is warm.
    both = 2 * WINDOW
    for _ in range(both):
        s = start + tick * period
        truth.add(s, *motion.at(s))
        push(arm, arm_names, s)
        push(gripper, gripper_names, s)
        tick += 1
    last_gripper = start + (tick - 1) * period
    # The first complete stamp is the estimator's first sample; window - 1 samples are held back,
    # then both parts of every stamp publish.
    assert node.stream_stats().processed == 2 * (both - (WINDOW - 1))

    # The gripper stops: the arm goes on (half a tick out of phase, so no age is exactly max_age);
    # outputs go on while the gripper's value is within max_age, then stop.
    max_age_ns = int(DEFAULTS.max_age * NS_PER_S)
    stale_ticks = 150
    arm_stamps = [last_gripper + period // 2 + k * period for k in range(stale_ticks)]
    for s in arm_stamps:
        push(arm, arm_names, s)
    # A few more once a diagnostics report has covered the fresh ones, so that the period of the
    # last message holds stale ones only.
    reports = len(diagnostics.statuses)
    assert ros.wait_for(lambda: len(diagnostics.statuses) > reports), 'no diagnostics'
    more = [arm_stamps[-1] + (k + 1) * period for k in range(5)]
    for s in more:
        push(arm, arm_names, s)
    arm_stamps += more
    stale_ticks += len(more)
    assert ros.wait_for(outputs_complete(node, collector))
    stamps = output_stamps(collector)
    assert len(stamps) == len(expected_positions)
    fresh = [s for s in arm_stamps if s - last_gripper <= max_age_ns]
    assert len(fresh) == max_age_ns // period
    assert len(stamps) == 2 * (both - (WINDOW - 1)) + len(fresh)
    assert stamps[-len(fresh):] == fresh  # then nothing

    # Newest value per joint in every published sample; exact where both parts share the stamp.
    published = [np.asarray(m.position) for m in collector.messages[contract.EFFORTS_TOPIC]]
    for k, (got, want) in enumerate(zip(published, expected_positions)):
        np.testing.assert_array_equal(got, want, err_msg=f'sample {k}')
    assert sum(complete) == both - (WINDOW - 1)
    for name, messages in collector.messages.items():
        for k, s in enumerate(stamps):
            if complete[k]:
                error = np.max(np.abs(published_value(messages[k]) - truth.expected(s)[name]))
                assert error <= EXACT_TOLERANCE, f'{name} at sample {k}: {error}'

    status = diagnostics.wait(
        ros, lambda s: s.get('messages received') == str(WINDOW + 5 + 2 * both + stale_ticks)
    )
    assert status['waiting'].startswith('stale joints: theta2 (')
    assert 'phi' not in status['waiting'] and 'theta1' not in status['waiting']
    age = float(status['waiting'].split('(')[1].split(' s)')[0])
    assert age == pytest.approx(
        (arm_stamps[-1] - last_gripper) * 1e-9, abs=PRINTED_AGE_RESOLUTION_S
    )
    assert status['level'] == b'\x01'  # WARN
    assert node.stream_stats().resets['stale_joints'] == 1


@pytest.mark.parametrize('compute_path', COMPUTE_PATHS)
def test_drivers_at_different_rates_keep_the_newest_value_of_each_joint(ros, compute_path):
    """
    An arm at 1 kHz and a gripper at 100 Hz on its own clock phase.

    Every sample holds each joint's newest value, and every message publishes once the estimator is
    warm.
    """
    wired = rig(ros, 'arm_driver', 'gripper_driver', compute_path=compute_path)
    node, robot, collector = wired.node, wired.robot, wired.collector
    arm, gripper = wired.drivers
    index = {name: i for i, name in enumerate(robot.joint_names)}
    rng = np.random.default_rng(11)
    start = wall_clock_ns() - 10 * NS_PER_S
    motion = motion_from(start, *ARM_MOTION)
    arm_stamps = jittered_stamps(rng, start, 1000.0, 200, jitter=0.1)
    gripper_stamps = [s + 450_000 for s in jittered_stamps(rng, start, 100.0, 20, jitter=0.05)]
    events = sorted([(s, 'arm') for s in arm_stamps] + [(s, 'gripper') for s in gripper_stamps])
    newest = np.full(len(index), np.nan)
    expected_positions = []
    for s, who in events:
        names = ['phi', 'theta1'] if who == 'arm' else ['theta2']
        q, qd, _ = motion.at(s)
        cols = [index[n] for n in names]
        newest[cols] = q[cols]
        if send_each(
            ros, node, arm if who == 'arm' else gripper, joint_state(names, s, q[cols], qd[cols])
        ):
            expected_positions.append(newest.copy())
    first_gripper = next(k for k, (_, who) in enumerate(events) if who == 'gripper')
    assert len(expected_positions) == len(events) - first_gripper - (WINDOW - 1)
    assert node.stream_stats().late_merges == 0 and sum(node.stream_stats().resets.values()) == 0
    assert ros.wait_for(outputs_complete(node, collector))
    published = [np.asarray(m.position) for m in collector.messages[contract.EFFORTS_TOPIC]]
    assert len(published) == len(expected_positions)
    for k, (got, want) in enumerate(zip(published, expected_positions)):
        np.testing.assert_array_equal(got, want, err_msg=f'sample {k}')
    for name, messages in collector.messages.items():
        assert all(all(math.isfinite(x) for x in numbers_of(m)) for m in messages), name


# --- 3. time jumps -------------------------------------------------------------------------------


@pytest.mark.parametrize('compute_path', COMPUTE_PATHS)
@pytest.mark.parametrize(
    'with_velocity', [True, False], ids=['measured_velocity', 'positions_only']
)
def test_stamps_jumping_back_and_forth_reset_the_estimator_without_a_spike(
    ros, with_velocity, compute_path
):
    """
    Check that time jumps reset the estimator without a spike.

    Segments of different constant-acceleration motions at 1 kHz, joined by a bag loop (back to
    the first stamp), a simulator reset (back 2.5 s, new motion), a short forward jump (below
    reset_gap: no reset), a gap above reset_gap (new motion) and a 5.5 ms step back. Every
    published value equals Pinocchio on the true motion of its segment: no spike, no mixed
    windows.
    """
    wired = rig(ros, compute_path=compute_path)
    node, robot, collector, (pub,) = wired.node, wired.robot, wired.collector, wired.drivers
    names = list(robot.joint_names)
    truth = Truth(robot)
    ms = 1_000_000
    t0 = wall_clock_ns() - 60 * NS_PER_S
    count = WINDOW + 10
    first = motion_from(t0, *ARM_MOTION)
    reset_motion = motion_from(t0 - 2500 * ms, [0.0, 0.1, 0.2], [0.0, 0.0, 0.0], [3.0, -2.0, 1.0])
    gap_motion = motion_from(0, [-0.4, 0.9, 0.1], [1.0, 0.5, -0.5], [-2.0, 1.0, 4.0])
    back_motion = motion_from(0, [0.6, -0.2, 0.7], [-0.5, 0.2, 0.1], [0.5, 3.0, -2.5])

    def run(motion, start_ns):
        return [start_ns + k * ms for k in range(count)]

    segments = []  # (motion, stamps, reset expected before it)
    segments.append((first, run(first, t0), None))
    segments.append((first, run(first, t0), 'stamp_backwards'))  # the bag loops
    sim = run(reset_motion, t0 - 2500 * ms)
    segments.append((reset_motion, sim, 'stamp_backwards'))  # a simulator reset
    jump = [
        sim[-1] + 200 * ms + k * ms for k in range(count)
    ]  # forward 0.2 s < reset_gap, same motion
    segments.append((reset_motion, jump, None))
    gap_start = jump[-1] + 400 * ms  # > reset_gap
    gap_motion.start_ns = gap_start
    segments.append((gap_motion, run(gap_motion, gap_start), 'gap'))
    back_start = (
        gap_start + (count - 1) * ms - 5 * ms - ms // 2
    )  # the driver's clock steps back 5.5 ms
    back_motion.start_ns = back_start
    segments.append((back_motion, run(back_motion, back_start), 'stamp_backwards'))

    expected_outputs = 0
    for motion, stamps, reset in segments:
        processed = node.stream_stats().processed
        send(
            ros, node, pub, motion_messages(motion, names, stamps, truth, with_velocity), collector
        )
        held_back = WINDOW - 1 if (reset is not None or motion is first and processed == 0) else 0
        got = node.stream_stats().processed - processed
        assert got == count - held_back, f'segment after {reset}: {got} samples'
        expected_outputs += got
    resets = node.stream_stats().resets
    assert resets['stamp_backwards'] == 3 and resets['gap'] == 1
    assert sum(resets.values()) == 4
    assert len(output_stamps(collector)) == expected_outputs
    # The bag loop republishes the same stamps: the truth there is the same motion, so every
    # output is checked against the motion it was computed from.
    assert_exact(collector, truth)


@pytest.mark.parametrize('compute_path', COMPUTE_PATHS)
def test_a_backwards_stamp_of_one_driver_does_not_publish_the_other_drivers_old_joints(
    ros, compute_path
):
    """
    An arm driver and a gripper driver on one timeline, then the arm's clock jumps back 2 s.

    The gripper's values are from the old timeline: nothing is published until the gripper
    speaks on the new one, then every sample holds the new values only (Pinocchio on the new
    motion).
    """
    wired = rig(ros, 'arm_driver', 'gripper_driver', compute_path=compute_path)
    node, robot, collector, (arm, gripper) = (
        wired.node, wired.robot, wired.collector, wired.drivers)
    assert node.compute_path == compute_path
    arm_names, gripper_names = ['phi', 'theta1'], ['theta2']
    index = {name: i for i, name in enumerate(robot.joint_names)}
    truth = Truth(robot)
    ms = 1_000_000
    old_start = wall_clock_ns() - 10 * NS_PER_S
    new_start = old_start - 2 * NS_PER_S
    old = motion_from(old_start, *ARM_MOTION)
    new = motion_from(new_start, [-0.5, 0.2, 0.9], [0.1, 0.6, -0.4], [-1.0, 2.5, 0.5])

    def both_drivers(motion, stamps):
        """Per stamp the arm's part then the gripper's: a complete sample at that stamp."""
        for s in stamps:
            q, qd, qdd = motion.at(s)
            truth.add(s, q, qd, qdd)
            for publisher, names in ((arm, arm_names), (gripper, gripper_names)):
                cols = [index[n] for n in names]
                send_each(ros, node, publisher, joint_state(names, s, q[cols], qd[cols]))

    both_drivers(old, [old_start + k * ms for k in range(2 * WINDOW)])
    assert ros.wait_for(outputs_complete(node, collector))
    published_before = node.stream_stats().processed
    assert published_before > 0
    arm_only = [new_start + k * ms for k in range(2 * WINDOW)]
    for s in arm_only:  # the arm alone on the new timeline: the gripper's joint is not fresh
        q, qd, _ = new.at(s)
        assert not send_each(ros, node, arm, joint_state(arm_names, s, q[:2], qd[:2]))
    assert node.stream_stats().resets['stamp_backwards'] == 1
    assert node.stream_stats().processed == published_before
    rejoined = [arm_only[-1] + k * ms for k in range(1, 2 * WINDOW + 1)]
    both_drivers(new, rejoined)
    assert ros.wait_for(outputs_complete(node, collector))
    # Once the estimator is warm, both parts of every rejoined stamp publish (the arm's part
    # with the gripper's value of the stamp before), and nothing else: a sample of the arm-only
    # phase arriving late would break this count.
    after = since(collector, published_before)
    stamps = output_stamps(after)
    assert stamps == [s for s in rejoined[WINDOW - 1:] for _ in (arm, gripper)]
    completed = Published({name: m[1::2] for name, m in after.messages.items()})  # gripper's
    assert_exact(completed, truth)
    gripper_positions = [m.position[index['theta2']]
                         for m in after.messages[contract.EFFORTS_TOPIC]]
    assert gripper_positions[0::2] == [new.at(s - ms)[0][index['theta2']] for s in stamps[0::2]]


def test_output_stamps_are_the_input_stamps_exactly_after_a_switch_of_timeline(ros):
    """
    A wall-clock stream, then a simulator's timeline near zero, then one far from both.

    Every output stamp equals its input stamp to the nanosecond (stamps are integers end to end).
    """
    wired = rig(ros)
    node, robot, collector, (pub,) = wired.node, wired.robot, wired.collector, wired.drivers
    names = list(robot.joint_names)
    truth = Truth(robot)
    rng = np.random.default_rng(17)
    starts = [wall_clock_ns() + 123_456_789, 12 * NS_PER_S + 987_654_321,
              2_100_000_000 * NS_PER_S + 555_555_555]
    sent = []
    for start in starts:
        stamps = sorted({s + int(rng.integers(0, 1000))
                         for s in jittered_stamps(rng, start, 1000.0, WINDOW + 10)})
        messages = motion_messages(motion_from(start, *ARM_MOTION), names, stamps, truth)
        send(ros, node, pub, messages, collector)
        sent += stamps[WINDOW - 1:]
    resets = node.stream_stats().resets
    assert resets['stamp_backwards'] == 1 and resets['gap'] == 1
    assert output_stamps(collector) == sent
    assert_exact(collector, truth)


# --- 4. replayed clock ---------------------------------------------------------------------------


def test_replayed_clock_far_from_wall_time_keeps_stamps_diagnoses_in_sim_time_and_loops_cleanly(
    ros,
):
    """
    use_sim_time with /clock replaying a recording from 2017 (like ``ros2 bag play --clock``).

    JointState stamps follow the sim clock at 1 kHz, /clock ticks at 100 Hz.
    """
    clock_topic = ros.namespace + '/clock'  # remapped, so parallel runs cannot share a clock
    node = ros.add(KinematicsNode(
        context=ros.context, namespace=ros.namespace,
        cli_args=['--ros-args', '-r', f'/clock:={clock_topic}'],
        parameter_overrides=[Parameter('description', value='angular_3dof'),
                             Parameter('use_sim_time', value=True),
                             Parameter('diagnostics_period', value=0.05)]))
    robot = node.robot
    names = list(robot.joint_names)
    collector = output_collector(ros, robot)
    diagnostics = Diagnostics(ros, node)
    peer = ros.node('bag_player')
    clock = peer.create_publisher(Clock, clock_topic, reliable(10))
    pub = peer.create_publisher(JointState, 'joint_states', reliable())
    assert ros.wait_for(
        lambda: clock.get_subscription_count() > 0
    ), 'node did not subscribe to the clock'
    connect(ros, [pub], collector)

    recorded_start = 1_500_000_000 * NS_PER_S + 123_456_789  # far from wall time
    assert abs(wall_clock_ns() - recorded_start) > 1e8 * NS_PER_S

    def tick(nanoseconds: int) -> None:
        from builtin_interfaces.msg import Time

        clock.publish(
            Clock(clock=Time(sec=nanoseconds // NS_PER_S, nanosec=nanoseconds % NS_PER_S))
        )
        assert ros.wait_for(
            lambda: node.get_clock().now().nanoseconds == nanoseconds
        ), 'clock not applied'

    truth = Truth(robot)
    motion = motion_from(recorded_start, *ARM_MOTION)
    stamps = [recorded_start + k * 1_000_000 for k in range(100)]  # 0.1 s of the recording
    messages = motion_messages(motion, names, stamps, truth)

    def play() -> None:
        for k in range(0, len(messages), 10):
            tick(stamps[k])  # /clock at 100 Hz, as the player publishes it
            send(ros, node, pub, messages[k:k + 10], collector, burst=10 // 2)
        tick(stamps[-1])

    tick(recorded_start - 10_000_000)
    play()
    first_pass = len(messages) - (WINDOW - 1)
    assert node.stream_stats().processed == first_pass
    got = output_stamps(collector)
    assert (
        got == stamps[WINDOW - 1:]
    )  # the outputs carry the input (sim) stamps, to the nanosecond
    assert_exact(collector, truth)

    # Diagnostics come on a steady timer, whatever the sim clock does.
    received = str(node.stream_stats().received)
    status = diagnostics.wait(ros, lambda s: s.get('messages received') == received)
    age = float(status['freshest data age (s)'])
    assert 0.0 <= age <= WAIT_TIMEOUT_S, age  # steady s since the last input; in sim time: years

    # The recording loops: the clock and the stamps jump back to the start.
    play()
    assert node.stream_stats().resets['stamp_backwards'] == 1
    assert node.stream_stats().processed == 2 * first_pass
    assert output_stamps(collector) == 2 * stamps[WINDOW - 1:]
    assert_exact(since(collector, first_pass), truth)
    received = str(node.stream_stats().received)
    status = diagnostics.wait(ros, lambda s: s.get('messages received') == received
                              and s['estimator state'] == 'warm')
    age = float(status['freshest data age (s)'])
    assert 0.0 <= age <= WAIT_TIMEOUT_S, age


# --- 5. realistic rates --------------------------------------------------------------------------


@pytest.mark.parametrize(
    'with_velocity', [True, False], ids=['measured_velocity', 'positions_only']
)
@pytest.mark.parametrize(('rate_hz', 'compute_path'),
                         [(100.0, 'compiled'), (1000.0, 'compiled'), (1000.0, 'numpy')])
def test_jittered_stamps_at_real_rates_give_exact_outputs_under_constant_acceleration(
    ros, rate_hz, with_velocity, compute_path
):
    wired = rig(ros, description='ur5e', compute_path=compute_path)
    node, robot, collector, (pub,) = wired.node, wired.robot, wired.collector, wired.drivers
    rng = np.random.default_rng(int(rate_hz))
    count = WINDOW + 15
    stamps = jittered_stamps(
        rng, wall_clock_ns() - count * int(NS_PER_S / rate_hz), rate_hz, count
    )
    truth = Truth(robot)
    motion = motion_from(
        stamps[0],
        [0.1, -1.2, 1.4, -0.5, 1.2, 0.3],
        [0.3, -0.2, 0.4, 0.5, -0.6, 0.7],
        [1.0, -0.5, 0.8, -1.2, 0.6, 2.0],
    )
    send(
        ros,
        node,
        pub,
        motion_messages(motion, list(robot.joint_names), stamps, truth, with_velocity),
        collector,
    )
    assert node.stream_stats().processed == count - (WINDOW - 1)
    assert output_stamps(collector) == stamps[WINDOW - 1:]
    assert_exact(collector, truth)


@pytest.mark.parametrize(('rate_hz', 'window'), [(100.0, 5), (1000.0, WINDOW)])
def test_smooth_motion_at_real_rates_stays_within_one_percent_of_the_amplitude(
    ros, rate_hz, window
):
    """
    Check a smooth motion, q = A sin(2 pi f t) per joint, f = 1 Hz, positions only.

    Jittered stamps, positions only (the hardest path).

    The window recommended for each rate (docs/estimation.md).
    """
    wired = rig(ros, **{'estimator.window': window})
    node, robot, collector, (pub,) = wired.node, wired.robot, wired.collector, wired.drivers
    names = list(robot.joint_names)
    rng = np.random.default_rng(5)
    frequency, amplitude, phase = 1.0, np.array([0.8, 0.5, 0.6]), np.array([0.0, 1.0, 2.0])
    w = 2 * math.pi * frequency
    count = int(rate_hz * 0.6)
    start = wall_clock_ns() - 10 * NS_PER_S
    stamps = jittered_stamps(rng, start, rate_hz, count, jitter=0.1)
    truth = Truth(robot)
    messages = []
    for s in stamps:
        t = (s - start) * 1e-9
        q = amplitude * np.sin(w * t + phase)
        truth.add(
            s, q, amplitude * w * np.cos(w * t + phase), -amplitude * w * w * np.sin(w * t + phase)
        )
        messages.append(joint_state(names, s, q))
    send(ros, node, pub, messages, collector)
    assert node.stream_stats().processed == count - (window - 1)
    # Amplitude of each topic along the true motion (over one full period, sampled finely).
    dense = Truth(robot)
    for k, t in enumerate(np.linspace(0.0, 1.0 / frequency, 200)):
        dense.add(k, amplitude * np.sin(w * t + phase), amplitude * w * np.cos(w * t + phase),
                  -amplitude * w * w * np.sin(w * t + phase))
    amplitudes: dict[str, float] = {}
    for k in dense.states:
        for name, value in dense.expected(k).items():
            amplitudes[name] = max(amplitudes.get(name, 0.0), float(np.max(np.abs(value))))
    for name, error in output_errors(collector, truth).items():
        assert (
            error.max() <= SMOOTH_FRACTION * amplitudes[name]
        ), (f'{name}: error {error.max():.3g} > {SMOOTH_FRACTION:.0%} of amplitude '
            f'{amplitudes[name]:.3g}')


def test_stamps_on_whole_seconds_are_real_stamps_not_zero_stamps(ros):
    """
    A simulator at 100 Hz stamps 12.00, 12.01, ....

    The first stamp is the node's internal epoch (internal time 0.0), which must not be mistaken
    for the zero-stamp marker.
    """
    wired = rig(ros)
    node, robot, collector, (pub,) = wired.node, wired.robot, wired.collector, wired.drivers
    start = (wall_clock_ns() // NS_PER_S - 10) * NS_PER_S
    stamps = [start + k * 10_000_000 for k in range(WINDOW + 5)]
    truth = Truth(robot)
    motion = motion_from(start, *ARM_MOTION)
    send(
        ros,
        node,
        pub,
        motion_messages(motion, list(robot.joint_names), stamps, truth, with_velocity=False),
        collector,
    )
    stats = node.stream_stats()
    assert stats.zero_stamps == 0 and sum(stats.resets.values()) == 0
    assert output_stamps(collector) == stamps[WINDOW - 1:]
    assert_exact(collector, truth)


# --- 6. diagnostics that tell the truth ----------------------------------------------------------

OK, WARN, ERROR = b'\x00', b'\x01', b'\x02'


class Feeder:
    """
    Input that flows while diagnostics are awaited.

    Each call publishes the next message of a constant-acceleration motion (stamps 1 ms apart,
    or zero) and waits until the node took it.
    """

    def __init__(self, ros, node, publisher, names: Sequence[str],
                 zero_stamps: bool = False) -> None:
        self.ros, self.node, self.publisher = ros, node, publisher
        self.names = list(names)
        self.zero_stamps = zero_stamps
        self.stamp = wall_clock_ns() - 60 * NS_PER_S
        self.motion = motion_from(self.stamp, *ARM_MOTION)
        self.index: list[int] | None = None  # the columns of names, from the first full set

    def message(self, stamp: int) -> JointState:
        q, qd, _ = self.motion.at(stamp)
        count = len(self.names)
        return joint_state(self.names, 0 if self.zero_stamps else stamp, q[:count], qd[:count])

    def __call__(self, message: JointState | None = None) -> None:
        self.stamp += 1_000_000
        before = self.node.stream_stats().received
        self.publisher.publish(message if message is not None else self.message(self.stamp))
        assert self.ros.wait_for(lambda: self.node.stream_stats().received > before), 'no message'


def test_diagnostics_clear_after_bad_input_and_faults_and_keep_lifetime_counts(ros, monkeypatch):
    node = ros.kinematics_node(description='angular_3dof', diagnostics_period=0.1)
    names = list(node.robot.joint_names)
    diagnostics = Diagnostics(ros, node)
    pub = driver(ros)
    connect(ros, [pub])
    good = Feeder(ros, node, pub, names)
    first = diagnostics.wait(ros, lambda s: s['message'] == 'publishing', spin=good)
    assert first['level'] == OK

    # A burst of malformed input alone in its period: said as such, then it clears.
    def bad() -> None:
        good(joint_state(names, good.stamp, [math.nan, 0.0, 0.0]))
    mark = len(diagnostics.statuses)
    rejected = diagnostics.wait(ros, lambda s: s['message'].startswith('not publishing'), spin=bad,
                                after=mark)
    assert rejected['level'] == WARN
    assert rejected['message'].startswith(
        'not publishing: every message of the last period rejected (non_finite ')
    assert rejected['output rate (Hz)'] == '0.0'
    assert rejected['rejected in the last period'].startswith('non_finite ')
    mark = len(diagnostics.statuses)
    cleared = diagnostics.wait(ros, lambda s: s['level'] == OK, spin=good, after=mark)
    assert cleared['message'] == 'publishing' and cleared['rejected in the last period'] == 'none'
    lifetime = node.stream_stats().rejected['non_finite']
    assert lifetime > 0 and int(cleared['rejected: non_finite']) == lifetime

    # Internal faults: ERROR while they happen, then it clears; the count stays.
    def broken(*args: Any, **kwargs: Any) -> Any:
        raise RuntimeError('injected')
    monkeypatch.setattr(
        node._live, 'computer', dataclasses.replace(node._live.computer, live=broken)
    )
    mark = len(diagnostics.statuses)
    failed = diagnostics.wait(ros, lambda s: s['level'] == ERROR, spin=good, after=mark)
    assert 'internal fault(s) in the last period' in failed['message']
    monkeypatch.undo()
    mark = len(diagnostics.statuses)
    recovered = diagnostics.wait(ros, lambda s: s['level'] == OK, spin=good, after=mark)
    assert recovered['message'] == 'publishing'
    assert int(recovered['fault: internal_error']) == node.faults['internal_error'] > 0
    assert int(recovered['rejected: non_finite']) == lifetime


def test_diagnostics_say_when_outputs_stop_and_when_input_stops(ros):
    node = ros.kinematics_node(description='angular_3dof', diagnostics_period=0.1)
    names = list(node.robot.joint_names)
    diagnostics = Diagnostics(ros, node)
    pub = driver(ros)
    connect(ros, [pub])
    full = Feeder(ros, node, pub, names)
    publishing = diagnostics.wait(ros, lambda s: s['message'] == 'publishing', spin=full)

    # The driver of the last joint stops, the arm's goes on: outputs stop, and it says why.
    partial = Feeder(ros, node, pub, names[:-1])
    partial.stamp = full.stamp
    mark = len(diagnostics.statuses)
    stale = diagnostics.wait(ros, lambda s: s['level'] == WARN, spin=partial, after=mark)
    assert stale['message'].startswith(f'not publishing: stale joints: {names[-1]} (')
    assert float(stale['input rate (Hz)']) > 0.0 and stale['output rate (Hz)'] == '0.0'
    assert float(publishing['input rate (Hz)']) > 0.0
    assert float(publishing['output rate (Hz)']) > 0.0

    # All input stops: the first report whose period had no input says so, at rate zero.
    received = str(node.stream_stats().received)

    def since_last() -> list[dict[str, Any]]:
        return [s for s in diagnostics.statuses if s['messages received'] == received]
    assert ros.wait_for(lambda: len(since_last()) >= 2)
    covering_last, after_last = since_last()[:2]
    assert float(covering_last['input rate (Hz)']) > 0.0  # the positive control: it had input
    assert after_last['level'] == WARN
    assert after_last['message'].startswith('not publishing: no input for ')
    assert after_last['input rate (Hz)'] == '0.0' and after_last['output rate (Hz)'] == '0.0'


@pytest.mark.parametrize('executor', ['single', 'events'])
def test_diagnostics_come_with_sim_time_and_no_clock_and_say_why_nothing_is_published(ros,
                                                                                      executor):
    ros.executor.shutdown()
    ros.executor = make_executor(executor, context=ros.context)
    node = ros.add(KinematicsNode(
        context=ros.context, namespace=ros.namespace,
        cli_args=['--ros-args', '-r', f'/clock:={ros.namespace}/clock'],  # nobody publishes it
        parameter_overrides=[Parameter('description', value='angular_3dof'),
                             Parameter('use_sim_time', value=True),
                             Parameter('diagnostics_period', value=0.1)]))
    diagnostics = Diagnostics(ros, node)
    before_input = diagnostics.wait(ros, lambda s: True)
    assert before_input['message'].startswith(
        'not publishing: no message yet; use_sim_time is true and no /clock')
    pub = driver(ros)
    connect(ros, [pub])
    zero_stamped = Feeder(ros, node, pub, list(node.robot.joint_names), zero_stamps=True)
    mark = len(diagnostics.statuses)
    status = diagnostics.wait(ros, lambda s: s['messages received'] != '0', spin=zero_stamped,
                              after=mark)
    assert status['level'] == WARN
    # every receive time is 0, so every zero-stamped message is the same sample
    assert status['message'].startswith('not publishing: estimator warming 1/')
    assert 'no /clock has arrived' in status['message']
    assert 'no /clock has arrived' in status['clock']


def test_negative_stamps_and_garbage_bytes_are_rejections_not_faults(ros):
    wired = rig(ros, diagnostics=True, diagnostics_period=0.1)
    node, robot, collector, diagnostics, (pub,) = (
        wired.node, wired.robot, wired.collector, wired.diagnostics, wired.drivers)
    names = list(robot.joint_names)
    truth = Truth(robot)
    start = wall_clock_ns() - 10 * NS_PER_S
    motion = motion_from(start, *ARM_MOTION)
    good = motion_messages(motion, names, [start + k * 1_000_000 for k in range(WINDOW + 5)],
                           truth)
    before_1970 = [joint_state(names, stamp, [0.1, 0.2, 0.3], [0.0, 0.0, 0.0])
                   for stamp in (-1, -NS_PER_S, -5 * NS_PER_S + 7)]
    from rclpy.serialization import serialize_message

    whole = bytes(serialize_message(good[0]))
    garbage = [b'\x00\x01\x00\x00', b'\x00\x01\x00\x00 not a JointState', whole[:len(whole) // 2]]
    send(ros, node, pub, [*before_1970, *garbage, *good], collector)

    stats = node.stream_stats()
    expected = {**dict.fromkeys(REJECTION_REASONS, 0), 'negative_stamp': 3, 'undecodable': 3}
    assert stats.rejected == expected
    assert node.faults == {'internal_error': 0, 'non_finite_output': 0}
    assert output_stamps(collector) == [stamp_ns(m.header.stamp) for m in good[WINDOW - 1:]]
    assert_exact(collector, truth)
    total = str(len(before_1970) + len(garbage) + len(good))
    status = diagnostics.wait(ros, lambda s: s['messages received'] == total)
    assert (status['rejected: negative_stamp'], status['rejected: undecodable']) == ('3', '3')
    assert status['fault: internal_error'] == '0'
