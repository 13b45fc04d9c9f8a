"""Torch run settings and the inference side shared by every network classifier in the pipeline."""

from __future__ import annotations

from collections.abc import Iterator
from contextlib import contextmanager
from typing import Any

import numpy as np
import torch
from sklearn.base import BaseEstimator, ClassifierMixin

from pipeline.errors import UserError
from pipeline.models.checks import check_samples


@contextmanager
def torch_settings(threads: int, deterministic: bool = False) -> Iterator[None]:
    """Run with ``threads`` intra-op threads (and, if asked, deterministic algorithms); restore both."""
    threads_before = torch.get_num_threads()
    mode_before = torch.are_deterministic_algorithms_enabled(), torch.is_deterministic_algorithms_warn_only_enabled()
    torch.set_num_threads(threads)
    if deterministic:
        torch.use_deterministic_algorithms(True)
    try:
        yield
    finally:
        torch.set_num_threads(threads_before)
        torch.use_deterministic_algorithms(mode_before[0], warn_only=mode_before[1])


class TorchClassifier(ClassifierMixin, BaseEstimator):
    """What a fitted network classifier does the same way: ``network_`` (float64, scaled
    features -> logits) gives softmax probabilities, and its state is a dict of tensors and
    plain values. Subclasses fit and restore (``load_state_dict``)."""

    threads: int  # set by the subclass constructor, like validation
    validation: float

    def _split(self, codes: np.ndarray, generator: torch.Generator) -> tuple[np.ndarray, np.ndarray]:
        """Training and validation indices for early stopping: ``validation`` of each class (at
        least one, never all), drawn with ``generator``."""
        train, val = [], []
        for c, label in enumerate(self.classes_):
            members = np.flatnonzero(codes == c)
            if len(members) < 2:
                raise UserError(f"class {label!r} has {len(members)} sample: early stopping needs at least 2 per class")
            members = members[torch.randperm(len(members), generator=generator).numpy()]
            n_val = min(max(1, round(self.validation * len(members))), len(members) - 1)
            val.append(members[:n_val])
            train.append(members[n_val:])
        return np.sort(np.concatenate(train)), np.sort(np.concatenate(val))

    def _fitted(self) -> torch.nn.Module:
        if not hasattr(self, "network_"):
            raise RuntimeError(f"{type(self).__name__} is not fitted: call fit or load_state_dict first")
        return self.network_

    def predict_proba(self, X: Any) -> np.ndarray:
        """Softmax outputs (n, k), float64, each row summing to 1, columns in ``classes_`` order."""
        net = self._fitted()
        x = torch.from_numpy(check_samples(X, self.n_features_in_))
        with torch_settings(self.threads), torch.inference_mode():
            return torch.softmax(net(x), dim=1).numpy()

    def predict(self, X: Any) -> np.ndarray:
        """The class of highest probability for each sample (n,)."""
        proba = self.predict_proba(X)
        return self.classes_[proba.argmax(axis=1)]

    def state_dict(self) -> dict[str, Any]:
        """Parameters, classes, weights and training record: tensors and plain values only."""
        net = self._fitted()
        return {"params": self.get_params(), "classes": self.classes_.tolist(),
                "n_features_in": self.n_features_in_, "network": net.state_dict(),
                "history": self.history_, "n_iter": self.n_iter_, "best_iter": self.best_iter_,
                "fit_seconds": self.fit_seconds_}
