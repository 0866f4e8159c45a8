"""
tf2_msgs for the tests, built by scripts/build_tf2_msgs.py into a temporary folder.

The same code that ``scripts/setup.sh`` runs to install it into the venv it made
(:func:`build_tf2_msgs` calls the script's ``install`` with the test's folder as the prefix and
site-packages), so the tests hold what a user gets; nothing is written outside ``folder``.
"""

from __future__ import annotations

import importlib.util
from pathlib import Path
from typing import Any

SCRIPT = Path(__file__).resolve().parents[2] / 'scripts' / 'build_tf2_msgs.py'


def _script() -> Any:
    spec = importlib.util.spec_from_file_location('build_tf2_msgs', SCRIPT)
    assert spec is not None and spec.loader is not None, SCRIPT
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


#: scripts/build_tf2_msgs.py, loaded once.
BUILD = _script()
#: tf2_msgs could not be built (the message says which step failed and why).
BuildError: type[Exception] = BUILD.BuildError


def build_tf2_msgs(folder: Path) -> Path:
    """
    Install tf2_msgs into ``folder`` as setup.sh does into a venv; return the folder to import.

    ``folder`` stands for both the venv's prefix and its site-packages (where the ``.pth`` file
    goes, unused here: the caller puts the returned folder on ``sys.path``). Raises
    :class:`BuildError` naming the step that failed.
    """
    python: Path = BUILD.install(folder, folder / 'site-packages')
    return python
