"""A small 1-D convolutional network over time for DG vectors, in the API of the gesture
classifiers (``fit(X, y)``, ``predict_proba``, ``predict``, ``classes_``, ``fit_seconds_``).

A DG vector is frame-major (``pipeline.features.resample.flatten``): eta frames of
``channels`` values. The network (:attr:`GestureCNN.network_`) takes those flat, already
range-scaled vectors (n, eta * channels) in float64 and returns logits (n, k); the reshape to
a series happens inside ``forward``, and :mod:`pipeline.bundle.networks` writes the same
steps as ONNX nodes, as it writes the MLP.
Each member of the network is

    series (channels, eta), with ``center``:
        "append": stacked with itself minus its per-channel time mean (2 * channels inputs),
        "none":   as is,
    -> ``layers`` x (Conv1d(``filters``, ``kernel``, same padding) -> BatchNorm -> ReLU),
       with MaxPool1d(``pool``) between the layers,
    -> global average and max pooling over time (2 * filters) -> dropout -> Linear (k),

and with ``ensemble`` > 1 the logits of that many members (seeds ``seed``, ``seed`` + 1, ...)
are averaged. Subtracting the time mean removes the static part of each channel (gravity
and sensor orientation in the accelerometers, gyroscope offsets) so the filters also see
the motion alone, which varies less between subjects; "append" keeps both views (on EAAI,
replacing the series by its centred version lost 1.5-2 points of leave-subject-out accuracy).

Training (per member) is minibatch Adam on the cross-entropy, early stopped on a stratified
``validation`` fraction held out of the samples given to ``fit`` (never optimised on): after
``patience`` epochs without a new minimum validation loss, the weights of the minimum are kept.
Each member holds out its own seeded split, so together they see every training sample.
Training batches are augmented in the scaled space the network sees (the range scaling is
per-feature affine, so these are the raw-space operations up to that map): a random affine
time warp (stretch ``warp`` and shift ``shift`` frames, linear interpolation, clamped at the
ends), a per-channel gain ``gain`` on the deviations from the sample's channel mean, a
per-channel offset ``offset`` and white noise ``noise``. Validation samples are never augmented.

Training runs in float32 with Conv1d and BatchNorm (faster). The fitted network is float64
like the MLP's and has no Conv node (ONNX Runtime has no float64 Conv): each member is folded
into a :class:`Folded` of matmuls over stacked time windows, BatchNorm merged into the
weights, so the exported graph agrees with :meth:`GestureCNN.predict_proba` to ~1e-12.
``fit`` uses deterministic algorithms, ``threads`` intra-op threads, a local generator for
the splits, shuffling and augmentation, and a forked, seeded global RNG for the initial
weights and dropout, and restores all of these: the same seed and data give identical
probabilities. Persistence is a dict of tensors and plain values
(:meth:`GestureCNN.state_dict`) that ``torch.load(..., weights_only=True)`` reads back.
"""

from __future__ import annotations

import time
from typing import Any, Self

import numpy as np
import torch
from torch import nn

from pipeline.errors import UserError
from pipeline.models.checks import check_frames, check_labels, check_samples
from pipeline.models.torchutil import TorchClassifier, torch_settings

_CENTERS = ("none", "append")


class _Member(nn.Module):
    """One convolutional network: flat frame-major vectors (n, eta * channels) -> logits (n, k)."""

    def __init__(self, channels: int, eta: int, n_out: int, filters: int, kernel: int, layers: int,
                 center: str, pool: int, dropout: float) -> None:
        super().__init__()
        self.channels, self.eta, self.center = channels, eta, center
        blocks: list[nn.Module] = []
        width = 2 * channels if center == "append" else channels
        for i in range(layers):
            blocks += [nn.Conv1d(width, filters, kernel, padding=kernel // 2), nn.BatchNorm1d(filters), nn.ReLU()]
            if pool > 1 and i < layers - 1:
                blocks.append(nn.MaxPool1d(pool))
            width = filters
        self.features = nn.Sequential(*blocks)
        self.dropout = nn.Dropout(dropout)
        self.out = nn.Linear(2 * filters, n_out)

    def series(self, x: torch.Tensor) -> torch.Tensor:
        """(n, eta * channels) frame-major -> (n, channels, eta)."""
        return x.reshape(-1, self.eta, self.channels).transpose(1, 2)

    def forward_series(self, s: torch.Tensor) -> torch.Tensor:
        if self.center == "append":
            s = torch.cat([s, s - s.mean(dim=2, keepdim=True)], dim=1)
        h = self.features(s)
        return self.out(self.dropout(torch.cat([h.mean(dim=2), h.amax(dim=2)], dim=1)))

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.forward_series(self.series(x))


class Folded(nn.Module):
    """A trained :class:`_Member` for inference, in float64 and with no Conv or BatchNorm node:
    each convolution (its BatchNorm folded in) is a matmul over the stacked, zero-padded time
    windows of the time-major (n, eta, width) series. ONNX Runtime has no float64 Conv; MatMul,
    Pad, Slice, Concat, Relu and the reductions it has, so the exported graph stays float64.

    With ``center == "append"`` the first convolution of [x, x - mean] is, by linearity, one
    convolution of x with the summed weights minus the zero-padded convolution of the constant
    mean, ``mean @ edge`` (``edge``: channels x (eta * filters)): the same values at half the cost."""

    def __init__(self, channels: int, eta: int, n_out: int, filters: int, kernel: int, layers: int,
                 center: str, pool: int) -> None:
        super().__init__()
        self.channels, self.eta, self.center, self.kernel, self.pool = channels, eta, center, kernel, pool
        width = channels
        convs = []
        for _ in range(layers):
            convs.append(nn.Linear(kernel * width, filters, dtype=torch.float64))
            width = filters
        self.convs = nn.ModuleList(convs)
        self.out = nn.Linear(2 * filters, n_out, dtype=torch.float64)
        if center == "append":
            self.register_buffer("edge", torch.zeros(channels, eta * filters, dtype=torch.float64))

    @classmethod
    def of(cls, member: _Member, kernel: int, pool: int) -> Folded:
        convs = [m for m in member.features if isinstance(m, nn.Conv1d)]
        norms = [m for m in member.features if isinstance(m, nn.BatchNorm1d)]
        c, eta, filters = member.channels, member.eta, convs[0].out_channels
        folded = cls(c, eta, member.out.out_features, filters, kernel, len(convs), member.center, pool)
        with torch.no_grad():
            for i, (linear, conv, norm) in enumerate(zip(folded.convs, convs, norms)):
                scale = norm.weight.double() / torch.sqrt(norm.running_var.double() + norm.eps)
                w = conv.weight.double() * scale[:, None, None]  # (filters, width, kernel)
                linear.bias.copy_((conv.bias.double() - norm.running_mean.double()) * scale + norm.bias.double())
                if i == 0 and member.center == "append":
                    raw, centred = w[:, :c, :], w[:, c:, :]
                    w = raw + centred
                    pad = kernel // 2
                    edge = torch.zeros(eta, filters, c, dtype=torch.float64)  # sum of the taps inside the series
                    for t in range(eta):
                        for j in range(kernel):
                            if 0 <= t + j - pad < eta:
                                edge[t] += centred[:, :, j]
                    folded.edge.copy_(edge.permute(2, 0, 1).reshape(c, eta * filters))
                linear.weight.copy_(w.permute(0, 2, 1).reshape(w.shape[0], -1))
            folded.out.weight.copy_(member.out.weight.double())
            folded.out.bias.copy_(member.out.bias.double())
        return folded.eval()

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        h = x.reshape(-1, self.eta, self.channels)  # frame-major: already (n, eta, channels)
        shift = None
        if self.center == "append":
            shift = (h.mean(dim=1) @ self.edge).reshape(-1, self.eta, self.edge.shape[1] // self.eta)
        pad, t = self.kernel // 2, self.eta
        for i, linear in enumerate(self.convs):
            padded = nn.functional.pad(h, (0, 0, pad, pad))
            windows = torch.cat([padded[:, j:j + t, :] for j in range(self.kernel)], dim=2)
            pre = linear(windows)
            h = torch.relu(pre - shift if i == 0 and shift is not None else pre)
            if self.pool > 1 and i < len(self.convs) - 1:  # MaxPool1d: floor(t / pool) windows
                t //= self.pool
                h = h[:, :t * self.pool, :].reshape(-1, t, self.pool, h.shape[2]).amax(dim=2)
        return self.out(torch.cat([h.mean(dim=1), h.amax(dim=1)], dim=1))


class Ensemble(nn.Module):
    """The mean of the members' logits."""

    def __init__(self, members: list[nn.Module]) -> None:
        super().__init__()
        self.members = nn.ModuleList(members)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        logits = self.members[0](x)
        for member in self.members[1:]:
            logits = logits + member(x)
        return logits / len(self.members)


def _augment(s: torch.Tensor, g: torch.Generator, warp: float, shift: float, gain: float, offset: float,
             noise: float) -> torch.Tensor:
    """Random affine time warp, per-channel gain about the mean and offset, white noise, on (n, c, t)."""
    n, c, t = s.shape
    if warp > 0 or shift > 0:
        frames = torch.arange(t, dtype=s.dtype)
        stretch = 1.0 + warp * (2 * torch.rand(n, 1, generator=g, dtype=s.dtype) - 1)
        moved = shift * (2 * torch.rand(n, 1, generator=g, dtype=s.dtype) - 1)
        centre = (t - 1) / 2
        pos = ((frames - centre) * stretch + centre + moved).clamp(0, t - 1)  # (n, t)
        lo = pos.floor().long().clamp(max=t - 2)
        w = (pos - lo).unsqueeze(1)
        lo = lo.unsqueeze(1).expand(n, c, t)
        s = torch.gather(s, 2, lo) * (1 - w) + torch.gather(s, 2, lo + 1) * w
    if gain > 0:
        mean = s.mean(dim=2, keepdim=True)
        s = mean + (s - mean) * (1 + gain * torch.randn(n, c, 1, generator=g, dtype=s.dtype))
    if offset > 0:
        s = s + offset * torch.randn(n, c, 1, generator=g, dtype=s.dtype)
    if noise > 0:
        s = s + noise * torch.randn(s.shape, generator=g, dtype=s.dtype)
    return s


class GestureCNN(TorchClassifier):
    """A small 1-D CNN (or a logit-averaging ensemble of them) classifying DG vectors (n, eta * channels).

    ``channels`` is the number of values per frame. Training runs at most ``max_epochs`` epochs of
    ``batch_size`` minibatches (Adam, ``lr``, ``weight_decay``) and stops after ``patience`` epochs
    without a better validation loss. After ``fit``: ``classes_`` (sorted), ``network_`` (the
    float64 ``nn.Module``, flat vectors -> logits), ``history_`` (per member, ``"train"`` and
    ``"validation"`` cross-entropy after 0, 1, ... epochs), ``n_iter_`` (epochs run, summed over
    the members), ``best_iter_`` (per member, the epoch whose weights are kept), ``fit_seconds_``.
    """

    def __init__(self, channels: int = 12, filters: int = 16, kernel: int = 5, layers: int = 2,
                 center: str = "append", pool: int = 2, dropout: float = 0.2, ensemble: int = 1, max_epochs: int = 60,
                 patience: int = 10, batch_size: int = 64, lr: float = 5e-3, weight_decay: float = 1e-4,
                 validation: float = 0.15, warp: float = 0.15, shift: float = 2.0, gain: float = 0.1,
                 offset: float = 0.05, noise: float = 0.02, seed: int = 0, threads: int = 1):
        self.channels = channels
        self.filters = filters
        self.kernel = kernel
        self.layers = layers
        self.center = center
        self.pool = pool
        self.dropout = dropout
        self.ensemble = ensemble
        self.max_epochs = max_epochs
        self.patience = patience
        self.batch_size = batch_size
        self.lr = lr
        self.weight_decay = weight_decay
        self.validation = validation
        self.warp = warp
        self.shift = shift
        self.gain = gain
        self.offset = offset
        self.noise = noise
        self.seed = seed
        self.threads = threads

    def _check_params(self) -> None:
        positive = {"channels": self.channels, "filters": self.filters, "layers": self.layers, "ensemble": self.ensemble,
                    "max_epochs": self.max_epochs, "patience": self.patience, "batch_size": self.batch_size}
        for name, value in positive.items():
            if not isinstance(value, (int, np.integer)) or isinstance(value, bool) or value < 1:
                raise UserError(f"{name} must be a positive integer, got {value!r}")
        if not isinstance(self.kernel, (int, np.integer)) or self.kernel < 1 or self.kernel % 2 == 0:
            raise UserError(f"the kernel length must be a positive odd integer, got {self.kernel!r}")
        if self.center not in _CENTERS:
            raise UserError(f"center must be one of {', '.join(_CENTERS)}, got {self.center!r}")
        if not isinstance(self.pool, (int, np.integer)) or self.pool < 1:
            raise UserError(f"pool must be a positive integer, got {self.pool!r}")
        if not 0.0 < self.validation < 1.0:
            raise UserError(f"the validation fraction must be in (0, 1), got {self.validation}")
        if not 0.0 <= self.dropout < 1.0:
            raise UserError(f"the dropout must be in [0, 1), got {self.dropout}")
        if self.lr <= 0 or self.weight_decay < 0:
            raise UserError(f"lr must be positive and weight_decay non-negative, got {self.lr} and {self.weight_decay}")
        if not 0.0 <= self.warp < 1.0 or min(self.shift, self.gain, self.offset, self.noise) < 0:
            raise UserError("the augmentation amounts must be non-negative (warp below 1)")

    def _eta(self, n_features: int) -> int:
        eta = check_frames(n_features, self.channels)
        if eta < max(2, self.pool ** (self.layers - 1)):
            raise UserError(f"the CNN needs at least {max(2, self.pool ** (self.layers - 1))} frames, got {eta}")
        return eta

    def _member(self, eta: int, n_out: int, seed: int) -> _Member:
        """A float32 training member initialised from ``seed`` without touching the global RNG."""
        with torch.random.fork_rng(devices=[]):
            torch.manual_seed(seed)
            return _Member(self.channels, eta, n_out, self.filters, self.kernel, self.layers,
                           self.center, self.pool, self.dropout)

    def _train_member(self, series: torch.Tensor, codes: np.ndarray, seed: int) -> tuple[_Member, dict, int, int]:
        generator = torch.Generator().manual_seed(seed)
        train, val = self._split(codes, generator)
        st, yt = series[train], torch.from_numpy(codes[train])
        sv, yv = series[val], torch.from_numpy(codes[val])
        loss_fn = nn.CrossEntropyLoss()
        net = self._member(series.shape[2], len(self.classes_), seed)
        opt = torch.optim.Adam(net.parameters(), lr=self.lr, weight_decay=self.weight_decay)
        history: dict[str, list[float]] = {"train": [], "validation": []}

        def record() -> float:
            net.eval()
            with torch.no_grad():
                history["train"].append(float(loss_fn(net.forward_series(st), yt)))
                history["validation"].append(float(loss_fn(net.forward_series(sv), yv)))
            return history["validation"][-1]

        best, best_epoch = record(), 0
        best_state = {k: v.clone() for k, v in net.state_dict().items()}
        epoch = 0
        for epoch in range(1, self.max_epochs + 1):
            net.train()
            order = torch.randperm(len(st), generator=generator)
            for i in range(0, len(order), self.batch_size):
                batch = order[i:i + self.batch_size]
                if len(batch) < 2:  # BatchNorm needs two samples
                    continue
                xb = _augment(st[batch], generator, self.warp, self.shift, self.gain, self.offset, self.noise)
                opt.zero_grad()
                loss_fn(net.forward_series(xb), yt[batch]).backward()
                opt.step()
            loss = record()
            if loss < best:
                best, best_epoch = loss, epoch
                best_state = {k: v.clone() for k, v in net.state_dict().items()}
            if epoch - best_epoch >= self.patience:
                break
        net.load_state_dict(best_state)
        return net, history, epoch, best_epoch

    def fit(self, X: Any, y: Any) -> Self:
        """Train on samples ``X`` (n, eta * channels) with labels ``y`` (n,), early-stopped on held-out splits."""
        start = time.perf_counter()
        self._check_params()
        x = check_samples(X)
        eta = self._eta(x.shape[1])
        self.classes_, codes = check_labels(y, len(x))
        self.n_features_in_ = x.shape[1]
        series = torch.from_numpy(x.astype(np.float32).reshape(len(x), eta, self.channels).transpose(0, 2, 1).copy())
        members, self.history_, self.best_iter_, self.n_iter_ = [], [], [], 0
        with torch_settings(self.threads, deterministic=True), torch.random.fork_rng(devices=[]):
            torch.manual_seed(self.seed)
            for i in range(self.ensemble):
                net, history, epochs, best_epoch = self._train_member(series, codes, self.seed + i)
                members.append(Folded.of(net.eval(), self.kernel, self.pool))
                self.history_.append(history)
                self.best_iter_.append(best_epoch)
                self.n_iter_ += epochs
        self.network_ = Ensemble(members).eval()
        self.fit_seconds_ = time.perf_counter() - start
        return self

    def load_state_dict(self, state: dict[str, Any]) -> Self:
        """Restore what :meth:`state_dict` gave (e.g. read with ``torch.load(..., weights_only=True)``)."""
        try:
            self.set_params(**state["params"])
            self._check_params()
            classes = np.asarray(state["classes"])
            n_features = int(state["n_features_in"])
            eta = self._eta(n_features)
            with torch.random.fork_rng(devices=[]):  # the initial values are overwritten
                net = Ensemble([Folded(self.channels, eta, len(classes), self.filters, self.kernel, self.layers,
                                         self.center, self.pool) for _ in range(self.ensemble)])
            net.load_state_dict(state["network"])
            history = [{"train": list(h["train"]), "validation": list(h["validation"])} for h in state["history"]]
            n_iter, seconds = int(state["n_iter"]), float(state["fit_seconds"])
            best_iter = [int(b) for b in state["best_iter"]]
        except (KeyError, TypeError, ValueError, RuntimeError, AttributeError) as e:
            raise UserError(f"not a GestureCNN state: {e}") from None
        self.classes_, self.n_features_in_, self.network_ = classes, n_features, net.eval()
        self.history_, self.n_iter_, self.best_iter_, self.fit_seconds_ = history, n_iter, best_iter, seconds
        return self
