"""
scripts/setup.sh: a stack it cannot set up stops it with a message, never a silent skip.

The Noble leg needs Python 3.12. On a machine without one, setup (and with it CI's noble leg)
must fail and say so. Here the script runs with a PATH that holds only the few tools it calls
before looking for the interpreter, and a pyenv root with no versions, so no Python 3.12 can be
found on any machine.
"""

from __future__ import annotations

from pathlib import Path
import shutil
import subprocess

REPO = Path(__file__).resolve().parent.parent
SETUP = REPO / 'scripts' / 'setup.sh'
TOOLS = ('cat', 'sha256sum', 'cut', 'dirname', 'grep')
TIMEOUT_S = 60


def run_setup(
    tmp_path: Path, *arguments: str, **environment: str
) -> subprocess.CompletedProcess[str]:
    bin_dir = tmp_path / 'bin'
    bin_dir.mkdir(exist_ok=True)
    for tool in TOOLS:
        found = shutil.which(tool)
        assert found, f'{tool} is needed to run setup.sh'
        if not (bin_dir / tool).exists():
            (bin_dir / tool).symlink_to(found)
    env = {'PATH': str(bin_dir), 'HOME': str(tmp_path), 'PYENV_ROOT': str(tmp_path / 'no_pyenv'),
           'MANIP_KINEMATICS_VENV': str(tmp_path / 'venv'), **environment}
    bash = shutil.which('bash')
    assert bash
    return subprocess.run([bash, str(SETUP), *arguments], env=env, capture_output=True, text=True,
                          timeout=TIMEOUT_S)


def test_noble_without_python_3_12_fails_saying_so(tmp_path):
    result = run_setup(tmp_path, 'noble')
    assert result.returncode == 1, result.stdout + result.stderr
    assert "the 'noble' stack needs Python 3.12, and none runs on this machine" in result.stderr
    assert not (tmp_path / 'venv').exists()


def test_the_stack_can_be_chosen_by_the_environment_too(tmp_path):
    result = run_setup(tmp_path, MANIP_KINEMATICS_STACK='noble')
    assert result.returncode == 1 and 'needs Python 3.12' in result.stderr


def test_an_unknown_stack_is_refused_by_name(tmp_path):
    result = run_setup(tmp_path, 'focal')
    assert result.returncode == 2
    assert "unknown stack 'focal' (choose latest or noble)" in result.stderr
