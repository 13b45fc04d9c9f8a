"""Motion features t(i) (eq. 5, 6, 9): per IMU the norm of angular velocity and of acceleration.

Gravity: the accelerometer measures specific force, gravity included, so a still sensor
reads 9.81 m/s². Thresholding that would make every pose "motion" (the paper's k_s = 3
times any threshold above 3.3 m/s² would also hide real motion), so the acceleration
feature is the norm of the *dynamic* acceleration |a - g_s|. Where a site reports its
orientation, g_s = R^T (0, 0, g) is exact and has no lag. Where it does not (raw
imported layouts), g_s is a causal low-pass of a (time constant ``gravity_tau_s``), the
same recursion offline and online. Such raw sites also carry their gyroscope's zero-rate
offset (a few counts that differ per part and drift with temperature), which a norm would
read as constant rotation: it is removed by a slower causal low-pass (``gyro_bias_tau_s``);
an orientation-reporting IMU has compensated it already. Layouts without a gyro, or with
partial axes, give the features that exist (norms over the axes present).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.signal import lfilter

from pipeline.errors import UserError
from pipeline.frames import ImuBatch
from pipeline.layout import Layout
from pipeline.recording.reader import Recording

G = 9.81


@dataclass(frozen=True)
class FeatureTable:
    """Features on the common frame grid: ``values[i]`` is t(i) at ``stamp_ns[i]``."""

    names: tuple[str, ...]
    stamp_ns: np.ndarray
    values: np.ndarray  # (n, p)


def _gravity_in_sensor(quat_wxyz: np.ndarray) -> np.ndarray:
    """R^T (0, 0, g) for unit quaternions (w, x, y, z) ``(..., 4)``: the third row of R, times g."""
    w, x, y, z = (quat_wxyz[..., i] for i in range(4))
    return G * np.stack([2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)], axis=-1)


def _norm(x: np.ndarray) -> np.ndarray:
    return np.sqrt((x ** 2).sum(axis=-1))


class _LowPass:
    """Causal first-order low-pass along frames, started at the first frame's value; its state
    carries from one call to the next, so a stream fed in pieces is filtered as one piece. A
    frame with a NaN or Inf gives NaN (counted as motion) and the filter starts afresh at the
    next finite frame, so one bad sample cannot poison the rest of the stream."""

    def __init__(self, rate_hz: float, tau_s: float):
        self.alpha = 1.0 - np.exp(-1.0 / (rate_hz * tau_s))
        self.state: np.ndarray | None = None

    def __call__(self, x: np.ndarray) -> np.ndarray:
        out = np.full(x.shape, np.nan)
        bad = np.flatnonzero(~np.isfinite(x).all(axis=1))
        for start, stop in zip(np.r_[0, bad + 1], np.r_[bad, len(x)]):
            if stop > start:
                out[start:stop] = self._run(x[start:stop])
            if stop < len(x):
                self.state = None
        return out

    def _run(self, x: np.ndarray) -> np.ndarray:
        if self.state is None:
            self.state = (1 - self.alpha) * x[:1]
        y, self.state = lfilter([self.alpha], [1.0, self.alpha - 1.0], x, axis=0, zi=self.state)
        return y


def feature_names(layout: Layout) -> tuple[str, ...]:
    names = []
    for site in layout.sites:
        if site.has("gyr"):
            names.append(f"{site.name}.gyr")
        if site.has("acc"):
            names.append(f"{site.name}.acc")
    if not names:
        raise UserError(f"layout {layout.name!r} has no acc or gyr channels: nothing to segment by motion")
    return tuple(names)


class SiteFeatures:
    """The motion features of one site's frames, by feature name, batch after batch: the
    low-pass filters (gravity, gyro offset) keep their state between calls, so the live
    recognizer, fed a frame at a time, computes what one call on the whole recording does."""

    def __init__(self, layout: Layout, site: str, gravity_tau_s: float = 0.5, gyro_bias_tau_s: float = 5.0):
        self.site = layout.site(site)
        self._gyr = [c.index for c in self.site.channels if c.quantity == "gyr"]
        self._acc = [c.index for c in self.site.channels if c.quantity == "acc"]
        self.names = tuple(f"{self.site.name}.{q}" for q, axes in (("gyr", self._gyr), ("acc", self._acc)) if axes)
        self._gravity = _LowPass(layout.rate_hz, gravity_tau_s)
        self._bias = _LowPass(layout.rate_hz, gyro_bias_tau_s)

    @property
    def channels(self) -> tuple[tuple[int, ...], tuple[int, ...]]:
        """The gyr and acc axes the features take."""
        return tuple(self._gyr), tuple(self._acc)

    def exact(self, b: ImuBatch) -> bool:
        """Features of ``b`` need no filter: its orientation gives gravity, its gyro is compensated."""
        return b.quat is not None and len(self._acc) in (0, 3)

    def exact_columns(self, quat: np.ndarray, gyr: np.ndarray | None, acc: np.ndarray | None) -> list[np.ndarray]:
        """The features (``names`` order) of frames that are :meth:`exact`, arrays ``(..., n, axes)``:
        a stateless function, so the frames of several such sites are computed as one array."""
        out = [_norm(gyr[..., self._gyr])] if self._gyr else []
        return out + ([_norm(acc[..., self._acc] - _gravity_in_sensor(quat))] if self._acc else [])

    def __call__(self, b: ImuBatch) -> dict[str, np.ndarray]:
        if self.exact(b):
            return dict(zip(self.names, self.exact_columns(b.quat, b.gyr, b.acc)))
        out: dict[str, np.ndarray] = {}
        if self._gyr:
            gyr = b.gyr[:, self._gyr]
            if b.quat is None:
                gyr = gyr - self._bias(gyr)
            out[f"{self.site.name}.gyr"] = _norm(gyr)
        if self._acc:
            acc = b.acc[:, self._acc]
            out[f"{self.site.name}.acc"] = _norm(acc - self._gravity(acc))
        return out


class LayoutFeatures:
    """The motion features of every site's frames of a live pass, by site, then by feature name:
    what each site's :class:`SiteFeatures` gives. Sites whose frames are :meth:`~SiteFeatures.exact`
    and share their stamps and axes (the hub sends all sites in one packet) are computed as one
    array: a pass holds a frame or two, so numpy's per-call cost, five sites over, was the cost."""

    def __init__(self, layout: Layout):
        self.sites = {s.name: SiteFeatures(layout, s.name) for s in layout.sites}

    def __call__(self, imu: dict[str, ImuBatch]) -> dict[str, dict[str, np.ndarray]]:
        groups: dict[tuple[object, ...], list[str]] = {}
        for site, b in imu.items():
            f = self.sites[site]
            groups.setdefault((f.channels, b.stamp_ns.tobytes()) if f.exact(b) else (site,), []).append(site)
        out: dict[str, dict[str, np.ndarray]] = {}
        for key, sites in groups.items():
            if len(key) == 1:
                out[sites[0]] = self.sites[sites[0]](imu[sites[0]])
                continue
            stack = lambda q: None if getattr(imu[sites[0]], q) is None else np.stack([getattr(imu[s], q) for s in sites])  # noqa: E731
            columns = self.sites[sites[0]].exact_columns(stack("quat"), stack("gyr"), stack("acc"))
            for i, site in enumerate(sites):
                out[site] = {name: c[i] for name, c in zip(self.sites[site].names, columns)}
        return out


def site_features(layout: Layout, b: ImuBatch, gravity_tau_s: float = 0.5) -> dict[str, np.ndarray]:
    """The motion features of one site's frames taken alone (filters started at its first frame)."""
    return SiteFeatures(layout, b.site, gravity_tau_s)(b)


def motion_features(rec: Recording, gravity_tau_s: float = 0.5) -> FeatureTable:
    """t(i) for every frame of the recording, on the union of the sites' device stamps.

    A site missing a frame another site has gives NaN there (counted as motion).
    """
    names = feature_names(rec.layout)
    stamps = np.unique(np.concatenate([b.stamp_ns for b in rec.imu.values()]))
    values = np.full((len(stamps), len(names)), np.nan)
    for site in rec.layout.sites:
        b = rec.imu[site.name]
        if not len(b):
            continue
        rows = np.searchsorted(stamps, b.stamp_ns)
        for name, column in site_features(rec.layout, b, gravity_tau_s).items():
            values[rows, names.index(name)] = column
    return FeatureTable(names, stamps, values)
