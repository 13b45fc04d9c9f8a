"""Synthetic sessions written with the real writer, for tests and benchmarks.

Smooth arm-like orientations (unit quaternions), gravity in the accelerometers, small gyro
noise, Bluetooth-like receive latency, a UWB tag at 10 Hz and an annotation every two seconds,
for any layout. ``write_recording`` returns exactly what it wrote (a :class:`Written`), so a
test can compare a reader's output with the truth array by array. Deterministic from ``seed``.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation

from pipeline.frames import Annotation, Batch, ImuBatch, UwbBatch
from pipeline.layout import Layout, Site, load_layout
from pipeline.recording.writer import RecordingWriter
from pipeline.rotations import euler_to_quat

T0_NS = 1_765_875_600_000_000_000  # 2025-12-16T09:00:00Z
GRAVITY = np.array([0.0, 0.0, 9.80665])
EARTH_FIELD_T = np.array([2.1e-5, 0.0, -4.3e-5])  # tesla, mid-latitude
UWB_HZ = 10.0


@dataclass
class Written:
    """Everything ``write_recording`` put into the file, in reader conventions."""

    path: Path
    layout: Layout
    session: dict[str, str]
    imu: dict[str, ImuBatch]
    euler: dict[str, np.ndarray]  # sites whose layout gives euler: the angles behind quat
    uwb: UwbBatch
    annotations: tuple[Annotation, ...]
    batches: list[Batch] = field(default_factory=list)

    @property
    def frames(self) -> int:
        return len(next(iter(self.imu.values())))


def _orientation(n: int, rate: float, rng: np.random.Generator, euler_site: bool) -> tuple[np.ndarray, ...]:
    """Smooth arm-like motion: quat w x y z, body rates rad/s, and the roll/pitch/yaw behind them.

    Sites whose layout gives euler keep pitch within +-1.2 rad, away from gimbal lock.
    """
    t = np.arange(n) / rate
    freq = rng.uniform(0.1, 0.6, 3)
    phase = rng.uniform(0, 2 * np.pi, 3)
    amp = np.array([0.8, 0.6, 1.5]) * rng.uniform(0.5, 1.0, 3)
    rpy = amp * np.sin(2 * np.pi * freq * t[:, None] + phase)
    if euler_site:
        rpy[:, 1] = np.clip(rpy[:, 1], -1.2, 1.2)
    quat = euler_to_quat(rpy)
    rot = Rotation.from_quat(quat, scalar_first=True)
    rel = rot[:-1].inv() * rot[1:]
    body = np.vstack([rel.as_rotvec() * rate, np.zeros((1, 3))])
    body[-1] = body[-2] if n > 1 else 0.0
    return quat, body, rpy


def _axes(site: Site, quantity: str, values: np.ndarray) -> np.ndarray | None:
    """``values`` with the axes the site lacks set to NaN; None if it lacks the quantity."""
    if not site.has(quantity):
        return None
    out = np.full_like(values, np.nan)
    for c in site.channels:
        if c.quantity == quantity:
            out[:, c.index] = values[:, c.index]
    return out


def make_frames(layout: Layout, n: int, seed: int, start_ns: int = T0_NS) -> tuple[dict[str, ImuBatch], dict[str, np.ndarray]]:
    """``n`` frames of every layout site: unit quaternions, gravity in acc, small gyro noise."""
    rng = np.random.default_rng(seed)
    period = 1e9 / layout.rate_hz
    stamp = start_ns + np.round(np.arange(n) * period).astype(np.int64)
    imu, euler = {}, {}
    for site in layout.sites:
        quat, body, rpy = _orientation(n, layout.rate_hz, rng, site.has("euler"))
        rot = Rotation.from_quat(quat, scalar_first=True)
        log = stamp + rng.integers(2_000_000, 9_000_000, n)  # Bluetooth latency, 2-9 ms

        oriented = site.has("quat") or site.has("euler")
        acc = rot.inv().apply(GRAVITY) + rng.normal(0, 0.05, (n, 3))
        gyr = body + rng.normal(0, 0.01, (n, 3))
        mag = rot.inv().apply(EARTH_FIELD_T) + rng.normal(0, 2e-7, (n, 3))
        imu[site.name] = ImuBatch(site.name, stamp, log, quat if oriented else None,
                                  _axes(site, "gyr", gyr), _axes(site, "acc", acc), _axes(site, "mag", mag))
        if site.has("euler"):
            euler[site.name] = rpy
    return imu, euler


def make_uwb(start_ns: int, stop_ns: int, seed: int) -> UwbBatch:
    rng = np.random.default_rng(seed + 1000)
    stamp = np.arange(start_ns, stop_ns + 1, int(1e9 / UWB_HZ), dtype=np.int64)
    walk = np.cumsum(rng.normal(0, 0.01, (len(stamp), 3)), axis=0)
    pos = np.array([1.4, 0.6, 1.1]) + walk
    return UwbBatch(stamp, stamp + rng.integers(1_000_000, 4_000_000, len(stamp)), pos)


def make_annotations(start_ns: int, stop_ns: int) -> tuple[Annotation, ...]:
    """One span every two seconds, of a few kinds, inside ``[start_ns, stop_ns]``."""
    kinds = [("calibration-static", "static"), ("sg", "SG3"), ("dg", "DG2"), ("rest", "rest"), ("composed", "BRING-PARTS")]
    out = []
    t, i = start_ns + 200_000_000, 0
    while t + 1_500_000_000 <= stop_ns:
        kind, label = kinds[i % len(kinds)]
        out.append(Annotation(label, kind, i // len(kinds) + 1, t, t + 1_500_000_000))
        t, i = t + 2_000_000_000, i + 1
    return tuple(out)


def _slice(b: ImuBatch, sl: slice) -> ImuBatch:
    cut = lambda a: None if a is None else a[sl]
    return ImuBatch(b.site, b.stamp_ns[sl], b.log_ns[sl], cut(b.quat), cut(b.gyr), cut(b.acc), cut(b.mag))


def recording_batches(imu: dict[str, ImuBatch], uwb: UwbBatch, annotations: tuple[Annotation, ...],
                      batch_frames: int) -> list[Batch]:
    """Cut whole-session arrays into the batches a source would deliver, in time order."""
    stamp = next(iter(imu.values())).stamp_ns
    batches = []
    for i in range(0, len(stamp), batch_frames):
        sl = slice(i, i + batch_frames)
        first, last = i == 0, i + batch_frames >= len(stamp)
        lo = -(1 << 62) if first else stamp[i]
        hi = (1 << 62) if last else stamp[i + batch_frames]  # up to the next batch's first frame
        u = (uwb.stamp_ns >= lo) & (uwb.stamp_ns < hi)
        anns = tuple(a for a in annotations if lo <= a.stop_ns < hi)
        batches.append(Batch(imu=tuple(_slice(b, sl) for b in imu.values()),
                             uwb=UwbBatch(uwb.stamp_ns[u], uwb.log_ns[u], uwb.pos[u]), annotations=anns))
    return batches


def write_recording(path: str | Path, layout: Layout | str | dict = "technaid-5", seconds: float = 10.0, seed: int = 0,
                    *, uwb: bool = True, annotations: bool = True, batch_frames: int = 5,
                    session: dict[str, str] | None = None) -> Written:
    """Write a synthetic session with ``RecordingWriter`` and return what was written."""
    if isinstance(layout, dict):
        layout = Layout.from_dict(layout)
    elif isinstance(layout, str):
        layout = load_layout(layout)
    n = round(seconds * layout.rate_hz)
    imu, euler = make_frames(layout, n, seed)
    stamp = next(iter(imu.values())).stamp_ns
    fixes = make_uwb(int(stamp[0]), int(stamp[-1]), seed) if uwb else UwbBatch(
        np.empty(0, np.int64), np.empty(0, np.int64), np.empty((0, 3)))
    anns = make_annotations(int(stamp[0]), int(stamp[-1])) if annotations else ()
    session = session or {"subject": "T1", "protocol": "synthetic", "source": f"test:seed={seed}"}
    batches = recording_batches(imu, fixes, anns, batch_frames)
    with RecordingWriter(path, layout, session) as w:
        for b in batches:
            w.write(b)
    return Written(Path(path), layout, dict(session), imu, euler, fixes, tuple(sorted(anns, key=lambda a: (a.start_ns, a.stop_ns))),
                   batches)
