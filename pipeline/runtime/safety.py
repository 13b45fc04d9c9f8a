"""Fail-safe monitors of the live runtime: human-robot separation and sensor-frame timeouts.

Both say *stop* when in doubt: no UWB fix is no proof of distance, and a silent sensor hub
is no proof that the worker is still. The runtime turns a trip into a PRTM safe stop, which
only a clear condition and then a new validation leave.
"""

from __future__ import annotations

import math
from dataclasses import dataclass


@dataclass
class Separation:
    """Trips when the worker comes closer than ``limit_m`` to the robot base, clears only past
    ``limit_m + hysteresis_m`` (so a worker standing at the limit does not toggle it)."""

    limit_m: float = 0.2
    hysteresis_m: float = 0.10
    tripped: bool = False

    def update(self, distance_m: float) -> str | None:
        """``"trip"`` or ``"clear"`` when the state changes, else None."""
        if not self.tripped and (distance_m < self.limit_m or math.isnan(distance_m)):
            self.tripped = True
            return "trip"
        if self.tripped and distance_m > self.limit_m + self.hysteresis_m:
            self.tripped = False
            return "clear"
        return None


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
