"""A pytest plugin that fails the session when a test skipped without leave.

A skip hides a broken install as well as a missing optional thing, so only the skips a list
names, each for a reason its pattern matches, are allowed (``tests/conftest.py`` holds the
project's list). It reads every test and collection report, so a module-level skip counts too;
under pytest-xdist it runs in the controller, which receives the workers' reports.
"""

from __future__ import annotations

import re
from collections.abc import Sequence

import pytest

#: (test id without its parameters, pattern its skip reason must match, why that skip is allowed)
Allowed = tuple[str, str, str]


def skip_reason(report: pytest.CollectReport | pytest.TestReport) -> str:
    """The reason a skipped report gives, without pytest's ``Skipped: `` prefix."""
    if getattr(report, "wasxfail", None) is not None:
        return f"xfail: {report.wasxfail}"
    longrepr = report.longrepr
    message = str(longrepr[2]) if isinstance(longrepr, (tuple, list)) and len(longrepr) == 3 else str(longrepr)
    return message.removeprefix("Skipped: ")


def allowed(nodeid: str, reason: str, rules: Sequence[Allowed]) -> bool:
    """Whether a rule names this test (any of its parameters) with a pattern matching ``reason``."""
    test = nodeid.split("[", 1)[0]
    return any(test == rule_test and re.search(pattern, reason) for rule_test, pattern, _ in rules)


class StrictSkips:
    """Collects the skips no rule allows; at the end, a failing exit status and a list of them."""

    def __init__(self, rules: Sequence[Allowed]):
        self.rules = tuple(rules)
        self.refused: list[tuple[str, str]] = []

    def _check(self, report: pytest.CollectReport | pytest.TestReport) -> None:
        if report.skipped:
            reason = skip_reason(report)
            if not allowed(report.nodeid, reason, self.rules):
                self.refused.append((report.nodeid, reason))

    def pytest_collectreport(self, report: pytest.CollectReport) -> None:
        self._check(report)

    def pytest_runtest_logreport(self, report: pytest.TestReport) -> None:
        self._check(report)

    @pytest.hookimpl(trylast=True)
    def pytest_sessionfinish(self, session: pytest.Session) -> None:
        if self.refused and session.exitstatus in (pytest.ExitCode.OK, pytest.ExitCode.NO_TESTS_COLLECTED):
            session.exitstatus = pytest.ExitCode.TESTS_FAILED

    def pytest_terminal_summary(self, terminalreporter) -> None:
        if self.refused:
            terminalreporter.section("skips that are not allowed", sep="=", red=True, bold=True)
            for nodeid, reason in self.refused:
                terminalreporter.line(f"{nodeid}: {reason}")
            terminalreporter.line("a skip fails the run unless ALLOWED_SKIPS in tests/conftest.py names it with its reason")
