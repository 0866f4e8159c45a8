"""
Each state has one owner: no module of the package touches another object's private names.

Scanned with ``ast`` over every module: an attribute ``x._name`` (one leading underscore) is read
or written only on ``self`` or ``cls``, and no module imports a private name of another. Stricter
than "another module's class" (it also refuses a private attribute of another object of the same
class), and cheap to hold.
"""

from __future__ import annotations

import ast
from pathlib import Path

PACKAGE = Path(__file__).resolve().parents[1] / 'manip_kinematics'
OWNERS = ('self', 'cls')


def _private(name: str) -> bool:
    return name.startswith('_') and not name.startswith('__')


def private_uses(path: Path) -> list[str]:
    """Return ``file:line: source`` of every private name ``path`` uses of another object."""
    found = []
    for node in ast.walk(ast.parse(path.read_text(encoding='utf-8'), str(path))):
        if isinstance(node, ast.Attribute) and _private(node.attr):
            if isinstance(node.value, ast.Name) and node.value.id in OWNERS:
                continue
            found.append(f'{path.name}:{node.lineno}: {ast.unparse(node)}')
        elif isinstance(node, ast.ImportFrom):
            found.extend(f'{path.name}:{node.lineno}: from {node.module} import {alias.name}'
                         for alias in node.names if _private(alias.name))
    return found


def test_no_module_touches_a_private_name_of_another_object() -> None:
    modules = sorted(PACKAGE.rglob('*.py'))
    assert len(modules) > 40  # the whole package was scanned
    found = [use for path in modules for use in private_uses(path)]
    assert not found, '\n'.join(found)


def test_the_scan_finds_private_names_of_other_objects(tmp_path: Path) -> None:
    module = tmp_path / 'sample.py'
    module.write_text('from estimation import _weights\n\n\n'
                      'def f(self, stream):\n'
                      '    stream._received += 1\n'
                      '    return self._ok + self._fit._count + stream.__class__\n')
    assert private_uses(module) == [
        'sample.py:1: from estimation import _weights',
        'sample.py:5: stream._received',
        'sample.py:6: self._fit._count',
    ]
