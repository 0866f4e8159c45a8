"""
The compiled fast path (``fast_path.StreamFastPath``) against the Python stream it stands in for.

Two pipelines take the same serialized JointState messages. The reference pushes each message
into a :class:`JointStream` (the compiled fits, called from Python: ``CausalFit.update``, held to
the numpy estimator in test_kernel.py), computes the outputs by the numpy core (no compiled code)
and fills :class:`SerializedOutputMessages`. The other tries the fast path first (its own fit
steps and the compiled kernel) and falls back to the node's slow path (the compiled kernel) when
it declines, re-arming after each. Held equal after every message: the decision (sample,
nothing, or the rejection reason and its text), the stream's stats and steady state (merged
arrays exactly), and every output topic's bytes: the float64 values to :data:`PATHS_TOLERANCE`,
every other byte exactly; a sign bug planted in the kernel fails it (the numpy core is the
independent side). The messages are a steady 1 kHz motion with everything the rules know mixed in:
NaN and inf velocities and efforts, NaN/inf/absurd positions, zero, negative, duplicate, backwards
and late stamps, gaps, other layouts (names reordered, extra names, partial messages, no velocity
or effort arrays), empty messages. The published bytes are also compared with rclpy's serializer of
the message objects.
"""

from __future__ import annotations

import array
from dataclasses import dataclass
import math
from typing import Any

from manip_kinematics.compiled import kernel
from manip_kinematics.compiled.fast_path import FastPathStatus, StreamFastPath
from manip_kinematics.compiled.kernel import CompiledCausalSavitzkyGolay, make_computer
from manip_kinematics.errors import JointStateError
from manip_kinematics.method.outputs import WrenchFrame
from manip_kinematics.model.description import load_description, Robot
from manip_kinematics.ros.messages import OutputMessages, SerializedOutputMessages, stamp_message
from manip_kinematics.stream.joint_stream import JointStream, StreamConfig
from manip_kinematics.wire.cdr import parse_joint_state
from manip_kinematics.wire.output_table import output_topics
import numpy as np
import pytest
from rclpy.serialization import serialize_message
from sensor_msgs.msg import JointState
from support.random_chains import seven_joint_chain

START_NS = 1_700_000_000 * 10**9
PATHS_TOLERANCE = 1e-9
"""Relative (to ``1 + |value|``) agreement of a published float64 between the fast path and the
reference: the same estimates, the kernel and the numpy core agree to rounding (1e-12 in
test_kernel.py); a wrong sign or term is off by far more."""


def _message(names: list[str], stamp: int, position: list[float],
             velocity: list[float] | None = None, effort: list[float] | None = None) -> bytes:
    message = JointState(name=list(names))
    sec, nanosec = divmod(stamp, 10**9)
    if not -(2**31) <= sec < 2**31:
        sec, nanosec = 0, 0
    message.header.stamp.sec, message.header.stamp.nanosec = sec, nanosec
    message.position = array.array('d', position)
    message.velocity = array.array('d', velocity or [])
    message.effort = array.array('d', effort or [])
    return bytes(serialize_message(message))


def fuzz_messages(robot: Robot, count: int, seed: int) -> list[tuple[bytes, int]]:
    """``count`` (bytes, receive time) of a smooth motion with every rule's case mixed in."""
    rng = np.random.default_rng(seed)
    names = list(robot.joint_names)
    n = len(names)
    messages: list[tuple[bytes, int]] = []
    stamp = START_NS
    nan_velocity = np.zeros(n, dtype=bool)  # the broadcaster's absent velocity interfaces
    with_effort = True
    for k in range(count):
        previous = stamp
        stamp += int(1_000_000 * (1.0 + rng.uniform(-0.2, 0.2)))
        t = (stamp - START_NS) * 1e-9
        frequency = 0.5 + 0.1 * np.arange(n)
        q = np.sin(frequency * t) + 0.1
        qd = frequency * np.cos(frequency * t)
        effort = 10.0 * np.cos(frequency * t)
        if rng.random() < 0.01:  # the set of joints without a velocity changes, and stays
            nan_velocity = rng.random(n) < rng.choice([0.0, 0.3, 1.0])
        if rng.random() < 0.005:
            with_effort = not with_effort
        qd = np.where(nan_velocity, np.nan, qd)
        eff = np.where(rng.random(n) < 0.05, np.nan, effort) if with_effort else None
        order = list(range(n))
        event = rng.random()
        when = stamp
        receive = stamp + int(rng.integers(50_000, 400_000))
        values: dict[str, Any] = {
            'q': q.copy(),
            'qd': qd.copy(),
            'eff': None if eff is None else eff.copy(),
        }
        j = int(rng.integers(n))
        if event < 0.80:
            pass  # the common case
        elif event < 0.81:
            values['qd'][j] = rng.choice([np.inf, -np.inf])
        elif event < 0.82:
            values['q'][j] = rng.choice([np.nan, np.inf, -np.inf])
        elif event < 0.83:
            values['eff'] = effort.copy()
            values['eff'][j] = rng.choice([np.inf, np.nan, 2e7])
        elif event < 0.84:
            values['q'][j] = rng.choice([1.5e4, -2e4])
        elif event < 0.85:
            values['qd'][j] = 2e4
        elif event < 0.86:
            when = 0  # unset stamp: the receive time is used
        elif event < 0.865:
            when = -5 * 10**9  # before 1970
        elif event < 0.88:
            when = previous + int(rng.integers(-2, 2))  # the same sample again (tolerance 1 ns)
            stamp = max(previous, when)
        elif event < 0.885:
            when = stamp - int(rng.choice([20_000_000, 500_000_000]))  # late or backwards
        elif event < 0.89:
            stamp += int(rng.choice([240_000_000, 260_000_000]))  # near the reset gap
            when = stamp
            receive = stamp + 100_000
        elif event < 0.91:
            order = list(rng.permutation(n))  # another layout: names reordered
        elif event < 0.92:
            order = order[: max(1, n - 2)]  # partial: a merge of sources
        elif event < 0.93:
            values['qd'] = None  # no velocity array
        elif event < 0.94:
            messages.append((_message(names + ['gripper_finger'], when,
                                      [*q.tolist(), float('nan')]), receive))
            continue
        elif event < 0.942:  # two sources: the second one's message arrives late
            half = n // 2
            messages.append((_message(names[:half], when, q[:half].tolist()), receive))
            messages.append((_message(names[half:], when - 300_000, q[half:].tolist()),
                             receive + 10_000))
            continue
        elif event < 0.945:
            messages.append((_message([], when, []), receive))
            continue
        elif event < 0.95:
            messages.append((_message(['not_a_joint'], when, [0.0]), receive))
            continue
        msg_names = [names[i] for i in order]
        vel = None if values['qd'] is None else [float(values['qd'][i]) for i in order]
        eff_values = None if values['eff'] is None else [float(values['eff'][i]) for i in order]
        messages.append((_message(msg_names, when, [float(values['q'][i]) for i in order],
                                  vel, eff_values), receive))
    return messages


@dataclass
class Pipeline:
    """A stream, the kernel and the serialized outputs: the node's per-input path."""

    robot: Robot
    stream: JointStream
    computer: kernel.Computer
    messages: SerializedOutputMessages

    @classmethod
    def build(cls, robot: Robot, config: StreamConfig, wrench_frame: WrenchFrame,
              path: str = 'compiled') -> Pipeline:
        """Build the node's slow path, its outputs by ``path``: the kernel or the numpy core."""
        stream = JointStream(robot.joint_names, config, fit=CompiledCausalSavitzkyGolay)
        computer = make_computer(robot, wrench_frame=wrench_frame, prefer=path)
        topics = output_topics(robot, wrench_frame)
        return cls(robot, stream, computer,
                   SerializedOutputMessages(robot.joint_names, topics, wrench_frame))

    def python(self, raw: bytes, receive: int) -> tuple[Any, ...]:
        """Return the slow path's result of one message, and the bytes published (if any)."""
        fields = parse_joint_state(raw)
        assert fields is not None
        try:
            sample = self.stream.push(fields.sec * 10**9 + fields.nanosec, receive, fields.name,
                                      fields.position, fields.velocity, fields.effort)
        except JointStateError as error:
            return ('rejected', error.reason, error.detail)
        if sample is None:
            return ('waiting',)
        outputs = self.computer.live(sample.q, sample.qd, sample.qdd)
        if not self.messages.fill_finite(outputs, stamp_message(sample.stamp), sample.q,
                                         sample.qd):
            return ('non_finite_output',)
        return ('published', tuple(self.messages.payloads()))


def _state(stream: JointStream) -> tuple[Any, ...]:
    """Return the stream's state through its public interface: stats, steady state, fits."""
    steady = stream.steady_state()
    arrays = () if steady is None else (
        steady.q.tobytes(), steady.qd.tobytes(), steady.measured.tobytes(),
        steady.time.tobytes(), steady.origin, steady.last_time, steady.mask)
    return (stream.stats(), arrays, *(fit.count for fit in stream.estimators))


def _assert_same_buffers(ours: SerializedOutputMessages, theirs: SerializedOutputMessages,
                         context: str) -> None:
    """
    Assert that two fills of the same layout wrote the same bytes, floats to rounding.

    The float64 items (every output, ``q``, ``qd``) agree to :data:`PATHS_TOLERANCE`; every other
    byte (names, lengths, frame ids, stamps) exactly.
    """
    slots = ours.slots()
    items = np.concatenate((slots.doubles, slots.position, slots.velocity))
    a, b = slots.buffer.copy(), theirs.slots().buffer.copy()
    assert a.size == b.size and a.size % 8 == 0, context
    values_a, values_b = a.view('<f8')[items], b.view('<f8')[items]
    error = np.abs(values_a - values_b) / (1.0 + np.abs(values_b))
    assert float(error.max()) <= PATHS_TOLERANCE, (context, float(error.max()))
    a.view('<f8')[items] = b.view('<f8')[items] = 0.0
    assert a.tobytes() == b.tobytes(), context


CASES = [
    ('ur5e', WrenchFrame.LINK, StreamConfig(), 0),
    ('ur5e', WrenchFrame.BASE, StreamConfig(window=7, order=1, reset_gap=0.05), 1),
    ('seven', WrenchFrame.LINK, StreamConfig(window=9, order=3), 2),
]


@pytest.mark.parametrize(('arm', 'wrench_frame', 'config', 'seed'), CASES)
def test_fast_path_decides_and_publishes_as_the_python_stream(
    arm: str, wrench_frame: WrenchFrame, config: StreamConfig, seed: int
) -> None:
    robot = seven_joint_chain() if arm == 'seven' else load_description(arm)
    reference = Pipeline.build(robot, config, wrench_frame, path='numpy')
    tested = Pipeline.build(robot, config, wrench_frame)
    fast = StreamFastPath(tested.stream, tested.computer.kernel, tested.messages)
    statuses: dict[int, int] = {}
    kinds: dict[str, int] = {}
    for index, (raw, receive) in enumerate(fuzz_messages(robot, 3000, seed)):
        expected = reference.python(raw, receive)
        status = fast.push(raw, receive)
        statuses[status] = statuses.get(status, 0) + 1
        if status == FastPathStatus.DECLINED:
            got = tested.python(raw, receive)
            fields = parse_joint_state(raw)
            assert fields is not None
            fast.rearm(fields.layout, got[0] in ('published', 'non_finite_output'))
        elif status == FastPathStatus.PUBLISH:
            got = ('published', tuple(tested.messages.payloads()))
        else:
            got = ('waiting',) if status == FastPathStatus.ESTIMATE_NON_FINITE else (
                'non_finite_output',)
        kind = got[1] if got[0] == 'rejected' else got[0]
        kinds[kind] = kinds.get(kind, 0) + 1
        context = f'message {index}: fast path status {status!r}'
        assert got[0] == expected[0], context
        if got[0] == 'published':
            _assert_same_buffers(tested.messages, reference.messages, context)
        else:
            assert got == expected, context
        assert _state(tested.stream) == _state(reference.stream), context
    # the fast path did the common case, and every kind of decision came up
    # (the fuzz resets the estimator often: a third of the messages are warm-up)
    assert statuses[FastPathStatus.PUBLISH] > 0.4 * 3000, (statuses, kinds)
    assert statuses[FastPathStatus.DECLINED] > 0.1 * 3000, (statuses, kinds)
    for kind in ('published', 'waiting', 'non_finite', 'absurd_magnitude', 'negative_stamp',
                 'empty', 'missing_joints'):
        assert kind in kinds, kinds
    stats = tested.stream.stats()
    assert stats.late_merges and stats.zero_stamps and stats.resets['stamp_backwards']
    assert stats.resets['gap'] and stats.resets['velocity_source_changed'], stats


def test_fast_path_takes_nan_velocity_and_effort_of_absent_interfaces() -> None:
    """
    The broadcaster's NaN for a joint without a velocity (or effort) interface.

    The fast path publishes, with qd of that joint estimated from positions, the same bytes as the
    stream.
    """
    robot = load_description('ur5e')
    names, n = list(robot.joint_names), robot.dof
    reference = Pipeline.build(robot, StreamConfig(), WrenchFrame.LINK)
    tested = Pipeline.build(robot, StreamConfig(), WrenchFrame.LINK)
    fast = StreamFastPath(tested.stream, tested.computer.kernel, tested.messages)
    taken = 0
    for k in range(60):
        stamp = START_NS + k * 1_000_000
        t = k * 1e-3
        velocity = [math.nan if j == 2 else math.cos(t + j) for j in range(n)]
        effort = [math.nan if j % 2 else 1.0 + j for j in range(n)]
        raw = _message(names, stamp, [math.sin(t + j) for j in range(n)], velocity, effort)
        expected = reference.python(raw, stamp + 1000)
        status = fast.push(raw, stamp + 1000)
        if status == FastPathStatus.DECLINED:
            got = tested.python(raw, stamp + 1000)
            layout = parse_joint_state(raw).layout  # type: ignore[union-attr]
            fast.rearm(layout, got[0] == 'published')
        else:
            taken += 1
            got = ('published', tuple(tested.messages.payloads()))
        assert got == expected
    assert taken >= 60 - 16  # all but the warm-up and the arming message
    assert tested.stream.stats().estimated_joints == (names[2],)


def test_fast_path_bytes_equal_rclpys_serializer_of_the_message_objects() -> None:
    """
    Check that the fast path writes what rclpy serializes for the same sample's messages.

    The message objects are the reference stream's, filled into rclpy messages.
    """
    robot = load_description('ur5e')
    names, n = list(robot.joint_names), robot.dof
    reference = Pipeline.build(robot, StreamConfig(), WrenchFrame.LINK)
    tested = Pipeline.build(robot, StreamConfig(), WrenchFrame.LINK)
    fast = StreamFastPath(tested.stream, tested.computer.kernel, tested.messages)
    objects = OutputMessages(robot.joint_names, tested.messages.topics, WrenchFrame.LINK)
    published = 0
    for k in range(40):
        stamp = START_NS + k * 1_000_000 + 7
        raw = _message(names, stamp, [math.sin(1e-3 * k + j) for j in range(n)],
                       [math.cos(1e-3 * k + j) for j in range(n)], [float(j) for j in range(n)])
        fields = parse_joint_state(raw)
        assert fields is not None
        sample = reference.stream.push(stamp, stamp, fields.name, fields.position,
                                       fields.velocity, fields.effort)
        if fast.push(raw, stamp) == FastPathStatus.DECLINED:
            got = tested.python(raw, stamp)
            fast.rearm(fields.layout, got[0] == 'published')
            continue
        assert sample is not None
        published += 1
        outputs = reference.computer.live(sample.q, sample.qd, sample.qdd)
        objects.fill(outputs, stamp_message(sample.stamp), sample.q, sample.qd)
        for (name, message), payload in zip(objects.messages(), tested.messages.payloads()):
            assert _without_padding(serialize_message(message), type(message)) == \
                _without_padding(payload, type(message), like=serialize_message(message)), name
    # every message after the warm-up (window - 1 = 14 held back) and the arming one (the first
    # published), whatever rclpy left in the padding bytes
    assert published == 40 - (StreamConfig().window - 1) - 1


def _without_padding(data: bytes, kind: type, like: bytes | None = None) -> bytes:
    """
    Return ``data`` without the bytes rclpy's deserializer does not read.

    Those are CDR alignment padding, which Fast DDS leaves unspecified (uninitialised memory),
    found on rclpy's own serialization
    ``like`` (default ``data``) by changing each byte in turn: a byte whose change leaves the
    deserialized message equal is padding.
    """
    from rclpy.serialization import deserialize_message

    probe = bytearray(like if like is not None else data)
    assert len(probe) == len(data)
    original = deserialize_message(bytes(probe), kind)
    kept = bytearray()
    for i in range(len(probe)):
        saved = probe[i]
        probe[i] = saved ^ 0x5A
        try:
            read = deserialize_message(bytes(probe), kind) != original
        except Exception:  # noqa: BLE001 - a changed length makes the bytes invalid: it is read
            read = True
        probe[i] = saved
        if read:
            kept.append(data[i])
    return bytes(kept)


def test_fast_path_declines_until_armed_and_after_a_reset() -> None:
    robot = load_description('ur5e')
    names, n = list(robot.joint_names), robot.dof
    tested = Pipeline.build(robot, StreamConfig(), WrenchFrame.LINK)
    fast = StreamFastPath(tested.stream, tested.computer.kernel, tested.messages)
    raws = [_message(names, START_NS + k * 1_000_000, [0.1 * j for j in range(n)],
                     [0.0] * n) for k in range(30)]
    assert fast.push(raws[0], START_NS) == FastPathStatus.DECLINED  # not armed: first message
    for raw in raws[:20]:
        got = tested.python(raw, START_NS)
        layout = parse_joint_state(raw).layout  # type: ignore[union-attr]
        fast.rearm(layout, got[0] == 'published')
    assert fast.armed
    assert fast.push(raws[20], START_NS) == FastPathStatus.PUBLISH
    tested.stream.reset()  # e.g. requested: the fits are empty, the merged arrays cleared
    assert fast.push(raws[21], START_NS) == FastPathStatus.DECLINED


def _warm(tested: Pipeline, fast: StreamFastPath, raws: list[bytes], receive: int) -> None:
    """Push ``raws`` by the Python path, re-arming after each (the node's order)."""
    for raw in raws:
        got = tested.python(raw, receive)
        layout = parse_joint_state(raw).layout  # type: ignore[union-attr]
        fast.rearm(layout, got[0] == 'published')


def test_a_huge_reset_gap_is_taken_by_the_fast_path_and_decided_as_the_stream() -> None:
    """
    ``reset_gap`` 1e10 s (1e19 ns, beyond int64): no OverflowError; no gap ever resets.

    A step of 1000 s is then no gap: the fast path takes it as the Python stream does (before,
    the C argument overflowed and the fast path could not be built).
    """
    robot = load_description('ur5e')
    names, n = list(robot.joint_names), robot.dof
    config = StreamConfig(reset_gap=1e10, max_age=2000.0)
    reference = Pipeline.build(robot, config, WrenchFrame.LINK, path='numpy')
    tested = Pipeline.build(robot, config, WrenchFrame.LINK)
    fast = StreamFastPath(tested.stream, tested.computer.kernel, tested.messages)
    stamps = [START_NS + k * 1_000_000 for k in range(20)]
    stamps += [stamps[-1] + 1000 * 10**9 + k * 1_000_000 for k in range(1, 4)]
    raws = [_message(names, stamp, [0.1 * j + 1e-3 * k for j in range(n)], [0.0] * n)
            for k, stamp in enumerate(stamps)]
    for raw, stamp in zip(raws[:18], stamps):
        reference.python(raw, stamp)
    _warm(tested, fast, raws[:18], START_NS)
    for raw, stamp in zip(raws[18:], stamps[18:]):
        expected = reference.python(raw, stamp)
        assert fast.push(raw, stamp) == FastPathStatus.PUBLISH
        assert expected[0] == 'published'
        _assert_same_buffers(tested.messages, reference.messages, str(stamp))
    assert tested.stream.stats().resets == reference.stream.stats().resets
    assert tested.stream.stats().resets['gap'] == 0


def test_arming_refuses_a_negative_row_index() -> None:
    """
    A negative message index of a joint is refused (as one past the message), nothing armed.

    Before, only too large indices were refused: a negative one read before the message bytes.
    """
    robot = load_description('ur5e')
    n = robot.dof
    computer = make_computer(robot, prefer='compiled')
    assert computer.kernel is not None
    positions, velocities = (CompiledCausalSavitzkyGolay(n, 15, order) for order in (3, 2))
    native = kernel.extension().StreamFastPath(
        computer.kernel.native, positions.native, velocities.native, np.zeros(64, np.uint8),
        b'', b'', b'', b'', 1e4, 1e4, 1e7, 250_000_000, tuple(FastPathStatus),
        lambda time, receive_time, estimate_finite: None)
    merged = (np.zeros(n), np.zeros(n), np.zeros(n, dtype=bool), np.zeros(n, dtype=np.int64))
    size = 64 + 8 * n

    def arm(rows: list[int]) -> None:
        native.arm(size, b'', b'', 40, 0, 0, 0, 0, np.array(rows, dtype=np.int64).tobytes(),
                   bytes(n), *merged, START_NS, START_NS)

    arm(list(range(n)))
    assert native.armed
    with pytest.raises(ValueError, match=r'rows: joint 2 has the message index -1 \(< 0\)'):
        arm([0, 1, -1, 3, 4, 5])
    assert not native.armed
    with pytest.raises(ValueError, match='value offsets out of range'):
        arm([0, 1, 2, 3, 4, 40])
    assert not native.armed


def test_the_stream_clears_its_merged_arrays_in_place() -> None:
    """
    A reset or a backwards stamp clears the arrays the fast path holds; it never replaces them.

    So no pointer of the C side ever points at a replaced array.
    """
    robot = load_description('ur5e')
    names, n = list(robot.joint_names), robot.dof
    tested = Pipeline.build(robot, StreamConfig(), WrenchFrame.LINK)
    fast = StreamFastPath(tested.stream, tested.computer.kernel, tested.messages)
    raws = [_message(names, START_NS + k * 1_000_000, [0.1 * j for j in range(n)], [0.0] * n)
            for k in range(40)]
    _warm(tested, fast, raws[:20], START_NS)
    steady = tested.stream.steady_state()
    assert steady is not None and fast.armed
    held = (steady.q, steady.qd, steady.measured, steady.time)
    tested.stream.reset()
    assert not held[0].any() and not held[2].any()  # cleared ...
    _warm(tested, fast, raws[:1], START_NS)  # ... and a backwards stamp clears again
    _warm(tested, fast, raws[20:], START_NS)
    again = tested.stream.steady_state()
    assert again is not None and fast.armed
    assert all(a is b for a, b in zip((again.q, again.qd, again.measured, again.time), held))


def test_fast_path_needs_the_compiled_fits() -> None:
    robot = load_description('ur5e')
    stream = JointStream(robot.joint_names)
    computer = make_computer(robot, prefer='compiled')
    messages = SerializedOutputMessages(robot.joint_names, output_topics(robot), WrenchFrame.LINK)
    with pytest.raises(ValueError, match='CompiledCausalSavitzkyGolay'):
        StreamFastPath(stream, computer.kernel, messages)  # type: ignore[arg-type]


# -- in the node (real rclpy and DDS) ---------------------------------------------------------

NODE_MOTION = ([0.1, -1.2, 1.4, -0.5, 1.2, 0.3], [0.3, -0.2, 0.4, 0.5, -0.6, 0.7],
               [1.0, -0.5, 0.8, -1.2, 0.6, 2.0])


def _feed_and_check(ros: Any, node: Any, samples: int) -> None:
    from conftest import (
        assert_outputs_match,
        ConstantAcceleration,
        expected_outputs,
        output_collector,
    )

    robot = node.robot
    motion = ConstantAcceleration(*NODE_MOTION)
    messages, last = motion.messages(list(robot.joint_names), 1000.0, samples)
    collector = output_collector(ros, robot)
    pub = ros.node(f'driver_{id(collector)}').create_publisher(JointState, 'joint_states', 10)
    assert ros.wait_for(lambda: pub.get_subscription_count() > 0 and collector.connected())
    before = node.stream_stats().processed
    ros.feed(node, pub, messages)
    new = node.stream_stats().processed - before
    assert new >= samples - 14  # all but a warm-up
    assert ros.wait_for(lambda: all(len(v) >= new for v in collector.messages.values()))
    q, qd, qdd = motion.at(last)
    expected = expected_outputs(robot, q, qd, qdd, payload=node.payload)
    assert_outputs_match(collector, robot, expected, last, 1e-9)


def test_the_node_publishes_through_the_fast_path_what_pinocchio_computes(ros) -> None:
    """
    Check that the node's inputs after the warm-up go through the fast path, as Pinocchio.

    What it publishes matches Pinocchio; after a payload change the fast path uses the new
    payload.
    """
    from rclpy.parameter import Parameter

    node = ros.kinematics_node(description='ur5e', compute_path='compiled',
                               **{'payload.mass': 1.5, 'payload.com': [0.01, -0.02, 0.05]})
    assert node.publishes_serialized and node._live.fast_path is not None
    _feed_and_check(ros, node, 40)
    assert node._live.fast_path.taken >= 40 - 16  # all after the warm-up and the arming sample
    assert node.set_parameters([Parameter('payload.mass', value=4.0)])[0].successful
    fast = node._live.fast_path
    _feed_and_check(ros, node, 40)
    assert node.payload.mass == 4.0 and fast.taken > 0


def test_the_numpy_path_has_no_fast_path(ros) -> None:
    node = ros.kinematics_node(description='ur5e', compute_path='numpy')
    assert node._live.fast_path is None


def test_the_environment_switch_turns_the_fast_path_off(ros, monkeypatch) -> None:
    from manip_kinematics.ros.live_path import FAST_PATH_SWITCH

    monkeypatch.setenv(FAST_PATH_SWITCH, 'off')
    node = ros.kinematics_node(description='ur5e', compute_path='compiled')
    assert node.compute_path == 'compiled' and node._live.fast_path is None


def test_a_failing_fast_path_is_counted_turned_off_and_the_input_still_published(ros) -> None:
    node = ros.kinematics_node(description='ur5e', compute_path='compiled')

    class Broken:
        taken = 0

        def push(self, raw: bytes, receive_time: int) -> int:
            raise RuntimeError('injected')

        def rearm(self, layout: Any, sampled: bool) -> None:
            raise RuntimeError('injected')

    node._live.fast_path = Broken()
    _feed_and_check(ros, node, 20)  # every input through the Python path, outputs right
    assert node._live.fast_path is None
    assert node.faults['internal_error'] == 1
