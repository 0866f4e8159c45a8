"""The pure-numpy core type-checks under ``mypy --strict`` (rclpy-free modules only)."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parent.parent
CORE = ("description", "errors", "kinematics", "kinetostatics", "outputs", "estimation", "stream",
        "urdf", "cdr", "diagnostics", "external", "identification", "payload_poses", "reference",
        "inputs", "names", "kernel", "external_inputs")
MYPY_TIMEOUT_S = 300


def test_core_modules_pass_mypy_strict() -> None:
    pytest.importorskip("mypy")
    files = [str(REPO / "manip_kinematics" / f"{name}.py") for name in CORE]
    result = subprocess.run(
        [sys.executable, "-m", "mypy", "--strict", "--ignore-missing-imports", "--no-incremental", *files],
        cwd=REPO, capture_output=True, text=True, timeout=MYPY_TIMEOUT_S,
    )
    assert result.returncode == 0, result.stdout + result.stderr
