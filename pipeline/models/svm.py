"""The SVM of Table 2 (MATLAB's "medium Gaussian" SVM, section 4.4), its ONNX form and an
onnxruntime classifier that runs a stored one without pickle.

Also the input rules and the argmax decision shared with :mod:`pipeline.models.baselines`.
Only numpy is imported here: scikit-learn and skl2onnx are imported by :class:`GestureSVM`,
onnxruntime by :class:`OnnxClassifier`, so the runtime (no scikit-learn) can load a stored SVM.
"""

from __future__ import annotations

import time
import warnings
from collections.abc import Sequence
from typing import Any, Self

import numpy as np

from pipeline.errors import UserError
from pipeline.models.checks import check_labels, check_samples

#: The input types :class:`OnnxClassifier` runs: float32 (the SVM), float64 (the random forest, MiniRocket).
INPUT_TYPES = {"tensor(float)": np.float32, "tensor(double)": np.float64}
#: ONNX opset of the SVM graph: the newest skl2onnx 1.20 is tested with; onnxruntime 1.32 runs it.
OPSET = 21


class ArgmaxClassifier:
    """``predict``: the class of highest ``predict_proba`` (the one decision rule), ``classes_`` order."""

    classes_: np.ndarray

    def predict_proba(self, X: Any) -> np.ndarray:
        raise NotImplementedError

    def predict(self, X: Any) -> np.ndarray:
        """The class of highest probability for each sample (n,)."""
        proba = self.predict_proba(X)
        return self.classes_[proba.argmax(axis=1)]

    def _fitted(self, name: str) -> Any:
        """The fitted estimator in attribute ``name``; RuntimeError before ``fit``."""
        if not hasattr(self, name):
            raise RuntimeError(f"{type(self).__name__} is not fitted: call fit first")
        return getattr(self, name)


def check_conversion(model: ArgmaxClassifier, data: bytes, x: np.ndarray, tolerance: float, what: str, on: str) -> float:
    """The largest difference between ``model``'s probabilities and its ONNX form ``data``'s (run by
    :class:`OnnxClassifier`) on samples ``x``; UserError beyond ``tolerance`` or if an argmax differs."""
    want, got = model.predict_proba(x), OnnxClassifier(data, model.classes_).predict_proba(x)
    diff = float(np.abs(got - want).max())
    if diff > tolerance or (got.argmax(axis=1) != want.argmax(axis=1)).any():
        raise UserError(f"the {what}'s ONNX form differs from scikit-learn by {diff:.2e} (limit {tolerance:g}) on its {on}")
    return diff


class GestureSVM(ArgmaxClassifier):
    """scikit-learn's ``SVC(kernel="rbf", gamma=1/P, probability=True)``, P = number of features.

    MATLAB's medium Gaussian preset has kernel scale sqrt(P): exp(-|x - z|² / sqrt(P)²),
    i.e. gamma = 1/P; box constraint 1 (``C=1``), one-vs-one like ``SVC``. MATLAB also
    standardises by default; here the head's [-1, 1] scaling (eq. 14-15) is the only one.
    Probabilities are libsvm's Platt scaling (an internal 5-fold CV seeded by ``seed``).
    After ``fit``: ``classes_`` (sorted), ``n_features_in_``, ``fit_seconds_``.
    """

    def __init__(self, seed: int = 0):
        self.seed = seed

    def fit(self, X: Any, y: Any) -> Self:
        """Train on samples ``X`` (n, d) with labels ``y`` (n,)."""
        from sklearn.svm import SVC

        start = time.perf_counter()
        x = check_samples(X)
        self.classes_, codes = check_labels(y, len(x))
        self.n_features_in_ = x.shape[1]
        svc = SVC(kernel="rbf", gamma=1.0 / x.shape[1], probability=True, random_state=self.seed)
        with warnings.catch_warnings():
            # scikit-learn 1.9 deprecates probability=True for CalibratedClassifierCV; Platt scaling is what we want.
            warnings.filterwarnings("ignore", "The `probability` parameter was deprecated", FutureWarning)
            self.svc_ = svc.fit(x, codes)
        self.fit_seconds_ = time.perf_counter() - start
        return self

    def predict_proba(self, X: Any) -> np.ndarray:
        """Platt probabilities (n, k), float64, each row summing to 1, columns in ``classes_`` order."""
        svc = self._fitted("svc_")
        return svc.predict_proba(check_samples(X, self.n_features_in_))

    def to_onnx(self, tolerance: float = 1e-5) -> bytes:
        """The fitted SVC as ONNX: float32 input ``features`` (n, d); outputs ``label`` (int64 index into
        ``classes_``, libsvm's vote) and ``probabilities`` (n, k) float32, run by :class:`OnnxClassifier`.

        Checked before it is returned: on the support vectors, ONNX Runtime's probabilities must
        match scikit-learn's within ``tolerance`` with the same argmax (UserError otherwise)."""
        from skl2onnx import to_onnx
        from skl2onnx.common.data_types import FloatTensorType

        svc = self._fitted("svc_")
        with warnings.catch_warnings():
            # skl2onnx reads probA_/probB_, deprecated with probability=True in scikit-learn 1.9.
            warnings.filterwarnings("ignore", "Attribute `prob[AB]_` was deprecated", FutureWarning)
            model = to_onnx(svc, initial_types=[("features", FloatTensorType([None, self.n_features_in_]))],
                            options={id(svc): {"zipmap": False}}, target_opset=OPSET)
        data = model.SerializeToString()
        self.onnx_max_diff_ = check_conversion(self, data, svc.support_vectors_, tolerance, "SVM", "support vectors")
        return data


class OnnxClassifier(ArgmaxClassifier):
    """An ONNX classifier run by onnxruntime on the CPU: float32 or float64 input ``features`` (n, d), output
    ``probabilities`` (n, k) with columns in ``classes`` order (what :meth:`GestureSVM.to_onnx` and
    :meth:`pipeline.models.forest.RandomForest.to_onnx`, :meth:`pipeline.models.baselines.MiniRocket.to_onnx` give). Samples are cast to the input's type; the probabilities come back as float64 rows renormalised to sum to 1."""

    def __init__(self, model_bytes: bytes, classes: Sequence[Any] | np.ndarray):
        import onnxruntime as ort

        self.classes_ = np.asarray(classes)
        self.model_bytes = model_bytes
        try:
            self.session = ort.InferenceSession(model_bytes, providers=["CPUExecutionProvider"])
        except Exception as exc:  # noqa: BLE001 - onnxruntime's errors derive from Exception only
            raise UserError(f"not a readable ONNX model: {str(exc).splitlines()[0]}") from None
        inputs = {i.name: i for i in self.session.get_inputs()}
        outputs = {o.name: o for o in self.session.get_outputs()}
        if set(inputs) != {"features"} or inputs["features"].type not in INPUT_TYPES or "probabilities" not in outputs:
            raise UserError("the ONNX model must map float or double 'features' to 'probabilities', "
                            f"it maps {[(i.name, i.type) for i in inputs.values()]} to {list(outputs)}")
        self.dtype = INPUT_TYPES[inputs["features"].type]
        d = inputs["features"].shape[1]
        self.n_features_in_: int | None = d if isinstance(d, int) else None
        k = outputs["probabilities"].shape[1]
        if isinstance(k, int) and k != len(self.classes_):
            raise UserError(f"the ONNX model gives {k} probabilities for {len(self.classes_)} classes")

    def predict_proba(self, X: Any) -> np.ndarray:
        """Probabilities (n, k), float64, each row summing to 1, columns in ``classes_`` order."""
        x = check_samples(X, self.n_features_in_)
        (proba,) = self.session.run(["probabilities"], {"features": x.astype(self.dtype)})
        proba = np.asarray(proba, dtype=float)
        return proba / proba.sum(axis=1, keepdims=True)
