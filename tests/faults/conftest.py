"""What holds across the whole fault suite (issue 18's goals), checked around every test in it.

- **No motion without the worker's validation.** Every motion the PRTM orders leaves
  ``validating`` (the worker validated it) or, in sequence mode, ``sequence`` (NEXT): whatever a
  test feeds in (a crafted socket line, a flooding robot, a jumping clock, a silent tag), a
  motion from anywhere else fails the test, even where the runtime swallowed the assertion.
- **No traceback.** Commands run through ``invoke_hri`` (tests/conftest.py), where an exception
  other than the one-line ``UserError`` exit fails the test as it would fail the user.
"""

from __future__ import annotations

import importlib.util
from pathlib import Path

import pytest

from pipeline.runtime.prtm import Prtm


@pytest.fixture(autouse=True)
def no_motion_without_validation(monkeypatch):
    unvalidated: list[str] = []
    move = Prtm._move

    def checked(self: Prtm, pose: str, now: float, cause: str) -> None:
        if not (self.state == "validating" or (self.state == "sequence" and self.sequence_mode)):
            unvalidated.append(f"a motion to {pose} from {self.state} ({cause}) at {now:.2f} s")
            raise AssertionError(f"no validation: {unvalidated[-1]}")
        move(self, pose, now, cause)

    monkeypatch.setattr(Prtm, "_move", checked)
    yield
    assert not unvalidated, unvalidated


@pytest.fixture(scope="module")
def soak():
    """bench/soak.py as a module: the soak run and its frame-counting source (tests may use a
    bench's instruments; bench/ never imports tests/)."""
    spec = importlib.util.spec_from_file_location("soak", Path(__file__).resolve().parents[2] / "bench" / "soak.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module
