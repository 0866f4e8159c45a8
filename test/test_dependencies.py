"""
Every third-party module imported is declared in package.xml with its rosdep key.

Every third-party module that the package, its launch file or the tests import is declared in
package.xml with its rosdep key, so `rosdep install --from-paths src` installs what `colcon test`
needs.

The imports are read from the source (``import``/``from`` statements anywhere in a module, and the
module names given to ``pytest.importorskip``, ``importlib.import_module`` and the tools'
``require``); the standard library and the repository's own modules are left out. Each import
name maps to its key below; a new import without a row fails here, as does a row whose key
package.xml lacks.
"""

from __future__ import annotations

import ast
from pathlib import Path
import sys

from catkin_pkg.package import parse_package
import pytest

REPO = Path(__file__).resolve().parent.parent
RUN_TIME_SOURCES = ('manip_kinematics', 'launch')
TEST_SOURCES = ('test',)
#: Calls whose first string argument names a module that gets imported.
IMPORTING_CALLS = ('importorskip', 'import_module', 'require')

#: import name -> rosdep key. Checked by reading ros/rosdistro (commit 8468e88, 2026-08-22):
#: python3-* keys in rosdep/python.yaml, each with an ubuntu entry (python3-rosbags-pip: pip
#: only); the others are packages released in jazzy/distribution.yaml.
IMPORT_KEYS = {
    'numpy': 'python3-numpy',
    'yaml': 'python3-yaml',
    'matplotlib': 'python3-matplotlib',
    'rosbags': 'python3-rosbags-pip',
    'pytest': 'python3-pytest',
    'sympy': 'python3-sympy',
    'catkin_pkg': 'python3-catkin-pkg',
    'mypy': 'python3-mypy',
    'pinocchio': 'pinocchio',
    'rclpy': 'rclpy',
    'ament_index_python': 'ament_index_python',
    'launch': 'launch',
    'launch_ros': 'launch_ros',
    'sensor_msgs': 'sensor_msgs',
    'geometry_msgs': 'geometry_msgs',
    'std_msgs': 'std_msgs',
    'diagnostic_msgs': 'diagnostic_msgs',
    'rcl_interfaces': 'rcl_interfaces',
    'builtin_interfaces': 'builtin_interfaces',
    'rosgraph_msgs': 'rosgraph_msgs',
    'trajectory_msgs': 'trajectory_msgs',
    'lifecycle_msgs': 'lifecycle_msgs',
    'tf2_msgs': 'tf2_msgs',
}

#: The ament linters' tests: ament_flake8, ament_pep257 and ament_xmllint are released in
#: jazzy/distribution.yaml (ament_lint), python3-lxml is in rosdep/python.yaml (same commit).
IMPORT_KEYS.update({
    'ament_flake8': 'ament_flake8',
    'ament_pep257': 'ament_pep257',
    'ament_xmllint': 'ament_xmllint',
    'lxml': 'python3-lxml',
})


#: Optional packages that have no rosdep key (ros/rosdistro, same commit: neither
#: rosdep/python.yaml nor rosdep/base.yaml names pyarrow, dask or distributed; dask.distributed
#: is imported as ``dask``), with the pip extra that installs them. package.xml says so in a
#: comment; the package imports them only through ``tools.common.require``, which names the pip
#: route (checked below), so the node never needs them.
NO_ROSDEP_KEY = {'pyarrow': 'fleet', 'dask': 'fleet'}


def local_modules() -> set[str]:
    test_helpers = {p.stem for p in (REPO / 'test').rglob('*.py')}
    return {'manip_kinematics', '__future__', 'support'} | test_helpers


def imported_modules(source: str) -> set[str]:
    """Top-level names of the modules that ``source`` imports, by statement or by name."""
    found: set[str] = set()
    for node in ast.walk(ast.parse(source)):
        if isinstance(node, ast.Import):
            found.update(alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            found.add(node.module)
        elif isinstance(node, ast.Call) and node.args and isinstance(node.args[0], ast.Constant):
            name = getattr(node.func, 'attr', getattr(node.func, 'id', None))
            if name in IMPORTING_CALLS and isinstance(node.args[0].value, str):
                found.add(node.args[0].value)
    return {name.split('.')[0] for name in found}


def third_party_imports(folders: tuple[str, ...]) -> dict[str, list[str]]:
    """``{import name: [files that import it]}`` over the ``.py`` files in ``folders``."""
    skip = set(sys.stdlib_module_names) | local_modules()
    result: dict[str, list[str]] = {}
    for folder in folders:
        for path in sorted((REPO / folder).rglob('*.py')):
            for name in imported_modules(path.read_text(encoding='utf-8')) - skip:
                result.setdefault(name, []).append(str(path.relative_to(REPO)))
    return result


def declared(kinds: tuple[str, ...]) -> set[str]:
    package = parse_package(str(REPO / 'package.xml'))
    return {dependency.name for kind in kinds for dependency in getattr(package, kind)}


def undeclared(imports: dict[str, list[str]], keys: set[str]) -> list[str]:
    problems = []
    for name, files in sorted(imports.items()):
        if name in NO_ROSDEP_KEY:
            continue
        if name not in IMPORT_KEYS:
            problems.append(f'{name} (imported by {files[0]}): no rosdep key in IMPORT_KEYS of '
                            f'{Path(__file__).name}')
        elif IMPORT_KEYS[name] not in keys:
            problems.append(f'{name} (imported by {files[0]}): package.xml does not declare '
                            f'{IMPORT_KEYS[name]}')
    return problems


def test_the_scan_finds_imports_of_every_form():
    source = ('import numpy.linalg\nfrom yaml import safe_load\nimport os, json\nfrom . import x\n'
              "def f():\n    import sympy\n    pytest.importorskip('pinocchio')\n"
              "    require('rosbags')\n")
    want = {'numpy', 'yaml', 'os', 'json', 'sympy', 'pinocchio', 'rosbags'}
    assert imported_modules(source) == want


def test_run_time_imports_are_exec_dependencies():
    imports = third_party_imports(RUN_TIME_SOURCES)
    assert {'numpy', 'yaml', 'rclpy', 'rosbags', 'matplotlib'} <= set(imports)  # seen by the scan
    assert undeclared(imports, declared(('exec_depends',))) == []


def test_test_imports_are_test_or_exec_dependencies():
    imports = third_party_imports(TEST_SOURCES)
    assert {'pytest', 'pinocchio', 'sympy', 'rosbags'} <= set(imports)  # the scan sees them
    assert undeclared(imports, declared(('test_depends', 'exec_depends'))) == []


@pytest.mark.parametrize('key', ['python3-sympy', 'python3-rosbags-pip', 'rclpy'])
def test_a_missing_declaration_is_reported_with_the_importing_file(key):
    imports = third_party_imports(RUN_TIME_SOURCES + TEST_SOURCES)
    problems = undeclared(imports, declared(('test_depends', 'exec_depends')) - {key})
    assert problems and all(key in p and '.py' in p for p in problems)


def test_an_import_without_a_key_is_reported():
    problems = undeclared({'no_such_library': ['test/test_x.py']}, declared(('exec_depends',)))
    assert problems == ['no_such_library (imported by test/test_x.py): no rosdep key in '
                        'IMPORT_KEYS of test_dependencies.py']


@pytest.mark.parametrize(('module', 'routes'), [
    ('rosbags.highlevel', ('rosdep install --from-paths src', 'python3-rosbags-pip',
                           'PIP_BREAK_SYSTEM_PACKAGES=1', 'pip install rosbags')),
    ('matplotlib.pyplot', ('rosdep install --from-paths src', 'python3-matplotlib',
                           'sudo apt install python3-matplotlib')),
])
def test_a_missing_offline_package_names_the_rosdep_apt_and_pip_routes(
    monkeypatch, module, routes
):
    from manip_kinematics.tools.common import require, ToolError

    for name in (module.split('.')[0], module):
        monkeypatch.setitem(sys.modules, name, None)  # importing them now raises ImportError
    with pytest.raises(ToolError) as caught:
        require(module)
    message = str(caught.value)
    for route in routes + ("pip install 'manip_kinematics[offline]'",):
        assert route in message, message
    key = next(r for r in routes if r.startswith('python3-'))
    assert key == IMPORT_KEYS[module.split('.')[0]]  # the message names the declared key


def test_packages_without_a_rosdep_key_are_imported_only_through_require():
    statements = []
    for path in sorted((REPO / 'manip_kinematics').rglob('*.py')):
        for node in ast.walk(ast.parse(path.read_text(encoding='utf-8'))):
            names = []
            if isinstance(node, ast.Import):
                names = [alias.name for alias in node.names]
            elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
                names = [node.module]
            statements += [f'{path.relative_to(REPO)}: {name}' for name in names
                           if name.split('.')[0] in NO_ROSDEP_KEY]
    assert statements == []
    assert set(NO_ROSDEP_KEY) <= set(third_party_imports(RUN_TIME_SOURCES))  # through require


@pytest.mark.parametrize('module', ['pyarrow.parquet', 'dask.distributed'])
def test_a_missing_fleet_package_names_the_pip_route_and_the_extra(monkeypatch, module):
    from manip_kinematics.tools.common import require, ToolError

    for name in (module.split('.')[0], module):
        monkeypatch.setitem(sys.modules, name, None)
    route = r"rosdep has no key.*pip install.*'manip_kinematics\[fleet\]'"
    with pytest.raises(ToolError, match=route):
        require(module, 'fleet')
