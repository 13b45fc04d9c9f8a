"""Training the classifier heads: scaling fitted on the training samples, then a model.

A head is one gesture kind (SG or DG) with one method. The raw feature vector goes in,
the [-1, 1] scaling of eq. 14-15 is part of the head (fitted on its training samples only),
and class probabilities come out; the one decision rule everywhere is their argmax.
"""

from __future__ import annotations

import time
from collections.abc import Mapping
from dataclasses import dataclass, field, fields
from typing import Any

import numpy as np

from pipeline.datasets import Dataset
from pipeline.errors import UserError
from pipeline.features.scaling import RangeScaler

METHODS = ("mlp", "svm")  # the paper's
#: Heads hri stores and exports (beyond the paper: cnn, rf a forest, rocket the MiniRocket baseline as a head).
STORABLE = METHODS + ("cnn", "rf", "rocket")
#: Methods that classify DG series only (make_model refuses them for SGs).
DG_ONLY = ("cnn", "rocket")
BASELINES = {"sg": ("rf",), "dg": ("rf", "dtw", "minirocket")}


@dataclass(frozen=True)
class TrainParams:
    """The knobs of section 4.4 (SG 30-50-8, DG 504-20-4, SCG, early stopping)."""

    sg_hidden: tuple[int, ...] = (50,)
    dg_hidden: tuple[int, ...] = (20,)
    optimizer: str = "scg"
    patience: int = 6
    validation: float = 0.15
    max_iter: int = 1000
    seed: int = 0

    @classmethod
    def from_record(cls, record: Mapping[str, Any], source: str) -> TrainParams:
        """The knobs as a training record or manifest stores them (``vars``, JSON: tuples as lists)."""
        names = {f.name for f in fields(cls)}
        if not isinstance(record, Mapping) or set(record) - names:
            raise UserError(f"{source}: training params hold {', '.join(sorted(set(record) - names)) or repr(record)}, "
                            f"not the knobs of this hri ({', '.join(sorted(names))})")
        return cls(**{k: tuple(v) if isinstance(v, list) else v for k, v in record.items()})


def takes(kind: str, method: str) -> bool:
    """Whether a ``kind`` dataset can have a ``method`` head: the DG-only methods classify series."""
    return kind == "dg" or method not in DG_ONLY


def make_model(kind: str, method: str, params: TrainParams, channels: int = 12) -> Any:
    """An unfitted model; ``channels`` is the values per DG frame (the series baselines read them back)."""
    if method == "mlp":
        from pipeline.models.mlp import GestureMLP

        return GestureMLP(hidden=params.sg_hidden if kind == "sg" else params.dg_hidden, optimizer=params.optimizer,
                          max_iter=params.max_iter, patience=params.patience, validation=params.validation, seed=params.seed)
    if method == "svm":
        from pipeline.models.svm import GestureSVM

        return GestureSVM(seed=params.seed)
    if not takes(kind, method):
        raise UserError(f"{method} heads classify DG series; use mlp or svm for SGs")
    if method == "cnn":
        from pipeline.models.cnn import GestureCNN

        return GestureCNN(channels=channels, seed=params.seed)
    if method == "rf":  # an SG vector as it is, a DG vector's window statistics
        from pipeline.models.forest import RandomForest

        return RandomForest(seed=params.seed, channels=channels if kind == "dg" else 0)
    from pipeline.models import baselines

    if method == "dtw":
        return baselines.DtwNearestNeighbour(eta_channels=channels)
    if method in ("minirocket", "rocket"):  # one model: the baseline, and the head stored as ONNX
        return baselines.MiniRocket(seed=params.seed, eta_channels=channels)
    raise UserError(f"unknown model {method!r}: use {', '.join(STORABLE)}")


@dataclass
class Head:
    kind: str
    method: str
    scaler: RangeScaler
    model: Any
    fit_seconds: float = 0.0
    info: dict[str, Any] = field(default_factory=dict)

    @property
    def classes(self) -> np.ndarray:
        return np.asarray(self.model.classes_)

    def predict_proba(self, x: np.ndarray) -> np.ndarray:
        return self.model.predict_proba(self.scaler.transform(x))

    def predict(self, x: np.ndarray) -> np.ndarray:
        return self.classes[self.predict_proba(x).argmax(axis=1)]


def fit_head(kind: str, method: str, x: np.ndarray, y: np.ndarray, params: TrainParams, eta: int = 42) -> Head:
    """A head fitted on raw vectors ``x``; a DG vector holds ``eta`` frames."""
    if len(x) == 0:
        raise UserError(f"no {kind.upper()} training samples (build the datasets with hri dataset build)")
    t = time.perf_counter()
    scaler = RangeScaler().fit(x)
    channels = x.shape[1] // eta if kind == "dg" else 0
    model = make_model(kind, method, params, channels).fit(scaler.transform(x), np.asarray(y))
    return Head(kind, method, scaler, model, time.perf_counter() - t)


def select(ds: Dataset, subjects: list[str] | None = None, parity: str | None = None) -> np.ndarray:
    """Rows of these subjects (all if None) and repetitions (``odd``, ``even`` or all)."""
    subj = np.asarray(ds.columns.get("subject", []))
    mask = np.ones(len(ds.x), bool) if subjects is None else np.isin(subj, subjects)
    return mask & of_parity(ds.columns.get("repetition", []), parity)


def of_parity(repetitions, parity: str | None) -> np.ndarray:
    """Which repetitions are ``odd``, ``even`` (the experts' training and test halves), or all (None)."""
    rep = np.asarray(repetitions, dtype=int)
    if parity is None:
        return np.ones(len(rep), bool)
    if parity not in ("odd", "even"):
        raise ValueError(f"parity must be odd, even or None, got {parity!r}")
    return rep % 2 == (1 if parity == "odd" else 0)


def labels(ds: Dataset) -> np.ndarray:
    return np.asarray(ds.columns.get("label", []), dtype=object)
