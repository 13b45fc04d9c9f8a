"""The live runtime's sensor-frame watchdog (speed and separation monitoring is :mod:`pipeline.runtime.ssm`).

It says *stop* when in doubt: a silent sensor hub is no proof that the worker is still. The
runtime turns a trip into a PRTM safe stop, which only a clear condition and then a new
validation leave.
"""

from __future__ import annotations

from dataclasses import dataclass


@dataclass
class FrameWatchdog:
    """Trips when no sensor frame arrived for ``timeout_s``: on the wall clock (live sources)
    and in the device stamps (a gap inside a batch); clears on the next frame after that."""

    timeout_s: float = 0.2
    last_wall: float | None = None
    last_stamp_ns: int | None = None
    tripped: bool = False

    def frames(self, stamps_ns: list[int], wall_s: float) -> str | None:
        """Frames arrived at ``wall_s``; ``"trip"`` on a gap between stamps, ``"clear"`` after a trip."""
        gap = False
        for stamp in stamps_ns:
            if self.last_stamp_ns is not None and stamp - self.last_stamp_ns > self.timeout_s * 1e9:
                gap = True
            self.last_stamp_ns = stamp
        self.last_wall = wall_s
        if gap and not self.tripped:
            self.tripped = True
            return "trip"
        if self.tripped and stamps_ns and not gap:
            self.tripped = False
            return "clear"
        return None

    def check(self, wall_s: float) -> str | None:
        """``"trip"`` if the wall clock ran ``timeout_s`` past the last frame."""
        if self.last_wall is not None and not self.tripped and wall_s - self.last_wall > self.timeout_s:
            self.tripped = True
            return "trip"
        return None
