"""Headless Chromium for screen tests: load a page, let its scripts run, read the DOM."""

from __future__ import annotations

import os
import signal
import subprocess
from html.parser import HTMLParser

import pytest

CHROMIUM = "/usr/bin/chromium"


class _Dom(HTMLParser):
    """The text of each element with an id, the option items with their classes, and body's attributes."""

    def __init__(self, html: str):
        super().__init__()
        self.text: dict[str, str] = {}
        self.options: list[tuple[str, str]] = []
        self.version = self.body_class = ""
        self._open: list[tuple[str | None, str]] = []
        self.feed(html)

    def handle_starttag(self, tag: str, attrs: list[tuple[str, str | None]]) -> None:
        a = dict(attrs)
        if tag == "body":
            self.version, self.body_class = a.get("data-version") or "", a.get("class") or ""
        if tag == "li":
            self.options.append(("", a.get("class") or ""))
        self._open.append((a.get("id"), tag))
        if a.get("id"):
            self.text[a["id"]] = ""

    def handle_endtag(self, tag: str) -> None:
        while self._open and self._open.pop()[1] != tag:
            pass

    def handle_data(self, data: str) -> None:
        for id_, _ in self._open:
            if id_:
                self.text[id_] += data
        if self._open and self._open[-1][1] == "li":
            text, cls = self.options[-1]
            self.options[-1] = (text + data, cls)


def dump_dom(url: str, profile: str) -> _Dom:
    """Load ``url`` in headless Chromium, let its scripts run for 3 s of virtual time, parse the DOM.
    A missing browser fails the test: `make test` installs it (.ci/install-chromium)."""
    if not os.access(CHROMIUM, os.X_OK):
        pytest.fail(f"{CHROMIUM} is not installed: run `bash .ci/install-chromium` (make test does)", pytrace=False)
    cmd = [CHROMIUM, "--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
           "--disable-background-networking", "--disable-component-update", "--disable-sync",
           "--disable-dev-shm-usage", f"--user-data-dir={profile}", "--virtual-time-budget=3000", "--dump-dom", url]
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, stdin=subprocess.DEVNULL,
                            text=True, start_new_session=True)
    try:
        out, _ = proc.communicate(timeout=60)
    finally:  # the whole session: a timed-out or lingering renderer, GPU or zygote process too
        try:
            os.killpg(proc.pid, signal.SIGKILL)
        except ProcessLookupError:
            pass
        proc.wait()
    assert proc.returncode == 0 and "<body" in out, f"chromium exited {proc.returncode}: {out[:300]!r}"
    return _Dom(out)
