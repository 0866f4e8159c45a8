"""
A window of a recording's outputs as an MCAP bag, from the Parquet file ``process_bag`` wrote.

    process_bag --from-parquet OUT_DIR/outputs.parquet --time-window START END -o WINDOW_DIR
                [--description NAME_OR_PATH] [--frame-prefix PREFIX] [--force]

Analysis reads the Parquet file; replay (RViz, Foxglove, ``ros2 bag play``) needs a bag, and
often only for the seconds around a peak. ``START`` and ``END`` are seconds from the file's first
sample (the times the summary and the plots give); the samples with ``START <= t <= END`` are
written as ``WINDOW_DIR/outputs_bag/``, byte for byte the messages that ``process_bag
--format bag`` writes for them: the same topics, header stamps (``stamp_ns``) and bag times
(``bag_ns``), in the same order (each row group of the file is one chunk of the run: its
estimate messages, then every output topic sample by sample), through the same writers
(:class:`~manip_kinematics.tools.bag.writer.OutputBagWriter`,
:class:`~manip_kinematics.tools.external_estimate.EstimateWriter`). The Parquet file holds every
float the messages carry, so nothing is recomputed.

The robot and the wrench frame come from the file metadata; the description (by default the one
the file names) must be the file the Parquet was written with (its SHA-256). The frame prefix is
not in the file: give the run's ``--frame-prefix`` again. ``--contact``'s topics are bag-only
and not in the Parquet file.
"""

from __future__ import annotations

from dataclasses import dataclass
import math
from pathlib import Path
from typing import Any

from manip_kinematics.arrays import FloatArray
from manip_kinematics.method.kinematics import GripperMotion
from manip_kinematics.method.kinetostatics import Reactions
from manip_kinematics.method.outputs import Outputs, WrenchFrame
from manip_kinematics.model.description import load_description, Robot
from manip_kinematics.timestamps import NS_PER_S
from manip_kinematics.tools.bag.writer import OutputBagWriter
from manip_kinematics.tools.common import require, ToolError
from manip_kinematics.tools.external_estimate import ChunkEstimates, EstimateWriter
from manip_kinematics.tools.parquet_output import (
    description_sha256,
    ESTIMATE_VALUES,
    output_columns,
)
from manip_kinematics.wire.output_table import Shape, SOURCES
import numpy as np


@dataclass(frozen=True)
class WindowBag:
    """What :func:`write_window_bag` wrote: samples, their first and last stamps (ns)."""

    samples: int
    first_stamp_ns: int
    last_stamp_ns: int
    estimates: int


def _metadata(schema: Any, path: Path) -> dict[str, str]:
    raw = schema.metadata or {}
    found = {key.decode(): value.decode() for key, value in raw.items()}
    missing = [k for k in ('robot', 'description', 'description_sha256', 'wrench_frame')
               if k not in found]
    if missing:
        names = ', '.join(missing)
        raise ToolError(f'--from-parquet {str(path)!r}: not a process_bag Parquet file (no '
                        f'{names} in its metadata)')
    return found


def _robot(meta: dict[str, str], description: str | None, path: Path) -> Robot:
    name = meta['description'] if description is None else description
    try:
        sha = description_sha256(name)
    except OSError as error:
        raise ToolError(f'--description {name!r}: cannot read it ({error}); give the description '
                        f'{str(path)!r} was written with') from None
    if sha != meta['description_sha256']:
        raise ToolError(f'--description {name!r} is not the description {str(path)!r} was '
                        f"written with (SHA-256 {meta['description_sha256'][:12]}..., this one "
                        f'{sha[:12]}...)')
    robot = load_description(name)
    if robot.name != meta['robot']:
        raise ToolError(f'--description {name!r} describes {robot.name!r}, the file '
                        f"{meta['robot']!r}")
    return robot


def _blocks(table: Any, robot: Robot, estimate: bool, rows: Any) -> dict[str, FloatArray]:
    """Return ``{value: (k, ...)}`` of the rows ``rows`` of one row group, shaped as Outputs'."""
    columns: dict[str, list[FloatArray]] = {}
    for column in output_columns(robot, estimate):
        values = table.column(column.name).to_numpy(zero_copy_only=False)[rows]
        columns.setdefault(column.value, []).append(np.asarray(values, dtype=np.float64))
    count, n = int(rows.size), robot.dof
    blocks = {}
    for value, parts in columns.items():
        stacked = np.stack(parts, axis=1) if parts else np.zeros((count, 0))
        shape = SOURCES[value].shape if value in SOURCES else Shape.JOINTS
        blocks[value] = (stacked.reshape(count, n, 3) if shape is Shape.JOINT_VECTORS
                         else stacked)
    return blocks


def _outputs(blocks: dict[str, FloatArray], count: int) -> Outputs:
    """Return the :class:`Outputs` the blocks hold (``pose``, which no topic carries: NaN)."""
    parts: dict[str, dict[str, FloatArray]] = {'gripper': {}, 'reactions': {}}
    for name, source in SOURCES.items():
        if source.field and name in blocks:
            group, attribute = source.field.split('.')
            parts[group][attribute] = blocks[name]
    return Outputs(GripperMotion(pose=np.full((count, 4, 4), np.nan), **parts['gripper']),
                   Reactions(**parts['reactions']))


def write_window_bag(parquet: Path | str, bag: Path | str, start_s: float, end_s: float,
                     description: str | None = None, frame_prefix: str = '') -> WindowBag:
    """
    Write the samples of ``parquet`` with ``start_s <= t <= end_s`` as the outputs bag ``bag``.

    ``t``: seconds from the file's first sample (module doc). Raises :class:`ToolError` for a
    bad window, a window without samples or a description other than the file's.

    Example: ``write_window_bag('out/outputs.parquet', 'win/outputs_bag', 118.0, 120.0)``
    writes the two seconds around a peak the summary gives at 119 s.
    """
    if not (math.isfinite(start_s) and math.isfinite(end_s) and 0.0 <= start_s <= end_s):
        raise ToolError('--time-window must be two finite seconds 0 <= START <= END, got '
                        f'{start_s:g} {end_s:g}')
    pq = require('pyarrow.parquet', 'fleet')
    path = Path(parquet)
    try:
        file = pq.ParquetFile(path)
    except (OSError, ValueError) as error:
        raise ToolError(f'--from-parquet {str(path)!r}: cannot read it ({error})') from None
    meta = _metadata(file.schema_arrow, path)
    robot = _robot(meta, description, path)
    estimate = f'{ESTIMATE_VALUES[0]}.x' in file.schema_arrow.names
    wrench_frame = WrenchFrame(meta['wrench_frame'])
    origin: int | None = None
    samples = estimates = 0
    first = last = 0
    with OutputBagWriter(bag, robot, wrench_frame, frame_prefix=frame_prefix) as writer:
        estimate_writer = EstimateWriter(writer.bag, robot, frame_prefix=frame_prefix)
        for group in range(file.num_row_groups):
            table = file.read_row_group(group)
            stamps = table.column('stamp_ns').to_numpy()
            if origin is None and stamps.size:
                origin = int(stamps[0])
            if origin is None:
                continue
            low, high = origin + round(start_s * NS_PER_S), origin + round(end_s * NS_PER_S)
            rows = np.flatnonzero((stamps >= low) & (stamps <= high))
            if rows.size == 0:
                continue
            blocks = _blocks(table, robot, estimate, rows)
            time_ns = np.ascontiguousarray(stamps[rows], dtype=np.int64)
            bag_ns = np.ascontiguousarray(table.column('bag_ns').to_numpy()[rows], dtype=np.int64)
            q, qd = blocks['q'], blocks['qd']
            if estimate:
                wrench = np.concatenate([blocks['external_force'], blocks['external_moment']],
                                        axis=1)
                have = np.flatnonzero(np.isfinite(wrench).all(axis=1))
                if have.size:  # written first, as process_bag writes each chunk's estimates
                    estimate_writer.write_rows(ChunkEstimates(
                        have, wrench[have], blocks['effort_residual'][have],
                        blocks['drive_effort'][have]), q, qd, time_ns, bag_ns)
                    estimates += int(have.size)
            writer.write(_outputs(blocks, int(rows.size)), q, qd, time_ns, bag_ns)
            if samples == 0:
                first = int(time_ns[0])
            samples += int(rows.size)
            last = int(time_ns[-1])
        if samples == 0:
            raise ToolError(f'--time-window {start_s:g} {end_s:g}: no samples of {str(path)!r} '
                            'in it (seconds from its first sample)')
    return WindowBag(samples, first, last, estimates)
