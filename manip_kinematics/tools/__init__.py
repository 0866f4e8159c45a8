"""Offline tools: bag to bag (``process_bag``), loads of a planned trajectory
(``trajectory_loads``) and a recorder for installs without the ros2 CLI (``record_outputs``).

They reuse the batch core (:func:`manip_kinematics.outputs.compute_outputs`) and the topic
contract (:func:`manip_kinematics.outputs.output_topics`); none has its own copy of the math.
The bag library (``rosbags``) and ``matplotlib`` are imported only when a tool needs them
(package.xml declares them; with pip the ``offline`` extra: ``pip install .[offline]``).

This module holds what every tool shares: the error class a tool stops with, the staged output
directory (nothing half-written is left behind as if complete), the progress bar and the
``main`` wrapper that turns an error into one message and exit code 2.
"""

from __future__ import annotations

import importlib
import os
import shutil
import sys
import tempfile
import time
from collections.abc import Callable, Iterator, Sequence
from contextlib import contextmanager
from pathlib import Path
from types import ModuleType
from typing import TextIO

from manip_kinematics.errors import ManipKinematicsError

#: Exit code of a tool stopped by bad input (argparse uses 2 for bad arguments too).
EXIT_BAD_INPUT = 2
#: Exit code after Ctrl-C.
EXIT_INTERRUPTED = 130
#: Seconds between progress-bar redraws.
PROGRESS_PERIOD = 0.2


class ToolError(ManipKinematicsError):
    """Bad input or a failed step of an offline tool; the message names the file, topic or field."""


#: How to install each optional package: in a ROS workspace by its rosdep key (package.xml), by
#: apt where Ubuntu packages it, else pip (python3-rosbags-pip is a pip key: on Ubuntu 24.04 rosdep
#: runs pip only with PIP_BREAK_SYSTEM_PACKAGES=1, PEP 668).
INSTALL_ROUTES = {
    "rosbags": "in a ROS workspace: PIP_BREAK_SYSTEM_PACKAGES=1 rosdep install --from-paths "
               "src --ignore-src (key python3-rosbags-pip: Ubuntu has no rosbags package), or "
               "pip install rosbags in a venv made with --system-site-packages",
    "matplotlib": "in a ROS workspace: rosdep install --from-paths src --ignore-src "
                  "(key python3-matplotlib), or sudo apt install python3-matplotlib",
}


def require(module: str, extra: str = "offline") -> ModuleType:
    """Import an optional dependency, or raise :class:`ToolError` saying how to install it."""
    try:
        return importlib.import_module(module)
    except ImportError as error:
        package = module.split(".")[0]
        route = INSTALL_ROUTES.get(package, "in a ROS workspace: rosdep install --from-paths src")
        raise ToolError(
            f"the Python package '{package}' is needed for this tool but is not installed "
            f"({error}); {route}; from a checkout with pip: "
            f"pip install 'manip_kinematics[{extra}]'"
        ) from None


@contextmanager
def staged_directory(out_dir: Path, force: bool = False) -> Iterator[Path]:
    """Yield a fresh temporary directory next to ``out_dir``; on success rename it to ``out_dir``,
    on any error remove it. ``out_dir`` must not exist or be an empty directory (``force``: an
    existing ``out_dir`` is replaced, but only once everything was written)."""
    out_dir = Path(out_dir)
    if out_dir.exists() and not force:
        if not out_dir.is_dir() or any(out_dir.iterdir()):
            raise ToolError(f"output directory {str(out_dir)!r} exists and is not empty (use --force to replace it)")
    parent = out_dir.parent
    try:
        parent.mkdir(parents=True, exist_ok=True)
        stage = Path(tempfile.mkdtemp(prefix=f".{out_dir.name}.partial-", dir=parent))
    except OSError as error:
        raise ToolError(f"cannot create the output directory next to {str(out_dir)!r}: {error}") from None
    umask = os.umask(0)
    os.umask(umask)
    os.chmod(stage, 0o777 & ~umask)  # mkdtemp makes it private; the result is an ordinary directory
    try:
        yield stage
        if out_dir.exists():
            if out_dir.is_dir():
                shutil.rmtree(out_dir)
            else:
                out_dir.unlink()
        os.replace(stage, out_dir)
    except BaseException:
        shutil.rmtree(stage, ignore_errors=True)
        raise


class Progress:
    """A one-line progress bar on stderr; silent when stderr is not a TTY or ``enabled`` is False."""

    def __init__(self, label: str, total: int, enabled: bool = True, stream: TextIO | None = None) -> None:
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
        bar = "#" * int(width * fraction) + "-" * (width - int(width * fraction))
        rate = self.done / max(now - self._start, 1e-9)
        self.stream.write(f"\r{self.label} [{bar}] {100 * fraction:5.1f}% {self.done}/{self.total} ({rate:,.0f}/s)")
        self.stream.flush()

    def close(self) -> None:
        if self.enabled:
            self._draw(time.monotonic())
            self.stream.write("\n")
            self.stream.flush()


def run_tool(name: str, body: Callable[[Sequence[str] | None], int], argv: Sequence[str] | None) -> int:
    """Run a tool's ``body``; a :class:`ManipKinematicsError` becomes ``<name>: error: <message>``
    on stderr and exit code 2 (no traceback), Ctrl-C exit code 130."""
    try:
        return body(argv)
    except ManipKinematicsError as error:
        print(f"{name}: error: {error}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except OSError as error:
        print(f"{name}: error: {error}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except KeyboardInterrupt:
        print(f"{name}: interrupted", file=sys.stderr)
        return EXIT_INTERRUPTED
