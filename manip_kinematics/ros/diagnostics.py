"""
What the node reports on ``/diagnostics``, from its counters (no ROS).

A :class:`Reporter` is asked for a :class:`Report` once per diagnostics period, on a steady
clock (so reports come with ``use_sim_time`` and no ``/clock`` too). The *level* and the
*message* judge only the last period, the time since the previous report: a burst of bad input
or a fault shows for one period and clears once good input flows again, while the lifetime
counts stay among the values. In order, the first that holds decides:

- ``ERROR``: internal faults (``internal_error``, ``non_finite_output``) in the period;
- ``WARN``, "not publishing: <why>": no outputs in the period, where *why* is "no message yet",
  "no input for <s> s", "every message of the last period rejected (<reason> <count>, ...)",
  or what the stream waits for (missing or stale joints, the estimator warming up); a note on
  the clock is added when ``use_sim_time`` is on and no ``/clock`` has arrived;
- ``WARN``, "publishing; <n> message(s) rejected in the last period (...)";
- ``OK``, "publishing".

Every status the node publishes is named ``<node>: <task>`` (:func:`status_name`, the node's
fully qualified name): :data:`JOINT_STATES_TASK` for this report, :data:`EXTERNAL_LOADS_TASK` for
the loads from outside the arm (``external_node``), so one diagnostic_aggregator rule
(``contains: ['/manip_kinematics:']`` or ``startswith``) catches both.

So when input stops, the first report whose period had no input says so and its input rate is
zero; when outputs stop while input goes on, the first report whose period had no output says
why. Rates are counts over the period divided by its length in steady seconds.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field

from manip_kinematics.stream.joint_stream import StreamStats
from manip_kinematics.stream.rules import REJECTION_REASONS

#: Levels of diagnostic_msgs/DiagnosticStatus.
OK, WARN, ERROR = 0, 1, 2
#: The tasks the node reports on, each a status of its own (:func:`status_name`).
JOINT_STATES_TASK = 'joint_states'
EXTERNAL_LOADS_TASK = 'external loads'


def status_name(node: str, task: str) -> str:
    """
    Return the name of the node's status on ``task``: ``<node>: <task>``.

    >>> status_name('/arm/manip_kinematics', EXTERNAL_LOADS_TASK)
    '/arm/manip_kinematics: external loads'
    """
    return f'{node}: {task}'


@dataclass(frozen=True)
class NodeState:
    """The node's state at one report. Times are steady-clock seconds (any fixed origin)."""

    now: float
    robot: str  # "" while the description is awaited
    description_waiting: str  # why there is no robot yet
    stats: StreamStats | None  # None while the description is awaited
    published: int  # output sets published, lifetime
    faults: Mapping[str, int]  # the node's own fault counts, lifetime
    last_input: float | None  # when the newest joint_states message arrived
    last_accepted: float | None  # when the newest message that the stream accepted arrived
    compute_mean: float = 0.0  # s per sample over the period
    compute_max: float = 0.0
    clock_note: str = ''  # what is wrong with the node's clock, "" when nothing


@dataclass
class NodeCounters:
    """
    What the node counts for its reports, besides the stream's counters.

    ``faults`` by key (``internal_error``, ``non_finite_output``), output sets ``published``,
    the compute times of the current period (s per sample), and the steady times (s) at which
    the newest message, and the newest accepted one, arrived.
    """

    faults: dict[str, int] = field(default_factory=dict)
    published: int = 0
    compute_sum: float = 0.0
    compute_max: float = 0.0
    compute_count: int = 0
    last_input: float | None = None
    last_accepted: float | None = None

    def computed(self, elapsed: float, samples: int = 1) -> None:
        """Count ``samples`` whose inputs took ``elapsed`` s from the callback to published."""
        self.compute_sum += elapsed
        self.compute_count += samples
        self.compute_max = max(self.compute_max, elapsed / samples)

    def state(self, now: float, robot: str, waiting: str, stats: StreamStats | None,
              clock_note: str) -> NodeState:
        """Return the :class:`NodeState` of a report, and start the next compute period."""
        mean = self.compute_sum / self.compute_count if self.compute_count else 0.0
        state = NodeState(now=now, robot=robot, description_waiting=waiting, stats=stats,
                          published=self.published, faults=dict(self.faults),
                          last_input=self.last_input, last_accepted=self.last_accepted,
                          compute_mean=mean, compute_max=self.compute_max,
                          clock_note=clock_note)
        self.compute_sum, self.compute_max, self.compute_count = 0.0, 0.0, 0
        return state


@dataclass(frozen=True)
class Report:
    level: int
    message: str
    values: list[tuple[str, object]]


@dataclass(frozen=True)
class _Counts:
    received: int = 0
    published: int = 0
    rejected: tuple[int, ...] = (0,) * len(REJECTION_REASONS)
    faults: int = 0

    @staticmethod
    def of(state: NodeState) -> _Counts:
        stats = state.stats
        if stats is None:
            return _Counts(faults=sum(state.faults.values()))
        rejected = tuple(stats.rejected[r] for r in REJECTION_REASONS)
        return _Counts(stats.received, state.published, rejected, sum(state.faults.values()))


def _counted(counts: Mapping[str, int]) -> str:
    return ', '.join(f'{key} {count}' for key, count in counts.items() if count)


def _age(now: float, then: float | None) -> str:
    return 'none yet' if then is None else f'{now - then:.3f}'


class Reporter:
    """Reports of consecutive periods; the first period starts at ``start`` (steady s)."""

    def __init__(self, start: float) -> None:
        self._time = start
        self._counts = _Counts()

    def report(self, state: NodeState) -> Report:
        counts = _Counts.of(state)
        elapsed = max(state.now - self._time, 1e-9)
        previous = self._counts
        self._time, self._counts = state.now, counts
        stats = state.stats
        if stats is None:
            why = state.description_waiting + (f'; {state.clock_note}' if state.clock_note else '')
            waiting: list[tuple[str, object]] = [('waiting', why), *self._fault_values(state)]
            return Report(WARN, f'not publishing: {why}', waiting)

        received = counts.received - previous.received
        published = counts.published - previous.published
        faults = counts.faults - previous.faults
        rejected = {reason: now - before for reason, now, before
                    in zip(REJECTION_REASONS, counts.rejected, previous.rejected)}
        rejected_count = sum(rejected.values())
        why = ''
        if not published:
            if not received:
                if state.last_input is None:
                    why = 'no message yet'
                else:
                    why = f'no input for {state.now - state.last_input:.3g} s'
            elif rejected_count == received:
                why = f'every message of the last period rejected ({_counted(rejected)})'
            else:
                why = stats.waiting or 'no sample in the last period'
            if state.clock_note:
                why += f'; {state.clock_note}'
        if faults:
            level, message = ERROR, f'{faults} internal fault(s) in the last period, see log'
            if why:
                message += f'; not publishing: {why}'
        elif why:
            level, message = WARN, f'not publishing: {why}'
        elif rejected_count:
            level = WARN
            message = (f'publishing; {rejected_count} message(s) rejected in the last period '
                       f'({_counted(rejected)})')
        else:
            level, message = OK, 'publishing'

        if stats.processed == 0:
            estimated = 'no sample yet'
        else:
            estimated = ', '.join(stats.estimated_joints) or 'none (all measured)'
        values: list[tuple[str, object]] = [
            ('robot', state.robot),
            ('input rate (Hz)', f'{received / elapsed:.1f}'),
            ('output rate (Hz)', f'{published / elapsed:.1f}'),
            ('period (s)', f'{elapsed:.3f}'),
            ('messages received', stats.received),
            ('messages processed', stats.processed),
            ('outputs published', state.published),
        ]
        values += [(f'rejected: {reason}', stats.rejected[reason]) for reason in REJECTION_REASONS]
        values.append(('rejected in the last period', _counted(rejected) or 'none'))
        values += self._fault_values(state)
        values += [
            ('compute time mean (ms)', f'{state.compute_mean * 1e3:.3f}'),
            ('compute time max (ms)', f'{state.compute_max * 1e3:.3f}'),
            ('estimator state', stats.estimator_state),
            ('estimator resets', ', '.join(f'{k} {v}' for k, v in stats.resets.items())),
            ('velocities estimated from positions', estimated),
            ('zero stamps', stats.zero_stamps),
            ('late merges', stats.late_merges),
            ('last input (s ago)', _age(state.now, state.last_input)),
            ('freshest data age (s)', _age(state.now, state.last_accepted)),
            ('clock', state.clock_note or 'ok'),
            ('waiting', why),
        ]
        return Report(level, message, values)

    @staticmethod
    def _fault_values(state: NodeState) -> list[tuple[str, object]]:
        return [(f'fault: {key}', count) for key, count in state.faults.items()]
