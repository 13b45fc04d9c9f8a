"""Replay a recording as a live source: as fast as possible, or paced with ``realtime``."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from pipeline.frames import Annotation, Batch, ImuBatch, UwbBatch
from pipeline.protocol import Step
from pipeline.recording.reader import Recording, read_recording
from pipeline.sources.pacing import Pacer

#: Annotation kinds that describe the signal itself (simulator ground truth) and so replay along.
TRUTH_KINDS = ("static", "dynamic")


class ReplaySource:
    """Frames of ``path`` in device-time order; ``now_ns`` is the recorded clock. ``recording``:
    the file already read (it is then not read again)."""

    def __init__(self, path: str | Path, realtime: bool = False, recording: Recording | None = None):
        self.path = Path(path)
        self.realtime = realtime
        self.name = f"replay:{self.path}"
        self._rec = recording
        self._connected = False
        self._pacer = Pacer()

    @property
    def layout(self):
        return self.recording.layout

    @property
    def recording(self) -> Recording:
        if not self._connected:
            self.connect()
        return self._rec

    def connect(self) -> None:
        if not self._connected:
            self._rec = self._rec or read_recording(self.path)
            self._connected = True
            self._now = self._rec.start_ns
            self._imu_pos = {site: 0 for site in self._rec.imu}
            self._uwb_pos = 0
            self._ann = [a for a in self._rec.annotations if a.kind in TRUTH_KINDS]
            self._stop_ns = self._rec.stop_ns

    @property
    def has_uwb(self) -> bool:
        """A recording with no fix at all (an imported dataset) has no tag."""
        return len(self.recording.uwb) > 0

    @property
    def exhausted(self) -> bool:
        self.connect()
        return self._now >= self._stop_ns

    def now_ns(self) -> int:
        return self._now

    def monotonic_ns(self) -> int:
        """The recorded clock stands in for the host's (read up to; paced onto it when ``realtime``)."""
        return self._now

    def cue(self, step: Step) -> None:
        """A replay cannot act on a prompt."""

    def read(self, until_ns: int | None = None) -> Batch:
        rec = self.recording
        limit = self._stop_ns if until_ns is None else until_ns
        if self.realtime:
            self._pacer.wait_until(limit)
        imu = []
        for site, b in rec.imu.items():
            i = self._imu_pos[site]
            j = int(np.searchsorted(b.stamp_ns, limit, side="right"))
            if j > i:
                imu.append(ImuBatch(site, b.stamp_ns[i:j], b.log_ns[i:j], *(
                    None if a is None else a[i:j] for a in (b.quat, b.gyr, b.acc, b.mag))))
            self._imu_pos[site] = max(i, j)
        u = rec.uwb
        k = int(np.searchsorted(u.stamp_ns, limit, side="right"))
        uwb = UwbBatch(u.stamp_ns[self._uwb_pos:k], u.log_ns[self._uwb_pos:k], u.pos[self._uwb_pos:k]) if k > self._uwb_pos else None
        self._uwb_pos = max(self._uwb_pos, k)
        done: list[Annotation] = [a for a in self._ann if a.stop_ns <= limit]
        self._ann = [a for a in self._ann if a.stop_ns > limit]
        self._now = max(self._now, limit)
        return Batch(imu=tuple(imu), uwb=uwb, annotations=tuple(done))

    def close(self) -> None:
        self._rec, self._connected = None, False
