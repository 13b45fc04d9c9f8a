"""Adapting a trained head to a new person from a few of their samples (the shots).

An adaptation is a small class in the scikit-learn manner: the constructor stores its
parameters, ``fit(base, x_train, y_train, shots_x, shots_y)`` adapts the base head (trained on
``x_train``, the other subjects) to the shots, and ``predict_proba``/``predict`` classify raw
vectors. The result, ``head_``, is an ordinary :class:`~pipeline.training.Head` of the base's
method, stored and exported like any other. With no shots ``head_`` is the base head: k = 0 is
leave-subject-out as it is.

:class:`WeightedRefit` is the one kept. Measured by k-shot leave-subject-out
(pipeline.evaluation.shots) on the development subjects, it was at least level with, and mostly
ahead of, nearest class means on the network's last hidden layer, a last-layer fine-tune from
the base weights, and an input offset estimated from the shots, for every head (MLP, SVM, CNN)
and dataset (simulated, EAAI, UC2017); it is also the one that works for any method.
"""

from __future__ import annotations

from typing import Self

import numpy as np

from pipeline.training import Head, TrainParams, fit_head


class WeightedRefit:
    """The base's method trained again (same knobs, scaling refitted) on the training samples
    and ``weight`` copies of each shot: a few samples of the new person count as many of the
    others'. ``eta`` is the frames of a DG vector (as :func:`~pipeline.training.fit_head`)."""

    def __init__(self, weight: int = 30, params: TrainParams = TrainParams(), eta: int = 42):
        self.weight = weight
        self.params = params
        self.eta = eta

    def fit(self, base: Head, x_train: np.ndarray, y_train: np.ndarray, shots_x: np.ndarray, shots_y: np.ndarray) -> Self:
        self.head_ = self.refit(base.kind, base.method, x_train, y_train, shots_x, shots_y) if len(shots_x) else base
        return self

    def refit(self, kind: str, method: str, x_train: np.ndarray, y_train: np.ndarray, shots_x: np.ndarray,
              shots_y: np.ndarray) -> Head:
        """The adapted head itself, for a base known only by its kind and method (a bundle's: its
        weights are not needed, only how it was trained)."""
        x = np.concatenate([x_train, np.repeat(shots_x, self.weight, axis=0)])
        y = np.concatenate([np.asarray(y_train, dtype=object), np.repeat(np.asarray(shots_y, dtype=object), self.weight)])
        return fit_head(kind, method, x, y, self.params, self.eta)

    def predict_proba(self, x: np.ndarray) -> np.ndarray:
        return self.head_.predict_proba(x)

    def predict(self, x: np.ndarray) -> np.ndarray:
        return self.head_.predict(x)
