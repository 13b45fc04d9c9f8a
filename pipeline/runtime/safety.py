"""The live runtime's sensor checks: frames keep coming, and the hub's clock keeps time
(speed and separation monitoring is :mod:`pipeline.runtime.ssm`).

They say *stop* when in doubt: a silent sensor hub is no proof that the worker is still, and
device stamps that jump are no measure of time. Both run on the host's monotonic clock
(``Source.monotonic_ns``), not on the device stamps they check. The runtime turns a trip into
a PRTM safe stop, which only every condition clear and then a new validation leave.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from pipeline.frames import ImuBatch


def newest_stamp(imu: Sequence[ImuBatch]) -> int | None:
    """The device stamp of the latest frame of a batch (each site's last in arrival order, the
    latest of those); None without frames. After a jump back it is the jumped one, not the largest."""
    last = [int(b.stamp_ns[-1]) for b in imu if len(b)]
    return max(last) if last else None


@dataclass
class FrameWatchdog:
    """Trips when no sensor frame arrived for ``timeout_s`` of host time, or when the device
    stamps step more than ``timeout_s`` forward (frames lost) or back (the hub's clock went
    back), inside a batch or from the last one; clears on the next frames without such a step."""

    timeout_s: float = 0.2
    last_host_s: float | None = None
    last_stamp_ns: int | None = None
    tripped: bool = False

    def frames(self, imu: Sequence[ImuBatch], host_s: float) -> str | None:
        """Frames arrived at ``host_s``; ``"trip"`` on a step between stamps, ``"clear"`` after a trip."""
        stamps = np.unique(np.concatenate([b.stamp_ns for b in imu])) if imu else np.empty(0, np.int64)
        if not len(stamps):
            return self.check(host_s)
        steps = np.diff(stamps if self.last_stamp_ns is None else np.r_[self.last_stamp_ns, stamps])
        self.last_stamp_ns, self.last_host_s = newest_stamp(imu), host_s
        return _latch(self, bool(np.any(np.abs(steps) > self.timeout_s * 1e9)))

    def check(self, host_s: float) -> str | None:
        """``"trip"`` if the host clock ran ``timeout_s`` past the last frame."""
        if self.last_host_s is not None and not self.tripped and host_s - self.last_host_s > self.timeout_s:
            self.tripped = True
            return "trip"
        return None


@dataclass
class DeviceClock:
    """Trips when the hub's clock jumps: between two passes with frames, the newest device stamp
    must advance as far as the host's monotonic clock did, to within ``tolerance_s`` (the
    frames' varying delay on the way; drift is far below it). ``jump_ns`` is the last
    difference (device progress minus host progress: < 0 back, > 0 forward). Clears on the
    next pass with frames that keeps time."""

    tolerance_s: float = 0.5
    last: tuple[int, int] | None = None  # (host ns, newest device stamp ns) of the last frames
    jump_ns: int = 0
    tripped: bool = False

    def frames(self, newest_ns: int, host_ns: int) -> str | None:
        """The newest frame's stamp, seen at ``host_ns``; ``"trip"`` on a jump, ``"clear"`` after one."""
        last, self.last = self.last, (host_ns, newest_ns)
        self.jump_ns = 0 if last is None else (newest_ns - last[1]) - (host_ns - last[0])
        return _latch(self, abs(self.jump_ns) > self.tolerance_s * 1e9)


def _latch(check: FrameWatchdog | DeviceClock, bad: bool) -> str | None:
    """A check's change on frames that are ``bad`` or not: trip once, clear on the next good ones."""
    if bad != check.tripped:
        check.tripped = bad
        return "trip" if bad else "clear"
    return None
