"""
A report, CSV and plots from a bag of the node's *outputs*.

For ``process_bag --report-only`` and ``record_outputs --report``: samples joined by header stamp
over the output topics. Where the bag holds the momentum observer's topics (the ``contact`` rows
of the output table: ``gripper/contact``, ``contact/<joint>``, ``joint_external_torques``), the
summary adds the contact intervals and the peak ``|tau_ext|`` (:func:`contact_notes`).
"""

from __future__ import annotations

from collections.abc import Sequence
from operator import attrgetter
from pathlib import Path
from typing import Any

from manip_kinematics.arrays import FloatArray
from manip_kinematics.method.observer import contact_intervals
from manip_kinematics.method.outputs import WrenchFrame
from manip_kinematics.model.description import load_description, Robot
from manip_kinematics.timestamps import NS_PER_S, stamp_ns
from manip_kinematics.tools.bag.common import (
    absolute_topic,
    BagError,
    DEFAULT_CHUNK,
    DEFAULT_DESCRIPTION,
    first_line,
)
from manip_kinematics.tools.bag.reader import find_connections, open_reader
from manip_kinematics.tools.common import input_paths, Progress, staged_directory, ToolError
from manip_kinematics.tools.report.load_report import (
    CSV_NAME,
    CsvColumns,
    LoadReport,
    Summary,
    write_plots,
    write_summary,
)
from manip_kinematics.tools.report.peaks import series_of_vectors
from manip_kinematics.wire.output_table import carrying, MESSAGES, Output, Topic, topics_of
import numpy as np

#: Most output stamps waiting for their last topic in --report-only (dropped messages).
PENDING_LIMIT = 10_000
#: What the report reads from a bag of the outputs; the topics are the stamped rows of the
#: output table that carry these values (samples of several topics join by stamp).
REPORT_VALUES = ('velocity', 'omega', 'acceleration', 'epsilon', 'wrench_force', 'wrench_moment',
                 'q', 'qd', 'effort')
#: What the report reads of the momentum observer, where the bag has it: the first estimate row
#: of the output table carrying each (docs/contact.md).
CONTACT_VALUES = ('contact', 'contact_joints', 'external_torque')


def report_from_outputs_bag(
    bag_dir: Path | str,
    out_dir: Path | str,
    *,
    description: str = DEFAULT_DESCRIPTION,
    wrench_frame: WrenchFrame = WrenchFrame.LINK,
    namespace: str = '/',
    plots: bool = True,
    csv: bool = True,
    progress: bool = True,
    force: bool = False,
) -> Summary:
    """
    Report, CSV and plots from a bag of the node's output topics (``record_outputs``).

    Samples are joined by header stamp over the stamped topics of the output table that carry
    :data:`REPORT_VALUES`: ``gripper/twist_stamped`` (v_M, omega), ``gripper/accel_stamped``
    (a_M, epsilon), every ``reactions/<joint>`` and ``joint_efforts`` (q, qd, effort); a stamp
    missing on some topic (a dropped message) is left out and counted.
    ``wrench_frame`` only labels the CSV's force/moment axes (magnitudes do not depend on it).
    """
    robot = load_description(description)
    bag_dir, out_dir = Path(bag_dir), Path(out_dir)
    found = carrying(REPORT_VALUES)
    missing = [name for name in REPORT_VALUES if name not in found]
    if missing:
        raise ToolError(f"no stamped row of the output table carries {', '.join(missing)}")
    rows = list(dict.fromkeys(row for row, _ in found.values()))
    topics = topics_of(rows, robot, wrench_frame)
    names = {absolute_topic(t.name, namespace): t for t in topics}
    efforts = absolute_topic(topics_of([found['effort'][0]], robot)[0].name, namespace)
    reader = open_reader(bag_dir)
    try:
        by_key = {key: find_connections(reader, key, t.type, bag_dir) for key, t in names.items()}
        key_of = {c.id: key for key, conns in by_key.items() for c in conns}
        connections = [c for conns in by_key.values() for c in conns]
        expected = int(sum(c.msgcount for c in by_key[efforts]))
        with staged_directory(
            out_dir, force, input_paths(bag_dir, description), 'process_bag'
        ) as stage:
            csv_file = (stage / CSV_NAME).open('w', encoding='utf-8', newline='') if csv else None
            bar = Progress('report', expected, progress)
            try:
                report = LoadReport(robot, expected, wrench_frame, csv_file, csv_qdd=False)
                incomplete = _stream_records(reader, connections, key_of, robot, report, bar, csv,
                                             _Values(found, names, robot))
            finally:
                if csv_file is not None:
                    csv_file.close()
                bar.close()
            if report.samples == 0:
                raise BagError(
                    f'bag {str(bag_dir)!r} has no complete output sample '
                    '(every topic at one stamp)'
                )
            notes: dict[str, Any] = {'incomplete stamps (left out)': incomplete}
            notes.update(contact_notes(reader, bag_dir, robot, namespace))
            summary = report.summary(
                'process_bag --report-only',
                str(bag_dir),
                {'namespace': namespace, 'description': description, 'source': 'recorded outputs'},
                notes,
            )
            write_summary(summary, stage)
            if plots:
                write_plots(report, summary, stage)
    finally:
        reader.close()
    return summary


def contact_notes(reader: Any, bag_dir: Path, robot: Robot, namespace: str) -> dict[str, Any]:
    """
    Return the summary's notes on the momentum observer's topics of a bag; ``{}`` without them.

    The rows of the output table that carry :data:`CONTACT_VALUES`: the contact intervals from
    the ``gripper/contact`` Bools (one per sample; their *bag* times: the sample stamps in a
    ``process_bag`` outputs bag, the receive times in a ``record_outputs`` recording; seconds
    from the first), the joints in contact in each from ``contact/<joint>`` (the k-th message
    of each is sample k's), and the peak ``|tau_ext|`` per joint of ``joint_external_torques``.
    """
    found = carrying(CONTACT_VALUES, stamped=False, estimate=True)
    if 'contact' not in found:
        return {}
    names = list(robot.joint_names)

    def topics(value: str) -> list[str]:
        if value not in found:
            return []
        return [absolute_topic(t.name, namespace) for t in topics_of([found[value][0]], robot)]

    (contact_topic,) = topics('contact')
    present = {c.topic for c in reader.connections}
    if contact_topic not in present:
        return {}
    joint_topics = topics('contact_joints')
    torque_topic = next(iter(topics('external_torque')), '')
    wanted = [t for t in [contact_topic, *joint_topics, torque_topic] if t in present]
    flags: dict[str, list[tuple[int, bool]]] = {t: [] for t in wanted if t != torque_topic}
    peak = np.zeros(len(names))
    torques = 0
    connections = [c for c in reader.connections if c.topic in wanted]
    try:
        for connection, timestamp, raw in reader.messages(connections=connections):
            message = reader.deserialize(raw, connection.msgtype)
            if connection.topic == torque_topic:
                values = _ordered(message, names, 'effort', torque_topic)
                peak = np.maximum(peak, np.abs(values))
                torques += 1
            else:
                flags[connection.topic].append((int(timestamp), bool(message.data)))
    except ToolError:
        raise
    except Exception as error:
        raise BagError(f'cannot read bag {str(bag_dir)!r} (corrupt file?): '
                       f'{first_line(error)}') from None
    samples = flags[contact_topic]
    times = np.array([t for t, _ in samples], dtype=np.int64)
    contact = np.array([c for _, c in samples], dtype=bool)
    origin = int(times[0]) if times.size else 0
    joints = [t for t in joint_topics if t in flags]
    aligned = bool(joints) and all(len(flags[t]) == len(samples) for t in joints)
    shown = []
    for first, last in contact_intervals(times, contact):
        text = (f'{(first - origin) / NS_PER_S:.3f}-{(last - origin) / NS_PER_S:.3f} s '
                f'(bag times {first}-{last} ns)')
        if aligned:
            inside = (times >= first) & (times <= last)
            loaded = [names[j] for j, t in enumerate(joint_topics)
                      if np.array([c for _, c in flags[t]])[inside].any()]
            text += ': ' + ', '.join(loaded)
        shown.append(text)
    notes: dict[str, Any] = {
        'contact samples (gripper/contact messages)': len(samples),
        'contacts': len(shown),
        'contact intervals': shown or ['none'],
    }
    if torque_topic in present:
        notes['joint_external_torques messages'] = torques
        notes['peak |tau_ext| per joint [N m or N]'] = [float(v) for v in peak]
    return notes


def _stream_records(
    reader: Any,
    connections: list[Any],
    key_of: dict[int, str],
    robot: Robot,
    report: LoadReport,
    bar: Progress,
    csv: bool,
    values: _Values,
) -> int:
    """
    Join messages by stamp and feed complete samples to ``report`` in chunks.

    Returns the number of stamps left out because a topic was missing.
    """
    keys = set(key_of.values())
    pending: dict[int, dict[str, Any]] = {}
    complete: list[tuple[int, dict[str, Any]]] = []
    first_ns: list[int] = []
    incomplete = 0
    last_emitted = -1

    def flush() -> None:
        if not complete:
            return
        complete.sort(key=lambda item: item[0])
        _feed(complete, values, report, first_ns, csv)
        bar.advance(len(complete))
        complete.clear()

    try:
        for connection, _, raw in reader.messages(connections=connections):
            message = reader.deserialize(raw, connection.msgtype)
            stamp = stamp_ns(message.header.stamp.sec, message.header.stamp.nanosec)
            if stamp <= last_emitted:
                continue
            record = pending.setdefault(stamp, {})
            record[key_of[connection.id]] = message
            if len(record) == len(keys):
                complete.append((stamp, pending.pop(stamp)))
                if len(complete) >= DEFAULT_CHUNK:
                    last_emitted = max(s for s, _ in complete)
                    flush()
            if len(pending) > PENDING_LIMIT:
                del pending[
                    next(iter(pending))
                ]  # the stamp waiting longest (dicts keep insertion order)
                incomplete += 1
    except ToolError:
        raise
    except Exception as error:
        raise BagError(
            f'cannot read bag (corrupt file?): {first_line(error)}'
        ) from None
    flush()
    return incomplete + len(pending)


class _Values:
    """
    The report's values read back from joined records.

    By the rows of the output table that carry them
    (:func:`~manip_kinematics.wire.output_table.carrying`) and the field each fills.
    """

    def __init__(
        self, found: dict[str, tuple[Output, str]], names: dict[str, Topic], robot: Robot
    ) -> None:
        self._found = found
        self._robot = robot
        self._topics: dict[Output, list[str]] = {}
        for name, topic in names.items():
            assert topic.row is not None
            self._topics.setdefault(topic.row, []).append(name)

    def read(self, value: str, records: list[tuple[int, dict[str, Any]]]) -> FloatArray:
        """``value`` of every record: ``(k, 3)``, ``(k, n, 3)`` (per joint) or ``(k, n)``."""
        row, field = self._found[value]
        names = self._topics[row]
        if MESSAGES[row.type].per_joint:  # a JointState: reordered by joint name
            return np.array([_ordered(r[names[0]], self._robot.joint_names, field, names[0])
                             for _, r in records])
        get = attrgetter(field)
        if row.per_joint:
            return np.array([[_vec(get(r[name])) for name in names] for _, r in records])
        return np.array([_vec(get(r[names[0]])) for _, r in records])


def _vec(v: Any) -> list[float]:
    return [v.x, v.y, v.z]


def _feed(
    records: list[tuple[int, dict[str, Any]]],
    values: _Values,
    report: LoadReport,
    first_ns: list[int],
    csv: bool,
) -> None:
    time_ns = np.array([s for s, _ in records], dtype=np.int64)
    if not first_ns:
        first_ns.append(int(time_ns[0]))
    t = (time_ns - first_ns[0]).astype(np.float64) / NS_PER_S
    read = values.read
    velocity, omega = read('velocity', records), read('omega', records)
    acceleration, epsilon = read('acceleration', records), read('epsilon', records)
    force, moment = read('wrench_force', records), read('wrench_moment', records)
    q, qd, effort = read('q', records), read('qd', records), read('effort', records)
    series = series_of_vectors(t, time_ns, velocity, acceleration, force, moment, effort)
    data = (
        CsvColumns(q, qd, None, velocity, omega, acceleration, epsilon, force, moment)
        if csv
        else None
    )
    report.add(series, data)


def _ordered(message: Any, joints: Sequence[str], field: str, topic: str) -> list[float]:
    """
    Return ``field`` of a JointState ``message`` in the order of ``joints``.

    Zeros when the message has no value per name in that field.
    """
    names = list(message.name)
    missing = [j for j in joints if j not in names]
    if missing:
        raise BagError(f"{topic.lstrip('/').rsplit('/', 1)[-1]} names {names}, "
                       f'missing {missing} of the description')
    values = list(getattr(message, field))
    if len(values) != len(names):
        return [0.0] * len(joints)
    return [float(values[names.index(j)]) for j in joints]
