"""
The one list of skips the suite may have, and the pytest hooks that hold every run to it.

A skip hides whatever it skips: a broken ``manip_kinematics.ros.node`` would turn the node cases of
``test_process_bag`` into skips, a missing rosbags whole modules. So every skip is printed with
its reason at the end of the run, and under ``MANIP_KINEMATICS_STRICT_SKIPS=1`` (set by
``.ci/run``) or ``CI=true`` a skip that :data:`ALLOWED_SKIPS` does not list fails the run (exit
status 1), whatever else passed. Outside CI (a user's ``colcon test`` without an optional test
dependency) skips are reported, not failed.

To allow a skip, add a row here with the reason why it cannot run on the CI machines; nowhere
else. The hooks are imported by ``test/conftest.py``.
"""

from __future__ import annotations

from dataclasses import dataclass
import fnmatch
import os
from typing import Any

import pytest

STRICT_ENV = 'MANIP_KINEMATICS_STRICT_SKIPS'


@dataclass(frozen=True)
class AllowedSkip:
    """
    A row of the allowed skips: a node id pattern, a reason and why skipping is legitimate.

    Tests whose node id matches ``nodeid`` (fnmatch pattern, relative to the repository) may
    skip, but only with a reason that contains ``reason``; ``why`` says why that is legitimate.
    """

    nodeid: str
    reason: str
    why: str

    def allows(self, nodeid: str, reason: str) -> bool:
        return fnmatch.fnmatchcase(nodeid, self.nodeid) and self.reason in reason


ALLOWED_SKIPS: tuple[AllowedSkip, ...] = (
    AllowedSkip(
        'test/test_launch.py::*', 'launch_ros is not installed',
        'launch_ros comes only with apt ROS, which cannot be installed on the CI machines; the '
        'launch file is still compiled there (test_launch_file_compiles)',
    ),
    AllowedSkip(
        'test/test_xmllint.py::test_xmllint',
        'ament_xmllint and the xmllint binary (libxml2-utils) are not both installed',
        'ament_xmllint has no Jazzy wheel (apt ROS only) and xmllint comes only with the system '
        'package libxml2-utils, which the pip-only setup does not install; the same '
        "package_format3 validation runs there through lxml's libxml2 "
        '(test_package_xml_is_valid_against_package_format3)',
    ),
)


@dataclass(frozen=True)
class Skip:
    nodeid: str
    reason: str


def strict(environ: Any = os.environ) -> bool:
    """Unexpected skips fail the run: set in CI, or asked for."""
    return environ.get(STRICT_ENV, '') not in ('', '0') or environ.get('CI', '').lower() == 'true'


def unexpected(skips: list[Skip], allowed: tuple[AllowedSkip, ...] = ALLOWED_SKIPS) -> list[Skip]:
    """Return the skips that no row of ``allowed`` covers."""
    return [s for s in skips if not any(a.allows(s.nodeid, s.reason) for a in allowed)]


def _reason(report: Any) -> str:
    longrepr = report.longrepr
    if isinstance(longrepr, tuple) and len(longrepr) == 3:
        text = str(longrepr[2])
        return text[len('Skipped: '):] if text.startswith('Skipped: ') else text
    return str(longrepr)


class SkipPolicy:
    """
    The pytest plugin that records every skip and prints them all.

    It fails the run on an unexpected one when :func:`strict`. Registered by ``test/conftest.py``.
    """

    def __init__(self, allowed: tuple[AllowedSkip, ...] = ALLOWED_SKIPS) -> None:
        self.allowed = allowed
        self.skips: list[Skip] = []

    def _record(self, report: Any) -> None:
        if report.skipped and not hasattr(report, 'wasxfail'):  # an xfail reports as a skip too
            self.skips.append(Skip(report.nodeid, _reason(report)))

    def pytest_runtest_logreport(self, report: pytest.TestReport) -> None:
        self._record(report)

    def pytest_collectreport(self, report: pytest.CollectReport) -> None:
        self._record(report)  # a module-level importorskip skips the whole module at collection

    def unexpected(self) -> list[Skip]:
        return unexpected(self.skips, self.allowed)

    @pytest.hookimpl(tryfirst=True)
    def pytest_sessionfinish(self, session: pytest.Session, exitstatus: int) -> None:
        if strict() and self.unexpected() and exitstatus == pytest.ExitCode.OK:
            session.exitstatus = pytest.ExitCode.TESTS_FAILED

    def pytest_terminal_summary(self, terminalreporter: Any) -> None:
        bad = self.unexpected()
        on = strict()
        write = terminalreporter.write_line
        terminalreporter.section('skip summary')
        mode = 'strict: those fail the run' if on else f'not strict: {STRICT_ENV}=1 fails them'
        write(f'{len(self.skips)} skipped, {len(bad)} of them not in test/skip_policy.py '
              f'ALLOWED_SKIPS ({mode})')
        for skip in self.skips:
            write(f"  {'UNEXPECTED' if skip in bad else 'allowed'}: {skip.nodeid}: {skip.reason}",
                  red=skip in bad and on)
        if bad and on:
            write(f'FAILED: {len(bad)} unexpected skip(s); a skip is allowed only by a row of '
                  'ALLOWED_SKIPS in test/skip_policy.py', red=True, bold=True)
