"""Torch heads as ONNX graphs, written node by node from their weights.

A head's network is one of a few fixed shapes: the MLP's ``nn.Sequential`` of Linear and Tanh
(eq. 7) and the CNN's :class:`pipeline.models.cnn.Ensemble` of
:class:`pipeline.models.cnn.Folded` members (convolutions as matmuls over stacked time
windows). Each becomes the same float64 arithmetic in ONNX operators, so the graph agrees with
``predict_proba`` to float64 rounding before its float32 output. Writing the nodes directly
takes about a millisecond; torch's tracing exporter took 1.7-3.7 s per head for the same graph.
"""

from __future__ import annotations

import functools
from typing import Any

import numpy as np
import onnx
from onnx import TensorProto
from torch import nn

from pipeline.errors import UserError
from pipeline.models.cnn import Ensemble, Folded
from pipeline.models.onnxgraph import Graph


def _tensor(t: Any) -> np.ndarray:
    return t.detach().double().numpy()


@functools.singledispatch
def emit(module: nn.Module, g: Graph, x: str) -> str:
    """Add ``module`` applied to the float64 value ``x`` to ``g``; the name of its output."""
    raise UserError(f"no ONNX form for a {type(module).__name__} network")


@emit.register
def _(module: nn.Sequential, g: Graph, x: str) -> str:
    for layer in module:
        x = emit(layer, g, x)
    return x


@emit.register
def _(module: nn.Linear, g: Graph, x: str) -> str:
    return linear(g, x, _tensor(module.weight), _tensor(module.bias))


@emit.register
def _(module: nn.Tanh, g: Graph, x: str) -> str:
    return g.op("Tanh", x)


def linear(g: Graph, x: str, weight: np.ndarray, bias: np.ndarray) -> str:
    """x @ weight.T + bias over the last axis (any leading axes)."""
    return g.op("Add", g.op("MatMul", x, g.const(weight.T)), g.const(bias))


@emit.register
def _(module: Ensemble, g: Graph, x: str) -> str:
    logits = [emit(member, g, x) for member in module.members]
    total = functools.reduce(lambda a, b: g.op("Add", a, b), logits)
    return g.op("Div", total, g.const(float(len(logits))))


@emit.register
def _(module: Folded, g: Graph, x: str) -> str:
    """:meth:`Folded.forward` operator for operator."""
    eta, pad, kernel = module.eta, module.kernel // 2, module.kernel
    h = g.op("Reshape", x, g.ints(-1, eta, module.channels))
    shift = None
    if module.center == "append":
        filters = module.edge.shape[1] // eta
        mean = g.op("ReduceMean", h, g.ints(1), keepdims=0)
        shift = g.op("Reshape", g.op("MatMul", mean, g.const(_tensor(module.edge))), g.ints(-1, eta, filters))
    t = eta
    for i, conv in enumerate(module.convs):
        padded = g.op("Pad", h, g.ints(0, pad, 0, 0, pad, 0))
        taps = [g.op("Slice", padded, g.ints(j), g.ints(j + t), g.ints(1)) for j in range(kernel)]
        pre = linear(g, g.op("Concat", *taps, axis=2), _tensor(conv.weight), _tensor(conv.bias))
        h = g.op("Relu", g.op("Sub", pre, shift) if i == 0 and shift is not None else pre)
        if module.pool > 1 and i < len(module.convs) - 1:
            t //= module.pool
            width = conv.out_features
            kept = g.op("Slice", h, g.ints(0), g.ints(t * module.pool), g.ints(1))
            h = g.op("ReduceMax", g.op("Reshape", kept, g.ints(-1, t, module.pool, width)), g.ints(2), keepdims=0)
    pooled = g.op("Concat", g.op("ReduceMean", h, g.ints(1), keepdims=0), g.op("ReduceMax", h, g.ints(1), keepdims=0),
                  axis=1)
    return emit(module.out, g, pooled)


def probabilities_graph(network: nn.Module, scale: np.ndarray, shift: np.ndarray, opset: int) -> onnx.ModelProto:
    """float32 ``features`` (n, d) -> float32 ``probabilities`` (n, k): the scaling (eq. 14),
    ``network`` and a softmax, all in float64 as the head computes them."""
    g = Graph()
    x = g.op("Add", g.op("Mul", g.op("Cast", "features", to=TensorProto.DOUBLE), g.const(scale)), g.const(shift))
    return g.softmax_model(emit(network, g, x), "head", TensorProto.FLOAT, len(scale), _outputs(network), opset)


def _outputs(network: nn.Module) -> int:
    """The number of classes: the out_features of the network's last Linear."""
    return [m for m in network.modules() if isinstance(m, nn.Linear)][-1].out_features
