"""
Bounded reading of untrusted input: file sizes, YAML, and the values quoted in messages.

Every input costs bounded time and memory before a clear refusal. Each :class:`Limit` has a
default and an environment variable that raises it; a refusal names both, for example::

    description file /tmp/big.yaml: 12582912 bytes, over the limit of 1048576 bytes
    (set MANIP_KINEMATICS_MAX_DESCRIPTION_BYTES to raise it)

YAML is read by :func:`load_yaml`: a safe loader (only plain data, as ``yaml.safe_load``) whose
composer counts every node it builds, an alias counting as the whole node it repeats, and
refuses past ``max_nodes`` (so a "billion laughs" of nested aliases costs as much as the nodes
it may expand to, whoever walks the data later), refuses nesting deeper than
:data:`YAML_DEPTH`, an alias inside the node it names, duplicate keys (with their key path) and
integers of more than :data:`MAX_INTEGER_CHARACTERS` characters (Python refuses ints of over
4300 digits, and such a number is absurd anyway).
"""

from __future__ import annotations

from dataclasses import dataclass
import os
from pathlib import Path
import reprlib
from typing import Any

from manip_kinematics.errors import ManipKinematicsError
import yaml
from yaml.events import (
    AliasEvent, MappingEndEvent, MappingStartEvent, ScalarEvent, SequenceEndEvent,
    SequenceStartEvent, StreamEndEvent,
)
from yaml.nodes import MappingNode, Node, ScalarNode, SequenceNode

#: Longest integer literal read from YAML (characters, sign and underscores included).
MAX_INTEGER_CHARACTERS = 100
#: Longest quotation of a value in a message (characters).
QUOTE_LENGTH = 60


class InputError(ManipKinematicsError):
    """An input is too large, too deep or malformed; the message names the input and the limit."""


@dataclass(frozen=True)
class Limit:
    """A bound on an input: ``default``, raised by the environment variable ``variable``."""

    what: str
    default: int
    variable: str
    unit: str

    def value(self) -> int:
        """Return the limit in force: ``$variable`` if a positive integer, else the default."""
        text = os.environ.get(self.variable, '').strip()
        if text.isdigit() and int(text) > 0:
            return int(text)
        return self.default

    def refusal(self, subject: str, amount: int | str) -> str:
        """``subject: amount unit, over the limit of N unit (set VARIABLE to raise it)``."""
        return (
            f'{subject}: {amount} {self.unit}, over the limit of {self.value()} {self.unit} '
            f'({self.what}; set {self.variable} to raise it)'
        )


DESCRIPTION_BYTES = Limit(
    'size of a YAML description', 1 << 20, 'MANIP_KINEMATICS_MAX_DESCRIPTION_BYTES', 'bytes'
)
YAML_NODES = Limit(
    'YAML nodes of a description, aliases expanded',
    100_000,
    'MANIP_KINEMATICS_MAX_YAML_NODES',
    'nodes',
)
TRAJECTORY_BYTES = Limit(
    'size of a trajectory file', 16 << 20, 'MANIP_KINEMATICS_MAX_TRAJECTORY_BYTES', 'bytes'
)
TRAJECTORY_NODES = Limit(
    'YAML nodes of a trajectory, aliases expanded',
    1_000_000,
    'MANIP_KINEMATICS_MAX_TRAJECTORY_NODES',
    'nodes',
)
METADATA_BYTES = Limit(
    "size of a bag's metadata.yaml", 16 << 20, 'MANIP_KINEMATICS_MAX_METADATA_BYTES', 'bytes'
)
METADATA_NODES = Limit(
    "YAML nodes of a bag's metadata.yaml, aliases expanded", 1_000_000,
    'MANIP_KINEMATICS_MAX_METADATA_NODES', 'nodes',
)
URDF_BYTES = Limit('size of a URDF', 16 << 20, 'MANIP_KINEMATICS_MAX_URDF_BYTES', 'bytes')
URDF_ELEMENTS = Limit(
    'XML elements of a URDF', 200_000, 'MANIP_KINEMATICS_MAX_URDF_ELEMENTS', 'elements'
)
YAML_DEPTH = Limit('nesting depth of YAML', 64, 'MANIP_KINEMATICS_MAX_YAML_DEPTH', 'levels')


# --- quoting values in messages -----------------------------------------------------------------


class _Quote(reprlib.Repr):
    """reprlib with small bounds; integers too long for ``repr`` are described, not printed."""

    def __init__(self) -> None:
        super().__init__()
        self.maxlevel, self.maxdict, self.maxlist, self.maxtuple = 2, 4, 6, 6
        self.maxset = self.maxfrozenset = self.maxdeque = self.maxarray = 6
        self.maxstring = self.maxother = self.maxlong = QUOTE_LENGTH // 2

    def repr_int(self, x: int, level: int) -> str:
        if x.bit_length() > 3 * QUOTE_LENGTH:  # ~54 digits; repr of > 4300 digits raises
            return f'<an integer of about {int(x.bit_length() * 0.30103) + 1} digits>'
        return super().repr_int(x, level)


_QUOTE = _Quote()


def quote(value: Any) -> str:
    """
    Return a short ``repr`` of ``value`` for a message.

    It is bounded in time and length whatever ``value`` is (deep, shared or self-referencing
    structures, huge strings and integers).
    """
    try:
        text = _QUOTE.repr(value)
    except Exception:  # noqa: BLE001 - a message must never fail on the value it quotes
        text = f'<{type(value).__name__}>'
    return text if len(text) <= QUOTE_LENGTH else text[: QUOTE_LENGTH - 3] + '...'


# --- files ---------------------------------------------------------------------------------------


def read_bounded(path: str | Path, limit: Limit, subject: str) -> bytes:
    """
    Return the bytes of the file at ``path``, refused with :class:`InputError` past ``limit``.

    The limit is checked on the size before reading, and on what is read, for files that grow
    or lie.
    """
    maximum = limit.value()
    path = Path(path).expanduser()
    try:
        size = path.stat().st_size
        if size > maximum:
            raise InputError(limit.refusal(f'{subject} {path}', size))
        with path.open('rb') as file:
            data = file.read(maximum + 1)
    except OSError as error:
        raise InputError(
            f'{subject} {path}: could not read file: {error.strerror or error}'
        ) from None
    if len(data) > maximum:
        raise InputError(limit.refusal(f'{subject} {path}', f'more than {maximum}'))
    return data


# --- YAML ----------------------------------------------------------------------------------------


class YamlRefused(yaml.YAMLError):  # type: ignore[misc]
    """The YAML document breaks a limit or a rule of :func:`load_yaml`."""


def _key_text(node: Node) -> str:
    return str(node.value) if isinstance(node, ScalarNode) else '?'


class _BoundedComposer:
    """
    PyYAML's composer with node counting, a depth limit, key paths and duplicate-key checks.

    It is placed before the parser in the loader's bases, so its ``get_single_node`` is used.
    """

    max_nodes = 0
    max_depth = 0
    _limit: Limit

    def _start(self) -> None:
        self.anchors: dict[str, Node] = {}
        self._total = 0  # nodes so far, each alias counted as the size of the node it repeats
        self._sizes: dict[int, int] = {}  # id(anchored node) -> its size, once complete
        self._path: list[str] = []

    def _where(self) -> str:
        """Return the key path being composed, e.g. ``joints[0].link.mass`` (shortened)."""
        text = ''
        for part in self._path:
            text += part if part.startswith('[') or not text else '.' + quote(part).strip("'")
        return (
            text if len(text) <= QUOTE_LENGTH else text[:30] + '...' + text[-25:]
        ) or 'top level'

    def _count(self, amount: int, mark: Any) -> None:
        self._total += amount
        if self._total > self.max_nodes:
            raise YamlRefused(
                f'{self._where()} (line {mark.line + 1}): more than {self.max_nodes} nodes with '
                f'aliases expanded ({self._limit.what}; set {self._limit.variable} to raise it)'
            )

    def get_single_node(self) -> Node | None:
        self._start()
        self.get_event()  # type: ignore[attr-defined]  # StreamStart
        document = None
        if not self.check_event(StreamEndEvent):  # type: ignore[attr-defined]
            self.get_event()  # type: ignore[attr-defined]  # DocumentStart
            document = self.compose_node(None, None)
            self.get_event()  # type: ignore[attr-defined]  # DocumentEnd
        if not self.check_event(StreamEndEvent):  # type: ignore[attr-defined]
            event = self.get_event()  # type: ignore[attr-defined]
            raise YamlRefused(f'line {event.start_mark.line + 1}: a second document; expected one')
        self.get_event()  # type: ignore[attr-defined]  # StreamEnd
        return document

    def compose_node(self, parent: Node | None, index: Any) -> Node:
        event = self.peek_event()  # type: ignore[attr-defined]
        if isinstance(event, AliasEvent):
            self.get_event()  # type: ignore[attr-defined]
            node = self.anchors.get(event.anchor)
            if node is None:
                raise YamlRefused(
                    f'{self._where()} (line {event.start_mark.line + 1}): '
                    f'undefined alias *{quote(event.anchor)}'
                )
            size = self._sizes.get(id(node))
            if size is None:
                raise YamlRefused(
                    f'{self._where()} (line {event.start_mark.line + 1}): alias '
                    f'*{quote(event.anchor)} inside the node it names (a cycle)'
                )
            self._count(size, event.start_mark)
            return node
        anchor = event.anchor
        if anchor is not None and anchor in self.anchors:
            raise YamlRefused(
                f'{self._where()} (line {event.start_mark.line + 1}): duplicate '
                f'anchor &{quote(anchor)}'
            )
        if len(self._path) >= self.max_depth:
            raise YamlRefused(
                f'{self._where()} (line {event.start_mark.line + 1}): nested deeper than '
                f'{self.max_depth} levels ({YAML_DEPTH.what}; set {YAML_DEPTH.variable} to raise '
                'it)'
            )
        before = self._total
        self._count(1, event.start_mark)
        if isinstance(event, ScalarEvent):
            node = self._scalar(anchor)
        elif isinstance(event, SequenceStartEvent):
            node = self._sequence(anchor)
        elif isinstance(event, MappingStartEvent):
            node = self._mapping(anchor)
        else:
            raise YamlRefused(
                f'line {event.start_mark.line + 1}: unexpected {type(event).__name__}'
            )
        if anchor is not None:
            self._sizes[id(node)] = self._total - before
        return node

    def _tag(self, event: Any, kind: type, value: Any) -> str:
        tag = event.tag
        if tag is None or tag == '!':
            tag = self.resolve(kind, value, event.implicit)  # type: ignore[attr-defined]
        return str(tag)

    def _scalar(self, anchor: str | None) -> Node:
        event = self.get_event()  # type: ignore[attr-defined]
        node = ScalarNode(
            self._tag(event, ScalarNode, event.value),
            event.value,
            event.start_mark,
            event.end_mark,
            style=event.style,
        )
        if anchor is not None:
            self.anchors[anchor] = node
        return node

    def _sequence(self, anchor: str | None) -> Node:
        start = self.get_event()  # type: ignore[attr-defined]
        node = SequenceNode(
            self._tag(start, SequenceNode, None),
            [],
            start.start_mark,
            None,
            flow_style=start.flow_style,
        )
        if anchor is not None:
            self.anchors[anchor] = node
        index = 0
        while not self.check_event(SequenceEndEvent):  # type: ignore[attr-defined]
            self._path.append(f'[{index}]')
            node.value.append(self.compose_node(node, index))
            self._path.pop()
            index += 1
        node.end_mark = self.get_event().end_mark  # type: ignore[attr-defined]
        return node

    def _mapping(self, anchor: str | None) -> Node:
        start = self.get_event()  # type: ignore[attr-defined]
        node = MappingNode(
            self._tag(start, MappingNode, None),
            [],
            start.start_mark,
            None,
            flow_style=start.flow_style,
        )
        if anchor is not None:
            self.anchors[anchor] = node
        seen: dict[tuple[str, str], int] = {}
        while not self.check_event(MappingEndEvent):  # type: ignore[attr-defined]
            self._path.append('?')
            key = self.compose_node(node, None)
            self._path[-1] = _key_text(key)
            if isinstance(key, ScalarNode):
                identity = (key.tag, key.value)
                if identity in seen:
                    raise YamlRefused(
                        f'{self._where()}: duplicate key (line {key.start_mark.line + 1}, '
                        f'first given at line {seen[identity]})'
                    )
                seen[identity] = key.start_mark.line + 1
            value = self.compose_node(node, key)
            self._path.pop()
            node.value.append((key, value))
        node.end_mark = self.get_event().end_mark  # type: ignore[attr-defined]
        return node


class _BoundedConstructor(yaml.constructor.SafeConstructor):  # type: ignore[misc]
    """``SafeConstructor`` that refuses integer literals longer than MAX_INTEGER_CHARACTERS."""

    def construct_yaml_int(self, node: ScalarNode) -> int:
        if len(node.value) > MAX_INTEGER_CHARACTERS:
            raise YamlRefused(
                f'line {node.start_mark.line + 1}: an integer of {len(node.value)} '
                f'characters; at most {MAX_INTEGER_CHARACTERS} are read'
            )
        return super().construct_yaml_int(node)  # type: ignore[no-any-return]


_BoundedConstructor.add_constructor(
    'tag:yaml.org,2002:int', _BoundedConstructor.construct_yaml_int
)

try:  # libyaml's parser where PyYAML was built with it (fast), else PyYAML's own
    from yaml.cyaml import CParser as _CParser
except ImportError:  # pragma: no cover - PyYAML without libyaml
    _CParser = None
_PARSER_BASES: tuple[type, ...] = (
    (_CParser,)
    if _CParser is not None
    else (yaml.reader.Reader, yaml.scanner.Scanner, yaml.parser.Parser)
)


_LOADER_BASES: tuple[type, ...] = (
    _BoundedComposer, *_PARSER_BASES, _BoundedConstructor, yaml.resolver.Resolver
)


class _BoundedLoader(*_LOADER_BASES):  # type: ignore[misc]

    def __init__(self, stream: bytes | str, limit: Limit, max_depth: int) -> None:
        if _CParser is not None:
            _CParser.__init__(self, stream)
        else:
            yaml.reader.Reader.__init__(self, stream)
            yaml.scanner.Scanner.__init__(self)
            yaml.parser.Parser.__init__(self)
        _BoundedConstructor.__init__(self)
        yaml.resolver.Resolver.__init__(self)
        self._limit = limit
        self.max_nodes = limit.value()
        self.max_depth = max_depth


def load_yaml(data: bytes | str, subject: str, nodes: Limit = YAML_NODES) -> Any:
    """
    Return the plain data of one YAML document (as ``yaml.safe_load``).

    Or raise :class:`InputError` naming ``subject`` (when not empty), the key path, the line and
    the rule or limit broken (module doc).
    """
    prefix = f'{subject}: ' if subject else ''
    loader = None
    try:
        loader = _BoundedLoader(data, nodes, YAML_DEPTH.value())
        return loader.get_single_data()
    except YamlRefused as error:
        raise InputError(f'{prefix}{error}') from None
    except yaml.YAMLError as error:
        raise InputError(f'{prefix}could not load YAML: {_first_lines(error)}') from None
    except RecursionError:  # unreachable under the depth limit; kept as a last guard
        raise InputError(f'{prefix}YAML nested too deeply') from None
    finally:
        if loader is not None:
            loader.dispose()


def _first_lines(error: BaseException, count: int = 4) -> str:
    lines = str(error).strip().splitlines()
    text = ' '.join(line.strip() for line in lines[:count])
    return text if len(text) <= 300 else text[:297] + '...'
