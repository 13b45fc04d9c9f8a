"""An ONNX graph under construction, node by node: the torch heads' networks
(:mod:`pipeline.bundle.networks`), the forest's window statistics (:mod:`pipeline.models.forest`)
and MiniRocket (:mod:`pipeline.models.rocket`); and the one output every head graph ends in."""

from __future__ import annotations

from typing import Any

import numpy as np
import onnx
from onnx import TensorProto, helper, numpy_helper

#: The output of every head graph: class probabilities (n, k), float32.
PROBABILITIES = "probabilities"


class Graph:
    """Nodes and constants of one graph under construction; every value gets a fresh name."""

    def __init__(self) -> None:
        self.nodes: list[onnx.NodeProto] = []
        self.initializers: list[onnx.TensorProto] = []
        self._count = 0

    def _name(self, stem: str) -> str:
        self._count += 1
        return f"{stem}_{self._count}"

    def const(self, value: Any, dtype: type = np.float64) -> str:
        name = self._name("c")
        self.initializers.append(numpy_helper.from_array(np.asarray(value, dtype=dtype), name))
        return name

    def ints(self, *values: int) -> str:
        return self.const(list(values), np.int64)

    def op(self, op_type: str, *inputs: str, outputs: int = 1, **attrs: Any) -> str:
        """Add one node; the name of its first output (of ``outputs``)."""
        out = self._name(op_type.lower())
        names = [out] + [f"{out}_{i}" for i in range(1, outputs)]
        self.nodes.append(helper.make_node(op_type, list(inputs), names, name=out, **attrs))
        return out

    def softmax_model(self, scores: str, name: str, input_type: int, n_in: int, n_out: int, opset: int) -> onnx.ModelProto:
        """The graph as a checked model from ``features`` (n, ``n_in``) of ``input_type`` to float32
        ``probabilities`` (n, ``n_out``): the softmax of the float64 ``scores``."""
        self.nodes.append(helper.make_node("Cast", [self.op("Softmax", scores, axis=1)], [PROBABILITIES],
                                           to=TensorProto.FLOAT, name=PROBABILITIES))
        graph = helper.make_graph(self.nodes, name, [helper.make_tensor_value_info("features", input_type, ["n", n_in])],
                                  [helper.make_tensor_value_info(PROBABILITIES, TensorProto.FLOAT, ["n", n_out])], self.initializers)
        model = helper.make_model_gen_version(graph, opset_imports=[helper.make_opsetid("", opset)])
        onnx.checker.check_model(model, full_check=True)
        return model


def only_probabilities(graph: onnx.GraphProto) -> None:
    """Drop every output of ``graph`` but the probabilities (skl2onnx's label outputs: the decision
    rule is the argmax of the probabilities, offline and live)."""
    keep = [o for o in graph.output if o.name == PROBABILITIES]
    del graph.output[:]
    graph.output.extend(keep)
