"""
Run code in a subprocess under resource limits: bounded memory and time, with no timing.

Run Python code or an executable in a subprocess under resource limits (address space and CPU
seconds, ``setrlimit``): a test of "bounded memory and time" that does not time anything. Past
the limits the child dies (MemoryError, SIGXCPU/SIGKILL) and the test sees it in the result.
"""

from __future__ import annotations

from collections.abc import Sequence
import os
from pathlib import Path
import resource
import subprocess
import sys

ROOT = Path(__file__).resolve().parents[2]
#: Address space of a child: Python with numpy and the package imports take ~110 MB with one
#: BLAS thread; the inputs the tests send must be refused well within this.
MEMORY_LIMIT_BYTES = 1 << 30
#: CPU seconds of a child (a guard against runaway work, not a measurement).
CPU_LIMIT_S = 120
#: Wall-clock guard only against a hung child (never reached by a passing test).
HANG_GUARD_S = 600


def _limits(memory: int, cpu: int) -> None:
    resource.setrlimit(resource.RLIMIT_AS, (memory, memory))
    resource.setrlimit(resource.RLIMIT_CPU, (cpu, cpu))


def run_bounded(
    args: Sequence[str],
    memory: int = MEMORY_LIMIT_BYTES,
    cpu: int = CPU_LIMIT_S,
    env: dict[str, str] | None = None,
    cwd: Path | None = None,
) -> subprocess.CompletedProcess[str]:
    """``args`` under the limits; stdout and stderr captured as text."""
    child_env = dict(os.environ if env is None else env)
    child_env.setdefault('OPENBLAS_NUM_THREADS', '1')  # BLAS threads reserve address space
    child_env['PYTHONPATH'] = os.pathsep.join(
        filter(None, [str(ROOT), child_env.get('PYTHONPATH', '')])
    )
    return subprocess.run(
        list(args),
        capture_output=True,
        text=True,
        env=child_env,
        cwd=cwd,
        preexec_fn=lambda: _limits(memory, cpu),
        timeout=HANG_GUARD_S,
        check=False,
    )


def run_python(code: str, *args: str, **kwargs: object) -> subprocess.CompletedProcess[str]:
    """``python -c code args...`` under the limits (:func:`run_bounded`)."""
    return run_bounded([sys.executable, '-c', code, *args], **kwargs)  # type: ignore[arg-type]
