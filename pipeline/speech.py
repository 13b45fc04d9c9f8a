"""Spoken prompts through espeak-ng, when it is installed; silent otherwise."""

from __future__ import annotations

import shutil
import subprocess


class Speaker:
    """Say one line at a time; a new line cuts the previous one short (prompts go stale)."""

    def __init__(self, enabled: bool = True, voice: str = "en", rate_wpm: int = 160):
        self.binary = shutil.which("espeak-ng") if enabled else None
        self.voice, self.rate = voice, rate_wpm
        self._proc: subprocess.Popen | None = None

    @property
    def available(self) -> bool:
        return self.binary is not None

    def say(self, text: str) -> None:
        """Speak ``text``, given on standard input: never an argument, where a task's text that
        starts with ``-`` (``-w FILE``) would be read as an option."""
        if not self.binary:
            return
        self.stop()
        self._proc = subprocess.Popen([self.binary, "-v", self.voice, "-s", str(self.rate), "--stdin"],
                                      stdin=subprocess.PIPE, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        try:
            self._proc.stdin.write(text.encode())
            self._proc.stdin.close()
        except OSError:  # the engine exited at once: nothing is said
            pass

    def stop(self) -> None:
        if self._proc and self._proc.poll() is None:
            self._proc.terminate()
        self._proc = None
