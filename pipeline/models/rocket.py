"""The MiniRocket head as ONNX: aeon's multivariate MiniRocket transform, the scaling and the ridge of
:class:`pipeline.models.baselines.MiniRocket` written operator by operator, from the raw (scaled) DG
vector to class probabilities, so that a bundle runs it with ONNX Runtime alone.

The transform is computed in float32 with aeon's own order of additions (its numba code casts the
series to float32): each tap of a kernel is a gather of the zero-padded series, the 84 kernels'
sums are built tap by tap and channel by channel as aeon builds them, so the convolutions, and
hence their comparisons with the biases, are aeon's bit for bit (an ONNX Conv sums in another
order, and a float64 sum differs from aeon's where a bias is a tie: a constant stretch of a series
makes one). The PPV shares are kept in float32 as aeon keeps them; the scaling, the ridge decision
values and the softmax are float64, as :class:`~pipeline.models.baselines.MiniRocket` computes them.
"""

from __future__ import annotations

from typing import Any

import numpy as np

#: MiniRocket's kernel length (each of its 84 kernels weighs three of the nine positions 2, the others -1).
KERNEL = 9
#: Biases compared at once: bounds the (n, 84, chunk, eta) comparison held in memory.
BIAS_CHUNK = 8


def _kernel_sums(g: Any, series: str, dilation: int, eta: int, channels: int, combos: list[np.ndarray],
                 indices: np.ndarray) -> str:
    """aeon's convolution of ``series`` (n, channels, eta) float32 with the 84 kernels at ``dilation``,
    summed over each kernel's channels (``combos``, aeon's order): (n, 84, eta) float32."""
    pad = (KERNEL - 1) * dilation // 2
    # a zero channel (for the kernels with fewer channels than the most) and zeros either side of the series
    padded = g.op("Pad", series, g.ints(0, 0, pad, 0, 1, pad))  # (n, c + 1, eta + 2 pad)
    taps = np.arange(KERNEL)[:, None] * dilation + np.arange(eta)  # tap q of output t reads the padded frame t + q d
    shifted = g.op("Gather", padded, g.const(taps, np.int64), axis=2)  # (n, c + 1, 9, eta)
    minus = g.op("Split", g.op("Neg", shifted), axis=2, num_outputs=KERNEL, outputs=KERNEL)
    tap = lambda q: minus if q == 0 else f"{minus}_{q}"  # noqa: E731 - the Split's outputs
    alpha = tap(KERNEL // 2)  # aeon's sum of -x: the centre, then taps 0-3, then 5-8
    for q in [*range(KERNEL // 2), *range(KERNEL // 2 + 1, KERNEL)]:
        alpha = g.op("Add", alpha, tap(q))
    alpha = g.op("Reshape", alpha, g.ints(0, channels + 1, eta))
    gamma = g.op("Reshape", g.op("Mul", shifted, g.const(3.0, np.float32)), g.ints(0, (channels + 1) * KERNEL, eta))  # 3x rounded once, as aeon
    width = max(len(c) for c in combos)
    slots = np.full((width, len(combos)), channels, np.int64)  # slot s of kernel k: its s-th channel, or the zero one
    for k, combo in enumerate(combos):
        slots[: len(combo), k] = combo
    terms = g.op("Gather", alpha, g.const(slots, np.int64), axis=1)  # (n, width, 84, eta)
    for position in indices.T:  # aeon: -x summed, then 3x at the kernel's three taps, in order
        terms = g.op("Add", terms, g.op("Gather", gamma, g.const(slots * KERNEL + position, np.int64), axis=1))
    if width == 1:
        return g.op("Squeeze", terms, g.ints(1))
    part = g.op("Split", terms, axis=1, num_outputs=width, outputs=width)
    total = part
    for s in range(1, width):  # aeon sums the channels in the combination's order
        total = g.op("Add", total, f"{part}_{s}")
    return g.op("Squeeze", total, g.ints(1))


def features_graph(g: Any, x: str, parameters: tuple, indices: np.ndarray, eta: int, channels: int) -> str:
    """aeon's MiniRocket ``transform`` (its fitted ``parameters``, kernel ``indices``) of the float64
    frame-major vectors ``x`` (n, eta * channels) in ONNX operators: the float64 features (n, F),
    each aeon's float32 PPV (the share of the convolution above the bias)."""
    from onnx import TensorProto

    per_combo, channel_indices, dilations, per_dilation, biases = parameters
    series = g.op("Transpose", g.op("Reshape", g.op("Cast", x, to=TensorProto.FLOAT), g.ints(-1, eta, channels)), perm=[0, 2, 1])
    combos = np.split(np.asarray(channel_indices), np.cumsum(per_combo)[:-1])
    n_kernels, start, blocks = len(indices), 0, []
    for j, (dilation, n_f) in enumerate(zip(map(int, dilations), map(int, per_dilation))):
        kernels = _kernel_sums(g, series, dilation, eta, channels, combos[j * n_kernels:(j + 1) * n_kernels], indices)
        pad = (KERNEL - 1) * dilation // 2
        inner = (j + np.arange(n_kernels)) % 2 == 1  # aeon's alternating padding: these kernels count the middle only
        outside = np.zeros((n_kernels, eta), np.float32)
        outside[inner, :pad] = outside[inner, eta - pad:] = -np.inf  # never above a bias
        sums = g.op("Unsqueeze", g.op("Add", kernels, g.const(outside, np.float32)), g.ints(2))  # (n, 84, 1, eta)
        length = g.const(np.where(inner, eta - 2 * pad, eta)[:, None])
        b = np.asarray(biases[start:start + n_kernels * n_f], np.float32).reshape(n_kernels, n_f, 1)
        start += n_kernels * n_f
        counts = []
        for lo in range(0, n_f, BIAS_CHUNK):  # eta innermost: each bias against a row of the convolution
            above = g.op("Cast", g.op("Greater", sums, g.const(b[:, lo:lo + BIAS_CHUNK], np.float32)), to=TensorProto.FLOAT)
            counts.append(g.op("ReduceSum", above, g.ints(3), keepdims=0))  # (n, 84, chunk), exact in float32
        joined = counts[0] if len(counts) == 1 else g.op("Concat", *counts, axis=2)  # (n, 84, n_f): kernel-major, as aeon
        share = g.op("Cast", g.op("Div", g.op("Cast", joined, to=TensorProto.DOUBLE), length), to=TensorProto.FLOAT)  # aeon keeps float32
        blocks.append(g.op("Reshape", g.op("Cast", share, to=TensorProto.DOUBLE), g.ints(-1, n_kernels * n_f)))
    return blocks[0] if len(blocks) == 1 else g.op("Concat", *blocks, axis=1)


def classifier_graph(transform: Any, scale: np.ndarray, coef: np.ndarray, intercept: np.ndarray, eta: int, channels: int,
                     opset: int) -> bytes:
    """The whole head as ONNX: float64 ``features`` (n, eta * channels) -> float32 ``probabilities`` (n, k),
    the softmax of the ridge decision values (``coef`` (k, F) or (1, F) for two classes, ``intercept``)
    on aeon's ``transform`` features divided by the scaler's ``scale``."""
    from onnx import TensorProto

    from pipeline.models.onnxgraph import Graph

    g = Graph()
    features = features_graph(g, "features", transform.parameters, transform._indices, eta, channels)
    coef, intercept = np.atleast_2d(coef).astype(np.float64), np.atleast_1d(intercept).astype(np.float64)
    if len(coef) == 1:  # two classes: one signed score s for the second, scores (-s, s) / 2
        coef, intercept = np.vstack([-coef, coef]) / 2, np.array([-intercept[0], intercept[0]]) / 2
    scores = g.op("Add", g.op("MatMul", g.op("Div", features, g.const(scale)), g.const(coef.T)), g.const(intercept))
    return g.softmax_model(scores, "minirocket", TensorProto.DOUBLE, eta * channels, len(coef), opset).SerializeToString()
