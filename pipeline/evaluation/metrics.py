"""Scores of one classifier on one subject's test set, JSON-able for DVC and reports."""

from __future__ import annotations

import math
from collections.abc import Hashable, Sequence
from typing import Any

import numpy as np


def wilson(k: int, n: int, z: float = 1.96) -> tuple[float, float]:
    """Wilson score interval of the proportion k/n; (0, 1) when n = 0.

    The ends are exactly 0 when k = 0 and 1 when k = n (rounding would put them past the point).
    """
    if n == 0:
        return 0.0, 1.0
    p, z2 = k / n, z * z
    centre = (p + z2 / (2 * n)) / (1 + z2 / n)
    half = z / (1 + z2 / n) * math.sqrt(p * (1 - p) / n + z2 / (4 * n * n))
    return (0.0 if k == 0 else max(0.0, centre - half)), (1.0 if k == n else min(1.0, centre + half))


def _ratio(a: float, b: float) -> float:
    return float(a / b) if b else 0.0


def confusion(y_true: Sequence[Hashable], y_pred: Sequence[Hashable], labels: Sequence[Hashable]) -> np.ndarray:
    """Counts, rows = true, columns = predicted, in ``labels`` order; other labels are left out."""
    index = {label: i for i, label in enumerate(labels)}
    cm = np.zeros((len(labels), len(labels)), dtype=int)
    for t, p in zip(y_true, y_pred, strict=True):
        if t in index and p in index:
            cm[index[t], index[p]] += 1
    return cm


def cell(y_true: Sequence[Hashable], y_pred: Sequence[Hashable], labels: Sequence[Hashable],
         fit_seconds: float, predict_seconds: float) -> dict[str, Any]:
    """Accuracy with its 95 % Wilson interval, per-class scores, confusion matrix and timings.

    Accuracy counts every sample; the confusion matrix and per-class scores only those whose
    true and predicted labels are both in ``labels``. Zero divisions score 0.
    """
    n = len(y_true)
    correct = sum(t == p for t, p in zip(y_true, y_pred, strict=True))
    cm = confusion(y_true, y_pred, labels)
    per_class = {}
    for i, label in enumerate(labels):
        precision, recall = _ratio(cm[i, i], cm[:, i].sum()), _ratio(cm[i, i], cm[i].sum())
        per_class[str(label)] = {"precision": precision, "recall": recall,
                                 "f1": _ratio(2 * precision * recall, precision + recall), "support": int(cm[i].sum())}
    return {
        "accuracy": _ratio(correct, n),
        "n": n,
        "correct": int(correct),
        "wilson": list(wilson(int(correct), n)),
        "labels": [str(label) for label in labels],
        "per_class": per_class,
        "macro_f1": float(np.mean([c["f1"] for c in per_class.values()])) if per_class else 0.0,
        "confusion": cm.tolist(),
        "fit_s": float(fit_seconds),
        "per_sample_ms": _ratio(predict_seconds * 1000, n),
    }


def composed_accuracy(pairs_true: Sequence[tuple[Hashable, Hashable]],
                      pairs_pred: Sequence[tuple[Hashable, Hashable]]) -> dict[str, Any]:
    """Composed gestures as (DG, SG) pairs: right when both halves are; also each half's accuracy."""
    n = len(pairs_true)
    dg = [t[0] == p[0] for t, p in zip(pairs_true, pairs_pred, strict=True)]
    sg = [t[1] == p[1] for t, p in zip(pairs_true, pairs_pred, strict=True)]
    correct = sum(d and s for d, s in zip(dg, sg))
    return {"accuracy": _ratio(correct, n), "n": n, "correct": correct, "wilson": list(wilson(correct, n)),
            "dg_accuracy": _ratio(sum(dg), n), "sg_accuracy": _ratio(sum(sg), n)}


def mcnemar(a_right: Sequence[bool], b_right: Sequence[bool]) -> dict[str, Any]:
    """Exact McNemar test of two classifiers on the same samples.

    Counts the samples only ``a`` gets right and only ``b`` gets right; the two-sided p-value
    is that of the binomial test of those discordant counts against 1/2.
    """
    from scipy.stats import binomtest

    a, b = np.asarray(a_right, bool), np.asarray(b_right, bool)
    a_only, b_only = int((a & ~b).sum()), int((~a & b).sum())
    p = binomtest(a_only, a_only + b_only).pvalue if a_only + b_only else 1.0
    return {"a_only": a_only, "b_only": b_only, "p": float(p)}
