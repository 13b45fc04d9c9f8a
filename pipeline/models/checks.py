"""Input checks every classifier shares: samples and labels, each failure one clear line."""

from __future__ import annotations

from typing import Any

import numpy as np

from pipeline.errors import UserError


def check_samples(x: Any, n_features: int | None = None) -> np.ndarray:
    """``x`` as a finite float64 (n, d) array with n, d > 0 (and d == ``n_features`` if given)."""
    x = np.asarray(x, dtype=float)
    if x.ndim != 2 or not x.shape[0] or not x.shape[1]:
        raise UserError(f"the samples must be a non-empty (n, features) array, got shape {x.shape}")
    if n_features is not None and x.shape[1] != n_features:
        raise UserError(f"the classifier was trained on {n_features} features, got {x.shape[1]}")
    if not np.isfinite(x).all():
        raise UserError(f"the samples hold NaN or inf (in {int((~np.isfinite(x)).any(axis=1).sum())} rows)")
    return x


def check_frames(n_values: int, channels: int) -> int:
    """The frames of a frame-major DG vector of ``n_values`` with ``channels`` values per frame."""
    if channels < 1 or n_values % channels:
        raise UserError(f"a DG vector of {n_values} values is not a whole number of {channels}-channel frames")
    return n_values // channels


def check_labels(y: Any, n: int) -> tuple[np.ndarray, np.ndarray]:
    """The sorted classes of ``n`` labels (at least 2) and each label's index into them."""
    labels = np.asarray(y)
    if labels.ndim != 1 or len(labels) != n:
        raise UserError(f"expected {n} labels for {n} samples, got shape {labels.shape}")
    classes, codes = np.unique(labels, return_inverse=True)
    if len(classes) < 2:
        raise UserError(f"training needs at least 2 classes, got {len(classes)}")
    return classes, codes
