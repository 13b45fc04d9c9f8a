"""Spoken prompts: espeak-ng is given the text on its standard input, and its absence is silent."""

import os
import stat
import time

from pipeline.speech import Speaker


def test_speaks_through_espeak_ng_on_path(tmp_path, monkeypatch):
    log = tmp_path / "said.txt"
    fake = tmp_path / "espeak-ng"
    fake.write_text(f"#!/bin/sh\necho \"$@\" >> {log}\ncat >> {log}\n")
    fake.chmod(fake.stat().st_mode | stat.S_IEXEC)
    monkeypatch.setenv("PATH", f"{tmp_path}{os.pathsep}{os.environ['PATH']}")
    s = Speaker()
    assert s.available
    s.say("Perform SG3.")
    said = lambda: log.read_text() if log.exists() else ""  # noqa: E731
    deadline = time.monotonic() + 30  # the engine runs in the background: wait for its whole line
    while "Perform SG3." not in said() and time.monotonic() < deadline:
        time.sleep(0.02)
    assert "Perform SG3." in said() and "-v en" in said()


def test_text_that_looks_like_an_option_is_only_spoken(tmp_path, monkeypatch):
    """A task's text such as ``-w FILE`` is never an argument (espeak-ng's -w writes a WAV file)."""
    log = tmp_path / "said.txt"
    fake = tmp_path / "espeak-ng"
    fake.write_text(f"#!/bin/sh\necho \"args: $@\" >> {log}\ncat >> {log}\n")
    fake.chmod(fake.stat().st_mode | stat.S_IEXEC)
    monkeypatch.setenv("PATH", f"{tmp_path}{os.pathsep}{os.environ['PATH']}")
    Speaker().say("-w owned.wav")
    deadline = time.monotonic() + 30
    while "-w owned.wav" not in (log.read_text() if log.exists() else "") and time.monotonic() < deadline:
        time.sleep(0.02)
    args, spoken = log.read_text().split("\n", 1)
    assert "-w" not in args and "--stdin" in args and spoken.strip() == "-w owned.wav"


def test_disabled_or_missing_engine_is_silent(tmp_path, monkeypatch):
    monkeypatch.setenv("PATH", str(tmp_path))
    assert not Speaker().available
    Speaker().say("nothing happens")
    assert not Speaker(enabled=False).available
