"""
The rules of the node's external-load inputs, without DDS.

Which tool wrench a sample uses, refusals, frame names with a prefix, the measured efforts a Sample
carries, the WrenchStamped reader and the serialized layout of the two estimate topics (against
rclpy's serializer).
"""

from __future__ import annotations

import array

from builtin_interfaces.msg import Time
from geometry_msgs.msg import WrenchStamped
from manip_kinematics.model.description import load_description
from manip_kinematics.ros.messages import ExternalOutputMessages
from manip_kinematics.stream.external_loads import (
    FRAME_CACHE_LIMIT,
    parse_wrench_stamped,
    TOOL_WRENCH_HISTORY,
    ToolWrenchBuffer,
)
from manip_kinematics.stream.joint_stream import JointStream, StreamConfig
from manip_kinematics.wire.output_table import external_topics
import numpy as np
import pytest
from rclpy.serialization import deserialize_message, serialize_message
from support.hostile_cdr import hand_wrench_stamped

MS = 1_000_000
START_NS = 1_700_000_000 * 1_000_000_000
ROBOT = load_description('angular_3dof')
WRENCH = np.array([1.0, 2.0, 3.0, 0.1, 0.2, 0.3])


def buffer(prefix: str = '') -> ToolWrenchBuffer:
    return ToolWrenchBuffer(ROBOT, max_age_ns=100 * MS, max_abs=1e7, frame_prefix=prefix)


def test_a_sample_uses_the_newest_wrench_at_or_before_its_stamp_within_max_age():
    tool = buffer()
    assert tool.select(1000 * MS) is None and tool.unused['none_received'] == 1
    for stamp, fz in ((900 * MS, 1.0), (950 * MS, 2.0), (1010 * MS, 3.0)):
        assert tool.offer(stamp, 'gripper', [0, 0, fz, 0, 0, 0]) == ''
    assert tool.select(1000 * MS).values[2] == 2.0  # not the newer one at 1010 ms
    assert tool.select(950 * MS).values[2] == 2.0  # at the stamp itself
    assert tool.select(1010 * MS).values[2] == 3.0
    assert tool.select(1110 * MS).values[2] == 3.0  # exactly max_age old
    assert tool.select(1110 * MS + 1) is None and tool.unused['stale'] == 1
    assert tool.select(899 * MS) is None and tool.unused['ahead'] == 1
    assert tool.used == 4


def test_a_late_wrench_is_placed_by_its_stamp_and_the_history_is_bounded():
    tool = buffer()
    tool.offer(1000 * MS, 'gripper', WRENCH)
    tool.offer(980 * MS, 'forearm', WRENCH)  # arrives after a newer one
    assert tool.select(990 * MS).frame == 'forearm'
    assert tool.select(1000 * MS).frame == 'gripper'
    for k in range(3 * TOOL_WRENCH_HISTORY):
        assert tool.offer(2000 * MS + k, 'base', WRENCH) == ''
    assert tool.held() == TOOL_WRENCH_HISTORY
    assert tool._stamps == sorted(tool._stamps)
    assert tool.evicted == 3 * TOOL_WRENCH_HISTORY + 2 - TOOL_WRENCH_HISTORY
    assert tool.accepted == tool.received == 3 * TOOL_WRENCH_HISTORY + 2


HOUR = 3600 * 1000 * MS


def test_a_wrench_more_than_max_age_after_a_sample_is_refused_when_the_sample_comes():
    tool = buffer()
    assert tool.offer(1000 * MS, 'gripper', WRENCH) == ''
    assert tool.offer(1100 * MS, 'forearm', WRENCH) == ''  # exactly max_age after the sample
    assert tool.offer(1100 * MS + 1, 'base', WRENCH) == ''  # taken, judged by a sample
    assert tool.select(1000 * MS).frame == 'gripper'
    assert tool.refused['future'] == 1 and tool.received == 3 and tool.accepted == 2
    assert tool.last_refusal == (
        'future: stamped 0.1 s after the sample (more than max_age 0.1 s)')
    assert tool.held() == 2 and tool.select(1200 * MS).frame == 'forearm'  # the base one is gone


def test_an_hour_ahead_wrench_does_not_stop_the_later_genuine_ones():
    tool = buffer()
    assert tool.select(1000 * MS) is None
    tool.offer(1000 * MS + HOUR, 'base', WRENCH)
    for k in range(5):
        stamp = 1001 * MS + 10 * k * MS
        assert tool.offer(stamp, 'gripper', [0, 0, k, 0, 0, 0]) == ''
        assert tool.select(stamp + 1 * MS).values[2] == k
    assert tool.used == 5 and tool.refused['future'] == 1


@pytest.mark.parametrize('count', [TOOL_WRENCH_HISTORY, 3 * TOOL_WRENCH_HISTORY])
@pytest.mark.parametrize('genuine_first', [False, True])
def test_a_flood_stamped_ahead_cannot_evict_a_genuine_wrench_once_a_sample_came(
    count, genuine_first
):
    tool = buffer()
    assert tool.offer(990 * MS, 'forearm', WRENCH) == ''
    assert tool.select(995 * MS).frame == 'forearm'
    flood = [(1000 * MS + HOUR + k, 'base') for k in range(count)]
    genuine = [(999 * MS, 'gripper')]
    for stamp, frame in (genuine + flood if genuine_first else flood + genuine):
        assert tool.offer(stamp, frame, WRENCH) == ''
    chosen = tool.select(1000 * MS)
    assert chosen is not None and (chosen.frame, chosen.stamp) == ('gripper', 999 * MS)
    # every wrench is accounted for: refused when the sample came, evicted, or still held
    assert tool.refused['future'] + tool.evicted + tool.held() == tool.received == count + 2
    assert tool.held() == 2  # forearm (superseded now) and gripper


@pytest.mark.parametrize('count', [TOOL_WRENCH_HISTORY, 3 * TOOL_WRENCH_HISTORY])
def test_a_flood_stamped_ahead_before_any_sample_leaves_the_genuine_one_that_follows(count):
    tool = buffer()
    for k in range(count):
        assert tool.offer(1000 * MS + HOUR + k, 'base', WRENCH) == ''  # nothing to judge by yet
    assert tool.offer(999 * MS, 'gripper', WRENCH) == ''
    chosen = tool.select(1000 * MS)
    assert chosen is not None and chosen.frame == 'gripper' and chosen.stamp == 999 * MS
    assert tool.refused['future'] == TOOL_WRENCH_HISTORY - 1  # the rest were evicted
    assert tool.refused['future'] + tool.evicted + tool.held() == tool.received == count + 1


def test_a_full_history_drops_the_wrenches_no_later_sample_can_choose_first():
    tool = buffer()
    for k in range(TOOL_WRENCH_HISTORY):
        tool.offer(1000 * MS + k * MS, 'base', WRENCH)
    assert tool.select(1020 * MS).stamp == 1020 * MS
    for k in range(5):  # newer ones arrive: the superseded older ones leave, oldest first
        tool.offer(1040 * MS + k * MS, 'gripper', WRENCH)
    assert tool.evicted == 5 and tool._stamps[0] == 1005 * MS
    assert tool.select(1021 * MS).stamp == 1021 * MS


def test_the_counts_add_up_and_a_new_period_is_started_in_place():
    tool = buffer()
    period = tool.period
    tool.offer(1000 * MS, 'gripper', WRENCH)
    tool.offer(1000 * MS, 'nowhere', WRENCH)
    tool.select(1000 * MS)
    tool.select(2000 * MS)
    assert (period.refused, period.used, period.unused) == (1, 1, 1)
    tool.start_period()
    assert tool.period is period and (period.refused, period.used, period.unused) == (0, 0, 0)
    assert tool.received == tool.accepted + sum(tool.refused.values())
    tool.clear()
    assert tool.held() == 0 and tool.select(1000 * MS) is None
    assert tool.unused['none_received'] == 1 and tool.used == 1  # lifetime counts stay


@pytest.mark.parametrize(
    ('values', 'reason'),
    [([np.nan, 0, 0, 0, 0, 0], 'non_finite'), ([0, 0, 0, 0, 0, np.inf], 'non_finite'),
     ([0, 0, 2e7, 0, 0, 0], 'absurd_magnitude')],
)
def test_bad_values_are_refused_with_their_reason(values, reason):
    tool = buffer()
    refusal = tool.offer(1000 * MS, 'gripper', values)
    assert refusal.startswith(reason)
    assert tool.refused[reason] == 1 and tool.received == 1
    assert tool.select(1000 * MS) is None  # nothing was kept


def test_frames_carry_the_prefix_and_unknown_ones_are_refused_naming_the_known():
    tool = buffer('left/')
    assert tool.offer(1000 * MS, 'left/upper_arm', WRENCH) == ''
    refusal = tool.offer(1000 * MS, 'upper_arm', WRENCH)
    assert refusal.startswith('unknown_frame')
    for name in ('left/base', 'left/column', 'left/upper_arm', 'left/forearm', 'left/gripper'):
        assert repr(name) in refusal
    assert buffer().offer(0, '', WRENCH).startswith('unknown_frame')


def test_the_frame_lookup_cache_stays_bounded_under_many_names():
    tool = buffer()
    for k in range(10 * FRAME_CACHE_LIMIT):
        tool.offer(k, f'frame_{k}', WRENCH)
    assert len(tool._frames) <= FRAME_CACHE_LIMIT
    assert tool.refused['unknown_frame'] == 10 * FRAME_CACHE_LIMIT
    assert tool.offer(1, 'gripper', WRENCH) == ''  # still looked up correctly


# --- measured efforts on a Sample ------------------------------------------------------------


def _stream_samples(names, efforts_of, count=20, form=list):
    """
    Push ``count`` messages of a constant-velocity motion.

    The efforts of message ``k`` are ``efforts_of(k)`` (in the message's order of ``names``).
    """
    stream = JointStream(ROBOT.joint_names, StreamConfig())
    index = {name: i for i, name in enumerate(ROBOT.joint_names)}
    samples = []
    for k in range(count):
        t = 1.0 + 1e-3 * k
        stamp = START_NS + k * MS
        position = [0.1 * index.get(n, 0) + 0.5 * t for n in names]
        sample = stream.push(
            stamp,
            stamp,
            list(names),
            form('d', position) if form is array.array else position,
            [],
            efforts_of(k),
        )
        if sample is not None:
            samples.append(sample)
    return samples


@pytest.mark.parametrize('form', ['list', 'array', 'ndarray'])
def test_a_sample_carries_the_efforts_in_the_robots_order(form):
    names = ['theta2', 'extra', 'phi', 'theta1']  # reordered, with a joint of other hardware
    values = {'theta2': 3.0, 'extra': 99.0, 'phi': 1.0, 'theta1': 2.0}

    def efforts(k):
        row = [values[n] + k for n in names]
        return {'list': row, 'array': array.array('d', row), 'ndarray': np.array(row)}[form]

    samples = _stream_samples(names, efforts)
    assert samples
    last_k = 19
    np.testing.assert_array_equal(samples[-1].effort, np.array([1.0, 2.0, 3.0]) + last_k)


def test_no_efforts_on_a_sample_when_a_joint_lacks_one():
    assert all(s.effort is None for s in _stream_samples(ROBOT.joint_names, lambda k: []))
    # a message naming two of the three joints: the sample (merged with older values) has none
    stream = JointStream(ROBOT.joint_names, StreamConfig())
    got = []
    for k in range(40):
        t, stamp = 1.0 + 1e-3 * k, START_NS + k * MS
        if k % 2 == 0:
            got.append(
                stream.push(
                    stamp, stamp, ['phi', 'theta1', 'theta2'], [t, t, t], [], [1.0, 2.0, 3.0]
                )
            )
        else:
            got.append(stream.push(stamp, stamp, ['phi', 'theta1'], [t, t], [], [1.0, 2.0]))
    samples = [(k, s) for k, s in enumerate(got) if s is not None]
    assert samples
    assert all((s.effort is None) == (k % 2 == 1) for k, s in samples)


def test_no_efforts_on_a_sample_when_an_effort_is_nan_an_absent_interface():
    """
    A sample carries no efforts when an effort is NaN (an absent interface).

    joint_state_broadcaster fills an absent effort interface with NaN: the message is used,
    the sample carries no efforts; with every effort finite, it does (positive control).
    """
    nan_first = _stream_samples(ROBOT.joint_names, lambda k: [np.nan, 2.0, 3.0])
    assert nan_first and all(s.effort is None for s in nan_first)
    finite = _stream_samples(ROBOT.joint_names, lambda k: [1.0, 2.0, 3.0])
    assert finite and all(s.effort is not None for s in finite)


# --- bytes ------------------------------------------------------------------------------------


def test_wrench_stamped_reader_matches_rclpys_serializer():
    for frame_id in ('', 'a', 'tool0', 'left/wrist_3_link_with_a_long_name', 'ü'):
        message = WrenchStamped()
        message.header.stamp = Time(sec=1_700_000_123, nanosec=456_789)
        message.header.frame_id = frame_id
        message.wrench.force.x, message.wrench.force.y, message.wrench.force.z = 1.5, -2.5, 3.5
        message.wrench.torque.x, message.wrench.torque.y, message.wrench.torque.z = (
            0.25,
            -0.5,
            0.75,
        )
        sec, nanosec, frame, values = parse_wrench_stamped(serialize_message(message))
        assert (sec, nanosec, frame) == (1_700_000_123, 456_789, frame_id)
        np.testing.assert_array_equal(values, [1.5, -2.5, 3.5, 0.25, -0.5, 0.75])


@pytest.mark.parametrize(
    'raw',
    [b'\x00\x01\x00\x00', b'\x00\x01\x00\x00' + bytes(11),
     b'\x00\x01\x00\x00' + bytes(8) + b'\xff\xff\xff\x00' + bytes(60)],
)
def test_wrench_stamped_reader_refuses_truncated_bytes(raw):
    with pytest.raises(ValueError):
        parse_wrench_stamped(raw)


@pytest.mark.parametrize('frame_id', [b'gripper', b'grip\x00per\x00', b'gripper\x00\x00', b''])
def test_wrench_stamped_reader_leaves_a_frame_id_without_its_one_nul_to_rclpy(frame_id):
    raw = hand_wrench_stamped(frame_id, list(WRENCH), (1, 2))
    with pytest.raises(ValueError, match='string in WrenchStamped frame_id'):
        parse_wrench_stamped(raw)


def test_wrench_stamped_reader_leaves_other_encodings_to_rclpy():
    assert parse_wrench_stamped(b'\x00\x00\x00\x00' + bytes(60)) is None  # big-endian CDR


@pytest.mark.parametrize('name', ['angular_3dof', 'ur5e'])
def test_estimate_topics_serialized_layout_matches_rclpy(name):
    robot = load_description(name)
    topics = external_topics(robot, 'arm/')
    rng = np.random.default_rng(3)
    values = rng.normal(size=6), *rng.normal(size=(3, robot.dof))
    for subset in (topics, topics[:1], topics[1:]):
        serialized = ExternalOutputMessages(robot.joint_names, subset)
        objects = ExternalOutputMessages(robot.joint_names, subset, serialized=False)
        for form in (serialized, objects):
            form.fill(Time(sec=7, nanosec=8), *values)
        for payload, message in zip(serialized.payloads(), objects.payloads(), strict=True):
            assert deserialize_message(payload, type(message)) == message


def test_apply_takes_outputs_with_spare_rows_as_the_compiled_path_hands_them_out():
    """
    The tool wrench goes into the used rows of outputs with spare rows.

    The compiled path's outputs are views of a buffer with room for 8 samples; a backlog of
    3 uses the first 3 rows. The tool wrench must go into those, not fail on the shapes.
    """
    from manip_kinematics.method.outputs import compute_outputs, Outputs
    from manip_kinematics.stream.external_loads import ExternalLoads

    rng = np.random.default_rng(4)
    q, qd, qdd = rng.normal(size=(3, 8, ROBOT.dof))
    spare = compute_outputs(ROBOT, q, qd, qdd)  # 8 rows, as the buffer
    exact = compute_outputs(ROBOT, q[:3], qd[:3], qdd[:3])
    tool = buffer()
    tool.offer(0, 'gripper', WRENCH)
    stamps = [1, 2, 3]
    with_spare, _ = ExternalLoads(ROBOT, tool, estimate=False).apply(
        spare, q[:3], stamps, [None] * 3
    )
    tool2 = buffer()
    tool2.offer(0, 'gripper', WRENCH)
    want, _ = ExternalLoads(ROBOT, tool2, estimate=False).apply(exact, q[:3], stamps, [None] * 3)
    np.testing.assert_allclose(with_spare.reactions.effort[:3], want.reactions.effort, atol=1e-12)
    assert isinstance(with_spare, Outputs)
