"""
The README's first command, scripts/demo.sh.

scripts/demo.sh, the README's first command: it runs the node on the bundled arm fed by the demo
publisher, prints the node's output and writes a report, and it never replaces a folder that it
did not write itself.
"""

from __future__ import annotations

import os
from pathlib import Path
import subprocess
import sys

import pytest

REPO = Path(__file__).resolve().parent.parent
DEMO = REPO / 'scripts' / 'demo.sh'
MARKER = '.manip_kinematics-demo'
#: Generous bound on a whole demo run (set-up check, 8 s of demo, the report): a hang, not speed.
DEMO_TIMEOUT_S = 300


def run_demo(out: Path) -> subprocess.CompletedProcess[str]:
    """
    Run demo.sh as the README runs it (its default durations).

    It runs on the venv and stack of this test run, writing to ``out``.
    """
    env = {k: v for k, v in os.environ.items() if k not in ('DEMO_SECONDS', 'RECORD_SECONDS')}
    env.update(
        DEMO_OUT=str(out), MANIP_KINEMATICS_VENV=sys.prefix,
        MANIP_KINEMATICS_STACK=env.get('MANIP_KINEMATICS_STACK', 'latest'),
    )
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
    result = run_demo(out)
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
    result = run_demo(out)
    assert result.returncode == 2, result.stdout + result.stderr
    assert 'was not written by the demo' in result.stderr
    assert sorted(p.name for p in out.iterdir()) == (['notes.txt'] if content == 'file' else [])
    if content == 'file':
        assert (out / 'notes.txt').read_text() == "the user's notes"
    assert '== node on' not in result.stdout  # refused before anything started
