"""JointStream: validation, merging, time rules and estimates against closed-form motions."""

from __future__ import annotations

import array
import math

import numpy as np
import pytest

from manip_kinematics.errors import JointStateError
from manip_kinematics.stream import (
    REJECTION_REASONS,
    JointStream,
    Sample,
    StreamConfig,
    stamp_to_seconds,
)

EPOCH = 1.7e9  # s, wall-clock stamps
PERIOD = 1e-3  # s, 1 kHz
JITTER = 0.3  # fraction of PERIOD, uniform +-
EXACT = 1e-8  # absolute tolerance, "exact to rounding"
NAMES = ("shoulder", "elbow", "wrist")
ACCELERATION = np.array([2.0, -3.5, 0.7])  # rad/s^2, constant
VELOCITY0 = np.array([0.4, 1.1, -0.2])  # rad/s at EPOCH
POSITION0 = np.array([0.3, -0.1, 1.2])  # rad at EPOCH
ACCURACY_TARGET = 0.01  # acceleration error / amplitude at 1 kHz on a smooth motion
WINDOW = StreamConfig().window


def motion(local: float) -> tuple[np.ndarray, np.ndarray]:
    """Constant-acceleration motion: (q, qd) at ``local`` seconds after EPOCH."""
    return POSITION0 + VELOCITY0 * local + 0.5 * ACCELERATION * local**2, VELOCITY0 + ACCELERATION * local


def stamps(count: int, seed: int = 0, start: float = EPOCH + 1.0) -> np.ndarray:
    rng = np.random.default_rng(seed)
    return start + np.cumsum(PERIOD * (1.0 + rng.uniform(-JITTER, JITTER, count)))


def push_motion(stream: JointStream, t: float, with_velocity: bool = True, names=NAMES) -> Sample | None:
    q, qd = motion(t - EPOCH)
    index = [NAMES.index(n) for n in names]
    return stream.push(t, t, list(names), q[index].tolist(), qd[index].tolist() if with_velocity else [], [])


def assert_exact(sample: Sample) -> None:
    q, qd = motion(sample.stamp - EPOCH)
    np.testing.assert_allclose(sample.q, q, rtol=0, atol=EXACT)
    np.testing.assert_allclose(sample.qd, qd, rtol=0, atol=EXACT)
    np.testing.assert_allclose(sample.qdd, ACCELERATION, rtol=0, atol=EXACT)


# -- estimates -----------------------------------------------------------------------------------


@pytest.mark.parametrize("with_velocity", [True, False], ids=["measured_velocity", "positions_only"])
def test_stream_estimates_constant_acceleration_exactly_with_epoch_stamps(with_velocity: bool) -> None:
    stream = JointStream(NAMES)
    samples = [push_motion(stream, t, with_velocity) for t in stamps(3 * WINDOW)]
    assert all(s is None for s in samples[: WINDOW - 1])
    ready = [s for s in samples if s is not None]
    assert len(ready) == len(samples) - WINDOW + 1
    for sample in ready:
        assert sample.velocity_estimated is (not with_velocity)
        assert_exact(sample)


def test_default_window_meets_accuracy_target_at_1khz_on_a_sinusoid() -> None:
    omega = 2.0 * math.pi * 2.0  # a 2 Hz motion, 1 rad amplitude
    stream = JointStream(["j"])
    worst = 0.0
    for t in stamps(1000, seed=3, start=EPOCH):
        local = t - EPOCH
        sample = stream.push(t, t, ["j"], [math.sin(omega * local)], [omega * math.cos(omega * local)], [])
        if sample is not None:
            worst = max(worst, abs(sample.qdd[0] + omega**2 * math.sin(omega * local)))
    assert worst <= ACCURACY_TARGET * omega**2


def test_stream_orders_joints_by_the_description_and_ignores_extra_names() -> None:
    stream = JointStream(NAMES)
    for t in stamps(WINDOW):
        q, qd = motion(t - EPOCH)
        sample = stream.push(
            t, t, ["wrist", "finger", "shoulder", "elbow"], [q[2], np.nan, q[0], q[1]], [qd[2], 1e9, qd[0], qd[1]], []
        )
    assert sample is not None
    assert_exact(sample)


def test_stream_merges_partial_messages_with_shared_stamps_by_name() -> None:
    stream = JointStream(NAMES)
    results = []
    for t in stamps(2 * WINDOW):
        push_motion(stream, t, names=("shoulder",))
        results.append(push_motion(stream, t, names=("wrist", "elbow")))
    ready = [s for s in results if s is not None]
    assert len(ready) == len(results) - WINDOW + 1
    for sample in ready:
        assert_exact(sample)


def test_stream_mixes_measured_and_estimated_velocities_per_joint() -> None:
    stream = JointStream(NAMES)
    results = []
    for t in stamps(2 * WINDOW):
        push_motion(stream, t, with_velocity=True, names=("elbow",))
        results.append(push_motion(stream, t, with_velocity=False, names=("shoulder", "wrist")))
    ready = [s for s in results if s is not None]
    assert len(ready) == len(results) - WINDOW + 1
    for sample in ready:
        assert sample.velocity_estimated
        assert_exact(sample)


def test_stream_waits_for_missing_joints_and_names_them() -> None:
    stream = JointStream(NAMES)
    for t in stamps(2 * WINDOW):
        assert push_motion(stream, t, names=("shoulder", "wrist")) is None
    assert stream.stats().waiting == "missing joints: elbow"
    assert stream.stats().processed == 0


def test_stream_holds_back_a_stale_joint_then_warms_up_again_without_a_spike() -> None:
    config = StreamConfig()
    stream = JointStream(NAMES, config)
    times = stamps(400)
    stale_from = times[2 * WINDOW]
    outputs = []
    for t in times:
        partial = t > stale_from and t < stale_from + 3 * config.max_age
        outputs.append((t, push_motion(stream, t, names=("shoulder", "elbow") if partial else NAMES)))
        if partial and t - stale_from > 1.5 * config.max_age:
            assert outputs[-1][1] is None
            assert stream.stats().waiting.startswith("stale joints: wrist")
    assert stream.stats().resets["stale_joints"] == 1
    resumed = [k for k, (t, _) in enumerate(outputs) if t >= stale_from + 3 * config.max_age][0]
    assert all(s is None for _, s in outputs[resumed : resumed + WINDOW - 1])
    for _, sample in outputs[resumed + WINDOW - 1 :]:
        assert sample is not None
        assert_exact(sample)


# -- time rules ----------------------------------------------------------------------------------


def test_zero_stamp_uses_the_receive_time_and_is_counted() -> None:
    stream = JointStream(NAMES)
    for t in stamps(WINDOW):
        q, qd = motion(t - EPOCH)
        sample = stream.push(0.0, t, list(NAMES), q.tolist(), qd.tolist(), [])
    assert sample is not None
    assert sample.stamp == t
    assert_exact(sample)
    assert stream.stats().zero_stamps == WINDOW


def test_repeated_stamp_is_merged_without_changing_the_estimate() -> None:
    stream = JointStream(NAMES)
    for t in stamps(WINDOW + 5):
        first = push_motion(stream, t)
        again = push_motion(stream, t)
    assert first is not None and again is not None
    assert again.stamp == first.stamp
    np.testing.assert_array_equal(again.qdd, first.qdd)
    assert_exact(again)


def test_repeated_stamp_with_positions_only_stays_finite() -> None:
    stream = JointStream(["j"])
    for k in range(3 * WINDOW):
        t = EPOCH + (k // 3) * PERIOD  # every stamp three times
        sample = stream.push(t, t, ["j"], [float(k)], [], [])
        if sample is not None:
            assert np.all(np.isfinite(sample.qd)) and np.all(np.isfinite(sample.qdd))


def test_backwards_stamp_resets_the_estimator_then_warms_up_without_a_spike() -> None:
    stream = JointStream(NAMES)
    for t in stamps(2 * WINDOW):
        push_motion(stream, t)
    restart = stamps(2 * WINDOW, seed=1, start=EPOCH + 0.5)
    outputs = [push_motion(stream, restart[0])]
    assert stream.stats().estimator_state == "reset: stamp_backwards"
    outputs += [push_motion(stream, t) for t in restart[1:]]
    assert stream.stats().resets["stamp_backwards"] == 1
    assert all(s is None for s in outputs[: WINDOW - 1])
    assert stream.stats().rejected == dict.fromkeys(REJECTION_REASONS, 0)
    for sample in outputs[WINDOW - 1 :]:
        assert sample is not None
        assert_exact(sample)


def test_small_backwards_step_of_one_source_resets_the_estimator() -> None:
    stream = JointStream(NAMES)
    times = stamps(2 * WINDOW)
    for t in times:
        push_motion(stream, t)
    assert push_motion(stream, times[-1] - 5 * PERIOD) is None
    assert stream.stats().resets["stamp_backwards"] == 1
    assert stream.stats().late_merges == 0


def test_late_message_from_another_source_is_merged_without_a_reset() -> None:
    delay = 0.3 * PERIOD  # the wrist source stamps earlier and is delivered after the arm's message
    stream = JointStream(NAMES)
    times = 1.0 + PERIOD * np.arange(3 * WINDOW)  # uniform: the held wrist is a pure time shift
    ready = []
    for t in times:
        q, qd = motion(t)
        ready.append(stream.push(t, t, ["shoulder", "elbow"], q[:2].tolist(), qd[:2].tolist(), []))
        q, qd = motion(t - delay)
        assert stream.push(t - delay, t, ["wrist"], [q[2]], [qd[2]], []) is None
    stats = stream.stats()
    assert stats.resets == dict.fromkeys(stats.resets, 0)
    assert stats.late_merges == len(times)  # every wrist message, the first included, is late
    samples = [s for s in ready if s is not None]
    assert len(samples) == len(ready) - WINDOW  # the first arm message has no wrist value yet
    for sample in samples:
        q, qd = motion(sample.stamp)
        q_wrist, qd_wrist = motion(sample.stamp - PERIOD - delay)  # from the previous late message
        np.testing.assert_allclose(sample.q, [q[0], q[1], q_wrist[2]], rtol=0, atol=EXACT)
        np.testing.assert_allclose(sample.qd, [qd[0], qd[1], qd_wrist[2]], rtol=0, atol=EXACT)
        np.testing.assert_allclose(sample.qdd, ACCELERATION, rtol=0, atol=EXACT)


def test_gap_longer_than_reset_gap_resets_the_estimator() -> None:
    config = StreamConfig()
    stream = JointStream(NAMES, config)
    for t in stamps(2 * WINDOW):
        last = push_motion(stream, t)
    assert last is not None
    after_gap = stamps(WINDOW, seed=2, start=t + 2 * config.reset_gap)
    outputs = [push_motion(stream, u) for u in after_gap]
    assert stream.stats().resets["gap"] == 1
    assert all(s is None for s in outputs[:-1])
    assert outputs[-1] is not None
    assert_exact(outputs[-1])


def test_change_of_velocity_source_resets_the_estimator() -> None:
    stream = JointStream(NAMES)
    for t in stamps(2 * WINDOW):
        push_motion(stream, t, with_velocity=True)
    outputs = [push_motion(stream, t, with_velocity=False) for t in stamps(WINDOW, seed=4, start=t)]
    assert stream.stats().resets["velocity_source_changed"] == 1
    assert all(s is None for s in outputs[:-1])
    assert outputs[-1] is not None and outputs[-1].velocity_estimated
    assert_exact(outputs[-1])


def test_stamp_to_seconds_keeps_nanoseconds_of_epoch_stamps() -> None:
    assert stamp_to_seconds(1_700_000_123, 456_789_001, epoch_sec=1_700_000_000) == pytest.approx(123.456789001, abs=1e-12)
    assert stamp_to_seconds(0, 0, epoch_sec=1_700_000_000) == 0.0


# -- rejections ----------------------------------------------------------------------------------

GOOD = (["shoulder", "elbow", "wrist"], [0.1, 0.2, 0.3], [0.0, 0.0, 0.0], [])


@pytest.mark.parametrize(
    ("stamp", "names", "position", "velocity", "effort", "reason"),
    [
        (1.0, [], [], [], [], "empty"),
        (1.0, ["shoulder", "elbow"], [0.1], [], [], "length_mismatch"),
        (1.0, ["shoulder"], [0.1], [0.0, 0.0], [], "length_mismatch"),
        (1.0, ["shoulder"], [0.1], [], [1.0, 2.0], "length_mismatch"),
        (1.0, ["shoulder", "shoulder"], [0.1, 0.2], [], [], "duplicate_name"),
        (1.0, ["shoulder"], [math.nan], [], [], "non_finite"),
        (1.0, ["shoulder"], [0.1], [math.inf], [], "non_finite"),
        (1.0, ["shoulder"], [0.1], [], [math.nan], "non_finite"),
        (math.nan, ["shoulder"], [0.1], [], [], "non_finite"),
        (1.0, ["shoulder"], ["a"], [], [], "non_finite"),
        (1.0, ["shoulder"], [2e4], [], [], "absurd_magnitude"),
        (1.0, ["shoulder"], [0.1], [-2e4], [], "absurd_magnitude"),
        (1.0, ["shoulder"], [0.1], [], [2e7], "absurd_magnitude"),
        (1.0, ["finger", "thumb"], [0.1, 0.2], [], [], "missing_joints"),
        (0.0, ["finger"], [0.1], [], [], "missing_joints"),
    ],
)
def test_stream_rejects_bad_messages_by_reason_and_counts_them(stamp, names, position, velocity, effort, reason) -> None:
    stream = JointStream(NAMES)
    with pytest.raises(JointStateError) as caught:
        stream.push(stamp, 1.0, names, position, velocity, effort)
    assert caught.value.reason == reason
    stats = stream.stats()
    assert stats.rejected[reason] == 1
    assert sum(stats.rejected.values()) == 1
    assert stats.received == 1
    assert stats.last_receive_time is None  # a rejected message changes no state
    assert stats.zero_stamps == 0


def test_rejected_message_does_not_disturb_the_estimate() -> None:
    stream = JointStream(NAMES)
    times = stamps(2 * WINDOW)
    for k, t in enumerate(times):
        if k == WINDOW + 3:
            with pytest.raises(JointStateError):
                stream.push(t, t, list(NAMES), [0.0, math.nan, 0.0], [], [])
        sample = push_motion(stream, t)
    assert sample is not None
    assert_exact(sample)


def test_fuzzed_messages_raise_only_joint_state_errors_and_never_output_non_finite_values() -> None:
    rng = np.random.default_rng(7)
    pool = list(NAMES) + ["extra", "", "shoulder"]
    specials = [math.nan, math.inf, -math.inf, 0.0, 1e300, -1e-300, 5e-324, 1e4, "x", None]
    stream = JointStream(NAMES, StreamConfig(window=5))
    t = EPOCH
    published = 0
    for _ in range(3000):
        t += float(rng.choice([PERIOD, PERIOD, 0.0, -0.01, 1.0, 1e-12, 1e-10, 1.5e-9, 3e-9]))
        count = int(rng.integers(0, 5))
        names = list(rng.choice(pool, size=count)) if count else []

        def values(length: int) -> list:
            return [
                specials[int(rng.integers(len(specials)))] if rng.random() < 0.05 else float(rng.normal(scale=3.0))
                for _ in range(length)
            ]

        lengths = [count + int(rng.integers(-1, 2)) if rng.random() < 0.1 else count for _ in range(3)]
        velocity = values(max(lengths[1], 0)) if rng.random() < 0.5 else []
        effort = values(max(lengths[2], 0)) if rng.random() < 0.3 else []
        stamp = 0.0 if rng.random() < 0.05 else (math.nan if rng.random() < 0.01 else t)
        try:
            sample = stream.push(stamp, t, names, values(max(lengths[0], 0)), velocity, effort)
        except JointStateError as error:
            assert error.reason in REJECTION_REASONS
            continue
        if sample is not None:
            published += 1
            for array in (sample.q, sample.qd, sample.qdd):
                assert array.shape == (3,) and np.all(np.isfinite(array))
    stats = stream.stats()
    assert stats.received == 3000
    assert stats.processed == published
    assert all(stats.rejected[r] > 0 for r in REJECTION_REASONS)


def test_fast_validation_of_float_arrays_agrees_with_the_full_rules(monkeypatch) -> None:
    """rclpy delivers array('d') fields: the vectorised check must give exactly what the per-value
    rules give for lists, sample for sample and rejection for rejection, and must be taken."""
    rng = np.random.default_rng(11)
    taken = []
    original = JointStream._validate_fast

    def counting(self, *args):
        result = original(self, *args)
        taken.append(result is not None)
        return result

    monkeypatch.setattr(JointStream, "_validate_fast", counting)
    as_lists, as_arrays = JointStream(NAMES, StreamConfig(window=5)), JointStream(NAMES, StreamConfig(window=5))
    layouts = [list(NAMES), ["wrist", "shoulder", "elbow"], ["extra", *NAMES], ["elbow", "wrist"]]
    specials = [math.nan, math.inf, -math.inf, 2e4, -3e7]
    t = EPOCH
    outcomes = 0
    with_velocity = True
    for _ in range(4000):
        t += float(rng.choice([PERIOD] * 20 + [0.0, -0.002]))
        names = layouts[0] if rng.random() < 0.8 else layouts[int(rng.integers(len(layouts)))]
        fields = [rng.normal(scale=2.0, size=len(names)).tolist() for _ in range(3)]
        for field in fields:
            if rng.random() < 0.03:
                field[int(rng.integers(len(field)))] = specials[int(rng.integers(len(specials)))]
        if rng.random() < 0.01:
            with_velocity = not with_velocity
        if not with_velocity:
            fields[1] = []
        if rng.random() < 0.7:
            fields[2] = []
        if rng.random() < 0.02:
            fields[0] = fields[0][:-1]
        results = []
        for stream, convert in ((as_lists, list), (as_arrays, lambda v: array.array("d", v))):
            try:
                results.append(stream.push(t, t, list(names), *(convert(f) for f in fields)))
            except JointStateError as error:
                results.append(error.reason)
        by_lists, by_arrays = results
        if isinstance(by_lists, Sample):
            assert isinstance(by_arrays, Sample)
            for left, right in zip((by_lists.q, by_lists.qd, by_lists.qdd), (by_arrays.q, by_arrays.qd, by_arrays.qdd)):
                np.testing.assert_array_equal(left, right)
            assert by_lists.stamp == by_arrays.stamp
            outcomes += 1
        else:
            assert by_lists == by_arrays
    assert outcomes > 1000
    assert as_lists.stats() == as_arrays.stats()
    assert sum(taken) > 2000  # most array messages took the vectorised check


# -- stats and configuration ---------------------------------------------------------------------


def test_stats_report_rate_freshness_and_warm_up() -> None:
    stream = JointStream(NAMES)
    assert stream.stats().freshest_age(5.0) is None
    for k, t in enumerate(stamps(2 * WINDOW)):
        push_motion(stream, t)
        if k == 2:
            assert stream.stats().estimator_state == f"warming 3/{WINDOW}"
            assert stream.stats().waiting == f"estimator warming 3/{WINDOW}"
    stats = stream.stats()
    assert stats.estimator_state == "warm" and stats.waiting == ""
    assert stats.input_rate_hz == pytest.approx(1.0 / PERIOD, rel=0.05)
    assert stats.freshest_age(t + 0.5) == pytest.approx(0.5)


@pytest.mark.parametrize(
    ("config", "match"),
    [
        (StreamConfig(window=3, order=2), "window"),
        (StreamConfig(order=0), "order"),
        (StreamConfig(max_age=0.0), "max_age"),
        (StreamConfig(reset_gap=math.nan), "reset_gap"),
    ],
)
def test_stream_rejects_invalid_configuration(config: StreamConfig, match: str) -> None:
    with pytest.raises(ValueError, match=match):
        JointStream(NAMES, config)


def test_stream_rejects_duplicate_configured_joint_names() -> None:
    with pytest.raises(ValueError, match="unique"):
        JointStream(["a", "a"])
