"""
Build tf2_msgs/msg/TFMessage from its interface definition; install it into a venv.

tf2_msgs has no wheel, but its one message the node publishes, ``TFMessage``
(``geometry_msgs/TransformStamped[] transforms``, ros2/geometry2 branch jazzy,
tf2_msgs/msg/TFMessage.msg, copied into :data:`TFMESSAGE_MSG`), builds with the rosidl wheels that
are installed: the generators (``rosidl_generator_c``, ``rosidl_generator_py``) and type supports
(``rosidl_typesupport_c``, ``_fastrtps_c``, ``_introspection_c``) write the C, C++ and Python
sources, which gcc and g++ compile against the headers and libraries of the venv
(``sys.prefix``/include and /lib), as ``rosidl_generate_interfaces`` would. The result is a Python
package ``tf2_msgs`` in ``<folder>/python`` (its libraries in ``<folder>/lib``, found by rpath,
those the type support dispatcher opens loaded with the extension: :data:`LIBRARIES`) that rclpy
publishes and subscribes as the apt one. About 10 s on this machine.

    python scripts/build_tf2_msgs.py --install   # into the venv of this python (setup.sh)
    python scripts/build_tf2_msgs.py FOLDER      # into FOLDER only (a manual check)

``--install`` (:func:`install`) builds into ``<venv>/manip_kinematics_tf2_msgs`` and puts its
``python`` folder on the venv's path with ``manip_kinematics_tf2_msgs.pth`` in site-packages;
deleting both removes it. It refuses an interpreter that is not a venv's, leaves alone a
tf2_msgs that is importable from elsewhere (an apt ROS, sourced), and replaces only a build of its
own (marked by :data:`MARKER`). The tests build with the same code into a temporary folder
(test/support/tf2_msgs_build.py).

The rosidl command line (``rosidl generate``) cannot be used: the venv holds each generator's
entry points twice (an egg-info and a dist-info), which it refuses ("Found duplicate entry
point"), so the generator classes are called directly.
"""

from __future__ import annotations

import argparse
import contextlib
import importlib
from importlib.metadata import entry_points
import importlib.util
import io
import os
from pathlib import Path
import shutil
import subprocess
import sys
import sysconfig
from typing import Any

#: ros2/geometry2, branch jazzy, tf2_msgs/msg/TFMessage.msg.
TFMESSAGE_MSG = 'geometry_msgs/TransformStamped[] transforms\n'
PACKAGE = 'tf2_msgs'
COMPILE_TIMEOUT_S = 300
#: The libraries the Python extension loads (rpath): the dispatcher's ``dlopen`` of a type support
#: by its bare name (rosidl_typesupport_c, type_support_dispatch.hpp) then finds it loaded, by its
#: soname, where ``LD_LIBRARY_PATH`` (read once, at the process's start) would not.
LIBRARIES = ('rosidl_generator_py', 'rosidl_typesupport_c', 'rosidl_typesupport_fastrtps_c',
             'rosidl_typesupport_introspection_c', 'rosidl_generator_c')
#: The folder of an installed build, under the venv's prefix, and its path file in site-packages.
INSTALL_FOLDER = 'manip_kinematics_tf2_msgs'
PATH_FILE = INSTALL_FOLDER + '.pth'
#: The file that marks an install folder as this script's.
MARKER = '.made_by_manip_kinematics'
_TYPES = 'rosidl_cli.command.generate.type_extensions'
_TYPESUPPORTS = 'rosidl_cli.command.generate.typesupport_extensions'


class BuildError(RuntimeError):
    """tf2_msgs could not be built (the message says which step failed and why)."""


def _extension(group: str, name: str) -> object:
    for point in entry_points(group=group):
        if point.name == name:
            module, attribute = point.value.split(':')
            return getattr(importlib.import_module(module), attribute)(name)
    raise BuildError(f'no rosidl generator {name!r} ({group}) is installed')


def _run(command: list[str], step: str) -> None:
    result = subprocess.run(command, capture_output=True, text=True, timeout=COMPILE_TIMEOUT_S)
    if result.returncode != 0:
        raise BuildError(f'{step} failed: {" ".join(command)}\n{result.stderr[-2000:]}')


def build_tf2_msgs(folder: Path) -> Path:
    """
    Build tf2_msgs into ``folder``; return the folder to put on ``sys.path``.

    Raises :class:`BuildError` naming the step that failed.
    """
    prefix = Path(sys.prefix)
    source = folder / 'src'
    (source / 'msg').mkdir(parents=True)
    (source / 'msg' / 'TFMessage.msg').write_text(TFMESSAGE_MSG)
    generated = folder / 'generated'
    os.environ.setdefault('AMENT_PREFIX_PATH', str(prefix))  # rosidl_generator_py asks the index
    steps = [(_TYPES, 'c', generated / 'c' / PACKAGE),
             (_TYPESUPPORTS, 'c', generated / 'typesupport_c' / PACKAGE),
             (_TYPESUPPORTS, 'introspection_c', generated / 'introspection_c' / PACKAGE),
             (_TYPESUPPORTS, 'fastrtps_c', generated / 'fastrtps_c' / PACKAGE),
             (_TYPES, 'py', generated / 'py' / PACKAGE)]
    for group, name, output in steps:
        try:
            generator: Any = _extension(group, name)
            generator.generate(PACKAGE, [f'{source}:msg/TFMessage.msg'], [str(prefix / 'share')],
                               output_path=output)
        except BuildError:
            raise
        except Exception as error:  # noqa: BLE001 - any generator failure is a build failure
            raise BuildError(f'rosidl generator {name} failed: {error!r}') from error
    lib = folder / 'lib'
    lib.mkdir()
    includes = [f'-I{prefix / "include"}']
    includes += [f'-I{d}' for d in sorted((prefix / 'include').iterdir()) if d.is_dir()]
    includes += [f'-I{generated / kind}'
                 for kind in ('c', 'typesupport_c', 'introspection_c', 'fastrtps_c')]
    includes += [f"-I{sysconfig.get_paths()['include']}", f'-I{_numpy_include()}']
    venv_lib = prefix / 'lib'
    links = [f'-L{lib}', f'-L{venv_lib}', f'-Wl,-rpath,{lib}', f'-Wl,-rpath,{venv_lib}']
    c = generated / 'c' / PACKAGE / 'msg' / 'detail'
    shared = ['-shared', '-fPIC', '-O1', *includes]

    def library(name: str, sources: list[Path], libraries: list[str], compiler: str = 'gcc'
                ) -> None:
        soname = f'lib{PACKAGE}__{name}.so'
        _run([compiler, *shared, f'-Wl,-soname,{soname}', '-o', str(lib / soname),
              *map(str, sources), *links, *(f'-l{x}' for x in libraries)], f'compiling {name}')

    library('rosidl_generator_c', sorted(c.glob('*.c')),
            ['geometry_msgs__rosidl_generator_c', 'rosidl_runtime_c', 'rcutils'])
    library('rosidl_typesupport_introspection_c',
            sorted((generated / 'introspection_c' / PACKAGE / 'msg' / 'detail').glob('*.c')),
            [f'{PACKAGE}__rosidl_generator_c', 'geometry_msgs__rosidl_typesupport_introspection_c',
             'rosidl_runtime_c'])
    library('rosidl_typesupport_fastrtps_c',
            sorted((generated / 'fastrtps_c' / PACKAGE / 'msg' / 'detail').glob('*.cpp')),
            [f'{PACKAGE}__rosidl_generator_c', 'geometry_msgs__rosidl_typesupport_fastrtps_c',
             'geometry_msgs__rosidl_generator_c', 'rosidl_typesupport_fastrtps_c',
             'rosidl_runtime_c', 'fastcdr', 'rmw', 'rcutils'], 'g++')
    library('rosidl_typesupport_c',
            sorted((generated / 'typesupport_c' / PACKAGE / 'msg').glob('*.cpp')),
            [f'{PACKAGE}__rosidl_generator_c', 'rosidl_typesupport_c', 'rosidl_runtime_c'], 'g++')
    py = generated / 'py' / PACKAGE
    library('rosidl_generator_py', sorted((py / 'msg').glob('*_s.c')),
            [f'{PACKAGE}__rosidl_generator_c', 'geometry_msgs__rosidl_generator_py',
             'geometry_msgs__rosidl_generator_c', 'rosidl_runtime_c'])
    package = folder / 'python' / PACKAGE
    (package / 'msg').mkdir(parents=True)
    (package / '__init__.py').write_text('')
    for module in (py / 'msg').glob('*.py'):
        shutil.copy(module, package / 'msg' / module.name)
    _run(['gcc', *shared, '-o', str(package / f'{PACKAGE}_s__rosidl_typesupport_c.so'),
          str(py / f'_{PACKAGE}_s.ep.rosidl_typesupport_c.c'), *links, '-Wl,--no-as-needed',
          *(f'-l{PACKAGE}__{name}' for name in LIBRARIES), '-lrosidl_runtime_c'],
         'compiling the Python extension')
    return folder / 'python'


def install(prefix: Path, site_packages: Path) -> Path:
    """
    Build tf2_msgs into ``prefix``/:data:`INSTALL_FOLDER`; put it on ``site_packages``' path.

    Return the folder that holds the ``tf2_msgs`` package. A folder of that name that this
    function did not make (no :data:`MARKER`) raises :class:`BuildError`, untouched; one it made
    is replaced. The generated sources are removed after the build (the libraries and the
    package stay). Raises :class:`BuildError` naming the step that failed.
    """
    folder = prefix / INSTALL_FOLDER
    if folder.exists():
        if not (folder / MARKER).is_file():
            raise BuildError(f'{folder} exists and was not made by this script: left alone')
        shutil.rmtree(folder)
    folder.mkdir(parents=True)
    (folder / MARKER).write_text('made by manip_kinematics scripts/build_tf2_msgs.py\n')
    python = build_tf2_msgs(folder)
    shutil.rmtree(folder / 'generated')
    site_packages.mkdir(parents=True, exist_ok=True)
    (site_packages / PATH_FILE).write_text(f'{python}\n')
    return python


def site_packages(prefix: Path) -> Path:
    """Return the site-packages folder of the venv at ``prefix`` (this Python's version)."""
    base = str(prefix)
    return Path(sysconfig.get_path('purelib', vars={'base': base, 'platbase': base}))


def _found_elsewhere(prefix: Path) -> str | None:
    """Where ``tf2_msgs`` imports from when that is not this script's install, else None."""
    spec = importlib.util.find_spec(PACKAGE)
    if spec is None or spec.origin is None:
        return None
    origin = Path(spec.origin).resolve()
    if (prefix / INSTALL_FOLDER).resolve() in origin.parents:
        return None
    return str(origin.parent)


def main(argv: list[str] | None = None) -> int:
    """
    Build tf2_msgs into a folder, or install it into this interpreter's venv; return 0 or 1.

    ``main(['--install'])`` in a venv prints ``tf2_msgs built into <venv>/...``.
    """
    parser = argparse.ArgumentParser(
        prog='build_tf2_msgs.py',
        description='Build tf2_msgs/msg/TFMessage from its interface definition with the rosidl '
                    'wheels of this venv.')
    target = parser.add_mutually_exclusive_group(required=True)
    target.add_argument('folder', nargs='?', type=Path,
                        help='build into this new folder only (it is put on no path)')
    target.add_argument('--install', action='store_true',
                        help=f'build into <venv>/{INSTALL_FOLDER} and add it to the path of '
                             f'this venv (site-packages/{PATH_FILE})')
    args = parser.parse_args(argv)
    try:
        if not args.install:
            print(build_tf2_msgs(args.folder))
            return 0
        prefix = Path(sys.prefix)
        if sys.prefix == sys.base_prefix:
            raise BuildError(f"{sys.executable} is not a virtual environment's python: "
                             'nothing is installed into it')
        elsewhere = _found_elsewhere(prefix)
        if elsewhere is not None:
            print(f'tf2_msgs is already importable from {elsewhere}: nothing built')
            return 0
        chatter = io.StringIO()  # the generators print every file they read and write
        with contextlib.redirect_stdout(chatter), contextlib.redirect_stderr(chatter):
            python = install(prefix, site_packages(prefix))
    except BuildError as error:
        print(f'build_tf2_msgs.py: {error}', file=sys.stderr)
        return 1
    print(f'tf2_msgs built into {python.parent}')
    return 0


def _numpy_include() -> str:
    import numpy

    return str(numpy.get_include())


if __name__ == '__main__':
    sys.exit(main())
