"""Window statistics of a DG vector: per channel, over its frames, the mean, the standard
deviation and order statistics (min, percentiles, max), the same of the first difference, and
the mean of each of a few consecutive parts of the frames.

They make a frame-major DG vector (``eta`` frames of ``channels`` values,
:func:`pipeline.features.resample.flatten`) a fixed set of features for the random forest
(:mod:`pipeline.models.forest`). The whole-window statistics do not say when in the gesture a
value occurs; the first difference and the part means say something of the order (on EAAI
development subjects 1-10, leave-subject-out: 73 % without them, 92 % with the difference, 96.6 %
with the six part means too).
Percentiles use numpy's ``nearest`` method (an order statistic, no interpolation), so the ONNX
form (TopK then Gather) computes exactly the same values.
"""

from __future__ import annotations

from typing import Any, Self

import numpy as np

from pipeline.errors import UserError
from pipeline.models.checks import check_frames, check_samples

#: Percentiles of each channel over the frames; 0 and 100 are the minimum and the maximum.
PERCENTILES = (0, 10, 25, 50, 75, 90, 100)
#: Consecutive parts of the frames (``numpy.array_split``'s) whose means are features.
SEGMENTS = 6


class WindowStats:
    """``transform``: (n, eta * channels) -> (n, n_features()): for each source (the frames, then
    with ``diff`` their first difference) the mean, the sd (ddof 0) and the percentiles, then the
    mean of each of ``segments`` consecutive parts of the frames, each a block of ``channels`` values."""

    def __init__(self, channels: int, percentiles: tuple[float, ...] = PERCENTILES, diff: bool = True,
                 segments: int = SEGMENTS):
        self.channels = channels
        self.percentiles = tuple(percentiles)
        self.diff = diff
        self.segments = segments

    def fit(self, X: Any, y: Any = None) -> Self:
        """Nothing to learn; checks that ``X`` is whole frames."""
        self.frames(check_samples(X).shape[1])
        return self

    def frames(self, n_values: int) -> int:
        """The frames of a vector of ``n_values``: at least 2 with ``diff`` (one difference) and one per segment."""
        frames = check_frames(n_values, self.channels)
        need = max(self.segments, 1 + self.diff)
        if frames < need:
            raise UserError(f"window statistics need at least {need} frames ({self.segments} parts"
                            f"{', a first difference' if self.diff else ''}), got {frames}")
        return frames

    def n_features(self) -> int:
        return ((1 + self.diff) * (2 + len(self.percentiles)) + self.segments) * self.channels

    def parts(self, frames: int) -> list[tuple[int, int]]:
        """(start, stop) of each segment of ``frames`` frames, as ``numpy.array_split`` cuts them."""
        cuts = [len(p) for p in np.array_split(np.arange(frames), self.segments)]
        stops = np.cumsum(cuts)
        return [(int(stop - cut), int(stop)) for cut, stop in zip(cuts, stops)]

    def order_indices(self, frames: int) -> list[int]:
        """Which sorted frame each percentile is (numpy's ``nearest``), of ``frames`` frames."""
        return [int(i) for i in np.percentile(np.arange(frames), self.percentiles, method="nearest")]

    def transform(self, X: Any) -> np.ndarray:
        x = check_samples(X)
        series = x.reshape(len(x), self.frames(x.shape[1]), self.channels)
        sources = [series, np.diff(series, axis=1)] if self.diff else [series]
        blocks = []
        for s in sources:
            order = np.percentile(s, self.percentiles, axis=1, method="nearest")  # (p, n, channels)
            blocks += [s.mean(axis=1), s.std(axis=1), *order]
        blocks += [series[:, start:stop].mean(axis=1) for start, stop in self.parts(series.shape[1])]
        return np.concatenate(blocks, axis=1)

    def fit_transform(self, X: Any, y: Any = None) -> np.ndarray:
        return self.fit(X).transform(X)
