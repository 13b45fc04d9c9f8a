"""Per-user feature normalisation without labels: each feature replaced by its rank among the same
user's samples (a transductive step: it needs the tested user's unlabelled samples, e.g. an adapt
recording, before any of them is classified). Not used by the runtime; bench/uc2017_zero.py
measures it on UC2017 apart from the purely zero-shot figures."""

from __future__ import annotations

import numpy as np


def rank_by_group(x: np.ndarray, groups: np.ndarray, columns: list[int] | None = None) -> np.ndarray:
    """A copy of ``x`` (n, d) whose ``columns`` (all if None) hold, within each group of ``groups``
    (n,), each sample's mid-rank in (0, 1): (rank + 0.5) / group size, ties sharing their mean rank.

    So a feature's value depends only on its order among the group's samples: any increasing
    recalibration of a sensor for one user (offset, gain, a monotone curve) leaves it unchanged."""
    from scipy.stats import rankdata

    x = np.asarray(x, dtype=float)
    groups = np.asarray(groups)
    if groups.shape != (len(x),):
        raise ValueError(f"one group per sample: {len(x)} samples, groups of shape {groups.shape}")
    cols = list(range(x.shape[1])) if columns is None else list(columns)
    out = x.copy()
    for g in np.unique(groups):
        rows = np.flatnonzero(groups == g)
        block = x[np.ix_(rows, cols)]
        out[np.ix_(rows, cols)] = (rankdata(block, axis=0) - 0.5) / len(rows)
    return out
