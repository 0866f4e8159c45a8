"""
The outputs of a recording as a Parquet file, for analysis (``process_bag --format parquet``).

One row per sample; ``stamp_ns`` (the sample's time, as the header stamps of the output bag) and
``bag_ns`` (the input bag time) are int64; then one float64 column per component of every value
of the output table (:data:`~manip_kinematics.wire.output_table.SOURCES`), named after it:

- a gripper vector ``<value>.<axis>``: ``velocity.x``, ``omega_local.z``, ...;
- a per-joint vector ``<value>.<joint>.<axis>``: ``force.theta1.x``, ``moment_local.phi.z``;
- a per-joint number ``<value>.<joint>``: ``effort.phi``, ``q.theta1``, ``qd.theta2``, and
  ``qdd.<joint>`` (the acceleration used, which no topic carries);

``<joint>`` is the joint's topic-name token (as in ``reactions/<joint>``), ``<axis>`` x, y, z.
With the external wrench estimate, ``external_force.*``, ``external_moment.*`` (gripper axes),
``effort_residual.<joint>`` and ``drive_effort.<joint>`` (what ``joint_efforts_drive``
carries) follow, null where a sample had no estimate.
(``wrench_force``/``wrench_moment`` are ``force``/``force_local`` for a chosen axis set: both
sets are written, so they are not repeated.) Each column's field metadata holds the value's
meaning and unit from the table.

Encoding: zstd, BYTE_STREAM_SPLIT for the float columns and DELTA_BINARY_PACKED for the stamps,
no dictionary (floats of a motion hardly repeat); one row group per chunk. The file metadata
holds the robot's name, the SHA-256 of the description file, the tool and its version
(:data:`METADATA_KEYS`).
"""

from __future__ import annotations

from dataclasses import dataclass
import hashlib
from pathlib import Path
from typing import Any

from manip_kinematics import __version__
from manip_kinematics.arrays import FloatArray
from manip_kinematics.method.outputs import Outputs
from manip_kinematics.model.description import bundled_descriptions, Robot
from manip_kinematics.model.names import topic_tokens
from manip_kinematics.tools.common import require
from manip_kinematics.tools.external_estimate import ChunkEstimates
from manip_kinematics.wire.output_table import Shape, SOURCES
import numpy as np
import numpy.typing as npt

IntArray = npt.NDArray[np.int64]

#: The Parquet file ``process_bag`` writes into its output directory.
PARQUET_NAME = 'outputs.parquet'
#: zstd level: 3 is zstd's default (about the size of level 9 here, at a fraction of the time).
ZSTD_LEVEL = 3
#: The int64 columns, first in every file.
STAMP_COLUMNS = ('stamp_ns', 'bag_ns')
#: Values of SOURCES that repeat another for one axis set (wrench_frame): not written.
REPEATED = ('wrench_force', 'wrench_moment')
#: Values of the external wrench estimate (null where a sample has none).
ESTIMATE_VALUES = ('external_force', 'external_moment', 'effort_residual', 'drive_effort')
#: Keys of the file metadata.
METADATA_KEYS = ('robot', 'description', 'description_sha256', 'tool', 'tool_version',
                 'wrench_frame', 'source')
AXES = ('x', 'y', 'z')


@dataclass(frozen=True)
class Column:
    """One float column: its name, the value of the table it comes from, joint and axis."""

    name: str
    value: str
    joint: int = -1
    axis: int = -1


def output_columns(robot: Robot, estimate: bool = False) -> list[Column]:
    """Return the float columns of ``robot`` in file order (module doc)."""
    tokens = topic_tokens(robot.joint_names)
    columns = []
    names = [name for name, source in SOURCES.items()
             if source.field and name not in REPEATED] + ['q', 'qd', 'qdd']
    if estimate:
        names += list(ESTIMATE_VALUES)
    for name in names:
        shape = SOURCES[name].shape if name in SOURCES else Shape.JOINTS
        if shape is Shape.VECTOR:
            columns += [Column(f'{name}.{a}', name, axis=k) for k, a in enumerate(AXES)]
        elif shape is Shape.JOINT_VECTORS:
            columns += [Column(f'{name}.{token}.{a}', name, j, k)
                        for j, token in enumerate(tokens) for k, a in enumerate(AXES)]
        else:
            columns += [Column(f'{name}.{token}', name, j) for j, token in enumerate(tokens)]
    return columns


def description_sha256(description: str) -> str:
    """Return the SHA-256 (hex) of the description file (a bundled name or a path)."""
    path = bundled_descriptions().get(description, Path(description).expanduser())
    return hashlib.sha256(path.read_bytes()).hexdigest()


def file_metadata(robot: Robot, description: str, tool: str, wrench_frame: str,
                  source: str) -> dict[str, str]:
    """Return the file metadata of :data:`METADATA_KEYS`."""
    return {
        'robot': robot.name,
        'description': description,
        'description_sha256': description_sha256(description),
        'tool': tool,
        'tool_version': __version__,
        'wrench_frame': wrench_frame,
        'source': source,
    }


def _meaning(value: str) -> str:
    if value == 'qdd':
        return 'joint accelerations used (rad/s^2 or m/s^2)'
    return SOURCES[value].meaning


class ParquetOutputWriter:
    """
    The Parquet file of one recording's outputs (use as a context manager; module doc).

    On an exception the file is closed and removed (it lives in the tool's staged directory).
    """

    def __init__(self, path: Path | str, robot: Robot, metadata: dict[str, str],
                 estimate: bool = False) -> None:
        self.pa = require('pyarrow', 'fleet')
        self.pq = require('pyarrow.parquet', 'fleet')
        self.path = Path(path)
        self.robot = robot
        self.estimate = estimate
        self.columns = output_columns(robot, estimate)
        pa = self.pa
        fields = [pa.field(name, pa.int64(), nullable=False) for name in STAMP_COLUMNS]
        fields += [pa.field(c.name, pa.float64(), nullable=c.value in ESTIMATE_VALUES,
                            metadata={'meaning': _meaning(c.value)}) for c in self.columns]
        self.schema = pa.schema(fields, metadata=metadata)
        encoding = {c.name: 'BYTE_STREAM_SPLIT' for c in self.columns}
        encoding.update(dict.fromkeys(STAMP_COLUMNS, 'DELTA_BINARY_PACKED'))
        self._writer: Any = self.pq.ParquetWriter(
            self.path, self.schema, compression='zstd', compression_level=ZSTD_LEVEL,
            use_dictionary=False, column_encoding=encoding, write_statistics=True,
        )
        self.rows = 0

    def __enter__(self) -> ParquetOutputWriter:
        return self

    def __exit__(self, exc_type: object, exc: object, tb: object) -> None:
        self.close()
        if exc_type is not None:
            self.path.unlink(missing_ok=True)

    def close(self) -> None:
        if self._writer is not None:
            self._writer.close()
            self._writer = None

    def values(self, outputs: Outputs, q: FloatArray, qd: FloatArray, qdd: FloatArray,
               estimate: ChunkEstimates | None = None) -> dict[str, FloatArray]:
        """
        Return ``{value: (N, width)}`` of the chunk: every value's components in column order.

        ``estimate``: the estimates of the samples that have one.
        """
        samples = q.shape[0]
        g, r = outputs.gripper, outputs.reactions
        blocks: dict[str, FloatArray] = {}
        for name, source in SOURCES.items():
            if not source.field or name in REPEATED:
                continue
            part, attribute = source.field.split('.')
            array = getattr(g if part == 'gripper' else r, attribute)
            blocks[name] = np.asarray(array, dtype=np.float64).reshape(samples, -1)
        blocks.update(q=q, qd=qd, qdd=qdd)
        if self.estimate:
            n = self.robot.dof
            wrench = np.full((samples, 6), np.nan)
            residual, drive = np.full((samples, n), np.nan), np.full((samples, n), np.nan)
            if estimate is not None:
                rows = estimate.rows
                wrench[rows], residual[rows] = estimate.wrench, estimate.residual
                drive[rows] = estimate.drive
            blocks.update(external_force=wrench[:, :3], external_moment=wrench[:, 3:],
                          effort_residual=residual, drive_effort=drive)
        return blocks

    def write(self, outputs: Outputs, q: FloatArray, qd: FloatArray, qdd: FloatArray,
              time_ns: IntArray, bag_ns: IntArray,
              estimate: ChunkEstimates | None = None) -> None:
        """Write ``N`` samples as one row group (``estimate``: see :meth:`values`)."""
        pa = self.pa
        blocks = self.values(outputs, q, qd, qdd, estimate)
        arrays = [pa.array(np.asarray(time_ns, dtype=np.int64)),
                  pa.array(np.asarray(bag_ns, dtype=np.int64))]
        offsets: dict[str, int] = {}
        for column in self.columns:
            block = blocks[column.value]
            k = offsets.get(column.value, 0)
            offsets[column.value] = k + 1
            values = np.ascontiguousarray(block[:, k])
            if column.value in ESTIMATE_VALUES:
                arrays.append(pa.array(values, mask=np.isnan(values)))
            else:
                arrays.append(pa.array(values))
        self._writer.write_table(pa.Table.from_arrays(arrays, schema=self.schema))
        self.rows += int(q.shape[0])
