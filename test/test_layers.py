"""
The package's layers: imports go only down, there is no import cycle, and the core has no ROS.

The layers, bottom to top, are the folders of ``manip_kinematics/`` (README "Layout",
docs/architecture.md): the foundation modules ``errors``, ``timestamps`` and ``arrays``, then
``model``, ``method``, ``wire``, ``stream``, ``compiled``, ``ros`` and ``tools``. A module may
import from its own layer and from any layer below it, by its defining module (never through a
package's ``__init__``, which is a face for users). Every import counts: at module level, inside
a function and under ``TYPE_CHECKING``. The checks read the source with :mod:`ast`; a control
tree in a temporary folder shows that each check fails on a planted violation.
"""

from __future__ import annotations

import ast
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import pytest

PACKAGE = Path(__file__).resolve().parents[1] / 'manip_kinematics'
#: The layers, bottom first. The foundation modules are single files at the top of the package.
LAYERS = (('errors', 'timestamps', 'arrays'), ('model',), ('method',), ('wire',), ('stream',),
          ('compiled',), ('ros',), ('tools',))
#: Layers below the ROS adapter: plain Python and numpy.
CORE = ('errors', 'timestamps', 'arrays', 'model', 'method', 'wire', 'stream', 'compiled')
ROS_MODULES = ('rclpy', 'rosidl_runtime_py', 'sensor_msgs', 'geometry_msgs', 'std_msgs',
               'diagnostic_msgs', 'builtin_interfaces', 'lifecycle_msgs', 'tf2_msgs')


@dataclass(frozen=True)
class Import:
    """One import of a package module by another."""

    source: str
    target: str
    line: int
    names: tuple[str, ...]


def module_name(path: Path, root: Path) -> str:
    parts = list(path.relative_to(root.parent).with_suffix('').parts)
    if parts[-1] == '__init__':
        parts.pop()
    return '.'.join(parts)


def modules(root: Path) -> dict[str, Path]:
    return {module_name(p, root): p for p in sorted(root.rglob('*.py'))}


def imports(root: Path) -> Iterator[Import]:
    """Every import of ``root``'s package by one of its modules, the imported names too."""
    package = root.name
    known = modules(root)
    for name, path in known.items():
        for node in ast.walk(ast.parse(path.read_text(), str(path))):
            if isinstance(node, ast.ImportFrom) and node.level == 0 and node.module and (
                    node.module == package or node.module.startswith(package + '.')):
                for alias in node.names:
                    submodule = f'{node.module}.{alias.name}'
                    if submodule in known:
                        yield Import(name, submodule, node.lineno, ())
                    else:
                        yield Import(name, node.module, node.lineno, (alias.name,))
            elif isinstance(node, ast.Import):
                for alias in node.names:
                    if alias.name == package or alias.name.startswith(package + '.'):
                        yield Import(name, alias.name, node.lineno, ())


def layer_of(module: str) -> int | None:
    parts = module.split('.')
    if len(parts) < 2:
        return None  # the package itself
    for rank, layer in enumerate(LAYERS):
        if parts[1] in layer:
            return rank
    return None


def upward_imports(root: Path) -> list[str]:
    found = []
    for item in imports(root):
        source, target = layer_of(item.source), layer_of(item.target)
        if source is None or target is None:
            continue
        if target > source:
            found.append(f'{item.source}:{item.line} imports {item.target} '
                         f'({LAYERS[target][0]} is above {LAYERS[source][0]})')
    return found


def imports_through_a_face(root: Path) -> list[str]:
    """Names imported from a package's ``__init__`` by a module of the package itself."""
    known = modules(root)
    faces = {name for name, path in known.items() if path.name == '__init__.py'}
    return [f'{item.source}:{item.line} imports {", ".join(item.names)} from the face '
            f'{item.target}' for item in imports(root)
            if item.target in faces and item.names and item.target != item.source
            and not known[item.source].name == '__init__.py'
            and not set(item.names) <= defined_in(known[item.target])]


def defined_in(path: Path) -> set[str]:
    """Return the names a module defines itself (assigned, def, class), not those it imports."""
    names: set[str] = set()
    for node in ast.parse(path.read_text(), str(path)).body:
        if isinstance(node, (ast.FunctionDef, ast.ClassDef)):
            names.add(node.name)
        elif isinstance(node, ast.Assign):
            names.update(t.id for t in node.targets if isinstance(t, ast.Name))
        elif isinstance(node, ast.AnnAssign) and isinstance(node.target, ast.Name):
            names.add(node.target.id)
    return names


def cycles(root: Path) -> list[list[str]]:
    graph: dict[str, set[str]] = {name: set() for name in modules(root)}
    for item in imports(root):
        if item.target in graph and item.target != item.source:
            graph[item.source].add(item.target)
    faces = {name for name, path in modules(root).items() if path.name == '__init__.py'}
    found: list[list[str]] = []
    state: dict[str, int] = {}  # 1: on the path, 2: done
    path: list[str] = []

    def visit(node: str) -> None:
        state[node] = 1
        path.append(node)
        for nxt in sorted(graph[node]):
            if nxt in faces:  # a face imports its own modules; a module never imports its face
                continue
            if state.get(nxt) == 1:
                found.append(path[path.index(nxt):] + [nxt])
            elif nxt not in state:
                visit(nxt)
        path.pop()
        state[node] = 2

    for node in sorted(graph):
        if node not in state:
            visit(node)
    return found


def ros_imports_in_the_core(root: Path) -> list[str]:
    found = []
    for name, path in modules(root).items():
        parts = name.split('.')
        if len(parts) < 2 or parts[1] not in CORE:
            continue
        for node in ast.walk(ast.parse(path.read_text(), str(path))):
            targets = ([node.module or ''] if isinstance(node, ast.ImportFrom)
                       else [a.name for a in node.names] if isinstance(node, ast.Import) else [])
            for target in targets:
                if target.split('.')[0] in ROS_MODULES:
                    found.append(f'{name}:{node.lineno} imports {target}')
    return found


def test_every_module_of_the_package_is_in_a_layer():
    stray = [name for name in modules(PACKAGE) if name != 'manip_kinematics'
             and layer_of(name) is None]
    assert stray == []
    folders = {p.name for p in PACKAGE.iterdir() if p.is_dir() and p.name != '__pycache__'}
    assert folders == {layer[0] for layer in LAYERS[1:]}


def test_imports_only_go_down_the_layers():
    assert upward_imports(PACKAGE) == []


def test_the_package_has_no_import_cycle():
    assert cycles(PACKAGE) == []


def test_modules_import_from_the_defining_module_not_through_a_face():
    assert imports_through_a_face(PACKAGE) == []


def test_the_foundation_modules_import_nothing_of_the_package():
    assert [item for item in imports(PACKAGE)
            if item.source.split('.')[-1] in LAYERS[0]] == []


def test_the_core_layers_do_not_import_ros():
    assert ros_imports_in_the_core(PACKAGE) == []


@pytest.fixture
def planted(tmp_path: Path) -> Path:
    """Build a small package of the same shape, with one violation of each rule."""
    root = tmp_path / 'manip_kinematics'
    files = {
        '__init__.py': '',
        'errors.py': '',
        'model/__init__.py': 'from manip_kinematics.model.a import A\n',
        'model/a.py': 'A = 1\nfrom manip_kinematics.model.b import B\n',
        'model/b.py': 'def f():\n    from manip_kinematics.model.a import A\n',  # a cycle
        'method/__init__.py': '',
        'method/m.py': 'from manip_kinematics.model import A\n',  # through the face
        'wire/__init__.py': '',
        'wire/w.py': 'import rclpy\n',  # ROS in the core
        'stream/__init__.py': '', 'compiled/__init__.py': '', 'ros/__init__.py': '',
        'tools/__init__.py': '',
        'ros/n.py': '',
        'stream/s.py': 'from typing import TYPE_CHECKING\nif TYPE_CHECKING:\n'
                       '    from manip_kinematics.ros.n import Node\n',  # upward
    }
    for name, text in files.items():
        (root / name).parent.mkdir(parents=True, exist_ok=True)
        (root / name).write_text(text)
    return root


def test_each_check_fails_on_a_planted_violation(planted: Path):
    assert upward_imports(planted) == [
        'manip_kinematics.stream.s:3 imports manip_kinematics.ros.n (ros is above stream)']
    assert cycles(planted) == [['manip_kinematics.model.a', 'manip_kinematics.model.b',
                                'manip_kinematics.model.a']]
    assert imports_through_a_face(planted) == [
        'manip_kinematics.method.m:1 imports A from the face manip_kinematics.model']
    assert ros_imports_in_the_core(planted) == ['manip_kinematics.wire.w:1 imports rclpy']
