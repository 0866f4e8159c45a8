"""
An unexpected skip fails a strict run (CI), an allowed one does not, and every skip is listed.

Each case runs pytest in a subprocess on a small project whose test/ holds copies of the real
``conftest.py`` and ``skip_policy.py``, so the wiring that CI uses is what is checked.
"""

from __future__ import annotations

import os
from pathlib import Path
import shutil
import subprocess
import sys
import textwrap

from support.skip_policy import ALLOWED_SKIPS, AllowedSkip, Skip, strict, STRICT_ENV, unexpected

TEST_DIR = Path(__file__).resolve().parent
RUN_TIMEOUT_S = 120

PASSING = 'def test_passes():\n    assert 1 + 1 == 2\n'
BAG_SKIP = "\ndef test_bag():\n    import pytest\n    pytest.skip('rosbags is missing')\n"
LAUNCH_SKIP = textwrap.dedent("""
    import pytest

    @pytest.mark.skipif(True, reason="launch_ros is not installed here")
    def test_launch_description():
        pass
""")


def run_suite(tmp_path: Path, files: dict[str, str],
              strict_skips: bool) -> subprocess.CompletedProcess[str]:
    project = tmp_path / 'project'
    (project / 'test').mkdir(parents=True)
    (project / 'pytest.ini').write_text('[pytest]\ntestpaths = test\n')
    (project / 'test' / 'support').mkdir()
    for name in ('conftest.py', 'support/__init__.py', 'support/skip_policy.py'):
        shutil.copy(TEST_DIR / name, project / 'test' / name)
    for name, text in files.items():
        (project / 'test' / name).write_text(text)
    env = {k: v for k, v in os.environ.items() if k not in ('CI', STRICT_ENV, 'PYTEST_ADDOPTS')}
    if strict_skips:
        env[STRICT_ENV] = '1'
    command = [sys.executable, '-m', 'pytest', '-p', 'no:cacheprovider', '-q', '-rs']
    return subprocess.run(command, cwd=project, env=env, capture_output=True, text=True,
                          timeout=RUN_TIMEOUT_S)


def test_an_unexpected_skip_fails_a_strict_run_and_is_named(tmp_path):
    result = run_suite(tmp_path, {'test_bag.py': PASSING + BAG_SKIP}, strict_skips=True)
    output = result.stdout + result.stderr
    assert result.returncode == 1, output
    assert 'UNEXPECTED: test/test_bag.py::test_bag: rosbags is missing' in output
    assert '1 unexpected skip(s)' in output


def test_the_same_skip_outside_ci_is_listed_but_does_not_fail(tmp_path):
    result = run_suite(tmp_path, {'test_bag.py': PASSING + BAG_SKIP}, strict_skips=False)
    output = result.stdout + result.stderr
    assert result.returncode == 0, output
    assert 'UNEXPECTED: test/test_bag.py::test_bag: rosbags is missing' in output


def test_a_module_skipped_at_collection_fails_a_strict_run(tmp_path):
    files = {'test_ok.py': PASSING,
             'test_node_cases.py': "import pytest\npytest.importorskip('no_such_xq')\n" + PASSING}
    result = run_suite(tmp_path, files, strict_skips=True)
    output = result.stdout + result.stderr
    assert result.returncode == 1, output
    assert 'UNEXPECTED: test/test_node_cases.py' in output


def test_a_skip_in_a_failing_run_keeps_the_failure_status(tmp_path):
    files = {'test_bad.py': 'def test_fails():\n    assert False\n\n'
                            "def test_skips():\n    import pytest\n    pytest.skip('why not')\n"}
    result = run_suite(tmp_path, files, strict_skips=True)
    assert result.returncode == 1, result.stdout


def test_the_allowed_launch_skip_passes_a_strict_run(tmp_path):
    result = run_suite(tmp_path, {'test_launch.py': PASSING + LAUNCH_SKIP}, strict_skips=True)
    output = result.stdout + result.stderr
    assert result.returncode == 0, output
    assert ('allowed: test/test_launch.py::test_launch_description: '
            'launch_ros is not installed here') in output
    assert '1 skipped, 0 of them not in' in output


def test_an_allowed_test_skipping_for_another_reason_fails_a_strict_run(tmp_path):
    other_reason = LAUNCH_SKIP.replace('launch_ros is not installed here', 'flaky')
    files = {'test_launch.py': PASSING + other_reason}
    result = run_suite(tmp_path, files, strict_skips=True)
    assert result.returncode == 1, result.stdout


def test_an_xfail_is_not_counted_as_a_skip(tmp_path):
    files = {'test_x.py': "import pytest\n\n@pytest.mark.xfail(reason='known', strict=True)\n"
                          'def test_known():\n    assert False\n'}
    result = run_suite(tmp_path, files, strict_skips=True)
    output = result.stdout + result.stderr
    assert result.returncode == 0, output
    assert '0 skipped, 0 of them' in output


def test_strict_is_set_by_ci_or_the_flag_only():
    assert strict({'CI': 'true'}) and strict({STRICT_ENV: '1'}) and strict({STRICT_ENV: 'yes'})
    assert not strict({}) and not strict({STRICT_ENV: '0'}) and not strict({'CI': 'false'})


def test_each_allowed_skip_says_why_and_matches_only_its_reason():
    assert ALLOWED_SKIPS, "the launch test's skip is the one legitimate skip today"
    for allowed in ALLOWED_SKIPS:
        assert allowed.nodeid and allowed.reason and len(allowed.why) > 20
    rule = AllowedSkip('test/test_launch.py::*', 'launch_ros', 'launch_ros needs apt ROS here')
    assert unexpected([Skip('test/test_launch.py::t', 'launch_ros missing')], (rule,)) == []
    assert unexpected([Skip('test/test_launch.py::t', 'other')], (rule,)) != []
    assert unexpected([Skip('test/test_node.py::t', 'launch_ros missing')], (rule,)) != []
