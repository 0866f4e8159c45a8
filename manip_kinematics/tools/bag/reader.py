"""
Reading rosbag2 JointState topics through rosbags' public ``AnyReader``.

:class:`JointStateBag` opens a rosbag2 directory as ``ros2 bag record`` writes it (sqlite3 or mcap
storage, embedded message definitions or the ROS 2 Jazzy typestore) and yields the JointState
samples of one topic in chunks, as arrays in the description's joint order.
"""

from __future__ import annotations

from collections import deque
from collections.abc import Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from manip_kinematics.arrays import FloatArray
from manip_kinematics.errors import JointStateError
from manip_kinematics.model.bounded_input import (
    InputError,
    load_yaml,
    METADATA_BYTES,
    METADATA_NODES,
    read_bounded,
)
from manip_kinematics.stream.joint_stream import JointStream, StreamConfig
from manip_kinematics.timestamps import NS_PER_S, stamp_ns
from manip_kinematics.tools.bag.common import (
    absolute_topic,
    BagError,
    first_line,
    JointSamples,
    ReadStats,
    SKIPPED_LISTED,
    SUPPORTED_STORAGE,
    typestore,
)
from manip_kinematics.tools.common import require
from manip_kinematics.wire import output_table as contract
from manip_kinematics.wire.cdr import (
    CDR_HEADER_SIZE,
    JointStateLayout,
    parse_joint_state,
    RawJointState,
    STAMP_END,
)
import numpy as np
import numpy.typing as npt

IntArray = npt.NDArray[np.int64]


def open_reader(path: Path) -> Any:
    """Open a rosbags ``AnyReader`` on the rosbag2 directory ``path``, or raise BagError."""
    highlevel = require('rosbags.highlevel')
    if not path.exists():
        raise BagError(f'bag {str(path)!r} does not exist')
    if not (path / 'metadata.yaml').is_file():
        raise BagError(f'bag {str(path)!r} is not a rosbag2 directory (no metadata.yaml)')
    storage = _storage_identifier(path)
    if storage not in SUPPORTED_STORAGE:
        raise BagError(
            f'bag {str(path)!r}: unknown storage format {storage!r} '
            f"(metadata.yaml storage_identifier; supported: {', '.join(SUPPORTED_STORAGE)})"
        )
    try:
        reader = highlevel.AnyReader([path], default_typestore=typestore())
        reader.open()
    except Exception as error:  # rosbags raises several types for bad files
        raise BagError(
            f'cannot open bag {str(path)!r} ({storage}; corrupt file?): {first_line(error)}'
        ) from None
    return reader


def _storage_identifier(path: Path) -> str:
    """``storage_identifier`` of the bag's metadata.yaml, or :class:`BagError`."""
    try:
        data = load_yaml(
            read_bounded(path / 'metadata.yaml', METADATA_BYTES, 'metadata.yaml'),
            '',
            METADATA_NODES,
        )
        return str(data['rosbag2_bagfile_information'].get('storage_identifier', ''))
    except (InputError, KeyError, TypeError, AttributeError) as error:
        raise BagError(
            f'bag {str(path)!r}: unreadable metadata.yaml ({first_line(error)})'
        ) from None


def find_connections(reader: Any, topic: str, msgtype: str, bag: Path) -> list[Any]:
    """Return the connections of ``topic`` (leading ``/`` optional), checked for ``msgtype``."""
    wanted = absolute_topic(topic)
    connections = [c for c in reader.connections if absolute_topic(c.topic) == wanted]
    if not connections:
        present = ', '.join(sorted({c.topic for c in reader.connections})) or 'none'
        raise BagError(f'bag {str(bag)!r} has no topic {wanted!r} (topics: {present})')
    wrong = sorted({c.msgtype for c in connections if c.msgtype != msgtype})
    if wrong:
        raise BagError(
            f"topic {wanted!r} in bag {str(bag)!r} carries {', '.join(wrong)}, not {msgtype}"
        )
    return connections


class JointStateBag:
    """
    JointState samples of one topic of a rosbag2, in chunks (use as a context manager).

    Rules: every message must name every joint of the description (extra names are ignored), else
    :class:`BagError`. Malformed messages (field lengths), times not after the previous sample, and
    samples the live node rejects (:class:`~manip_kinematics.stream.joint_stream.JointStream`'s
    rules on the description's joints: ``negative_stamp``, ``non_finite`` for a NaN or inf position
    or an inf velocity or effort, and ``absurd_magnitude`` past ``limits``, the node's
    ``limits.max_abs_*``) are skipped and counted in :attr:`stats`, the first ones with where they
    were and the stream's own words. As in the live node (joint_state_broadcaster's convention), a
    NaN velocity is no measured velocity for that joint in that message (``qd`` then comes from
    positions, joint by joint), the same as no velocity array; a NaN effort is ignored.
    """

    def __init__(
        self,
        path: Path | str,
        topic: str,
        joint_names: Sequence[str],
        description: str = '',
        limits: StreamConfig = StreamConfig(),
        efforts: bool = False,
    ) -> None:
        self.path = Path(path)
        self.limits = limits
        self.keeps_efforts = efforts
        self.topic = absolute_topic(topic)
        self.joint_names = tuple(joint_names)
        self.description = description
        self.stats = ReadStats()
        self._reader = open_reader(self.path)
        try:
            self._connections = find_connections(
                self._reader, self.topic, contract.JOINT_STATE_TYPE, self.path
            )
        except BaseException:
            self._reader.close()
            raise
        self.message_count = int(sum(c.msgcount for c in self._connections))

    def __enter__(self) -> JointStateBag:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def close(self) -> None:
        self._reader.close()

    def chunks(self, size: int) -> Iterator[JointSamples]:
        """
        Yield chunks of at most ``size`` samples, in bag order.

        Consecutive messages with one :class:`JointStateLayout` (the usual case: one driver) are
        decoded together by numpy; any other message is decoded alone (rosbags for non-CDR-LE).
        """
        pending = _Columns()
        batch: list[bytes] = []
        batch_ts: list[int] = []
        first = 0  # number of the first message of the batch
        layout: _CheckedLayout | None = None
        messages = self._reader.messages(connections=self._connections)
        while True:
            try:
                item = next(messages, None)
            except Exception as error:
                raise BagError(
                    f'cannot read bag {str(self.path)!r} (corrupt file?): {first_line(error)}'
                ) from None
            if item is None:
                break
            _, timestamp, raw = item
            raw = bytes(raw)
            self.stats.messages += 1
            if layout is not None and layout.matches(raw):
                if not batch:
                    first = self.stats.messages
                batch.append(raw)
                batch_ts.append(timestamp)
                if len(batch) >= size:
                    self._decode(layout, batch, batch_ts, pending, first)
                    batch, batch_ts = [], []
                    yield from pending.take(size, self, final=False)
                continue
            if batch:
                assert layout is not None
                self._decode(layout, batch, batch_ts, pending, first)
                batch, batch_ts = [], []
            layout = self._single(item, raw, pending)
            yield from pending.take(size, self, final=False)
        if batch and layout is not None:
            self._decode(layout, batch, batch_ts, pending, first)
        yield from pending.take(size, self, final=True)

    def effort_chunks(self, size: int, efforts: deque[FloatArray]) -> Iterator[JointSamples]:
        """
        Yield the samples of :meth:`chunks` that carry a finite effort for every joint.

        The reader must be made with ``efforts=True``. The rest are skipped and counted as
        ``no_effort``. Each chunk's efforts ``(k, n)`` are appended to ``efforts`` as it is
        yielded (the chunk itself carries none).
        """
        if not self.keeps_efforts:
            raise ValueError('effort_chunks needs a JointStateBag made with efforts=True')
        self.stats.skipped.setdefault('no_effort', 0)
        for samples in self.chunks(size):
            assert samples.effort is not None
            kept = np.isfinite(samples.effort).all(axis=1)
            self.stats.skipped['no_effort'] += int((~kept).sum())
            self.stats.samples -= int((~kept).sum())
            if not kept.any():
                continue
            velocity = None if samples.velocity is None else samples.velocity[kept]
            efforts.append(samples.effort[kept])
            yield JointSamples(
                samples.time_ns[kept],
                samples.bag_ns[kept],
                samples.position[kept],
                None if velocity is None or np.isnan(velocity).all() else velocity,
            )

    def _single(
        self, item: tuple[Any, int, Any], raw: bytes, pending: _Columns
    ) -> _CheckedLayout | None:
        """Decode one message on its own; returns its layout if it can start a batch."""
        connection, timestamp, _ = item
        try:
            message = parse_joint_state(raw)
            if message is None:  # not little-endian CDR: rosbags decodes it
                full = self._reader.deserialize(raw, connection.msgtype)
                message = RawJointState(
                    full.header.stamp.sec,
                    full.header.stamp.nanosec,
                    list(full.name),
                    np.asarray(full.position, dtype=np.float64),
                    np.asarray(full.velocity, dtype=np.float64),
                    np.asarray(full.effort, dtype=np.float64),
                    None,
                )
        except Exception as error:
            raise BagError(
                f'message {self.stats.messages} on {self.topic} in bag {str(self.path)!r} '
                f'cannot be deserialised (corrupt file?): {first_line(error)}'
            ) from None
        names = message.name
        missing = [j for j in self.joint_names if j not in names]
        if missing:
            raise BagError(
                f'joints do not match the description {self.description!r}: message '
                f'{self.stats.messages} on {self.topic} names {names}, missing {missing} '
                f'(the description has {list(self.joint_names)})'
            )
        count = len(names)
        optional = ((0,), (count,))
        if (
            message.position.shape != (count,)
            or message.velocity.shape not in optional
            or message.effort.shape not in optional
            or len(set(names)) != count
        ):
            self.stats.skipped['malformed'] += 1
            self.stats.note(
                self.stats.messages,
                stamp_ns(message.sec, message.nanosec),
                'malformed',
                f'{message.position.shape[0]} positions, {message.velocity.shape[0]} velocities, '
                f'{message.effort.shape[0]} efforts for {count} names'
                + (', a name twice' if len(set(names)) != count else ''),
            )
            return None
        has_velocity = message.velocity.shape == (count,)
        has_effort = message.effort.shape == (count,)
        columns = np.array([names.index(j) for j in self.joint_names], dtype=np.intp)
        checked = (
            _CheckedLayout(message.layout, columns, has_velocity, has_effort,
                           _reference_spans(message.layout, raw))
            if message.layout is not None
            else None
        )
        pending.add(
            self,
            np.array([stamp_ns(message.sec, message.nanosec)], dtype=np.int64),
            np.array([timestamp], dtype=np.int64),
            message.position[columns][None, :],
            message.velocity[columns][None, :] if has_velocity else None,
            message.effort[columns][None, :] if has_effort else None,
            self.stats.messages,
        )
        return checked

    def _decode(
        self,
        checked: _CheckedLayout,
        batch: list[bytes],
        batch_ts: list[int],
        pending: _Columns,
        first: int,
    ) -> None:
        """Decode messages of one layout at once: stamps and value columns by offset."""
        layout = checked.layout
        rows = np.frombuffer(b''.join(batch), dtype=np.uint8).reshape(len(batch), layout.size)
        sec = (
            rows[:, CDR_HEADER_SIZE:CDR_HEADER_SIZE + 4]
            .copy()
            .view('<i4')[:, 0]
            .astype(np.int64)
        )
        nanosec = (
            rows[:, CDR_HEADER_SIZE + 4:STAMP_END].copy().view('<u4')[:, 0].astype(np.int64)
        )

        def values(offset: int) -> FloatArray:
            block = (
                rows[:, offset:offset + 8 * layout.position_count]
                .copy()
                .view('<f8')
                .astype(np.float64)
            )
            return block[:, checked.columns]

        position = values(layout.position_offset)
        velocity = values(layout.velocity_offset) if checked.has_velocity else None
        effort = values(layout.effort_offset) if checked.has_effort else None
        pending.add(
            self,
            sec * NS_PER_S + nanosec,
            np.asarray(batch_ts, dtype=np.int64),
            position,
            velocity,
            effort,
            first,
        )


@dataclass(frozen=True)
class _CheckedLayout:
    """
    A layout whose names were checked against the description.

    ``columns`` picks the description's joints, ``has_velocity``/``has_effort`` whether those
    sequences are filled.
    """

    layout: JointStateLayout
    columns: npt.NDArray[np.intp]
    has_velocity: bool
    has_effort: bool
    #: The bytes of the message the layout was read from, over the spans of
    #: :func:`_reference_spans` (what :meth:`matches` compares first).
    reference: tuple[tuple[int, int, bytes], ...] = ()

    def matches(self, raw: bytes) -> bool:
        """
        Return whether ``raw`` has this layout (``JointStateLayout.matches``).

        First against the reference message over a few wide spans (the key slices and the
        padding between them): equal there, ``raw`` has the reference's key, so it matches; else
        the layout's own test decides (another padding, or another layout).
        """
        if len(raw) != self.layout.size:
            return False
        for start, stop, part in self.reference:
            if raw[start:stop] != part:
                return self.layout.matches(raw)
        return True


def _reference_spans(layout: JointStateLayout, raw: bytes) -> tuple[tuple[int, int, bytes], ...]:
    """
    Return ``raw``'s bytes over the key slices of ``layout``, merged across padding.

    Two neighbouring key slices merge when the gap between them holds no stamp and no value
    (only alignment padding), so a message of the usual kind is checked in 4 comparisons, not
    one per slice. ``raw``: a message that matches ``layout``.
    """
    values = [(CDR_HEADER_SIZE, STAMP_END)] + [
        (offset, offset + 8 * count) for offset, count in (
            (layout.position_offset, layout.position_count),
            (layout.velocity_offset, layout.velocity_count),
            (layout.effort_offset, layout.effort_count)) if count]
    spans: list[tuple[int, int]] = []
    for start, stop in layout.key_slices:
        end = spans[-1][1] if spans else -1
        if spans and not any(low < start and high > end for low, high in values):
            spans[-1] = (spans[-1][0], stop)
        else:
            spans.append((start, stop))
    return tuple((start, stop, raw[start:stop]) for start, stop in spans)


def _why(
    source: JointStateBag, stamp: int, bag: int, values: list[FloatArray | None], row: int
) -> tuple[str, str]:
    """
    Return the rule a skipped sample breaks, in the live node's words.

    The sample is given to a fresh :class:`~manip_kinematics.stream.joint_stream.JointStream` with
    the reader's limits, whose rejection names the rule, the joint and the value.
    """
    stream = JointStream(source.joint_names, source.limits)
    position, velocity, effort = (() if v is None else v[row].tolist() for v in values)
    try:
        stream.push(stamp, bag, source.joint_names, position, velocity, effort)
    except JointStateError as error:
        return error.reason, error.detail
    return 'unknown', "accepted by the live node's rules"


def skip_reasons(
    stamp: IntArray,
    position: FloatArray,
    velocity: FloatArray | None,
    effort: FloatArray | None,
    limits: StreamConfig,
) -> npt.NDArray[np.str_]:
    """
    Return, per sample, the live node's rejection reason, or ``""`` for a usable sample.

    The rules 1 of :mod:`manip_kinematics.stream.joint_stream` on the description's joints,
    vectorised: ``negative_stamp`` before 1970; ``non_finite`` for a NaN or inf position, or an inf
    velocity or effort (NaN: absent, joint_state_broadcaster's mark); ``absurd_magnitude`` for a
    finite value past ``limits``.
    """
    fields = [(position, limits.max_abs_position, False)]
    if velocity is not None:
        fields.append((velocity, limits.max_abs_velocity, True))
    if effort is not None:
        fields.append((effort, limits.max_abs_effort, True))
    non_finite = np.zeros(stamp.shape[0], dtype=bool)
    absurd = non_finite.copy()
    for values, limit, nan_is_absent in fields:
        bad = np.isinf(values) if nan_is_absent else ~np.isfinite(values)
        non_finite |= bad.any(axis=1)
        absurd |= (np.abs(values) > limit).any(axis=1)  # NaN > limit is False
    reasons = np.full(stamp.shape[0], '', dtype='<U16')
    reasons[absurd] = 'absurd_magnitude'
    reasons[non_finite] = 'non_finite'  # the stream checks every value's finiteness first
    reasons[stamp < 0] = 'negative_stamp'
    return reasons


class _Columns:
    """
    Accepted samples not yet yielded.

    Applies the skip rules (non-finite values, times not after the previous sample) and the
    zero-stamp rule to every added block.
    """

    def __init__(self) -> None:
        self.time: list[IntArray] = []
        self.bag: list[IntArray] = []
        self.position: list[FloatArray] = []
        self.velocity: list[FloatArray] = []
        self.effort: list[FloatArray] = []
        self.count = 0
        self.last_time: int | None = None

    def add(
        self,
        source: JointStateBag,
        time: IntArray,
        bag: IntArray,
        position: FloatArray,
        velocity: FloatArray | None,
        effort: FloatArray | None,
        first_message: int,
    ) -> None:
        """
        Add a block of consecutive messages, the first of them message ``first_message``.

        ``velocity``/``effort`` ``None``: the messages have no such array.
        """
        stats = source.stats
        number = first_message + np.arange(time.shape[0])
        reasons = skip_reasons(time, position, velocity, effort, source.limits)
        sane = reasons == ''
        if not sane.all():
            for reason in np.unique(reasons[~sane]).tolist():
                stats.skipped[reason] += int((reasons == reason).sum())
            for row in np.flatnonzero(~sane):
                if len(stats.skipped_at) >= SKIPPED_LISTED:
                    break
                reason, detail = _why(
                    source, int(time[row]), int(bag[row]), [position, velocity, effort], int(row)
                )
                stats.note(int(number[row]), int(time[row]), reason, detail)
            time, bag, position, number = time[sane], bag[sane], position[sane], number[sane]
            velocity = velocity[sane] if velocity is not None else None
            effort = effort[sane] if effort is not None else None
        zero = time == 0
        stats.zero_stamps += int(zero.sum())
        time = np.where(zero, bag, time)
        # a sample is kept when its time is after every earlier one (skipped ones are never later)
        before = np.maximum.accumulate(
            np.concatenate([[self.last_time if self.last_time is not None else -(2**62)], time])
        )[:-1]
        increasing = time > before
        stats.skipped['stamp_not_increasing'] += int((~increasing).sum())
        if not increasing.all():
            for row in np.flatnonzero(~increasing)[:SKIPPED_LISTED]:
                stats.note(
                    int(number[row]),
                    int(time[row]),
                    'stamp_not_increasing',
                    'not after the previous sample',
                )
            time, bag, position = time[increasing], bag[increasing], position[increasing]
            velocity = velocity[increasing] if velocity is not None else None
            effort = effort[increasing] if effort is not None else None
        if time.shape[0] == 0:
            return
        if velocity is None:
            velocity = np.full(position.shape, np.nan)  # no array: no joint measured
        stats.count_velocities(source.joint_names, ~np.isnan(velocity))
        self.last_time = int(time[-1])
        self.time.append(time)
        self.bag.append(bag)
        self.position.append(position)
        self.velocity.append(velocity)
        if source.keeps_efforts:
            self.effort.append(np.full(position.shape, np.nan) if effort is None else effort)
        self.count += int(time.shape[0])

    def take(self, size: int, source: JointStateBag, final: bool) -> Iterator[JointSamples]:
        """Yield full chunks of ``size`` (and the rest when ``final``)."""
        if self.count < size and not (final and self.count):
            return
        time, bag = np.concatenate(self.time), np.concatenate(self.bag)
        position, velocity = np.concatenate(self.position), np.concatenate(self.velocity)
        effort = np.concatenate(self.effort) if source.keeps_efforts else None
        start = 0
        while self.count - start >= size or (final and start < self.count):
            stop = min(start + size, self.count)
            source.stats.samples += stop - start
            part = velocity[start:stop]
            yield JointSamples(
                time[start:stop],
                bag[start:stop],
                position[start:stop],
                None if np.isnan(part).all() else part,
                None if effort is None else effort[start:stop],
            )
            start = stop
        self.time, self.bag, self.position = [time[start:]], [bag[start:]], [position[start:]]
        self.velocity = [velocity[start:]]
        self.effort = [] if effort is None else [effort[start:]]
        self.count -= start
