"""
Where every number of a set of output topics comes from: the layout derived from the table.

:class:`FillPlan` lays one sample's values out in one flat row and says, for every field of
every topic (:data:`~manip_kinematics.wire.output_table.TABLE`), which entries of that row fill it;
:meth:`FillPlan.sentinel_message` is each topic's message with sentinel values, from which a
library serializer makes the topic's CDR template (:mod:`manip_kinematics.wire.cdr`). The live
messages (``messages.py``) and the bag writers (``tools/bag_writer.py``,
``tools/external_estimate.py``) fill from it. No ROS here.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable, Mapping, Sequence
from typing import Any, TYPE_CHECKING

from manip_kinematics.arrays import FloatArray
from manip_kinematics.method.outputs import WrenchFrame
from manip_kinematics.wire.output_table import FLAG_SHAPES, MESSAGES, Output, Shape, SOURCES, Topic
import numpy as np
import numpy.typing as npt

if TYPE_CHECKING:
    from manip_kinematics.method.outputs import Outputs

IndexArray = npt.NDArray[np.intp]


def _size(shape: Shape, dof: int) -> int:
    return {Shape.VECTOR: 3, Shape.JOINT_VECTORS: 3 * dof, Shape.JOINTS: dof, Shape.FLAG: 1,
            Shape.JOINT_FLAGS: dof}[shape]


class FillPlan:
    """
    Where every number of ``topics`` comes from, for ``dof`` joints.

    One sample's values lie in one flat row, the *extended row*: first the values ``Outputs``
    holds (:attr:`computed`, in first use over ``rows``: :meth:`gather` makes this part, the
    *gather row*), then those the caller hands in (:attr:`given`, e.g. ``q``, ``qd``). ``rows``
    are the table rows the row is laid out for (all the per-sample rows, or all the estimate
    rows), so that a subset of topics shares the layout. :attr:`pick` lists, topic by topic and
    field by field, the extended-row index of every float64 of the messages, in the order of
    the sentinels of :meth:`sentinel_message`.
    """

    def __init__(self, rows: Sequence[Output], topics: Sequence[Topic], dof: int,
                 wrench_frame: WrenchFrame = WrenchFrame.LINK) -> None:
        self.topics = list(topics)
        self.dof = dof
        self.wrench_frame = wrench_frame
        used: list[str] = []
        for row in (*rows, *(t.row for t in self.topics if t.row is not None)):
            used += [name for name in row.value if name not in used]
        self.computed = tuple(name for name in used if SOURCES[name].field)
        self.given = tuple(name for name in used if not SOURCES[name].field)
        self.offsets: dict[str, int] = {}
        offset = 0
        for name in self.computed + self.given:
            self.offsets[name] = offset
            offset += _size(SOURCES[name].shape, dof)
        self.row_size = sum(_size(SOURCES[name].shape, dof) for name in self.computed)
        self.size = offset
        self._fields = [tuple(SOURCES[name].field_for(wrench_frame).split('.'))
                        for name in self.computed]
        self.gather: Callable[..., FloatArray] = self._compiled_gather()
        """``gather(outputs, sample=0, out=None)``: the gather row of sample ``sample`` (every
        computed value, in order), into ``out`` (``(row_size,)``) when given."""
        self.fields: list[list[IndexArray]] = [self._topic_fields(t) for t in self.topics]
        flags = [MESSAGES[t.type].boolean for t in self.topics]
        self.slot_counts = [0 if flag else sum(len(f) for f in fields)
                            for fields, flag in zip(self.fields, flags)]
        self.flag_counts = [sum(len(f) for f in fields) if flag else 0
                            for fields, flag in zip(self.fields, flags)]
        self.pick: IndexArray = _joined(f for f, flag in zip(self.fields, flags) if not flag)
        self.flag_pick: IndexArray = _joined(f for f, flag in zip(self.fields, flags) if flag)

    def _compiled_gather(self) -> Callable[..., FloatArray]:
        """
        Return the gather of this layout as one generated function.

        As rosbags generates its (de)serializers from the message definitions: one
        ``concatenate`` of the named fields, as fast as the hand-written gather it replaces
        (a loop over the fields costs about 2 µs more per sample).
        """
        groups = sorted({group for group, _ in self._fields})
        parts = []
        for name, (group, field) in zip(self.computed, self._fields):
            if not (group.isidentifier() and field.isidentifier()):
                raise ValueError(f'{group}.{field}: not a field name')
            ravel = '.ravel()' if SOURCES[name].shape is Shape.JOINT_VECTORS else ''
            parts.append(f'{group}.{field}[sample]{ravel}')
        source = '\n'.join([
            'def gather(outputs, sample=0, out=None):',
            *(f'    {group} = outputs.{group}' for group in groups),
            f'    return concatenate(({", ".join(parts)},), out=out)' if parts else
            '    return empty(0) if out is None else out',
        ])
        namespace: dict[str, Any] = {'concatenate': np.concatenate, 'empty': np.empty}
        exec(compile(source, f'<gather of {len(parts)} fields>', 'exec'), namespace)  # noqa: S102
        gather: Callable[..., FloatArray] = namespace['gather']
        return gather

    def _topic_fields(self, topic: Topic) -> list[IndexArray]:
        """Extended-row indices of each field of ``topic``."""
        if topic.row is None:
            raise ValueError(f'{topic.name}: not a topic of the output table')
        out = []
        for name in topic.row.value:
            source, start = SOURCES[name], self.offsets[name]
            if source.shape is Shape.JOINT_VECTORS:
                start += 3 * topic.joint
            if source.shape is Shape.JOINT_FLAGS and topic.joint >= 0:
                start += topic.joint  # a per-joint topic: its joint's flag
            size = (self.dof if source.shape is Shape.JOINTS
                    else 1 if source.shape in FLAG_SHAPES else 3)
            out.append(start + np.arange(size, dtype=np.intp))
        return out

    def gather_many(self, outputs: Outputs) -> FloatArray:
        """Return the gather rows of every sample of ``outputs``, ``(N, row_size)``."""
        parts = [getattr(getattr(outputs, group), name) for group, name in self._fields]
        return np.concatenate([p.reshape(p.shape[0], -1) for p in parts], axis=1)

    def extended(self, gathered: FloatArray, given: Mapping[str, npt.ArrayLike]) -> FloatArray:
        """Return ``gathered`` (``(row_size,)`` or ``(N, row_size)``) with ``given`` after it."""
        lead = gathered.shape[:-1]
        parts = [gathered] + [np.asarray(given[name], dtype=np.float64).reshape(*lead, -1)
                              for name in self.given]
        return np.concatenate(parts, axis=-1)

    def sentinel_message(self, index: int, joint_names: Sequence[str],
                         first: float, stamp: tuple[int, int], true_flag: int = -1,
                         ) -> dict[str, Any]:
        """
        Return topic ``index``'s message as nested fields, its float64 slots ``first + k``.

        ``k`` counts the topic's slots in :attr:`pick` order; the header (if any) carries
        ``stamp`` ``(sec, nanosec)`` and the topic's frame id, a JointState the joint names.
        Its boolean slots are ``False`` but the one numbered ``true_flag`` (in
        :attr:`flag_pick` order): a flag holds no sentinel, so a backend serializes the message
        once with every flag false and once per flag with that one true, and the byte that
        changes is the flag's (:meth:`~manip_kinematics.wire.cdr.Template.locate`). Each
        backend builds it as its message class and serializes it.
        """
        topic = self.topics[index]
        shape = MESSAGES[topic.type]
        fields: dict[str, Any] = {}
        if shape.header:
            fields['header'] = {'stamp': {'sec': stamp[0], 'nanosec': stamp[1]},
                                'frame_id': topic.frame_id or ''}
        if shape.per_joint:
            fields['name'] = list(joint_names)
        k = flag = 0
        for path, indices in zip(shape.fields, self.fields[index]):
            *parents, last = path.split('.')
            target = fields
            for part in parents:
                target = target.setdefault(part, {})
            if shape.boolean:
                target[last] = flag == true_flag
                flag += 1
                continue
            values = [first + k + i for i in range(len(indices))]
            k += len(indices)
            if shape.per_joint:
                target[last] = values
            else:
                target[last] = dict(zip('xyz', values))
        return fields


def _joined(fields: Iterable[list[IndexArray]]) -> IndexArray:
    """Return the indices of ``fields`` (each topic's, each field's) as one array."""
    parts = [np.concatenate(f) for f in fields if f]
    joined: IndexArray = np.concatenate(parts or [np.zeros(0, dtype=np.intp)]).astype(np.intp)
    return joined
