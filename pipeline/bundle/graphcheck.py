"""What a bundle's graph may hold before ONNX Runtime sees it: nothing outside the one file, and
no value too large to allocate.

External data (a tensor whose bytes are in another file) is refused: ONNX Runtime would read
that file relative to the current directory, outside the content hash and the signature.

Sizes are checked from ONNX shape inference (with data propagation): a value whose shape is
known and holds more than :data:`MAX_VALUE_BYTES` at a batch of one (a symbolic dimension
counts as 1) is refused before a session is made, since ONNX Runtime would allocate it while
constant-folding at session creation or at the first run. A value whose size depends on the
input data cannot be bounded here; ONNX Runtime's failures on it are one line
(:func:`pipeline.bundle.load.head_sessions`, :meth:`pipeline.bundle.load.Bundle.predict_proba`).
"""

from __future__ import annotations

from collections.abc import Iterator
from typing import Any

from pipeline.errors import UserError

#: Largest value a bundle's graph may declare; the heads' largest is below 1 MiB.
MAX_VALUE_BYTES = 256 * 2**20


def _graphs(graph: Any) -> Iterator[Any]:
    """``graph`` and every subgraph in its nodes' attributes (If, Loop, Scan bodies), depth first."""
    stack = [graph]
    while stack:
        g = stack.pop()
        yield g
        for node in g.node:
            for attr in node.attribute:
                stack.extend([attr.g] if attr.HasField("g") else [])
                stack.extend(attr.graphs)


def tensors(graph: Any) -> Iterator[Any]:
    """Every TensorProto of ``graph`` and its subgraphs: initializers, sparse ones, node attributes."""
    for g in _graphs(graph):
        yield from g.initializer
        for sparse in g.sparse_initializer:
            yield from (sparse.values, sparse.indices)
        for node in g.node:
            for attr in node.attribute:
                yield from [attr.t] if attr.HasField("t") else []
                yield from attr.tensors
                for sparse in [attr.sparse_tensor] if attr.HasField("sparse_tensor") else []:
                    yield from (sparse.values, sparse.indices)
                for sparse in attr.sparse_tensors:
                    yield from (sparse.values, sparse.indices)


def refuse_external_data(model: Any, source: str) -> None:
    """A UserError if any tensor keeps its data in another file: a bundle is one file."""
    from onnx import TensorProto

    for tensor in tensors(model.graph):
        if tensor.data_location == TensorProto.EXTERNAL or len(tensor.external_data):
            where = next((e.value for e in tensor.external_data if e.key == "location"), "another file")
            raise UserError(f"{source}: tensor {tensor.name[:60]!r} keeps its data outside the bundle ({where[:60]!r}); "
                            "a bundle is one file, so external data is refused")


def _bytes(elem_type: int, dims: list[int]) -> int:
    """The bytes of a tensor of ``dims`` (a symbolic or unknown one given as 0 counts as 1)."""
    from onnx import helper

    try:
        n = helper.tensor_dtype_to_np_dtype(elem_type).itemsize
    except (KeyError, ValueError, TypeError):
        n = 8
    for dim in dims:
        n *= max(dim, 1)
    return n


def _declared(graph: Any) -> Iterator[tuple[str, int]]:
    """(name, bytes at a batch of one) of every value and initializer of ``graph`` and its subgraphs."""
    for g in _graphs(graph):
        for v in [*g.input, *g.value_info, *g.output]:
            t = v.type.tensor_type
            yield v.name, _bytes(t.elem_type, [d.dim_value if d.HasField("dim_value") else 0 for d in t.shape.dim])
        for t in g.initializer:
            yield t.name, _bytes(t.data_type, list(t.dims))


def refuse_huge_values(model: Any, source: str) -> None:
    """A UserError if a value or initializer the graph declares, or shape inference finds,
    holds more than :data:`MAX_VALUE_BYTES`."""
    import onnx

    try:
        inferred = onnx.shape_inference.infer_shapes(model, data_prop=True)
    except Exception as exc:  # noqa: BLE001 - onnx's inference raises its own and plain errors
        raise UserError(f"{source}: the bundle's graph is not valid ONNX ({first_line(exc)})") from None
    name, size = max(_declared(inferred.graph), key=lambda d: d[1], default=("", 0))
    if size > MAX_VALUE_BYTES:
        raise UserError(f"{source}: the bundle's graph makes {name[:60]!r} of {size / 2**30:.1f} GiB for one sample "
                        f"(at most {MAX_VALUE_BYTES // 2**20} MiB); refused before ONNX Runtime allocates it")


def first_line(exc: BaseException, limit: int = 200) -> str:
    """The first line of an ONNX or ONNX Runtime error, at most ``limit`` characters."""
    text = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
    return text if len(text) <= limit else text[:limit - 1] + "…"
