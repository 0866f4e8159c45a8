"""
Joint names as ROS topic-name tokens: the rule behind ``reactions/<joint>``.

URDF and YAML allow any string as a joint name (``joint-1``, ``elbow joint``, ``épaule``,
``1st``, ``~tool``), but a ROS topic-name token is ``[A-Za-z_][A-Za-z0-9_]*``. Each joint gets
the token of :func:`topic_tokens`, one rule used by the node, the offline tools and
``urdf_to_yaml``:

1. A name that already is a token of at most :data:`MAX_TOKEN_LENGTH` characters is kept.
2. Any other name: every character outside ``[A-Za-z0-9_]`` becomes ``_`` (a space, ``-``,
   ``~``, ``/``, each non-ASCII letter); a result that is empty or starts with a digit or ``_``
   gets the prefix ``j`` (a leading ``_`` would hide the topic from ``ros2 topic list``); it is
   cut to :data:`MAX_TOKEN_LENGTH` characters.
3. Collisions: kept names (rule 1) are taken first; a mapped name already taken gets the first
   free suffix ``_2``, ``_3``, ... in chain order. So the mapping is one-to-one.

>>> topic_tokens(["joint-1", "joint_1", "elbow joint", "1st", "~tool"])
('joint_1_2', 'joint_1', 'elbow_joint', 'j1st', 'j_tool')

The joint keeps its real name everywhere else: in ``joint_efforts.name``, in the logs and in the
descriptions. Only the topic name is mapped.
"""

from __future__ import annotations

from collections.abc import Sequence
import re

#: Longest token kept or produced before a collision suffix: with ``reactions/`` and a
#: namespace of up to ~120 characters the full name stays within rmw's 247 characters.
MAX_TOKEN_LENGTH = 100
#: Prefix of a mapped name that would start with a digit or an underscore.
TOKEN_PREFIX = 'j'

_TOKEN = re.compile(r'[A-Za-z_][A-Za-z0-9_]*')
_NOT_TOKEN_CHARACTER = re.compile(r'[^A-Za-z0-9_]')


def is_topic_token(name: str) -> bool:
    """Whether ``name`` is kept as it is (rule 1 of the module doc)."""
    return len(name) <= MAX_TOKEN_LENGTH and _TOKEN.fullmatch(name) is not None


def mapped_token(name: str) -> str:
    """Rule 2 of the module doc, without collision handling."""
    if is_topic_token(name):
        return name
    token = _NOT_TOKEN_CHARACTER.sub('_', name)
    if not token or token[0].isdigit() or token[0] == '_':
        token = TOKEN_PREFIX + token
    return token[:MAX_TOKEN_LENGTH]


def topic_tokens(names: Sequence[str]) -> tuple[str, ...]:
    """One distinct topic-name token per name, in order (module doc, rules 1 to 3)."""
    taken = {name for name in names if is_topic_token(name)}
    tokens = []
    for name in names:
        if is_topic_token(name):
            tokens.append(name)
            continue
        base = mapped_token(name)
        token, suffix = base, 2
        while token in taken:
            token, suffix = f'{base}_{suffix}', suffix + 1
        taken.add(token)
        tokens.append(token)
    return tuple(tokens)


def renamed(names: Sequence[str]) -> list[tuple[str, str]]:
    """``(name, token)`` for each name whose token differs from it (for logs and notes)."""
    return [(name, token) for name, token in zip(names, topic_tokens(names)) if name != token]
