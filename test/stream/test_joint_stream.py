"""
JointStream: validation, merging, time rules and estimates against closed-form motions.

Every rule is exercised with the message fields in each form the stream meets: Python lists
(the Python API), ``array('d')`` (rclpy's message fields) and read-only float64 ndarrays (the
node's views of the raw CDR bytes), so the vectorised fast path and the per-value rules are both
held to the same results.
"""

from __future__ import annotations

import array
import math

from manip_kinematics.errors import JointStateError
from manip_kinematics.stream.estimation import CausalKalman
from manip_kinematics.stream.joint_stream import JointStream, KALMAN_WARMUP, Sample, StreamConfig
from manip_kinematics.stream.rules import JointStateRules
from manip_kinematics.stream.rules import REJECTION_REASONS, WIRE_REJECTION_REASONS
from manip_kinematics.timestamps import stamp_ns
import numpy as np
import pytest

NS = 1_000_000_000
EPOCH = 1_700_000_000 * NS  # wall-clock stamps, integer ns as the stream takes them
PERIOD = 1_000_000  # ns, 1 kHz
JITTER = 0.3  # fraction of PERIOD, uniform +-
EXACT = 1e-8  # absolute tolerance, "exact to rounding"
NAMES = ('shoulder', 'elbow', 'wrist')
ACCELERATION = np.array([2.0, -3.5, 0.7])  # rad/s^2, constant
VELOCITY0 = np.array([0.4, 1.1, -0.2])  # rad/s at EPOCH
POSITION0 = np.array([0.3, -0.1, 1.2])  # rad at EPOCH
ACCURACY_TARGET = 0.01  # acceleration error / amplitude at 1 kHz on a smooth motion
WINDOW = StreamConfig().window
#: Forms of a message's float fields: Python list, rclpy's array('d'), the node's ndarray views.
FORMS = ('list', 'array', 'ndarray')
#: The reasons JointStream.push itself finds (the wire-level ones are counted by refuse()).
PUSH_REASONS = tuple(r for r in REJECTION_REASONS if r not in WIRE_REJECTION_REASONS)


@pytest.fixture(params=FORMS)
def form(request) -> str:
    return request.param


def as_form(values, form: str):
    """``values`` as the field type ``form`` names (``list`` keeps non-numbers as they are)."""
    if form == 'list':
        return list(values)
    if form == 'array':
        return array.array('d', values)
    view = np.array(values, dtype=np.float64)
    view.flags.writeable = False  # like np.frombuffer over the received bytes
    return view


def ns(seconds: float) -> int:
    return round(seconds * NS)


def seconds(t: int) -> float:
    """Seconds from EPOCH to the stamp ``t`` (ns), the exact integer difference first."""
    return (t - EPOCH) / NS


def motion(local: float) -> tuple[np.ndarray, np.ndarray]:
    """Constant-acceleration motion: (q, qd) at ``local`` seconds after EPOCH."""
    return (
        POSITION0 + VELOCITY0 * local + 0.5 * ACCELERATION * local**2,
        VELOCITY0 + ACCELERATION * local,
    )


def stamps(count: int, seed: int = 0, start: int = EPOCH + NS) -> list[int]:
    """Return ``count`` increasing times (ns) about PERIOD apart, with jitter."""
    rng = np.random.default_rng(seed)
    steps = np.round(PERIOD * (1.0 + rng.uniform(-JITTER, JITTER, count))).astype(np.int64)
    return [start + int(x) for x in np.cumsum(steps)]


def push_motion(stream: JointStream, t: int, with_velocity: bool = True, names=NAMES,
                form: str = 'list') -> Sample | None:
    q, qd = motion(seconds(t))
    index = [NAMES.index(n) for n in names]
    velocity = qd[index].tolist() if with_velocity else []
    fields = (q[index].tolist(), velocity, [])
    return stream.push(t, t, list(names), *(as_form(f, form) for f in fields))


def assert_exact(sample: Sample) -> None:
    q, qd = motion(seconds(sample.stamp))
    np.testing.assert_allclose(sample.q, q, rtol=0, atol=EXACT)
    np.testing.assert_allclose(sample.qd, qd, rtol=0, atol=EXACT)
    np.testing.assert_allclose(sample.qdd, ACCELERATION, rtol=0, atol=EXACT)


# -- estimates -----------------------------------------------------------------------------------


@pytest.mark.parametrize(
    'with_velocity', [True, False], ids=['measured_velocity', 'positions_only']
)
def test_stream_estimates_constant_acceleration_exactly_with_epoch_stamps(with_velocity: bool,
                                                                          form) -> None:
    stream = JointStream(NAMES)
    samples = [push_motion(stream, t, with_velocity, form=form) for t in stamps(3 * WINDOW)]
    assert all(s is None for s in samples[: WINDOW - 1])
    ready = [s for s in samples if s is not None]
    assert len(ready) == len(samples) - WINDOW + 1
    for sample in ready:
        assert sample.velocity_estimated is (not with_velocity)
        assert_exact(sample)


def test_default_window_meets_accuracy_target_at_1khz_on_a_sinusoid() -> None:
    omega = 2.0 * math.pi * 2.0  # a 2 Hz motion, 1 rad amplitude
    stream = JointStream(['j'])
    worst = 0.0
    for t in stamps(1000, seed=3, start=EPOCH):
        local = seconds(t)
        sample = stream.push(
            t, t, ['j'], [math.sin(omega * local)], [omega * math.cos(omega * local)], []
        )
        if sample is not None:
            worst = max(worst, abs(sample.qdd[0] + omega**2 * math.sin(omega * local)))
    assert worst <= ACCURACY_TARGET * omega**2


@pytest.mark.parametrize('extra', [math.nan, math.inf, -math.inf, 1e300],
                         ids=['nan', 'inf', '-inf', 'huge'])
def test_stream_orders_joints_by_name_and_ignores_extra_names_whatever_they_carry(form, extra):
    stream = JointStream(NAMES)
    for t in stamps(WINDOW):
        q, qd = motion(seconds(t))
        sample = stream.push(t, t, ['wrist', 'finger', 'shoulder', 'elbow'],
                             as_form([q[2], extra, q[0], q[1]], form),
                             as_form([qd[2], extra, qd[0], qd[1]], form),
                             as_form([0.0, extra, 0.0, 0.0], form))
    assert sample is not None
    assert_exact(sample)
    assert stream.stats().rejected == dict.fromkeys(REJECTION_REASONS, 0)


def test_stream_merges_partial_messages_with_shared_stamps_by_name(form) -> None:
    stream = JointStream(NAMES)
    results = []
    for t in stamps(2 * WINDOW):
        push_motion(stream, t, names=('shoulder',), form=form)
        results.append(push_motion(stream, t, names=('wrist', 'elbow'), form=form))
    ready = [s for s in results if s is not None]
    assert len(ready) == len(results) - WINDOW + 1
    for sample in ready:
        assert_exact(sample)


def test_stream_mixes_measured_and_estimated_velocities_per_joint(form) -> None:
    stream = JointStream(NAMES)
    results = []
    for t in stamps(2 * WINDOW):
        push_motion(stream, t, with_velocity=True, names=('elbow',), form=form)
        results.append(push_motion(stream, t, with_velocity=False, names=('shoulder', 'wrist'),
                                   form=form))
    ready = [s for s in results if s is not None]
    assert len(ready) == len(results) - WINDOW + 1
    for sample in ready:
        assert sample.velocity_estimated
        assert_exact(sample)


def test_stream_waits_for_missing_joints_and_names_them(form) -> None:
    stream = JointStream(NAMES)
    for t in stamps(2 * WINDOW):
        assert push_motion(stream, t, names=('shoulder', 'wrist'), form=form) is None
    assert stream.stats().waiting == 'missing joints: elbow'
    assert stream.stats().processed == 0


def test_stream_holds_back_a_stale_joint_then_warms_up_again_without_a_spike(form) -> None:
    config = StreamConfig()
    stream = JointStream(NAMES, config)
    times = stamps(400)
    stale_from = times[2 * WINDOW]
    outputs = []
    for t in times:
        partial = t > stale_from and t < stale_from + ns(3 * config.max_age)
        names = ('shoulder', 'elbow') if partial else NAMES
        outputs.append((t, push_motion(stream, t, names=names, form=form)))
        if partial and t - stale_from > ns(1.5 * config.max_age):
            assert outputs[-1][1] is None
            assert stream.stats().waiting.startswith('stale joints: wrist')
    assert stream.stats().resets['stale_joints'] == 1
    back = stale_from + ns(3 * config.max_age)
    resumed = [k for k, (t, _) in enumerate(outputs) if t >= back][0]
    assert all(s is None for _, s in outputs[resumed:resumed + WINDOW - 1])
    for _, sample in outputs[resumed + WINDOW - 1:]:
        assert sample is not None
        assert_exact(sample)


# -- time rules ----------------------------------------------------------------------------------


def test_zero_stamp_uses_the_receive_time_and_is_counted(form) -> None:
    stream = JointStream(NAMES)
    for t in stamps(WINDOW):
        q, qd = motion(seconds(t))
        sample = stream.push(0, t, list(NAMES), as_form(q, form), as_form(qd, form), [])
    assert sample is not None
    assert sample.stamp == t
    assert_exact(sample)
    assert stream.stats().zero_stamps == WINDOW


def test_repeated_stamp_is_merged_without_changing_the_estimate(form) -> None:
    stream = JointStream(NAMES)
    for t in stamps(WINDOW + 5):
        first = push_motion(stream, t, form=form)
        again = push_motion(stream, t, form=form)
    assert first is not None and again is not None
    assert again.stamp == first.stamp
    np.testing.assert_array_equal(again.qdd, first.qdd)
    assert_exact(again)


def test_repeated_stamp_with_positions_only_stays_finite() -> None:
    stream = JointStream(['j'])
    for k in range(3 * WINDOW):
        t = EPOCH + (k // 3) * PERIOD  # every stamp three times
        sample = stream.push(t, t, ['j'], [float(k)], [], [])
        if sample is not None:
            assert np.all(np.isfinite(sample.qd)) and np.all(np.isfinite(sample.qdd))


def test_backwards_stamp_resets_the_estimator_then_warms_up_without_a_spike(form) -> None:
    stream = JointStream(NAMES)
    for t in stamps(2 * WINDOW):
        push_motion(stream, t, form=form)
    restart = stamps(2 * WINDOW, seed=1, start=EPOCH + ns(0.5))
    outputs = [push_motion(stream, restart[0], form=form)]
    assert stream.stats().estimator_state == 'reset: stamp_backwards'
    outputs += [push_motion(stream, t, form=form) for t in restart[1:]]
    assert stream.stats().resets['stamp_backwards'] == 1
    assert all(s is None for s in outputs[: WINDOW - 1])
    assert stream.stats().rejected == dict.fromkeys(REJECTION_REASONS, 0)
    for sample in outputs[WINDOW - 1:]:
        assert sample is not None
        assert_exact(sample)


def test_backwards_stamp_of_one_source_forgets_the_other_sources_joints(form) -> None:
    arm, wrist = ['shoulder', 'elbow'], ['wrist']
    stream = JointStream(NAMES)
    for t in stamps(2 * WINDOW):  # two sources on one timeline: samples flow
        push_motion(stream, t, names=arm, form=form)
        push_motion(stream, t, names=wrist, form=form)
    assert stream.stats().processed > 0
    restart = stamps(2 * WINDOW, seed=1, start=EPOCH + ns(0.5))  # the arm's source jumps back
    outputs = [push_motion(stream, t, names=arm, form=form) for t in restart]
    assert stream.stats().resets['stamp_backwards'] == 1
    assert outputs == [None] * len(outputs)  # the wrist's values are from the old timeline
    assert stream.stats().waiting == 'missing joints: wrist'
    later = stamps(2 * WINDOW, seed=2, start=restart[-1])
    samples = []
    for t in later:  # the wrist's source joins the new timeline: samples of new values only
        push_motion(stream, t, names=arm, form=form)
        samples.append(push_motion(stream, t, names=wrist, form=form))  # completes the sample
    assert all(s is None for s in samples[:WINDOW - 1])
    for sample in samples[WINDOW - 1:]:
        assert sample is not None
        assert_exact(sample)


def test_small_backwards_step_of_one_source_resets_the_estimator(form) -> None:
    stream = JointStream(NAMES)
    times = stamps(2 * WINDOW)
    for t in times:
        push_motion(stream, t, form=form)
    assert push_motion(stream, times[-1] - 5 * PERIOD, form=form) is None
    assert stream.stats().resets['stamp_backwards'] == 1
    assert stream.stats().late_merges == 0


def test_late_message_from_another_source_is_merged_without_a_reset(form) -> None:
    delay = 3 * PERIOD // 10  # the wrist's source stamps earlier, is delivered after the arm's
    stream = JointStream(NAMES)
    times = [EPOCH + NS + PERIOD * k for k in range(3 * WINDOW)]  # uniform: the wrist lags purely
    ready = []
    for t in times:
        q, qd = motion(seconds(t))
        ready.append(stream.push(t, t, ['shoulder', 'elbow'], as_form(q[:2], form),
                                 as_form(qd[:2], form), []))
        q, qd = motion(seconds(t - delay))
        late = stream.push(t - delay, t, ['wrist'], as_form([q[2]], form), as_form([qd[2]], form),
                           [])
        assert late is None
    stats = stream.stats()
    assert stats.resets == dict.fromkeys(stats.resets, 0)
    assert stats.late_merges == len(times)  # every wrist message, the first included, is late
    samples = [s for s in ready if s is not None]
    assert len(samples) == len(ready) - WINDOW  # the first arm message has no wrist value yet
    for sample in samples:
        q, qd = motion(seconds(sample.stamp))
        q_wrist, qd_wrist = motion(seconds(sample.stamp - PERIOD - delay))  # the previous late one
        np.testing.assert_allclose(sample.q, [q[0], q[1], q_wrist[2]], rtol=0, atol=EXACT)
        np.testing.assert_allclose(sample.qd, [qd[0], qd[1], qd_wrist[2]], rtol=0, atol=EXACT)
        np.testing.assert_allclose(sample.qdd, ACCELERATION, rtol=0, atol=EXACT)


def test_gap_longer_than_reset_gap_resets_the_estimator(form) -> None:
    config = StreamConfig()
    stream = JointStream(NAMES, config)
    for t in stamps(2 * WINDOW):
        last = push_motion(stream, t, form=form)
    assert last is not None
    after_gap = stamps(WINDOW, seed=2, start=t + ns(2 * config.reset_gap))
    outputs = [push_motion(stream, u, form=form) for u in after_gap]
    assert stream.stats().resets['gap'] == 1
    assert all(s is None for s in outputs[:-1])
    assert outputs[-1] is not None
    assert_exact(outputs[-1])


def test_change_of_velocity_source_resets_the_estimator(form) -> None:
    stream = JointStream(NAMES)
    for t in stamps(2 * WINDOW):
        push_motion(stream, t, with_velocity=True, form=form)
    outputs = [push_motion(stream, u, with_velocity=False, form=form)
               for u in stamps(WINDOW, seed=4, start=t)]
    assert stream.stats().resets['velocity_source_changed'] == 1
    assert all(s is None for s in outputs[:-1])
    assert outputs[-1] is not None and outputs[-1].velocity_estimated
    assert_exact(outputs[-1])


def test_samples_carry_the_input_stamps_exactly_on_any_timeline(form) -> None:
    """
    Integer nanoseconds in, the same integers out.

    Epoch stamps with odd nanoseconds, then a jump back to a sim-time timeline near zero, then one
    far in the future (int32 seconds).
    """
    stream = JointStream(NAMES)
    timelines = [stamps(2 * WINDOW, seed=5, start=EPOCH + 123_456_789),
                 stamps(2 * WINDOW, seed=6, start=7),
                 stamps(2 * WINDOW, seed=7, start=(2**31 - 10) * NS + 999_999_000)]
    for times in timelines:
        got = []
        for t in times:
            q, qd = motion((t - times[0]) / NS)
            got.append(stream.push(t, t, list(NAMES), as_form(q, form), as_form(qd, form),
                                   as_form([], form)))
        assert [s.stamp for s in got if s is not None] == times[WINDOW - 1:]
        assert all(type(s.stamp) is int for s in got if s is not None)
        last = got[-1]
        np.testing.assert_allclose(last.qdd, ACCELERATION, rtol=0, atol=EXACT)
    assert stream.stats().resets['stamp_backwards'] == 1 and stream.stats().resets['gap'] == 1


def test_stamp_ns_is_exact() -> None:
    assert stamp_ns(1_700_000_123, 456_789_001) == 1_700_000_123_456_789_001
    assert stamp_ns(0, 0) == 0


def test_a_one_nanosecond_step_is_the_same_sample_and_two_are_not() -> None:
    stream = JointStream(['j'], StreamConfig(window=4))
    t = EPOCH
    for k in range(8):
        t += PERIOD
        stream.push(t, t, ['j'], [0.1 * k], [1.0], [])
    same = stream.push(t + 1, t + 1, ['j'], [0.5], [1.0], [])
    assert same is not None and same.stamp == t  # merged into the newest sample
    later = stream.push(t + 3, t + 3, ['j'], [0.5], [1.0], [])
    assert later is not None and later.stamp == t + 3


# -- rejections ----------------------------------------------------------------------------------

NAN, INF = math.nan, math.inf
#: (stamp, names, position, velocity, effort, reason): one case per rule, and the NaN/inf cases
#: of each field. Numbers only, so that every case runs in every form.
REJECTIONS = [
    (NS, [], [], [], [], 'empty'),
    (NS, ['shoulder', 'elbow'], [0.1], [], [], 'length_mismatch'),
    (NS, ['shoulder'], [0.1], [0.0, 0.0], [], 'length_mismatch'),
    (NS, ['shoulder'], [0.1], [], [1.0, 2.0], 'length_mismatch'),
    (NS, ['shoulder', 'shoulder'], [0.1, 0.2], [], [], 'duplicate_name'),
    (NS, ['shoulder'], [NAN], [], [], 'non_finite'),
    (NS, ['shoulder'], [INF], [], [], 'non_finite'),
    (NS, ['shoulder', 'elbow'], [0.1, -INF], [NAN, NAN], [NAN, NAN], 'non_finite'),
    (NS, ['shoulder'], [0.1], [INF], [], 'non_finite'),
    (NS, ['shoulder', 'elbow'], [0.1, 0.2], [NAN, -INF], [], 'non_finite'),
    (NS, ['shoulder'], [0.1], [], [INF], 'non_finite'),
    (NS, ['shoulder', 'elbow'], [0.1, 0.2], [0.0, 0.0], [NAN, -INF], 'non_finite'),
    (NAN, ['shoulder'], [0.1], [], [], 'non_finite'),
    (INF, ['shoulder'], [0.1], [], [], 'non_finite'),
    (1.5, ['shoulder'], [0.1], [], [], 'non_finite'),  # not integer nanoseconds
    (-1, ['shoulder'], [0.1], [], [], 'negative_stamp'),
    (-5 * NS + 3, [], [], [], [], 'negative_stamp'),  # checked first
    (NS, ['shoulder'], [2e4], [], [], 'absurd_magnitude'),
    (NS, ['shoulder'], [0.1], [-2e4], [], 'absurd_magnitude'),
    (NS, ['shoulder', 'elbow'], [0.1, 0.2], [NAN, 2e4], [], 'absurd_magnitude'),
    (NS, ['shoulder'], [0.1], [], [2e7], 'absurd_magnitude'),
    (NS, ['shoulder', 'elbow'], [0.1, 0.2], [], [NAN, -2e7], 'absurd_magnitude'),
    (NS, ['finger', 'thumb'], [0.1, 0.2], [], [], 'missing_joints'),
    (NS, ['finger'], [NAN], [INF], [NAN], 'missing_joints'),
    (0, ['finger'], [0.1], [], [], 'missing_joints'),
]


def assert_rejected_alone(stream: JointStream, reason: str, received: int) -> None:
    stats = stream.stats()
    assert stats.rejected[reason] == 1
    assert sum(stats.rejected.values()) == 1
    assert stats.received == received


CASE = ('stamp', 'names', 'position', 'velocity', 'effort', 'reason')


@pytest.mark.parametrize(CASE, REJECTIONS)
def test_stream_rejects_bad_messages_by_reason_and_counts_them(form, stamp, names, position,
                                                               velocity, effort, reason):
    stream = JointStream(NAMES)
    with pytest.raises(JointStateError) as caught:
        stream.push(stamp, NS, names, *(as_form(f, form) for f in (position, velocity, effort)))
    assert caught.value.reason == reason
    assert_rejected_alone(stream, reason, 1)
    stats = stream.stats()
    assert stats.last_receive_time is None  # a rejected message changes no state
    assert stats.zero_stamps == 0


#: The cases whose names a valid message can carry (non-empty, unique, one configured joint).
SAME_LAYOUT_REJECTIONS = [c for c in REJECTIONS
                          if c[1] and len(set(c[1])) == len(c[1]) and set(c[1]) & set(NAMES)]


@pytest.mark.parametrize(CASE, SAME_LAYOUT_REJECTIONS)
def test_stream_rejects_the_same_after_a_valid_message_of_the_same_layout(form, stamp, names,
                                                                          position, velocity,
                                                                          effort, reason):
    """
    After a valid message with the same names the vectorised check is tried first.

    It must refuse what the rules refuse, with the same reason, and leave the state alone.
    """
    stream = JointStream(NAMES)
    good = [0.5] * len(names)
    stream.push(NS // 2, NS // 2, list(names), as_form(good, form),
                as_form(good if velocity else [], form), as_form(good if effort else [], form))
    before = stream.stats()
    with pytest.raises(JointStateError) as caught:
        stream.push(stamp, NS, list(names),
                    *(as_form(f, form) for f in (position, velocity, effort)))
    assert caught.value.reason == reason
    assert_rejected_alone(stream, reason, before.received + 1)
    assert stream.stats().last_receive_time == before.last_receive_time


def test_non_numbers_in_list_fields_are_non_finite() -> None:
    stream = JointStream(NAMES)
    for fields in ((['a'], [], []), ([0.1], [None], []), ([0.1], [], [object()])):
        with pytest.raises(JointStateError) as caught:
            stream.push(NS, NS, ['shoulder'], *fields)
        assert caught.value.reason == 'non_finite'
    assert stream.stats().rejected['non_finite'] == 3


@pytest.mark.parametrize('reason', WIRE_REJECTION_REASONS)
def test_wire_level_rejections_are_counted_like_the_others(reason) -> None:
    stream = JointStream(NAMES)
    stream.refuse(JointStateError(reason, 'found by the caller'))
    assert_rejected_alone(stream, reason, 1)
    with pytest.raises(ValueError, match='unknown rejection reason'):
        stream.refuse(JointStateError('made_up', 'no such rule'))


# -- ros2_control's joint_state_broadcaster: NaN marks an absent interface ------------------------


def broadcaster_push(stream: JointStream, t: float, form: str, velocity_nan=(), effort_nan=True,
                     extra: bool = True) -> Sample | None:
    """
    Push what joint_state_broadcaster publishes for the motion at ``t``.

    Every joint (its names
    sorted, as the broadcaster orders joints from the URDF), velocity NaN for the joints in
    ``velocity_nan`` and effort NaN everywhere (``effort_nan``), plus a gripper finger of other
    hardware whose interfaces are all NaN (``extra``).
    """
    q, qd = motion(seconds(t))
    order = sorted(NAMES)
    names = order + (['finger_joint'] if extra else [])
    index = [NAMES.index(n) for n in order]
    position = q[index].tolist() + ([NAN] if extra else [])
    velocity = [NAN if n in velocity_nan else v for n, v in zip(order, qd[index].tolist())]
    velocity += [NAN] if extra else []
    effort = [NAN if effort_nan else 1.5] * len(names)
    return stream.push(t, t, names, *(as_form(f, form) for f in (position, velocity, effort)))


@pytest.mark.parametrize('effort_nan', [True, False], ids=['effort_nan', 'effort_measured'])
def test_nan_velocities_throughout_are_positions_only(form, effort_nan) -> None:
    """
    Check position-only hardware: velocity all NaN is the same as no velocity array.

    It gives the very samples of a message without a velocity array, and diagnostics can name
    every joint as estimated.
    """
    nan_stream, plain = JointStream(NAMES), JointStream(NAMES)
    times = stamps(3 * WINDOW)
    got = [broadcaster_push(nan_stream, t, form, velocity_nan=NAMES, effort_nan=effort_nan)
           for t in times]
    want = [push_motion(plain, t, with_velocity=False, form=form) for t in times]
    assert [s is None for s in got] == [s is None for s in want]
    ready = [(a, b) for a, b in zip(got, want) if a is not None]
    assert len(ready) == len(times) - WINDOW + 1
    for a, b in ready:
        for left, right in ((a.q, b.q), (a.qd, b.qd), (a.qdd, b.qdd)):
            np.testing.assert_array_equal(left, right)
        assert a.velocity_estimated and a.estimated_joints == NAMES
        assert_exact(a)
    assert nan_stream.stats().estimated_joints == NAMES
    assert nan_stream.stats().rejected == dict.fromkeys(REJECTION_REASONS, 0)


def test_nan_effort_is_ignored(form) -> None:
    with_nan, without = JointStream(NAMES), JointStream(NAMES)
    for t in stamps(2 * WINDOW):
        got = broadcaster_push(with_nan, t, form, effort_nan=True, extra=False)
        want = push_motion(without, t, form=form)
    assert got is not None and want is not None
    np.testing.assert_array_equal(got.qdd, want.qdd)
    assert not got.velocity_estimated and got.estimated_joints == ()
    assert_exact(got)


@pytest.mark.parametrize('estimated', [('elbow',), ('shoulder', 'wrist')], ids=['one', 'two'])
def test_nan_velocity_of_some_joints_is_estimated_for_those_joints_only(form, estimated) -> None:
    stream = JointStream(NAMES)
    samples = [broadcaster_push(stream, t, form, velocity_nan=estimated)
               for t in stamps(3 * WINDOW)]
    ready = [s for s in samples if s is not None]
    assert len(ready) == len(samples) - WINDOW + 1
    measured = [i for i, n in enumerate(NAMES) if n not in estimated]
    for sample in ready:
        assert sample.velocity_estimated
        assert sample.estimated_joints == tuple(n for n in NAMES if n in estimated)
        q, qd = motion(seconds(sample.stamp))
        assert sample.qd[measured].tolist() == qd[measured].tolist()  # the measured values
        assert_exact(sample)
    assert stream.stats().resets == dict.fromkeys(stream.stats().resets, 0)


def test_a_joint_whose_velocity_becomes_nan_switches_to_estimation_after_a_reset(form) -> None:
    stream = JointStream(NAMES)
    times = stamps(4 * WINDOW)
    first = [broadcaster_push(stream, t, form) for t in times[:2 * WINDOW]]
    after = [broadcaster_push(stream, t, form, velocity_nan=('wrist',))
             for t in times[2 * WINDOW:]]
    assert first[-1] is not None and first[-1].estimated_joints == ()
    assert stream.stats().resets['velocity_source_changed'] == 1
    assert all(s is None for s in after[:WINDOW - 1])  # held back: a new window, no spike
    for sample in after[WINDOW - 1:]:
        assert sample is not None and sample.estimated_joints == ('wrist',)
        assert_exact(sample)


def test_rejected_message_does_not_disturb_the_estimate(form) -> None:
    stream = JointStream(NAMES)
    times = stamps(2 * WINDOW)
    for k, t in enumerate(times):
        if k == WINDOW + 3:
            with pytest.raises(JointStateError):
                stream.push(t, t, list(NAMES), [0.0, math.nan, 0.0], [], [])
        sample = push_motion(stream, t, form=form)
    assert sample is not None
    assert_exact(sample)


def test_fuzzed_messages_raise_only_joint_state_errors_and_never_output_non_finite_values() -> (
    None
):
    rng = np.random.default_rng(7)
    pool = list(NAMES) + ['extra', '', 'shoulder']
    specials = [math.nan, math.inf, -math.inf, 0.0, 1e300, -1e-300, 5e-324, 1e4, 'x', None]
    stream = JointStream(NAMES, StreamConfig(window=5))
    t = EPOCH
    published = 0
    for _ in range(3000):
        t += int(rng.choice([PERIOD, PERIOD, 0, -ns(0.01), NS, 1, 2, 3]))
        count = int(rng.integers(0, 5))
        names = list(rng.choice(pool, size=count)) if count else []

        def values(length: int) -> list:
            return [
                (
                    specials[int(rng.integers(len(specials)))]
                    if rng.random() < 0.05
                    else float(rng.normal(scale=3.0))
                )
                for _ in range(length)
            ]

        lengths = [
            count + int(rng.integers(-1, 2)) if rng.random() < 0.1 else count for _ in range(3)
        ]
        velocity = values(max(lengths[1], 0)) if rng.random() < 0.5 else []
        effort = values(max(lengths[2], 0)) if rng.random() < 0.3 else []
        event = rng.random()
        stamp = 0 if event < 0.05 else (math.nan if event < 0.06 else (-t if event < 0.07 else t))
        try:
            sample = stream.push(stamp, t, names, values(max(lengths[0], 0)), velocity, effort)
        except JointStateError as error:
            assert error.reason in REJECTION_REASONS
            continue
        if sample is not None:
            published += 1
            for values in (sample.q, sample.qd, sample.qdd):
                assert values.shape == (3,) and np.all(np.isfinite(values))
    stats = stream.stats()
    assert stats.received == 3000
    assert stats.processed == published
    assert all(stats.rejected[r] > 0 for r in PUSH_REASONS)


def test_fast_validation_of_float_arrays_agrees_with_the_full_rules(monkeypatch) -> None:
    """
    Check the vectorised check on array('d') fields and views of the raw bytes.

    rclpy delivers array('d') fields and the node views of the raw bytes.

    The vectorised check must give exactly what the per-value rules give for lists, sample for
    sample and rejection for rejection, and must be taken; with the broadcaster's NaN for absent
    velocities and efforts (all of them, or some joints') as well.
    """
    rng = np.random.default_rng(11)
    taken = []
    original = JointStateRules.validate_fast

    def counting(self, *args):
        result = original(self, *args)
        taken.append(result is not None)
        return result

    monkeypatch.setattr(JointStateRules, 'validate_fast', counting)
    streams = {form: JointStream(NAMES, StreamConfig(window=5)) for form in FORMS}
    layouts = [list(NAMES), ['wrist', 'shoulder', 'elbow'], ['extra', *NAMES], ['elbow', 'wrist']]
    specials = [math.nan, math.inf, -math.inf, 2e4, -3e7]
    t = EPOCH
    outcomes = estimated = 0
    with_velocity, nan_velocity = True, 0
    for _ in range(4000):
        t += int(rng.choice([PERIOD] * 20 + [0, -2 * PERIOD]))
        names = layouts[0] if rng.random() < 0.8 else layouts[int(rng.integers(len(layouts)))]
        fields = [rng.normal(scale=2.0, size=len(names)).tolist() for _ in range(3)]
        for field in fields:
            if rng.random() < 0.03:
                field[int(rng.integers(len(field)))] = specials[int(rng.integers(len(specials)))]
        if rng.random() < 0.01:
            with_velocity = not with_velocity
        if not with_velocity:
            fields[1] = []
        if rng.random() < 0.01:
            nan_velocity = int(rng.integers(4))  # the broadcaster's absent velocities change
        if fields[1] and nan_velocity:
            first = [k for k, n in enumerate(names) if n == NAMES[0]]
            picked = range(len(names)) if nan_velocity == 3 else first
            for k in picked:
                fields[1][k] = math.nan
        if rng.random() < 0.7:
            fields[2] = []
        elif rng.random() < 0.5:
            fields[2] = [math.nan] * len(names)
        if rng.random() < 0.02:
            fields[0] = fields[0][:-1]
        results = []
        for form, stream in streams.items():
            try:
                results.append(stream.push(t, t, list(names), *(as_form(f, form) for f in fields)))
            except JointStateError as error:
                results.append(error.reason)
        by_lists = results[0]
        if isinstance(by_lists, Sample):
            for other in results[1:]:
                assert isinstance(other, Sample)
                for key in ('q', 'qd', 'qdd'):
                    np.testing.assert_array_equal(getattr(by_lists, key), getattr(other, key))
                assert by_lists.stamp == other.stamp
                assert by_lists.estimated_joints == other.estimated_joints
            outcomes += 1
            estimated += bool(by_lists.estimated_joints)
        else:
            assert results[1:] == [by_lists] * 2
    assert outcomes > 1000 and estimated > 100
    stats = [stream.stats() for stream in streams.values()]
    assert stats[1:] == stats[:1] * 2
    assert sum(taken) > 4000  # most array messages took the vectorised check


def test_broadcaster_messages_with_nan_take_the_vectorised_check(monkeypatch) -> None:
    """
    Position-only hardware sends NaN velocities in every message.

    They must not fall back to the per-value rules (the 1 kHz path), and neither must NaN efforts
    or a NaN finger.
    """
    outcomes = []
    original = JointStateRules.validate_fast

    def recording(self, *args):
        result = original(self, *args)
        outcomes.append(result is not None)
        return result

    monkeypatch.setattr(JointStateRules, 'validate_fast', recording)
    for velocity_nan in ((), ('elbow',), NAMES):
        stream = JointStream(NAMES)
        outcomes.clear()
        for t in stamps(2 * WINDOW):
            broadcaster_push(stream, t, 'ndarray', velocity_nan=velocity_nan)
        # the first message sets the layout
        assert outcomes == [False] + [True] * (2 * WINDOW - 1), velocity_nan


# -- stats and configuration ---------------------------------------------------------------------


def test_stats_report_rate_freshness_and_warm_up(form) -> None:
    stream = JointStream(NAMES)
    assert stream.stats().freshest_age(5 * NS) is None
    for k, t in enumerate(stamps(2 * WINDOW)):
        push_motion(stream, t, form=form)
        if k == 2:
            assert stream.stats().estimator_state == f'warming 3/{WINDOW}'
            assert stream.stats().waiting == f'estimator warming 3/{WINDOW}'
    stats = stream.stats()
    assert stats.estimator_state == 'warm' and stats.waiting == ''
    assert stats.input_rate_hz == pytest.approx(NS / PERIOD, rel=0.05)
    assert stats.freshest_age(t + NS // 2) == pytest.approx(0.5)


@pytest.mark.parametrize(
    ('config', 'match'),
    [
        (StreamConfig(window=3, order=2), 'window'),
        (StreamConfig(order=0), 'order'),
        (StreamConfig(max_age=0.0), 'max_age'),
        (StreamConfig(reset_gap=math.nan), 'reset_gap'),
        (StreamConfig(estimator='ekf'), "estimator must be one of savgol, kalman, got 'ekf'"),
        (StreamConfig(estimator='kalman', order=1),
         'order must be an integer >= 2 with the kalman estimator, got 1'),
        (StreamConfig(estimator='kalman', process_noise=-1.0),
         'process_noise must be a finite number > 0, got -1.0'),
        (StreamConfig(estimator='kalman', position_noise=0.0), 'position_noise'),
        (StreamConfig(estimator='kalman', velocity_noise=math.nan), 'velocity_noise'),
    ],
)
def test_stream_rejects_invalid_configuration(config: StreamConfig, match: str) -> None:
    with pytest.raises(ValueError, match=match):
        JointStream(NAMES, config)


def test_configuration_problems_name_their_field_as_the_path() -> None:
    problems = StreamConfig(window=3, order=2, max_age=0.0).problems()
    assert [(p.path, p.message) for p in problems] == [
        ('window', 'must be an integer >= order + 2 = 4, got 3'),
        ('max_age', 'must be a finite number > 0, got 0.0'),
    ]
    with pytest.raises(ValueError) as raised:
        JointStream(NAMES, StreamConfig(window=3, order=2, max_age=0.0))
    assert str(raised.value) == (
        'invalid StreamConfig: window must be an integer >= order + 2 = 4, '
        'got 3; max_age must be a finite number > 0, got 0.0'
    )


def test_stream_rejects_duplicate_configured_joint_names() -> None:
    with pytest.raises(ValueError, match='unique'):
        JointStream(['a', 'a'])


# --- estimator: kalman ---------------------------------------------------------------------


def _cubic(tl: float) -> tuple[list[float], list[float], list[float]]:
    """q, qd, qdd of cubic joint motions at local time ``tl`` (s)."""
    q = [0.2 + tl - 0.5 * tl**3, -0.1 + 2.0 * tl**2, 0.4 * tl**3]
    qd = [1.0 - 1.5 * tl**2, 4.0 * tl, 1.2 * tl**2]
    qdd = [-3.0 * tl, 4.0, 2.4 * tl]
    return q, qd, qdd


@pytest.mark.parametrize('measured', [False, True])
def test_kalman_stream_holds_back_its_warm_up_then_is_exact_for_cubic_motion(measured) -> None:
    stream = JointStream(NAMES, StreamConfig(estimator='kalman'))
    assert all(isinstance(f, CausalKalman) for f in stream.estimators)
    rng = np.random.default_rng(3)
    stamps = EPOCH + np.cumsum(PERIOD + rng.integers(-PERIOD // 4, PERIOD // 4, 120))
    published = 0
    for k, stamp in enumerate(stamps.tolist()):
        q, qd, qdd = _cubic((stamp - int(stamps[0])) / NS)
        sample = stream.push(stamp, stamp, NAMES, q, qd if measured else [], [])
        if k + 1 < KALMAN_WARMUP:
            assert sample is None
            assert stream.stats().estimator_state == f'warming {k + 1}/{KALMAN_WARMUP}'
            continue
        assert sample is not None
        published += 1
        np.testing.assert_allclose(sample.qd, qd, rtol=0, atol=1e-6)
        np.testing.assert_allclose(sample.qdd, qdd, rtol=0, atol=1e-6)
    assert published == len(stamps) - KALMAN_WARMUP + 1
    assert stream.stats().estimator_state == 'warm'


def test_kalman_stream_takes_a_new_process_noise_without_a_reset() -> None:
    stream = JointStream(NAMES, StreamConfig(estimator='kalman'))
    for k in range(KALMAN_WARMUP):
        stamp = EPOCH + k * PERIOD
        stream.push(stamp, stamp, NAMES, _cubic(k * PERIOD / NS)[0], [], [])
    stream.set_process_noise(1e4)
    assert stream.config.process_noise == 1e4
    assert all(f.process_noise == 1e4 for f in stream.estimators)
    stamp = EPOCH + KALMAN_WARMUP * PERIOD
    q, qd, qdd = _cubic(KALMAN_WARMUP * PERIOD / NS)
    sample = stream.push(stamp, stamp, NAMES, q, [], [])
    assert sample is not None and stream.stats().resets == dict.fromkeys(stream.stats().resets, 0)
    np.testing.assert_allclose(sample.qdd, qdd, rtol=0, atol=1e-6)


def test_set_process_noise_is_refused_by_name_when_bad_or_without_the_kalman() -> None:
    kalman = JointStream(NAMES, StreamConfig(estimator='kalman'))
    with pytest.raises(ValueError, match=r'process_noise must be a finite number > 0, got 0.0'):
        kalman.set_process_noise(0.0)
    assert kalman.config.process_noise == StreamConfig().process_noise
    with pytest.raises(ValueError, match=r'process_noise applies to the kalman estimator only; '
                                         r'this stream differentiates by savgol'):
        JointStream(NAMES).set_process_noise(10.0)
