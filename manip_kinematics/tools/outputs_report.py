"""A report, CSV and plots from a bag of the node's *outputs* (``process_bag --report-only``,
``record_outputs``): samples joined by header stamp over the output topics."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from manip_kinematics import outputs as contract
from manip_kinematics.description import Robot, load_description
from manip_kinematics.names import topic_tokens
from manip_kinematics.outputs import WrenchFrame
from manip_kinematics.tools import Progress, ToolError, input_paths, staged_directory
from manip_kinematics.tools.bag_common import (
    DEFAULT_CHUNK,
    DEFAULT_DESCRIPTION,
    NS_PER_S,
    BagError,
    absolute_topic,
    first_line,
    stamp_ns,
)
from manip_kinematics.tools.bag_reader import find_connections, open_reader
from manip_kinematics.tools.report import (
    CSV_NAME,
    CsvColumns,
    LoadReport,
    Summary,
    series_of_vectors,
    write_plots,
    write_summary,
)

#: Most output stamps waiting for their last topic in --report-only (dropped messages).
PENDING_LIMIT = 10_000
#: Record key of a joint's reaction in --report-only (so a joint named "twist" is no clash).
_REACTION_KEY = "reaction:"


def report_from_outputs_bag(
    bag_dir: Path | str,
    out_dir: Path | str,
    *,
    description: str = DEFAULT_DESCRIPTION,
    wrench_frame: WrenchFrame = WrenchFrame.LINK,
    namespace: str = "/",
    plots: bool = True,
    csv: bool = True,
    progress: bool = True,
    force: bool = False,
) -> Summary:
    """Report, CSV and plots from a bag of the node's output topics (``record_outputs``).

    Samples are joined by header stamp over ``gripper/twist_stamped`` (v_M, omega),
    ``gripper/accel_stamped`` (a_M, epsilon), every ``reactions/<joint>`` and ``joint_efforts``
    (q, qd, effort); a stamp missing on some topic (a dropped message) is left out and counted.
    ``wrench_frame`` only labels the CSV's force/moment axes (magnitudes do not depend on it).
    """
    robot = load_description(description)
    bag_dir, out_dir = Path(bag_dir), Path(out_dir)
    names = {
        "twist": absolute_topic(contract.TWIST_STAMPED_TOPIC, namespace),
        "accel": absolute_topic(contract.ACCEL_STAMPED_TOPIC, namespace),
        "efforts": absolute_topic(contract.EFFORTS_TOPIC, namespace),
    }
    types = {
        "twist": contract.TWIST_STAMPED_TYPE,
        "accel": contract.ACCEL_STAMPED_TYPE,
        "efforts": contract.JOINT_STATE_TYPE,
    }
    for j, token in zip(robot.joint_names, topic_tokens(robot.joint_names)):
        names[_REACTION_KEY + j] = absolute_topic(contract.REACTIONS_PREFIX + token, namespace)
        types[_REACTION_KEY + j] = contract.WRENCH_STAMPED_TYPE
    reader = open_reader(bag_dir)
    try:
        by_key = {key: find_connections(reader, names[key], types[key], bag_dir) for key in names}
        key_of = {c.id: key for key, conns in by_key.items() for c in conns}
        connections = [c for conns in by_key.values() for c in conns]
        expected = int(sum(c.msgcount for c in by_key["efforts"]))
        with staged_directory(
            out_dir, force, input_paths(bag_dir, description), "process_bag"
        ) as stage:
            csv_file = (stage / CSV_NAME).open("w", encoding="utf-8", newline="") if csv else None
            bar = Progress("report", expected, progress)
            try:
                report = LoadReport(robot, expected, wrench_frame, csv_file, csv_qdd=False)
                incomplete = _stream_records(reader, connections, key_of, robot, report, bar, csv)
            finally:
                if csv_file is not None:
                    csv_file.close()
                bar.close()
            if report.samples == 0:
                raise BagError(
                    f"bag {str(bag_dir)!r} has no complete output sample "
                    "(every topic at one stamp)"
                )
            summary = report.summary(
                "process_bag --report-only",
                str(bag_dir),
                {"namespace": namespace, "description": description, "source": "recorded outputs"},
                {"incomplete stamps (left out)": incomplete},
            )
            write_summary(summary, stage)
            if plots:
                write_plots(report, summary, stage)
    finally:
        reader.close()
    return summary


def _stream_records(
    reader: Any,
    connections: list[Any],
    key_of: dict[int, str],
    robot: Robot,
    report: LoadReport,
    bar: Progress,
    csv: bool,
) -> int:
    """Join messages by stamp and feed complete samples to ``report`` in chunks; returns the
    number of stamps left out because a topic was missing."""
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
        _feed(complete, robot, report, first_ns, csv)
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
            f"cannot read bag (corrupt file?): {first_line(error)}"
        ) from None
    flush()
    return incomplete + len(pending)


def _feed(
    records: list[tuple[int, dict[str, Any]]],
    robot: Robot,
    report: LoadReport,
    first_ns: list[int],
    csv: bool,
) -> None:
    def vec(v: Any) -> list[float]:
        return [v.x, v.y, v.z]

    time_ns = np.array([s for s, _ in records], dtype=np.int64)
    if not first_ns:
        first_ns.append(int(time_ns[0]))
    t = (time_ns - first_ns[0]).astype(np.float64) / NS_PER_S
    velocity = np.array([vec(r["twist"].twist.linear) for _, r in records])
    omega = np.array([vec(r["twist"].twist.angular) for _, r in records])
    acceleration = np.array([vec(r["accel"].accel.linear) for _, r in records])
    epsilon = np.array([vec(r["accel"].accel.angular) for _, r in records])
    keys = [_REACTION_KEY + j for j in robot.joint_names]
    force = np.array([[vec(r[key].wrench.force) for key in keys] for _, r in records])
    moment = np.array([[vec(r[key].wrench.torque) for key in keys] for _, r in records])
    columns = [_ordered(r["efforts"], robot.joint_names) for _, r in records]
    q = np.array([c[0] for c in columns])
    qd = np.array([c[1] for c in columns])
    effort = np.array([c[2] for c in columns])
    series = series_of_vectors(t, time_ns, velocity, acceleration, force, moment, effort)
    data = (
        CsvColumns(q, qd, None, velocity, omega, acceleration, epsilon, force, moment)
        if csv
        else None
    )
    report.add(series, data)


def _ordered(message: Any, joints: Sequence[str]) -> tuple[list[float], list[float], list[float]]:
    names = list(message.name)
    missing = [j for j in joints if j not in names]
    if missing:
        raise BagError(f"joint_efforts names {names}, missing {missing} of the description")
    index = [names.index(j) for j in joints]

    def pick(values: Any) -> list[float]:
        values = list(values)
        return (
            [float(values[i]) for i in index] if len(values) == len(names) else [0.0] * len(joints)
        )

    return pick(message.position), pick(message.velocity), pick(message.effort)
