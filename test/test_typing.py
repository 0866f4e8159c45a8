"""
The whole package type-checks under ``mypy --strict``.

The numpy core, the rclpy node and its parameters, the messages, the demo and the offline tools
(settings in setup.cfg ``[mypy]``).
"""

from __future__ import annotations

from pathlib import Path
import subprocess
import sys

import pytest

REPO = Path(__file__).resolve().parent.parent
PACKAGE = REPO / 'manip_kinematics'
MYPY_TIMEOUT_S = 300


def package_modules() -> list[Path]:
    """Every module of the package, found on disk, so that a new one is checked too."""
    return sorted(p for p in PACKAGE.rglob('*.py') if '__pycache__' not in p.parts)


def test_the_scan_finds_every_layer_of_the_package() -> None:
    names = {p.relative_to(PACKAGE).as_posix() for p in package_modules()}
    assert {'model/description.py', 'method/kinematics.py', 'ros/node.py', 'ros/params.py',
            'ros/messages.py', 'ros/demo.py', 'tools/__init__.py', 'tools/process_bag.py',
            'tools/bag/__init__.py', 'compiled/kernel.py', 'stream/joint_stream.py',
            'wire/cdr.py'} <= names


def test_every_module_passes_mypy_strict() -> None:
    pytest.importorskip('mypy')
    files = [str(p) for p in package_modules()]
    result = subprocess.run(
        [sys.executable, '-m', 'mypy', '--strict', '--ignore-missing-imports', '--no-incremental',
         *files],
        cwd=REPO, capture_output=True, text=True, timeout=MYPY_TIMEOUT_S,
    )
    assert result.returncode == 0, result.stdout + result.stderr
