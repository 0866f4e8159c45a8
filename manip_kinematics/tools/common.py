"""
What every offline tool shares.

The error class a tool stops with (:class:`ToolError`), the staged output directory (nothing
half-written is left behind as if complete), the progress bar, the install routes of the
optional packages (``rosbags``, ``matplotlib``: package.xml declares them; with pip the
``offline`` extra; ``pyarrow``, ``dask.distributed``: no rosdep key exists, the ``fleet``
extra) and the ``main`` wrapper that turns an error into one message and exit code 2.
"""

from __future__ import annotations

from collections.abc import Callable, Iterator, Sequence
from contextlib import contextmanager
import importlib
import os
from pathlib import Path
import shutil
import signal
import sys
import tempfile
import threading
import time
from types import ModuleType
from typing import TextIO

from manip_kinematics.errors import ManipKinematicsError, Problem

#: Exit code of a tool stopped by bad input (argparse uses 2 for bad arguments too).
EXIT_BAD_INPUT = 2
#: Exit code after Ctrl-C.
EXIT_INTERRUPTED = 130
#: Exit code after SIGTERM (128 + 15, as a shell reports a process the signal ended).
EXIT_TERMINATED = 143
#: Seconds between progress-bar redraws.
PROGRESS_PERIOD = 0.2


class ToolError(ManipKinematicsError):
    """Bad input or a failed step of an offline tool; the message names the file, topic, field."""


def option_problem(problem: Problem) -> str:
    """Render ``problem`` as a command-line option's: ``--max-abs-velocity must be ...``."""
    return f"--{problem.path.replace('_', '-')} {problem.message}"


#: How to install each optional package: in a ROS workspace by its rosdep key (package.xml), by
#: apt where Ubuntu packages it, else pip (python3-rosbags-pip is a pip key: on Ubuntu 24.04 rosdep
#: runs pip only with PIP_BREAK_SYSTEM_PACKAGES=1, PEP 668).
INSTALL_ROUTES = {
    'rosbags': 'in a ROS workspace: PIP_BREAK_SYSTEM_PACKAGES=1 rosdep install --from-paths '
               'src --ignore-src (key python3-rosbags-pip: Ubuntu has no rosbags package), or '
               'pip install rosbags in a venv made with --system-site-packages',
    'matplotlib': 'in a ROS workspace: rosdep install --from-paths src --ignore-src '
                  '(key python3-matplotlib), or sudo apt install python3-matplotlib',
    'pyarrow': 'rosdep has no key and Ubuntu no package for it: pip install pyarrow (on a ROS '
               'install in a venv made with --system-site-packages)',
    'dask': 'rosdep has no key for it: pip install "dask[distributed]" (on a ROS install in a '
            'venv made with --system-site-packages)',
}


def require(module: str, extra: str = 'offline') -> ModuleType:
    """Import an optional dependency, or raise :class:`ToolError` saying how to install it."""
    try:
        return importlib.import_module(module)
    except ImportError as error:
        package = module.split('.')[0]
        route = INSTALL_ROUTES.get(package, 'in a ROS workspace: rosdep install --from-paths src')
        raise ToolError(
            f"the Python package '{package}' is needed for this tool but is not installed "
            f'({error}); {route}; from a checkout with pip: '
            f"pip install 'manip_kinematics[{extra}]'"
        ) from None


#: Written into every output directory: what the tool wrote there, one relative path a line.
#: ``--force`` replaces an existing directory only when it holds this file and nothing else
#: than what it lists.
MANIFEST = '.manip_kinematics-output'
#: Most unknown files named in a refusal.
LISTED_FILES = 5


#: What ``--force`` says in every tool's ``--help``.
FORCE_HELP = (
    'replace an existing output directory, but only one these tools wrote (it holds their '
    f'{MANIFEST} and nothing else); never an input, a folder holding an input, or the current '
    'directory'
)
#: What ``-o`` says in every tool's ``--help``.
OUTPUT_HELP = (
    'output directory: must not exist, or be empty (see --force); written next to it under a '
    'hidden .NAME.partial-* name and renamed when complete. Nothing else is written or removed'
)


def input_paths(*given: Path | str) -> list[Path]:
    """Return the inputs that are files or directories (a bundled description name is none)."""
    return [Path(p).expanduser() for p in given if Path(p).expanduser().exists()]


def _inside(path: Path, folder: Path) -> bool:
    return folder == path or folder in path.parents


def _unknown_files(out_dir: Path) -> list[str] | None:
    """Files in ``out_dir`` that its manifest does not list; ``None`` without a manifest."""
    try:
        listed = set((out_dir / MANIFEST).read_text(encoding='utf-8').splitlines()[1:])
    except (OSError, UnicodeDecodeError):
        return None
    unknown = []
    for root, dirs, files in os.walk(out_dir):
        for name in dirs + files:
            relative = (Path(root) / name).relative_to(out_dir).as_posix()
            if relative != MANIFEST and relative not in listed:
                unknown.append(relative)
    return sorted(unknown)


def output_problem(out_dir: Path, force: bool, inputs: Sequence[Path | str] = ()) -> str:
    """
    Why ``out_dir`` must not become (or be replaced by) an output directory, or ``""``.

    Never: the current directory or a folder containing it, an input (file or bag), a folder
    containing an input, a folder inside an input bag, a symbolic link, an existing file. An
    existing directory must be empty, or (``force``) one the tools wrote: it holds the
    :data:`MANIFEST` and only what that lists.
    """
    where = out_dir.resolve()
    cwd = Path.cwd().resolve()
    if _inside(cwd, where):
        what = 'is the current directory' if where == cwd else 'contains the current directory'
        return (f'output directory {str(out_dir)!r} {what}; it is never replaced: choose a new '
                'directory')
    for given in inputs:
        source = Path(given).expanduser().resolve()
        if _inside(source, where):
            what = 'is the input' if source == where else 'contains the input'
            return (f'output directory {str(out_dir)!r} {what} {str(given)!r}; choose another '
                    'directory')
        if source.is_dir() and _inside(where, source):
            return (f'output directory {str(out_dir)!r} is inside the input {str(given)!r}; '
                    'choose another directory')
    if out_dir.is_symlink():
        return f'output directory {str(out_dir)!r} is a symbolic link; name a directory'
    if not out_dir.exists():
        return ''
    if not out_dir.is_dir():
        return f'output {str(out_dir)!r} exists and is not a directory; it is never replaced'
    if not any(out_dir.iterdir()):
        return ''
    if not force:
        return (f'output directory {str(out_dir)!r} exists and is not empty (--force replaces '
                'one these tools wrote)')
    unknown = _unknown_files(out_dir)
    if unknown is None:
        return (
            f'output directory {str(out_dir)!r} was not written by these tools (it has no '
            f'{MANIFEST}); '
            '--force replaces only such a directory: remove it yourself or choose another'
        )
    if unknown:
        shown = ', '.join(unknown[:LISTED_FILES]) + (
            f' and {len(unknown) - LISTED_FILES} more' if len(unknown) > LISTED_FILES else ''
        )
        return (
            f'output directory {str(out_dir)!r} holds files these tools did not write ({shown}); '
            '--force does not remove them: move them or choose another directory'
        )
    return ''


def _write_manifest(stage: Path, tool: str) -> None:
    written = sorted(path.relative_to(stage).as_posix() for path in stage.rglob('*'))
    (stage / MANIFEST).write_text(
        '\n'.join([f'# written by {tool}'] + written) + '\n', encoding='utf-8'
    )


@contextmanager
def staged_directory(
    out_dir: Path,
    force: bool = False,
    inputs: Sequence[Path | str] = (),
    tool: str = 'manip_kinematics',
) -> Iterator[Path]:
    """
    Yield a fresh temporary directory next to ``out_dir``, renamed to ``out_dir`` on success.

    On any error (or SIGINT/SIGTERM, see :func:`run_tool`) it is removed. ``out_dir`` must pass
    :func:`output_problem` (``inputs``: the files and bags read), checked before anything is
    written and again before an existing directory is replaced; the replaced one is moved aside
    first and removed only once the new one is in place.
    """
    out_dir = Path(out_dir)
    problem = output_problem(out_dir, force, inputs)
    if problem:
        raise ToolError(problem)
    parent = out_dir.parent
    try:
        parent.mkdir(parents=True, exist_ok=True)
        stage = Path(tempfile.mkdtemp(prefix=f'.{out_dir.name}.partial-', dir=parent))
    except OSError as error:
        raise ToolError(
            f'cannot create the output directory next to {str(out_dir)!r}: {error}') from None
    umask = os.umask(0)
    os.umask(umask)
    os.chmod(stage, 0o777 & ~umask)  # mkdtemp makes it private; the result is an ordinary one
    aside: Path | None = None
    try:
        yield stage
        _write_manifest(stage, tool)
        problem = output_problem(out_dir, force, inputs)
        if problem:
            raise ToolError(problem)
        if out_dir.exists():
            aside = Path(tempfile.mkdtemp(prefix=f'.{out_dir.name}.replaced-', dir=parent))
            os.replace(out_dir, aside / 'old')
        try:
            os.replace(stage, out_dir)
        except OSError:
            if aside is not None:
                os.replace(aside / 'old', out_dir)  # put the old one back
            raise
    except BaseException:
        shutil.rmtree(stage, ignore_errors=True)
        raise
    finally:
        if aside is not None:
            shutil.rmtree(aside, ignore_errors=True)


class Progress:
    """A one-line progress bar on stderr; silent when stderr is no TTY or ``enabled`` is False."""

    def __init__(
        self, label: str, total: int, enabled: bool = True, stream: TextIO | None = None
    ) -> None:
        self.stream = stream if stream is not None else sys.stderr
        self.enabled = enabled and self.stream.isatty()
        self.label = label
        self.total = max(int(total), 0)
        self.done = 0
        self._start = time.monotonic()
        self._last_draw = 0.0

    def advance(self, count: int) -> None:
        self.done += count
        now = time.monotonic()
        if self.enabled and now - self._last_draw >= PROGRESS_PERIOD:
            self._last_draw = now
            self._draw(now)

    def _draw(self, now: float) -> None:
        width = 30
        fraction = min(self.done / self.total, 1.0) if self.total else 0.0
        bar = '#' * int(width * fraction) + '-' * (width - int(width * fraction))
        rate = self.done / max(now - self._start, 1e-9)
        self.stream.write(f'\r{self.label} [{bar}] {100 * fraction:5.1f}% '
                          f'{self.done}/{self.total} ({rate:,.0f}/s)')
        self.stream.flush()

    def close(self) -> None:
        if self.enabled:
            self._draw(time.monotonic())
            self.stream.write('\n')
            self.stream.flush()


class Terminated(BaseException):
    """
    SIGTERM arrived (raised by the handler :func:`run_tool` installs).

    So cleanup runs as after Ctrl-C: staged output is removed, files are closed.
    """


def _on_sigterm(signum: int, frame: object) -> None:
    raise Terminated


def run_tool(
    name: str, body: Callable[[Sequence[str] | None], int], argv: Sequence[str] | None
) -> int:
    """
    Run a tool's ``body`` and return its exit code.

    A :class:`ManipKinematicsError` becomes ``<name>: error: <message>`` on stderr and exit
    code 2 (no traceback), Ctrl-C exit code 130, SIGTERM exit code 143 (in the main thread a
    SIGTERM handler raises :class:`Terminated`, so a staged output directory is removed as on
    Ctrl-C).
    """
    previous = None
    if threading.current_thread() is threading.main_thread():
        previous = signal.signal(signal.SIGTERM, _on_sigterm)
    try:
        return body(argv)
    except ManipKinematicsError as error:
        print(f'{name}: error: {error}', file=sys.stderr)
        return EXIT_BAD_INPUT
    except OSError as error:
        print(f'{name}: error: {error}', file=sys.stderr)
        return EXIT_BAD_INPUT
    except KeyboardInterrupt:
        print(f'{name}: interrupted', file=sys.stderr)
        return EXIT_INTERRUPTED
    except Terminated:
        print(f'{name}: terminated', file=sys.stderr)
        return EXIT_TERMINATED
    finally:
        if previous is not None:
            signal.signal(signal.SIGTERM, previous)
