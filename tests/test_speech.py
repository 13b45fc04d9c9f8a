"""Spoken prompts: espeak-ng is given the text on its standard input, and its absence is silent."""

import os
import stat
import time

from pipeline.speech import Speaker


def engine_said(tmp_path, monkeypatch, text: str) -> tuple[str, str]:
    """Say ``text`` through a fake espeak-ng on PATH; (its arguments, what it read on stdin)."""
    log = tmp_path / "said.txt"
    fake = tmp_path / "espeak-ng"
    fake.write_text(f"#!/bin/sh\necho \"args: $@\" >> {log}\ncat >> {log}\n")
    fake.chmod(fake.stat().st_mode | stat.S_IEXEC)
    monkeypatch.setenv("PATH", f"{tmp_path}{os.pathsep}{os.environ['PATH']}")
    speaker = Speaker()
    assert speaker.available
    speaker.say(text)
    said = lambda: log.read_text() if log.exists() else ""  # noqa: E731
    deadline = time.monotonic() + 30  # the engine runs in the background: wait for its whole line
    while text not in said() and time.monotonic() < deadline:
        time.sleep(0.02)
    args, spoken = said().split("\n", 1)
    return args, spoken.strip()


def test_speaks_through_espeak_ng_on_path(tmp_path, monkeypatch):
    args, spoken = engine_said(tmp_path, monkeypatch, "Perform SG3.")
    assert spoken == "Perform SG3." and "-v en" in args


def test_text_that_looks_like_an_option_is_only_spoken(tmp_path, monkeypatch):
    """A task's text such as ``-w FILE`` is never an argument (espeak-ng's -w writes a WAV file)."""
    args, spoken = engine_said(tmp_path, monkeypatch, "-w owned.wav")
    assert "-w" not in args and "--stdin" in args and spoken == "-w owned.wav"


def test_disabled_or_missing_engine_is_silent(tmp_path, monkeypatch):
    monkeypatch.setenv("PATH", str(tmp_path))
    assert not Speaker().available
    Speaker().say("nothing happens")
    assert not Speaker(enabled=False).available
