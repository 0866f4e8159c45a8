"""
The tests' own layout: no file under test/ imports a test module, no two share a name.

Helpers shared by test files live in ``test/support/`` (``from support.x import ...``); a test
file that imports another (``from test_process_bag import ...``) runs that module's import-time
code, skips and fixtures in the importer, and breaks when the other test is renamed or moved.
Every import counts: ``import`` and ``from ... import`` at module level or inside a function, and
``importlib.import_module`` or ``__import__`` with a literal name. The check reads the source with
:mod:`ast`; a planted tree in a temporary folder shows that it fails on each form.
"""

from __future__ import annotations

import ast
from collections.abc import Iterator
from pathlib import Path

TESTS = Path(__file__).resolve().parent
#: Calls that import the module their first argument names.
IMPORTING_CALLS = ('import_module', '__import__')


def is_test_module(name: str) -> bool:
    """Whether a dotted module name is a test module (``test_x``, or ``a.b.test_x``)."""
    return name.split('.')[-1].startswith('test_')


def imported_names(tree: ast.AST) -> Iterator[tuple[int, str]]:
    """Every ``(line, module)`` a parsed file imports, by statement or by a literal call."""
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            for alias in node.names:
                yield node.lineno, alias.name
        elif isinstance(node, ast.ImportFrom):
            if node.module:
                yield node.lineno, node.module
            for alias in node.names:  # from . import test_x, from test import test_x
                if node.level or node.module in (None, 'test'):
                    yield node.lineno, alias.name
        elif isinstance(node, ast.Call) and node.args:
            function = node.func
            name = function.attr if isinstance(function, ast.Attribute) else getattr(
                function, 'id', None)
            first = node.args[0]
            if name in IMPORTING_CALLS and isinstance(first, ast.Constant) and isinstance(
                    first.value, str):
                yield node.lineno, first.value


def imports_of_test_modules(root: Path) -> list[str]:
    """Return ``path:line imports module`` for each import of a test module under ``root``."""
    found = []
    for path in sorted(root.rglob('*.py')):
        tree = ast.parse(path.read_text(encoding='utf-8'), str(path))
        for line, module in imported_names(tree):
            if is_test_module(module):
                found.append(f'{path.relative_to(root)}:{line} imports {module}')
    return found


def test_no_file_under_test_imports_a_test_module() -> None:
    assert imports_of_test_modules(TESTS) == []


def test_the_check_finds_each_form_of_a_test_module_import(tmp_path: Path) -> None:
    tree = tmp_path / 'test'
    (tree / 'tools').mkdir(parents=True)
    (tree / 'support').mkdir()
    (tree / 'tools' / 'test_a.py').write_text('def helper():\n    return 1\n')
    (tree / 'tools' / 'test_b.py').write_text('from test_a import helper\n')
    (tree / 'tools' / 'test_c.py').write_text('def test_x():\n    import test_a\n')
    (tree / 'tools' / 'test_d.py').write_text(
        'import importlib\n\n\ndef test_y():\n    importlib.import_module("test_a")\n')
    (tree / 'tools' / 'test_e.py').write_text('from test.tools.test_a import helper\n')
    (tree / 'tools' / 'test_f.py').write_text('from . import test_a\n')
    (tree / 'support' / 'helpers.py').write_text('x = __import__("test_a")\n')
    assert imports_of_test_modules(tree) == [
        'support/helpers.py:1 imports test_a',
        'tools/test_b.py:1 imports test_a',
        'tools/test_c.py:2 imports test_a',
        'tools/test_d.py:5 imports test_a',
        'tools/test_e.py:1 imports test.tools.test_a',
        'tools/test_f.py:1 imports test_a',
    ]


def test_the_check_passes_imports_from_support_and_the_package(tmp_path: Path) -> None:
    tree = tmp_path / 'test'
    (tree / 'support').mkdir(parents=True)
    (tree / 'support' / 'helpers.py').write_text('def helper():\n    return 1\n')
    (tree / 'test_g.py').write_text(
        'from support.helpers import helper\nimport pytest\n'
        'from manip_kinematics.tools.process_bag import main\n'
        'from conftest import help_text\n')
    assert imports_of_test_modules(tree) == []


def shared_basenames(root: Path) -> list[str]:
    """
    Return each test file name that two folders under ``root`` both hold.

    The test folders are no packages (pytest's ``prepend`` import mode): two files of one name
    are one module ``test_x``, and the second stops the collection ("import file mismatch").
    """
    seen: dict[str, list[str]] = {}
    for path in sorted(root.rglob('test_*.py')):
        seen.setdefault(path.name, []).append(str(path.parent.relative_to(root)))
    return [f"{name} in {', '.join(folders)}" for name, folders in seen.items()
            if len(folders) > 1]


def test_no_two_test_files_share_a_name() -> None:
    assert shared_basenames(TESTS) == []


def test_the_name_check_finds_two_files_of_one_name(tmp_path: Path) -> None:
    for folder in ('method', 'compiled'):
        (tmp_path / folder).mkdir()
        (tmp_path / folder / 'test_observer.py').write_text('def test_x():\n    pass\n')
    (tmp_path / 'compiled' / 'test_kernel.py').write_text('def test_y():\n    pass\n')
    assert shared_basenames(tmp_path) == ['test_observer.py in compiled, method']
