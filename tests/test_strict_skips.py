"""The strict-skip plugin on small suites run by pytester: an unlisted skip, a listed test skipped
for another reason, and a module-level skip fail the session; a listed skip does not; the same
under pytest-xdist, where the workers' reports reach the controller."""

from __future__ import annotations

from pathlib import Path

import pytest

TESTS = Path(__file__).resolve().parent

CONFTEST = """
from strict_skips import StrictSkips

def pytest_configure(config):
    if not hasattr(config, "workerinput"):
        config.pluginmanager.register(StrictSkips([("test_suite.py::test_needs_a_widget", r"^no widget here$", "widgets are external")]))
"""

SUITE = """
import pytest

@pytest.mark.parametrize("n", [1, 2])
def test_needs_a_widget(n):
    pytest.skip({reason!r})

def test_passes():
    assert True
"""

UNLISTED = "\ndef test_other():\n    pytest.skip('too lazy today')\n"
#: Plugins the small suites do without: hypothesis's alone adds seconds to each run.
LEAN = ("-p", "no:hypothesispytest", "-p", "no:hydra_pytest")
MISSING_MODULE = "import pytest\npytest.importorskip('no_such_module_here')\n"


@pytest.fixture
def suite(pytester: pytest.Pytester, monkeypatch: pytest.MonkeyPatch):
    """Write the conftest and a suite whose listed test skips for ``reason``, with ``extra`` tests after it."""
    monkeypatch.setenv("PYTHONPATH", str(TESTS))  # the plugin, for a pytest in a subprocess and its workers
    pytester.makeconftest(CONFTEST)

    def make(reason: str, extra: str = "") -> pytest.Pytester:
        pytester.makepyfile(test_suite=SUITE.format(reason=reason) + extra)
        return pytester
    return make


def refused(result: pytest.RunResult) -> str:
    """The plugin's closing section: what follows its heading, or '' when it printed none."""
    return result.stdout.str().partition("skips that are not allowed")[2]


def test_a_listed_skip_passes(suite):
    result = suite("no widget here").runpytest(*LEAN)
    result.assert_outcomes(passed=1, skipped=2)
    assert result.ret == pytest.ExitCode.OK and refused(result) == ""


def test_an_unlisted_skip_fails_the_session_and_is_named(suite):
    result = suite("no widget here", UNLISTED).runpytest(*LEAN)
    result.assert_outcomes(passed=1, skipped=3)
    assert result.ret == pytest.ExitCode.TESTS_FAILED
    assert "test_suite.py::test_other: too lazy today" in refused(result) and "test_needs_a_widget" not in refused(result)


def test_a_listed_test_skipped_for_another_reason_fails(suite):
    result = suite("the widget broke").runpytest(*LEAN)
    assert result.ret == pytest.ExitCode.TESTS_FAILED
    for n in (1, 2):
        assert f"test_suite.py::test_needs_a_widget[{n}]: the widget broke" in refused(result)


def test_a_module_level_skip_fails(suite):
    suite("no widget here").makepyfile(test_missing=MISSING_MODULE)
    result = suite("no widget here").runpytest(*LEAN)
    assert result.ret == pytest.ExitCode.TESTS_FAILED
    assert "test_missing.py: could not import 'no_such_module_here'" in refused(result)


def test_under_xdist_the_controller_sees_the_workers_skips(suite):
    suite("no widget here", UNLISTED).makepyfile(test_missing=MISSING_MODULE)
    result = suite("no widget here", UNLISTED).runpytest_subprocess(*LEAN, "-n", "2")
    assert result.ret == pytest.ExitCode.TESTS_FAILED
    listed = refused(result)
    assert "test_suite.py::test_other: too lazy today" in listed and "test_missing.py: could not import" in listed
    assert "test_needs_a_widget" not in listed and listed.count("too lazy today") == 1
