"""
The README's first command, scripts/demo.sh.

scripts/demo.sh, the README's first command: it runs the node on the bundled arm fed by the demo
publisher, prints the node's output and writes a report, and it never replaces a folder that it
did not write itself.

The demo runs on an environment this test makes in its own temporary folder, never on the one
running the suite (demo.sh would set that one up): an install prefix holding the package's
executables, written from its declared entry points as an install writes them, each running this
interpreter, which they only read. demo.sh is told (MANIP_KINEMATICS_SKIP_SETUP=1) that the prefix
is not setup.sh's; without that, setup.sh refuses it, untouched.
"""

from __future__ import annotations

from importlib.metadata import distribution
import os
from pathlib import Path
import subprocess
import sys

import pytest

REPO = Path(__file__).resolve().parent.parent
DEMO = REPO / 'scripts' / 'demo.sh'
MARKER = '.manip_kinematics-demo'
#: How an install writes a console script (pip's wrapper, less its argv[0] clean-up).
CONSOLE_SCRIPT = """#!{python}
import sys
from {module} import {function}
if __name__ == '__main__':
    sys.exit({function}())
"""
#: Generous bound on a whole demo run (set-up check, 8 s of demo, the report): a hang, not speed.
DEMO_TIMEOUT_S = 300


def make_environment(prefix: Path) -> Path:
    """
    Make an install prefix of the package's executables in ``prefix``.

    ``prefix/lib/manip_kinematics/<name>`` as setup.cfg places them, one per console_scripts
    entry point of the installed distribution, each running ``sys.executable``.
    """
    scripts = prefix / 'lib' / 'manip_kinematics'
    scripts.mkdir(parents=True)
    entry_points = distribution('manip_kinematics').entry_points.select(group='console_scripts')
    for entry in entry_points:
        script = scripts / entry.name
        script.write_text(CONSOLE_SCRIPT.format(
            python=sys.executable, module=entry.module, function=entry.attr))
        script.chmod(0o755)
    return prefix


def run_demo(
    out: Path, environment: Path, skip_setup: bool = True
) -> subprocess.CompletedProcess[str]:
    """
    Run demo.sh as the README runs it (its default durations), writing to ``out``.

    It runs the executables of ``environment``, which the caller made in a temporary folder.
    """
    env = {k: v for k, v in os.environ.items()
           if k not in ('DEMO_SECONDS', 'RECORD_SECONDS', 'MANIP_KINEMATICS_SKIP_SETUP')}
    env.update(DEMO_OUT=str(out), MANIP_KINEMATICS_VENV=str(environment))
    if skip_setup:
        env['MANIP_KINEMATICS_SKIP_SETUP'] = '1'
    return subprocess.run(['bash', str(DEMO)], env=env, capture_output=True, text=True,
                          timeout=DEMO_TIMEOUT_S, stdin=subprocess.DEVNULL)


@pytest.mark.ros
@pytest.mark.slow
def test_demo_prints_the_node_output_and_writes_the_report(tmp_path):
    # A folder an earlier demo wrote (it carries the marker) is replaced whole.
    out = tmp_path / 'demo'
    (out / 'report').mkdir(parents=True)
    (out / MARKER).touch()
    stale = out / 'report' / 'stale.txt'
    stale.write_text('from an earlier run')
    result = run_demo(out, make_environment(tmp_path / 'prefix'))
    assert result.returncode == 0, result.stdout + result.stderr
    log = result.stdout + result.stderr
    assert '|v_M|' in log and 'efforts [' in log, log  # the node's once-a-second line
    assert (out / 'report' / 'summary.md').is_file()
    assert '## Joints' in (out / 'report' / 'summary.md').read_text()
    assert (out / 'recording' / 'metadata.yaml').is_file()
    assert (out / MARKER).is_file() and not stale.exists()


@pytest.mark.parametrize('content', ['file', 'empty'])
def test_demo_refuses_a_folder_it_did_not_write_and_keeps_it(tmp_path, content):
    out = tmp_path / 'mine'
    out.mkdir()
    if content == 'file':
        (out / 'notes.txt').write_text("the user's notes")
    result = run_demo(out, make_environment(tmp_path / 'prefix'))
    assert result.returncode == 2, result.stdout + result.stderr
    assert 'was not written by the demo' in result.stderr
    assert sorted(p.name for p in out.iterdir()) == (['notes.txt'] if content == 'file' else [])
    if content == 'file':
        assert (out / 'notes.txt').read_text() == "the user's notes"
    assert '== node on' not in result.stdout  # refused before anything started


def test_demo_on_an_environment_setup_did_not_make_stops_before_anything_and_keeps_it(tmp_path):
    environment = make_environment(tmp_path / 'prefix')
    before = sorted(p.relative_to(environment) for p in environment.rglob('*'))
    result = run_demo(tmp_path / 'demo', environment, skip_setup=False)
    assert result.returncode == 3, result.stdout + result.stderr
    assert f'{environment} exists and was not made by setup.sh' in result.stderr
    assert 'MANIP_KINEMATICS_SKIP_SETUP=1' in result.stderr  # the way to run it anyway
    assert sorted(p.relative_to(environment) for p in environment.rglob('*')) == before
    assert '== node on' not in result.stdout and not (tmp_path / 'demo').exists()


def test_demo_on_an_environment_without_the_package_says_what_is_missing(tmp_path):
    (tmp_path / 'prefix').mkdir()
    result = run_demo(tmp_path / 'demo', tmp_path / 'prefix')
    assert result.returncode == 2, result.stdout + result.stderr
    assert 'lib/manip_kinematics/kinematics_node is missing' in result.stderr
