"""The gesture classifier: the MLNN of eq. 7 with tanh hidden layers and a softmax output,
trained on the cross-entropy E_ce = -t·log y (section 2.1) with SCG or Adam, stopped early
on a validation loss (section 4.4: SG 30-50-8, DG 504-20-4).

Training is full-batch: one iteration is one optimizer step on the whole training part.
As in the paper the validation samples are never optimised on; their loss is monitored
and training stops after ``patience`` iterations without a new minimum, keeping the
weights of that minimum. Here they are a stratified ``validation`` fraction held out of
the samples given to ``fit`` (never the test subjects).

The network runs in float64 with ``threads`` intra-op threads; ``fit`` uses deterministic
algorithms, a local generator for the split and a forked, seeded global RNG for the
initial weights, and restores all of these. The same seed and data give identical loss
curves and probabilities. Persistence is a dict of tensors and plain values
(:meth:`GestureMLP.state_dict`) that ``torch.load(..., weights_only=True)`` reads back.
"""

from __future__ import annotations

import time
from itertools import pairwise
from typing import Any, Self

import numpy as np
import torch
from torch import nn

from pipeline.errors import UserError
from pipeline.models.checks import check_labels, check_samples
from pipeline.models.scg import SCG
from pipeline.models.torchutil import TorchClassifier, torch_settings

_OPTIMIZERS = ("scg", "adam")


def _network(n_in: int, hidden: tuple[int, ...], n_out: int, seed: int) -> nn.Sequential:
    """Linear→tanh per hidden layer, then a Linear to the logits (eq. 7; softmax applied by the loss),
    initialised from ``seed`` without touching the global RNG."""
    sizes = (n_in, *hidden)
    layers: list[nn.Module] = []
    with torch.random.fork_rng(devices=[]):
        torch.manual_seed(seed)
        for a, b in pairwise(sizes):
            layers += [nn.Linear(a, b, dtype=torch.float64), nn.Tanh()]
        layers.append(nn.Linear(sizes[-1], n_out, dtype=torch.float64))
    return nn.Sequential(*layers)


class GestureMLP(TorchClassifier):
    """A multi-layer network classifying feature vectors (n, d) into string labels.

    ``hidden`` gives the tanh layer sizes; ``optimizer`` is ``"scg"`` (Møller, no learning
    rate) or ``"adam"`` (learning rate ``lr``). Training runs at most ``max_iter``
    iterations and stops after ``patience`` without a better validation loss, or when SCG
    has converged. After ``fit``: ``classes_`` (sorted), ``history_`` (``"train"`` and
    ``"validation"`` cross-entropy after 0, 1, ... iterations), ``n_iter_``, ``best_iter_``
    (the iteration whose weights are kept), ``fit_seconds_``.
    """

    def __init__(self, hidden: tuple[int, ...] = (50,), optimizer: str = "scg", max_iter: int = 1000,
                 patience: int = 6, validation: float = 0.15, seed: int = 0, lr: float = 1e-3, threads: int = 1):
        self.hidden = hidden
        self.optimizer = optimizer
        self.max_iter = max_iter
        self.patience = patience
        self.validation = validation
        self.seed = seed
        self.lr = lr
        self.threads = threads

    def _check_params(self) -> None:
        if self.optimizer not in _OPTIMIZERS:
            raise UserError(f"the optimizer must be one of {', '.join(_OPTIMIZERS)}, got {self.optimizer!r}")
        if not all(isinstance(h, int) and h > 0 for h in self.hidden):
            raise UserError(f"the hidden layer sizes must be positive integers, got {self.hidden!r}")
        if self.max_iter < 1 or self.patience < 1:
            raise UserError(f"max_iter and patience must be at least 1, got {self.max_iter} and {self.patience}")
        if not 0.0 < self.validation < 1.0:
            raise UserError(f"the validation fraction must be in (0, 1), got {self.validation}")

    def fit(self, X: Any, y: Any) -> Self:
        """Train on samples ``X`` (n, d) with labels ``y`` (n,), early-stopped on a held-out split."""
        start = time.perf_counter()
        self._check_params()
        x = check_samples(X)
        self.classes_, codes = check_labels(y, len(x))
        self.n_features_in_ = x.shape[1]
        train, val = self._split(codes, torch.Generator().manual_seed(self.seed))
        xt, yt = torch.from_numpy(x[train]), torch.from_numpy(codes[train])
        xv, yv = torch.from_numpy(x[val]), torch.from_numpy(codes[val])
        loss_fn = nn.CrossEntropyLoss()

        with torch_settings(self.threads, deterministic=True):
            net = _network(self.n_features_in_, tuple(self.hidden), len(self.classes_), self.seed)
            opt: torch.optim.Optimizer = (SCG(net.parameters()) if self.optimizer == "scg"
                                          else torch.optim.Adam(net.parameters(), lr=self.lr))
            self.history_: dict[str, list[float]] = {"train": [], "validation": []}

            def closure() -> torch.Tensor:
                opt.zero_grad()
                loss = loss_fn(net(xt), yt)
                loss.backward()
                return loss

            def record() -> float:
                with torch.no_grad():
                    self.history_["train"].append(float(loss_fn(net(xt), yt)))
                    self.history_["validation"].append(float(loss_fn(net(xv), yv)))
                return self.history_["validation"][-1]

            best, self.best_iter_ = record(), 0
            best_state = {k: v.clone() for k, v in net.state_dict().items()}
            for it in range(1, self.max_iter + 1):
                opt.step(closure)
                loss = record()
                if loss < best:
                    best, self.best_iter_ = loss, it
                    best_state = {k: v.clone() for k, v in net.state_dict().items()}
                if it - self.best_iter_ >= self.patience or (isinstance(opt, SCG) and opt.converged):
                    break
            net.load_state_dict(best_state)
        self.network_ = net.eval()
        self.n_iter_ = it
        self.fit_seconds_ = time.perf_counter() - start
        return self

    def load_state_dict(self, state: dict[str, Any]) -> Self:
        """Restore what :meth:`state_dict` gave (e.g. read with ``torch.load(..., weights_only=True)``)."""
        try:
            self.set_params(**state["params"])
            classes = np.asarray(state["classes"])
            net = _network(int(state["n_features_in"]), tuple(self.hidden), len(classes), self.seed)
            net.load_state_dict(state["network"])
            history = {"train": list(state["history"]["train"]), "validation": list(state["history"]["validation"])}
            n_iter, best_iter, seconds = int(state["n_iter"]), int(state["best_iter"]), float(state["fit_seconds"])
        except (KeyError, TypeError, ValueError, RuntimeError) as e:
            raise UserError(f"not a GestureMLP state: {e}") from None
        self.classes_, self.n_features_in_, self.network_ = classes, int(state["n_features_in"]), net.eval()
        self.history_, self.n_iter_, self.best_iter_, self.fit_seconds_ = history, n_iter, best_iter, seconds
        return self
