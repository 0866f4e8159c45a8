"""
scripts/setup.sh: a stack it cannot set up stops it with a message, never a silent skip.

The Noble leg needs Python 3.12. On a machine without one, setup (and with it CI's noble leg)
must fail and say so. Here the script runs with a PATH that holds only the few tools it calls
before looking for the interpreter, and a pyenv root with no versions, so no Python 3.12 can be
found on any machine.

setup.sh only ever creates or installs into a venv it made: a folder without its marker (or the
stamp of a venv made before the marker) is refused untouched. Where it does go on, a stand-in
``python3`` (a bash script in the test's own bin folder) records what it was asked to do, so no
environment is made or installed into by these tests.
"""

from __future__ import annotations

from pathlib import Path
import shutil
import subprocess

import pytest

REPO = Path(__file__).resolve().parent.parent
SETUP = REPO / 'scripts' / 'setup.sh'
TOOLS = ('cat', 'sha256sum', 'cut', 'dirname', 'grep', 'mkdir', 'chmod')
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


MARKER = '.manip_kinematics_venv'
STAMP = '.manip_kinematics_setup'
#: A stand-in for python3: ``-m venv DIR`` makes DIR/bin/python (this script again) and logs; any
#: other call (the venv's pip installs, --version) is logged and succeeds.
FAKE_PYTHON = """#!BASH
echo "$0 $*" >> "$FAKE_PYTHON_LOG"
if [ "$1 $2" = "-m venv" ]; then
  mkdir -p "$3/bin"
  cp_self="$(cat "$0")"; echo "$cp_self" > "$3/bin/python"; chmod +x "$3/bin/python"
fi
if [ "$1" = --version ]; then echo 'Python 0.0'; fi
"""


def with_fake_python(tmp_path: Path) -> dict[str, str]:
    bin_dir = tmp_path / 'bin'
    bin_dir.mkdir(exist_ok=True)
    bash = shutil.which('bash')
    assert bash
    python = bin_dir / 'python3'
    python.write_text(FAKE_PYTHON.replace('BASH', bash))
    python.chmod(0o755)
    return {'FAKE_PYTHON_LOG': str(tmp_path / 'python.log')}


def snapshot(folder: Path) -> dict[str, bytes]:
    return {str(p.relative_to(folder)): p.read_bytes() for p in folder.rglob('*') if p.is_file()}


@pytest.mark.parametrize('stack', ['latest', 'noble'])
def test_a_folder_setup_did_not_make_is_refused_untouched_naming_it(tmp_path, stack):
    venv = tmp_path / 'venv'
    (venv / 'bin').mkdir(parents=True)
    (venv / 'pyvenv.cfg').write_text('home = /usr/bin\n')  # someone else's venv
    (venv / 'bin' / 'python').write_text('#!/bin/false\n')
    before = snapshot(venv)
    environment = with_fake_python(tmp_path)
    result = run_setup(tmp_path, stack, **environment)
    assert result.returncode == 3, result.stdout + result.stderr
    assert f'{venv} exists and was not made by setup.sh (it has no {MARKER})' in result.stderr
    assert 'set MANIP_KINEMATICS_VENV to a new or empty folder' in result.stderr
    assert snapshot(venv) == before
    assert not (tmp_path / 'python.log').exists()  # no python was run on it at all


def test_a_file_in_place_of_the_venv_is_refused(tmp_path):
    (tmp_path / 'venv').write_text('not a folder')
    result = run_setup(tmp_path, **with_fake_python(tmp_path))
    assert result.returncode == 3, result.stdout + result.stderr
    assert (tmp_path / 'venv').read_text() == 'not a folder'


@pytest.mark.parametrize('state', ['absent', 'empty', 'marker', 'stamp from before the marker'])
def test_a_venv_setup_made_or_an_empty_folder_is_set_up(tmp_path, state):
    venv = tmp_path / 'venv'
    if state != 'absent':
        venv.mkdir()
    if state == 'marker':
        (venv / MARKER).write_text('made by setup.sh')
    if state.startswith('stamp'):
        (venv / STAMP).write_text('an older setup')
    result = run_setup(tmp_path, **with_fake_python(tmp_path))
    assert result.returncode == 0, result.stdout + result.stderr
    assert f'environment ready (latest stack, Python 0.0): {venv}' in result.stdout
    assert (venv / MARKER).is_file() and (venv / STAMP).is_file()
    calls = (tmp_path / 'python.log').read_text().splitlines()
    assert calls[0].endswith(f'python3 -m venv {venv}')
    assert all(' -m pip install ' in call for call in calls[1:3])


def test_a_second_run_finds_its_stamp_and_does_nothing(tmp_path):
    environment = with_fake_python(tmp_path)
    assert run_setup(tmp_path, **environment).returncode == 0
    (tmp_path / 'python.log').unlink()
    result = run_setup(tmp_path, **environment)
    assert result.returncode == 0 and result.stdout == '' and result.stderr == ''
    assert not (tmp_path / 'python.log').exists()
