"""Adapting a trained head to a new person from a few of their samples (the shots).

Each adaptation is a small class in the scikit-learn manner: the constructor stores its
parameters, ``fit(base, x_train, y_train, shots_x, shots_y)`` adapts the base head (trained on
``x_train``, the other subjects) to the shots, and ``predict_proba``/``predict`` classify raw
vectors. The result, ``head_``, is an ordinary :class:`~pipeline.training.Head` of the base's
method, so an adapted head is stored and exported like any other. With no shots ``head_`` is
the base head: k = 0 is leave-subject-out as it is.

- :class:`WeightedRefit` (any method): the head trained again on the training samples plus the
  shots, each shot counted ``weight`` times.
- :class:`Prototypes` (MLP, CNN): nearest class means on the network's embedding (the input of
  its last Linear), each class mean moved toward the mean of its shots; distances become logits
  of a Linear readout that replaces the base's.
- :class:`LastLayer` (MLP, CNN): the last Linear fine-tuned from the base weights on the
  embeddings of the training samples and the ``weight``-counted shots, with an L2 pull toward
  the base weights.
"""

from __future__ import annotations

import copy
from collections.abc import Callable
from typing import Self

import numpy as np
import torch
from torch import nn

from pipeline.errors import UserError
from pipeline.models.torchutil import torch_settings
from pipeline.training import Head, TrainParams, fit_head

Readout = tuple[Callable[[np.ndarray], np.ndarray], np.ndarray, np.ndarray]  # embed(raw x), W (k, d), b (k,)


def _linears(head: Head) -> tuple[list[nn.Module], list[nn.Linear]]:
    """The network's embedding parts and their last Linears: one of each for an MLP, one per CNN member."""
    from pipeline.models.cnn import Ensemble

    net = getattr(head.model, "network_", None)
    if isinstance(net, nn.Sequential):
        return [net[:-1]], [net[-1]]
    if isinstance(net, Ensemble):
        return list(net.members), [m.out for m in net.members]
    raise UserError(f"this adaptation needs a network head (mlp, cnn), not {head.method}")


def readout(head: Head) -> Readout:
    """The head as an embedding of raw vectors and a Linear readout on it: logits = e @ W.T + b.
    A CNN ensemble's embedding is its members' side by side, W theirs over the member count."""
    parts, outs = _linears(head)

    def embed(x: np.ndarray) -> np.ndarray:
        z = torch.from_numpy(head.scaler.transform(x))
        with torch_settings(1), torch.inference_mode():
            return torch.cat([p.features(z) if hasattr(p, "features") else p(z) for p in parts], dim=1).numpy()

    w = np.concatenate([o.weight.detach().numpy() for o in outs], axis=1) / len(outs)
    b = np.mean([o.bias.detach().numpy() for o in outs], axis=0)
    return embed, w, b


def with_readout(head: Head, w: np.ndarray, b: np.ndarray) -> Head:
    """A copy of ``head`` whose last Linear(s) give logits e @ W.T + b (what :func:`readout` reads)."""
    new = copy.deepcopy(head)
    _, outs = _linears(new)
    width = w.shape[1] // len(outs)
    with torch.no_grad():
        for i, out in enumerate(outs):
            out.weight.copy_(torch.from_numpy(len(outs) * w[:, i * width:(i + 1) * width]))
            out.bias.copy_(torch.from_numpy(b))
    return new


def _codes(head: Head, y: np.ndarray) -> np.ndarray:
    classes = head.classes
    unknown = set(np.asarray(y)) - set(classes)
    if unknown:
        raise UserError(f"the shots hold classes the head does not know: {', '.join(map(str, sorted(unknown)))}")
    return np.searchsorted(classes, np.asarray(y))


class _Adapted:
    """``fit`` (the base head as it is when there are no shots, else :meth:`_adapt`'s) and
    ``predict_proba``/``predict`` of the adapted head ``head_``."""

    head_: Head

    def fit(self, base: Head, x_train: np.ndarray, y_train: np.ndarray, shots_x: np.ndarray, shots_y: np.ndarray) -> Self:
        self.head_ = self._adapt(base, x_train, y_train, shots_x, shots_y) if len(shots_x) else base
        return self

    def _adapt(self, base: Head, x_train: np.ndarray, y_train: np.ndarray, shots_x: np.ndarray, shots_y: np.ndarray) -> Head:
        raise NotImplementedError

    def predict_proba(self, x: np.ndarray) -> np.ndarray:
        return self.head_.predict_proba(x)

    def predict(self, x: np.ndarray) -> np.ndarray:
        return self.head_.predict(x)


class WeightedRefit(_Adapted):
    """The base's method trained again (same knobs, scaling refitted) on the training samples
    and ``weight`` copies of each shot."""

    def __init__(self, weight: int = 10, params: TrainParams = TrainParams(), eta: int = 42):
        self.weight = weight
        self.params = params
        self.eta = eta

    def _adapt(self, base: Head, x_train: np.ndarray, y_train: np.ndarray, shots_x: np.ndarray, shots_y: np.ndarray) -> Head:
        x = np.concatenate([x_train, np.repeat(shots_x, self.weight, axis=0)])
        y = np.concatenate([np.asarray(y_train, dtype=object), np.repeat(np.asarray(shots_y, dtype=object), self.weight)])
        return fit_head(base.kind, base.method, x, y, self.params, self.eta)


class Prototypes(_Adapted):
    """Nearest class means on the embedding. A class's prototype is its training mean moved toward
    the mean of its k shots by k / (k + ``prior``); logits are minus the squared distance over the
    training samples' mean squared distance to their class mean (the scale only sets the
    probabilities' sharpness)."""

    def __init__(self, prior: float = 1.0):
        self.prior = prior

    def _adapt(self, base: Head, x_train: np.ndarray, y_train: np.ndarray, shots_x: np.ndarray, shots_y: np.ndarray) -> Head:
        embed, _, _ = readout(base)
        e, codes = embed(x_train), _codes(base, y_train)
        es, shot_codes = embed(shots_x), _codes(base, shots_y)
        protos = np.stack([e[codes == c].mean(axis=0) for c in range(len(base.classes))])
        tau = float(((e - protos[codes]) ** 2).sum(axis=1).mean()) or 1.0
        for c in np.unique(shot_codes):
            k = int((shot_codes == c).sum())
            alpha = k / (k + self.prior)
            protos[c] = (1 - alpha) * protos[c] + alpha * es[shot_codes == c].mean(axis=0)
        # -|e - p|² / tau = (2 p.e - |p|²) / tau - |e|² / tau, and the last term is the same for every class
        return with_readout(base, 2 * protos / tau, -(protos ** 2).sum(axis=1) / tau)


class LastLayer(_Adapted):
    """The last Linear trained further (L-BFGS, ``steps`` iterations, from the base weights) on the
    weighted mean cross-entropy of the training samples (weight 1) and the shots (``weight``), plus
    ``l2`` times the squared distance to the base weights."""

    def __init__(self, weight: float = 10.0, l2: float = 1e-3, steps: int = 50):
        self.weight = weight
        self.l2 = l2
        self.steps = steps

    def _adapt(self, base: Head, x_train: np.ndarray, y_train: np.ndarray, shots_x: np.ndarray, shots_y: np.ndarray) -> Head:
        embed, w0, b0 = readout(base)
        e = torch.from_numpy(np.concatenate([embed(x_train), embed(shots_x)]))
        y = torch.from_numpy(np.concatenate([_codes(base, y_train), _codes(base, shots_y)]))
        sw = torch.cat([torch.ones(len(x_train), dtype=torch.float64), torch.full((len(shots_x),), float(self.weight),
                                                                                     dtype=torch.float64)])
        w0t, b0t = torch.from_numpy(w0), torch.from_numpy(b0)
        w, b = w0t.clone().requires_grad_(True), b0t.clone().requires_grad_(True)
        with torch_settings(1, deterministic=True):
            opt = torch.optim.LBFGS([w, b], max_iter=self.steps, line_search_fn="strong_wolfe")

            def closure() -> torch.Tensor:
                opt.zero_grad()
                ce = nn.functional.cross_entropy(e @ w.T + b, y, reduction="none")
                loss = (sw * ce).sum() / sw.sum() + self.l2 * (((w - w0t) ** 2).sum() + ((b - b0t) ** 2).sum())
                loss.backward()
                return loss

            opt.step(closure)
        return with_readout(base, w.detach().numpy(), b.detach().numpy())


class Offset(_Adapted):
    """The base head on inputs moved by the new person's offset: per feature, the mean over the
    shots of shot minus its class's training mean, shrunk by n / (n + ``prior``) (n shots in all).
    Folded into the scaling (x - d scaled by min, max is x scaled by min + d, max + d), so the
    network is the base's; a sensor's bias or a glove's calibration is such an offset."""

    def __init__(self, prior: float = 0.0):
        self.prior = prior

    def _adapt(self, base: Head, x_train: np.ndarray, y_train: np.ndarray, shots_x: np.ndarray, shots_y: np.ndarray) -> Head:
        codes, shot_codes = _codes(base, y_train), _codes(base, shots_y)
        means = np.stack([x_train[codes == c].mean(axis=0) for c in range(len(base.classes))])
        delta = (shots_x - means[shot_codes]).mean(axis=0) * len(shots_x) / (len(shots_x) + self.prior)
        head = copy.deepcopy(base)
        head.scaler.min_, head.scaler.max_ = base.scaler.min_ + delta, base.scaler.max_ + delta
        return head
