"""Streaming MCAP writer: append-only, flushed at least every second, never overwrites.

Frames of all sites that share a device stamp stay in one chunk, so a reader of a
truncated file never sees half a frame. A chunk is closed when a second of recorded time
has passed since the last one or, live (``wall_clock``), half a second of wall clock,
whichever comes first. A killed live recorder so keeps every frame older than a second: a
frame waits half a second for its chunk, at most a read interval (<= 0.1 s) for the check,
and however long it took to reach the writer (tens of ms on a busy machine). A prompted
step's annotation is flushed as soon as it is written; a source's own annotations (the
simulator's ground truth) ride with its frames.
"""

from __future__ import annotations

import json
import os
import time
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import numpy as np
from mcap.writer import CompressionType, IndexType, Writer

from pipeline import __version__
from pipeline.errors import UserError
from pipeline.frames import Annotation, Batch, ImuBatch, UwbBatch
from pipeline.layout import Layout
from pipeline.recording import EXTENT_METADATA, SESSION_METADATA
from pipeline.recording import schemas as S

FLUSH_NS = 1_000_000_000  # of recorded time: the same input gives the same bytes
LIVE_FLUSH_NS = 500_000_000  # of wall clock, live: half the promised second, the rest is reading
UWB_FRAME = "cell"
#: No attachment index: hri writes no attachments, and an empty index group would leave a
#: SummaryOffset pointing at nothing, which MCAP checkers (``mcap doctor``) report as an error.
INDEXES = IndexType.CHUNK | IndexType.MESSAGE | IndexType.METADATA


def _covariance_flag(n: int, present: bool) -> np.ndarray:
    """ROS convention: covariance[0] = -1 marks a quantity the device does not provide."""
    cov = np.zeros((n, 9))
    if not present:
        cov[:, 0] = -1.0
    return cov


class RecordingWriter:
    """Write one session to ``path``, which must not exist yet.

    ``session`` goes into the ``hri.session`` metadata record (subject, protocol, source...);
    the layout and hri's version are added. Use as a context manager or call ``close``.
    """

    def __init__(self, path: str | Path, layout: Layout, session: dict[str, Any], wall_clock: bool = True):
        self.path = Path(path)
        self.wall_clock = wall_clock
        self.layout = layout
        self.path.parent.mkdir(parents=True, exist_ok=True)
        try:
            self._file = open(self.path, "xb")  # exclusive: a recording is never overwritten
        except FileExistsError:
            raise UserError(f"{self.path} exists; recordings are never overwritten (choose another --out)") from None
        self._mcap = Writer(self._file, chunk_size=1 << 30, compression=CompressionType.ZSTD, index_types=INDEXES)
        self._mcap.start(profile="ros2", library=f"hri {__version__}")
        ids = {name: self._mcap.register_schema(name, "ros2msg", data) for name, data in S.DEFINITIONS.items()}
        self._imu: dict[str, tuple[int, np.dtype]] = {}
        self._mag: dict[str, tuple[int, np.dtype]] = {}
        for site in layout.sites:
            if any(site.has(q) for q in ("acc", "gyr", "quat", "euler")):
                self._imu[site.name] = (self._mcap.register_channel(f"/imu/{site.name}", "cdr", ids[S.IMU]), S.imu_dtype(site.name))
            if site.has("mag"):
                self._mag[site.name] = (self._mcap.register_channel(f"/mag/{site.name}", "cdr", ids[S.MAG]),
                                        S.vector_dtype(site.name, 3, covariance=True))
        self._uwb = (self._mcap.register_channel("/uwb/tag", "cdr", ids[S.POINT]), S.vector_dtype(UWB_FRAME, 3, covariance=False))
        self._ann = self._mcap.register_channel("/hri/annotation", "cdr", ids[S.ANNOTATION])
        meta = {k: v if isinstance(v, str) else json.dumps(v) for k, v in session.items()}
        # The channel table again, outside any chunk: if the first chunk of a killed file
        # is damaged, recover still knows every channel.
        channels = {str(cid): [topic, schema] for cid, topic, schema in self._channel_table()}
        meta.update(layout=layout.to_json(), hri_version=__version__, channels=json.dumps(channels))
        self._mcap.add_metadata(SESSION_METADATA, meta)
        with self._naming_errors():
            self._mcap.flush()
        self._seq: dict[int, int] = {}
        self._last_flush_wall = time.monotonic_ns()
        self._last_flush_stamp: int | None = None
        self._pending = False
        self._stamps: dict[int, tuple[int, int]] = {}  # site channel -> first, last device stamp
        self.frames = 0
        self.closed = False

    def _channel_table(self) -> list[tuple[int, str, str]]:
        rows = [(cid, f"/imu/{site}", S.IMU) for site, (cid, _) in self._imu.items()]
        rows += [(cid, f"/mag/{site}", S.MAG) for site, (cid, _) in self._mag.items()]
        return sorted(rows + [(self._uwb[0], "/uwb/tag", S.POINT), (self._ann, "/hri/annotation", S.ANNOTATION)])

    # -- encoding -----------------------------------------------------------------------
    def _stamped(self, channel: int, stamp_ns: np.ndarray) -> None:
        lo, hi = int(stamp_ns.min()), int(stamp_ns.max())
        first, last = self._stamps.get(channel, (lo, hi))
        self._stamps[channel] = (min(first, lo), max(last, hi))

    def _imu_messages(self, b: ImuBatch) -> list[tuple[int, int, int, bytes]]:
        out = []
        n = len(b)
        if b.site in self._imu and (b.quat is not None or b.gyr is not None or b.acc is not None):
            channel, dtype = self._imu[b.site]
            rec = np.zeros(n, dtype=dtype)
            rec["sec"], rec["nanosec"] = S.split_ns(b.stamp_ns)
            nan3, nan4 = np.full((n, 3), np.nan), np.full((n, 4), np.nan)
            # ROS orders quaternions x y z w; hri batches carry w x y z.
            rec["orientation"] = nan4 if b.quat is None else np.asarray(b.quat)[:, [1, 2, 3, 0]]
            rec["gyr"] = nan3 if b.gyr is None else b.gyr
            rec["acc"] = nan3 if b.acc is None else b.acc
            rec["orientation_cov"] = _covariance_flag(n, b.quat is not None)
            rec["gyr_cov"] = _covariance_flag(n, b.gyr is not None)
            rec["acc_cov"] = _covariance_flag(n, b.acc is not None)
            self._stamped(channel, b.stamp_ns)
            out += zip([channel] * n, b.stamp_ns.tolist(), b.log_ns.tolist(), S.encode_records(dtype, b.site, rec))
        if b.mag is not None and b.site in self._mag:
            channel, dtype = self._mag[b.site]
            rec = np.zeros(n, dtype=dtype)
            rec["sec"], rec["nanosec"] = S.split_ns(b.stamp_ns)
            rec["v"] = b.mag
            self._stamped(channel, b.stamp_ns)
            out += zip([channel] * n, b.stamp_ns.tolist(), b.log_ns.tolist(), S.encode_records(dtype, b.site, rec))
        return out

    def _uwb_messages(self, u: UwbBatch) -> list[tuple[int, int, int, bytes]]:
        channel, dtype = self._uwb
        rec = np.zeros(len(u), dtype=dtype)
        rec["sec"], rec["nanosec"] = S.split_ns(u.stamp_ns)
        rec["v"] = u.pos
        return list(zip([channel] * len(u), u.stamp_ns.tolist(), u.log_ns.tolist(), S.encode_records(dtype, UWB_FRAME, rec)))

    # -- writing ------------------------------------------------------------------------
    def write(self, batch: Batch) -> None:
        """Append a batch; frames are written in device-time order, whole frames per chunk."""
        if self.closed:
            raise RuntimeError("write after close")
        messages: list[tuple[int, int, int, bytes]] = []
        for b in batch.imu:
            if len(b):
                unknown = b.site not in self._imu and b.site not in self._mag
                if unknown:
                    raise UserError(f"source sent site {b.site!r}, which layout {self.layout.name!r} does not have")
                messages += self._imu_messages(b)
        if batch.uwb is not None and len(batch.uwb):
            messages += self._uwb_messages(batch.uwb)
        messages.sort(key=lambda m: m[1])  # stable: sites keep layout order within a frame
        add = self._mcap.add_message
        last_stamp = None
        for channel, stamp, log, data in messages:
            if stamp != last_stamp:
                self._maybe_flush(stamp)
                last_stamp = stamp
                if channel != self._uwb[0]:
                    self.frames += 1
            seq = self._seq.get(channel, 0)
            self._seq[channel] = seq + 1
            add(channel, log_time=log, publish_time=stamp, data=data, sequence=seq)
            self._pending = True
        for a in batch.annotations:  # a source's own annotations ride with its frames
            self.annotate(a, flush=False)

    def annotate(self, a: Annotation, flush: bool = True) -> None:
        """Write an annotation; a prompted step's is flushed at once (work not to be lost)."""
        data = S.encode_annotation(a.label, a.kind, a.repetition, a.start_ns, a.stop_ns)
        self._mcap.add_message(self._ann, log_time=a.stop_ns, publish_time=a.stop_ns, data=data)
        self._pending = True
        if flush:
            self.flush()

    def _maybe_flush(self, stamp: int) -> None:
        if self._last_flush_stamp is None:
            self._last_flush_stamp = stamp
        if self._pending and (stamp - self._last_flush_stamp >= FLUSH_NS or self._wall_due()):
            self.flush()
            self._last_flush_stamp = stamp

    def _wall_due(self) -> bool:
        return self.wall_clock and time.monotonic_ns() - self._last_flush_wall >= LIVE_FLUSH_NS

    def tick(self) -> None:
        """Between reads: flush what waits if half a second of wall clock has passed.

        Without it a live source that stalls would keep its last frames in memory. Files
        written with ``wall_clock=False`` (simulated and replayed sessions) depend on the
        recorded clock only, so the same input gives the same bytes.
        """
        if self._pending and self._wall_due():
            self.flush()

    @contextmanager
    def _naming_errors(self):
        """A failed write (disk full, file size limit) names this file: the OS error does not."""
        try:
            yield
        except OSError as exc:
            if exc.filename is None:
                exc.filename = str(self.path)
            raise

    def flush(self) -> None:
        """Close the current chunk and push it to the disk."""
        with self._naming_errors():
            self._mcap.flush()
        self._last_flush_wall = time.monotonic_ns()
        self._pending = False

    def _extent(self) -> dict[str, str]:
        """The first and last device stamp of the sites' frames, as the reader measures them:
        a site's stamps are its Imu channel's, or its MagneticField channel's if it has no Imu."""
        spans = [self._stamps.get(imu) or self._stamps.get(self._mag.get(site, (None,))[0])
                 for site, (imu, _) in self._imu.items()]
        spans += [self._stamps.get(mag) for site, (mag, _) in self._mag.items() if site not in self._imu]
        spans = [s for s in spans if s]
        return {"start_ns": str(min((s[0] for s in spans), default=0)), "stop_ns": str(max((s[1] for s in spans), default=0))}

    def close(self) -> None:
        """Write the extent, the summary and the footer, fsync and close; safe to call twice."""
        if self.closed:
            return
        self.closed = True
        with self._naming_errors():
            try:
                self._mcap.flush()  # the last chunk first: the extent record follows every frame
                self._mcap.add_metadata(EXTENT_METADATA, self._extent())
                self._mcap.finish()
                self._file.flush()
                os.fsync(self._file.fileno())
            finally:
                self._file.close()

    def __enter__(self) -> RecordingWriter:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
