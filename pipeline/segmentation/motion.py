"""The motion function m(i) of eq. 1-3, offline over a whole array and online frame by frame.

A frame is static only if no feature exceeded its threshold within the last ``w`` frames:

    rho_m(i) = max_{g=1..w} |T_mg(i)| >= k_s * t0_m          (eq. 3)
    m(i)     = 1 if ||rho(i)||_inf >= 1 else 0               (eq. 2)

where T(i) holds frames i-w+1 .. i (eq. 1); near the start the window holds the frames
there are. A NaN feature counts as an exceedance, so a dropout never reads as a static
pose. Both classes compute exactly this; ``OfflineMotion`` is vectorised (no window loop),
``OnlineMotion`` costs O(p) per frame, independent of w.

Speed (``bench/segmentation.py``): a frame is static iff every |t_m| <= ``static_bound``,
one comparison that also catches NaN; offline runs it feature-major in cache-sized chunks
so the test over features is an elementwise AND, and ORs the window by doubling shifts;
online compares Python floats, as numpy's overhead dominates on a 10-element frame.
"""

from __future__ import annotations

import operator
from dataclasses import dataclass

import numpy as np

_CHUNK_VALUES = 1 << 15  # feature values per chunk in ``exceedances``: 256 KiB, stays in cache


def static_bound(limit: np.ndarray) -> np.ndarray:
    """The bound b with: |t| >= limit or t is NaN (an exceedance)  <=>  not |t| <= b.

    Exact in float64: no float lies between nextafter(limit, -inf) and limit. A NaN limit
    is never reached (|t| >= NaN is false), so its bound is inf, which only NaN fails.
    """
    limit = np.asarray(limit, dtype=float)
    return np.where(np.isnan(limit), np.inf, np.nextafter(limit, -np.inf))


def exceedances(features: np.ndarray, thresholds: np.ndarray, k_s: float) -> np.ndarray:
    """Per frame: does any feature reach k_s * t0 (or is NaN)? Shape (n,) bool.

    ``thresholds`` may also be (P, p) for P threshold vectors at once, giving (P, n).
    """
    t = np.asarray(features, dtype=float)
    bound = static_bound(k_s * np.asarray(thresholds, dtype=float))
    if bound.ndim == 2:
        return ~(np.abs(t)[None, :, :] <= bound[:, None, :]).all(axis=2)
    n, p = t.shape
    rows = max(1, _CHUNK_VALUES // max(p, 1))
    magnitude = np.empty((p, min(rows, n)))
    static = np.empty(n, dtype=bool)
    for s in range(0, n, rows):
        chunk = magnitude[:, : min(rows, n - s)]
        np.abs(t[s:s + rows].T, out=chunk)  # feature-major: the AND over features is elementwise
        np.logical_and.reduce(chunk <= bound[:, None], axis=0, out=static[s:s + rows])
    return ~static


def window_any(hits: np.ndarray, w: int) -> np.ndarray:
    """m(i) = any(hits[i-w+1 .. i]) along the last axis (w >= 1), by doubling shifted ORs."""
    out = np.array(hits, dtype=bool)
    span = 1  # out[i] covers hits[i-span+1 .. i]
    while 2 * span <= w:
        out[..., span:] |= out[..., :-span].copy()
        span *= 2
    if span < w:
        out[..., w - span:] |= out[..., : span - w].copy()
    return out


@dataclass(frozen=True)
class OfflineMotion:
    """m(i) over a whole (n, p) feature array."""

    thresholds: np.ndarray
    w: int = 20
    k_s: float = 3.0

    def transform(self, features: np.ndarray) -> np.ndarray:
        return window_any(exceedances(features, self.thresholds, self.k_s), self.w)


class OnlineMotion:
    """m(i) fed one frame at a time, as the live runtime feeds it; same result as offline."""

    def __init__(self, thresholds: np.ndarray, w: int = 20, k_s: float = 3.0):
        self.limit = k_s * np.asarray(thresholds, dtype=float)
        self.w = w
        self._bound = static_bound(self.limit).tolist()
        self.reset()

    def reset(self) -> None:
        self._since = self.w  # frames since the last exceedance; >= w means static

    @property
    def still_frames(self) -> int:
        """Frames since the last exceedance: the current stillness, in frames (static once >= w)."""
        return self._since

    def update(self, frame: np.ndarray) -> bool:
        values = np.asarray(frame, dtype=float).tolist()
        if len(values) != len(self._bound):
            raise ValueError(f"a frame of {len(values)} features for {len(self._bound)} thresholds")
        if all(map(operator.le, map(abs, values), self._bound)):
            self._since += 1
        else:
            self._since = 0
        return self._since < self.w
