"""DG classification baselines for Table 2, in the API of the gesture classifiers
(``fit(X, y)``, ``predict_proba``, ``predict``, ``classes_``, ``fit_seconds_``):
:class:`DtwNearestNeighbour` and :class:`MiniRocket`, which read the frame-major DG vectors
(``pipeline.features.resample.flatten``) back as (n, channels, eta) series. MiniRocket is also the
``rocket`` DG head hri stores and exports, as ONNX (:mod:`pipeline.models.rocket`). The random forest,
a baseline for both kinds and a head hri stores, is :mod:`pipeline.models.forest`.

aeon and scikit-learn are imported where they are used, so importing this module stays cheap.
"""

from __future__ import annotations

import time
import warnings
from typing import Any, Self

import numpy as np

from pipeline.errors import UserError
from pipeline.models.checks import check_frames, check_labels, check_samples
from pipeline.models.svm import OPSET, ArgmaxClassifier, check_conversion

#: Ridge penalties searched by leave-one-out, as in MiniRocket's reference classifier.
RIDGE_ALPHAS = np.logspace(-3, 3, 10)
#: MiniRocket's kernels are 9 frames long.
MINIROCKET_MIN_FRAMES = 9


def as_series(x: np.ndarray, channels: int) -> np.ndarray:
    """Frame-major vectors (n, eta * channels) -> C-contiguous series (n, channels, eta)."""
    check_frames(x.shape[1], channels)
    return np.ascontiguousarray(x.reshape(len(x), -1, channels).transpose(0, 2, 1))


def _one_hot(index: np.ndarray, k: int) -> np.ndarray:
    proba = np.zeros((len(index), k))
    proba[np.arange(len(index)), index] = 1.0
    return proba


class _Fitted(ArgmaxClassifier):
    n_features_in_: int

    def _samples(self, X: Any) -> np.ndarray:
        if not hasattr(self, "fit_seconds_"):
            raise RuntimeError(f"{type(self).__name__} is not fitted: call fit first")
        return check_samples(X, self.n_features_in_)


class DtwNearestNeighbour(_Fitted):
    """1-NN under multivariate (dependent) DTW with a Sakoe-Chiba band of ``window`` x eta frames
    (aeon's numba ``dtw_pairwise_distance``). Ties go to the first training sample; the
    probabilities are one-hot. ``eta_channels`` is the number of values per frame."""

    def __init__(self, window: float = 0.1, eta_channels: int = 12):
        self.window = window
        self.eta_channels = eta_channels

    def fit(self, X: Any, y: Any) -> Self:
        """Keep the training series ``X`` (n, eta * channels) and labels ``y`` (n,)."""
        start = time.perf_counter()
        if not 0.0 <= self.window <= 1.0:
            raise UserError(f"the DTW window is a fraction of the gesture length in [0, 1], got {self.window}")
        x = check_samples(X)
        self.classes_, self.codes_ = check_labels(y, len(x))
        self.series_ = as_series(x, self.eta_channels)
        self.n_features_in_ = x.shape[1]
        self.fit_seconds_ = time.perf_counter() - start
        return self

    def predict_proba(self, X: Any) -> np.ndarray:
        """One-hot (n, k): the class of each sample's nearest training series."""
        from aeon.distances import dtw_pairwise_distance
        from numba.core.errors import NumbaTypeSafetyWarning

        series = as_series(self._samples(X), self.eta_channels)
        with warnings.catch_warnings():
            # numba compiling aeon's DTW (first call, cold cache) warns of a uint64 -> int64 cast of
            # array indices: nothing the user can act on, so not shown
            warnings.filterwarnings("ignore", category=NumbaTypeSafetyWarning)
            distances = dtw_pairwise_distance(series, self.series_, window=self.window)
        nearest = distances.argmin(axis=1)
        return _one_hot(self.codes_[nearest], len(self.classes_))


class MiniRocket(_Fitted):
    """aeon's multivariate MiniRocket transform (``n_kernels`` features, rounded down to a multiple of 84,
    seeded), then scikit-learn's ``StandardScaler(with_mean=False)`` and ``RidgeClassifierCV``, as aeon's
    ``MiniRocketClassifier``. Probabilities are the softmax of the ridge decision values: their argmax
    is the ridge's prediction, but they are not calibrated. ``eta_channels`` is the values per frame."""

    def __init__(self, seed: int = 0, n_kernels: int = 10_000, eta_channels: int = 12):
        self.seed = seed
        self.n_kernels = n_kernels
        self.eta_channels = eta_channels

    def fit(self, X: Any, y: Any) -> Self:
        """Fit the kernels' biases, the scaling and the ridge on ``X`` (n, eta * channels), ``y`` (n,)."""
        from aeon.transformations.collection.convolution_based import (
            MiniRocket as Transform,
        )
        from sklearn.linear_model import RidgeClassifierCV
        from sklearn.preprocessing import StandardScaler

        start = time.perf_counter()
        x = check_samples(X)
        self.classes_, codes = check_labels(y, len(x))
        series = as_series(x, self.eta_channels)
        if series.shape[2] < MINIROCKET_MIN_FRAMES:
            raise UserError(f"MiniRocket needs at least {MINIROCKET_MIN_FRAMES} frames, got {series.shape[2]}")
        self.transform_ = Transform(n_kernels=self.n_kernels, n_jobs=1, random_state=self.seed).fit(series)
        self.scaler_ = StandardScaler(with_mean=False)
        features = self.scaler_.fit_transform(self._features(series))
        self.ridge_ = RidgeClassifierCV(alphas=RIDGE_ALPHAS).fit(features, codes)
        self.n_features_in_ = x.shape[1]
        self.training_samples_ = x
        self.fit_seconds_ = time.perf_counter() - start
        return self

    def _features(self, series: np.ndarray) -> np.ndarray:
        """aeon's float32 PPV features, as float64: the scaling and the ridge work in float64, as the ONNX form does."""
        return self.transform_.transform(series).astype(np.float64)

    def predict_proba(self, X: Any) -> np.ndarray:
        """Softmax of the ridge decision values (n, k), float64, columns in ``classes_`` order."""
        series = as_series(self._samples(X), self.eta_channels)
        scores = self.ridge_.decision_function(self.scaler_.transform(self._features(series)))
        scores = np.asarray(scores, dtype=float)
        if scores.ndim == 1:  # two classes: one signed score for the second
            scores = np.column_stack([-scores, scores]) / 2
        scores = np.exp(scores - scores.max(axis=1, keepdims=True))
        return scores / scores.sum(axis=1, keepdims=True)


    def to_onnx(self, tolerance: float = 1e-5) -> bytes:
        """The fitted head as ONNX (:mod:`pipeline.models.rocket`): float64 input ``features`` (n, eta * channels),
        float32 output ``probabilities`` (n, k), run by :class:`pipeline.models.svm.OnnxClassifier`.

        Checked before it is returned: on the training samples, ONNX Runtime's probabilities must
        match these within ``tolerance`` with the same argmax (UserError otherwise)."""
        from pipeline.models.rocket import classifier_graph

        ridge = self._fitted("ridge_")
        data = classifier_graph(self.transform_, self.scaler_.scale_, ridge.coef_, ridge.intercept_,
                                self.n_features_in_ // self.eta_channels, self.eta_channels, OPSET)
        self.onnx_max_diff_ = check_conversion(self, data, self.training_samples_, tolerance, "MiniRocket", "training samples")
        return data
