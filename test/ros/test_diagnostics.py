"""The /diagnostics report of each period, from a real JointStream's counters (no ROS)."""

from __future__ import annotations

import math

from manip_kinematics.ros.diagnostics import ERROR, NodeCounters, NodeState, OK, Reporter, WARN
from manip_kinematics.stream.joint_stream import JointStream, StreamConfig
import pytest

NAMES = ('a', 'b')
PERIOD = 1.0  # s between reports (steady)
STEP = 1_000_000  # ns between stamps
TIME_ROUNDING = 1e-15  # s: a mean of a few float seconds of order 1e-3, to rounding


class Node:
    """What the node feeds a Reporter with: a stream, its published count and fault counts."""

    def __init__(self) -> None:
        self.stream = JointStream(NAMES, StreamConfig(window=3, order=1))
        self.reporter = Reporter(0.0)
        self.now = 0.0
        self.stamp = 100 * 1_000_000_000
        self.published = 0
        self.faults = {'internal_error': 0, 'non_finite_output': 0}
        self.last_input: float | None = None
        self.last_accepted: float | None = None

    def push(self, count: int, names=NAMES, position: float | None = None) -> None:
        for _ in range(count):
            self.stamp += STEP
            self.now += 1e-4
            self.last_input = self.now
            values = [math.sin(self.stamp * 1e-9) if position is None else position] * len(names)
            try:
                sample = self.stream.push(self.stamp, self.stamp, list(names), values, [], [])
            except Exception:  # noqa: BLE001 - a rejection: counted by the stream
                continue
            self.last_accepted = self.now
            self.published += sample is not None

    def report(self, clock_note: str = ''):
        self.now = (int(self.now / PERIOD) + 1) * PERIOD
        report = self.reporter.report(NodeState(
            now=self.now, robot='arm', description_waiting='', stats=self.stream.stats(),
            published=self.published, faults=dict(self.faults), last_input=self.last_input,
            last_accepted=self.last_accepted, clock_note=clock_note))
        return report, dict(report.values)


def test_before_any_input_it_warns_no_message_yet():
    report, values = Node().report()
    assert (report.level, report.message) == (WARN, 'not publishing: no message yet')
    assert values['input rate (Hz)'] == '0.0' and values['last input (s ago)'] == 'none yet'


def test_without_a_robot_it_says_what_it_waits_for():
    waiting = 'waiting for /robot_description'
    state = NodeState(now=1.0, robot='', description_waiting=waiting, stats=None, published=0,
                      faults={'internal_error': 0}, last_input=None, last_accepted=None)
    report = Reporter(0.0).report(state)
    assert (report.level, report.message) == (WARN, f'not publishing: {waiting}')


def test_good_input_is_ok_with_its_rates_over_the_period():
    node = Node()
    node.push(50)
    report, values = node.report()
    assert (report.level, report.message) == (OK, 'publishing')
    assert values['input rate (Hz)'] == '50.0'
    assert values['output rate (Hz)'] == '48.0'  # 2 held back (window 3)
    assert values['waiting'] == '' and values['velocities estimated from positions'] == 'a, b'


def test_rejections_warn_for_their_period_only_and_stay_counted():
    node = Node()
    node.push(10)
    node.push(5, position=math.nan)
    node.push(10)
    report, values = node.report()
    assert report.level == WARN
    assert report.message == 'publishing; 5 message(s) rejected in the last period (non_finite 5)'
    node.push(10, position=math.nan)
    report, values = node.report()
    assert report.level == WARN
    assert report.message == ('not publishing: every message of the last period rejected '
                              '(non_finite 10)')
    node.push(10)
    report, values = node.report()
    assert (report.level, report.message) == (OK, 'publishing')
    assert values['rejected: non_finite'] == 15 and values['rejected in the last period'] == 'none'


def test_faults_are_an_error_for_their_period_only_and_stay_counted():
    node = Node()
    node.push(10)
    node.faults['internal_error'] += 2
    report, _ = node.report()
    assert report.level == ERROR
    assert report.message == '2 internal fault(s) in the last period, see log'
    node.push(10)
    report, values = node.report()
    assert (report.level, report.message) == (OK, 'publishing')
    assert values['fault: internal_error'] == 2


def test_input_that_stops_is_said_in_the_next_report_with_rate_zero():
    node = Node()
    node.push(10)
    report, values = node.report()
    assert report.level == OK and float(values['input rate (Hz)']) > 0.0
    report, values = node.report()
    assert report.level == WARN and report.message.startswith('not publishing: no input for ')
    assert values['input rate (Hz)'] == values['output rate (Hz)'] == '0.0'
    assert float(values['last input (s ago)']) > 0.9 * PERIOD


def test_outputs_that_stop_while_input_flows_say_why():
    node = Node()
    node.push(10)
    node.report()
    node.push(200, names=('a',))  # b's source stopped; a's goes on past max_age
    node.report()
    node.push(10, names=('a',))
    report, values = node.report()
    assert report.level == WARN and report.message.startswith('not publishing: stale joints: b (')
    assert float(values['input rate (Hz)']) > 0.0 and values['output rate (Hz)'] == '0.0'
    assert values['waiting'].startswith('stale joints: b (')


@pytest.mark.parametrize('published', [False, True])
def test_a_clock_note_is_given_as_the_reason_only_when_nothing_is_published(published):
    node = Node()
    if published:
        node.push(10)
    report, values = node.report(clock_note='no /clock')
    assert values['clock'] == 'no /clock'
    assert report.message.endswith('; no /clock') is (not published)


def test_node_counters_report_the_compute_times_of_the_period_then_start_a_new_one():
    counts = NodeCounters({'internal_error': 0})
    counts.computed(0.003, 3)  # a backlog of three inputs in 3 ms: 1 ms each
    counts.computed(0.004)
    counts.published, counts.last_input, counts.last_accepted = 4, 2.0, 1.5
    counts.faults['internal_error'] += 1
    state = counts.state(5.0, 'arm', '', None, '')
    assert state.compute_mean == pytest.approx(0.007 / 4, abs=TIME_ROUNDING)  # 7 ms, 4 inputs
    assert state.compute_max == 0.004
    assert (state.published, state.last_input, state.last_accepted) == (4, 2.0, 1.5)
    assert state.faults == {'internal_error': 1}
    following = counts.state(6.0, 'arm', '', None, '')
    assert following.compute_mean == following.compute_max == 0.0
    assert following.published == 4 and following.faults == {'internal_error': 1}
