"""Window statistics of a DG vector: per channel, over its frames, the mean, the standard
deviation and order statistics (min, percentiles, max), and the same of the first difference.

They make a frame-major DG vector (``eta`` frames of ``channels`` values,
:func:`pipeline.features.resample.flatten`) a fixed set of features that do not depend on when
in the gesture a value occurs: the random forest's input (:mod:`pipeline.models.forest`).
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


class WindowStats:
    """``transform``: (n, eta * channels) -> (n, len(sources) * (2 + len(percentiles)) * channels),
    for each source (the frames, then with ``diff`` their first difference) the mean, the sd
    (ddof 0) and the percentiles, each a block of ``channels`` values."""

    def __init__(self, channels: int, percentiles: tuple[float, ...] = PERCENTILES, diff: bool = True):
        self.channels = channels
        self.percentiles = tuple(percentiles)
        self.diff = diff

    def fit(self, X: Any, y: Any = None) -> Self:
        """Nothing to learn; checks that ``X`` is whole frames."""
        self.frames(check_samples(X).shape[1])
        return self

    def frames(self, n_values: int) -> int:
        """The frames of a vector of ``n_values``; with ``diff`` at least 2 (one difference)."""
        frames = check_frames(n_values, self.channels)
        if self.diff and frames < 2:
            raise UserError(f"window statistics of first differences need at least 2 frames, got {frames}")
        return frames

    def n_features(self) -> int:
        return (1 + self.diff) * (2 + len(self.percentiles)) * self.channels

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
        return np.concatenate(blocks, axis=1)

    def fit_transform(self, X: Any, y: Any = None) -> np.ndarray:
        return self.fit(X).transform(X)
