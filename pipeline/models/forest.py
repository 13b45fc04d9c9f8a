"""The random forest head: scikit-learn's ``RandomForestClassifier`` on the SG vector as it is,
or on a DG vector's window statistics (:class:`pipeline.features.stats.WindowStats`), and its
ONNX form (the statistics as ONNX operators, then skl2onnx's tree ensemble), stored and
exported like the SVM's, without pickle.

scikit-learn compares float32 features with float64 thresholds; the ONNX tree ensemble
compares float32 with float32. Each threshold is therefore lowered, right after fitting, to the
largest float32 not above it: the forest decides every float32 input as before, and its ONNX
form decides it the same way.
"""

from __future__ import annotations

import time
from typing import Any, Self

import numpy as np

from pipeline.features.stats import WindowStats
from pipeline.models.checks import check_labels, check_samples
from pipeline.models.svm import OPSET, ArgmaxClassifier, check_conversion

#: The ai.onnx.ml opset skl2onnx writes the tree ensemble in.
ML_OPSET = 1


def _float32_below(t: np.ndarray) -> np.ndarray:
    """The largest float32 not above each of ``t`` (float64)."""
    t32 = t.astype(np.float32)
    return np.where(t32 > t, np.nextafter(t32, np.float32(-np.inf)), t32).astype(np.float64)


class RandomForest(ArgmaxClassifier):
    """``RandomForestClassifier(n_estimators, random_state=seed, n_jobs=1)`` on the samples
    (``channels`` 0: an SG vector) or on their :class:`WindowStats` (``channels`` values per DG
    frame). Probabilities are the trees' mean class fractions. After ``fit``: ``classes_``,
    ``n_features_in_``, ``fit_seconds_``."""

    def __init__(self, seed: int = 0, n_estimators: int = 200, channels: int = 0):
        self.seed = seed
        self.n_estimators = n_estimators
        self.channels = channels

    def fit(self, X: Any, y: Any) -> Self:
        """Grow the forest on ``X`` (n, d) with labels ``y`` (n,)."""
        from sklearn.ensemble import RandomForestClassifier

        start = time.perf_counter()
        x = check_samples(X)
        self.classes_, codes = check_labels(y, len(x))
        self.stats_ = WindowStats(self.channels).fit(x) if self.channels else None
        forest = RandomForestClassifier(n_estimators=self.n_estimators, random_state=self.seed, n_jobs=1)
        self.forest_ = forest.fit(self._features(x), codes)
        for tree in self.forest_.estimators_:
            tree.tree_.threshold[:] = _float32_below(tree.tree_.threshold)  # a writable view of the nodes
        self.n_features_in_ = x.shape[1]
        self.training_samples_ = x
        self.fit_seconds_ = time.perf_counter() - start
        return self

    def _features(self, x: np.ndarray) -> np.ndarray:
        return x if self.stats_ is None else self.stats_.transform(x)

    def predict_proba(self, X: Any) -> np.ndarray:
        """Mean tree votes (n, k), float64, columns in ``classes_`` order."""
        forest = self._fitted("forest_")
        return forest.predict_proba(self._features(check_samples(X, self.n_features_in_)))

    def to_onnx(self, tolerance: float = 1e-5) -> bytes:
        """The forest as ONNX: float64 input ``features`` (n, d) (the window statistics are
        computed in float64 inside, :func:`stats_graph`), float32 output ``probabilities`` (n, k).

        Checked before it is returned: on the training samples, ONNX Runtime's probabilities must
        match scikit-learn's within ``tolerance`` with the same argmax (UserError otherwise)."""
        import onnx
        from onnx import TensorProto, helper
        from skl2onnx import to_onnx
        from skl2onnx.common.data_types import FloatTensorType

        from pipeline.models.onnxgraph import Graph, only_probabilities

        forest = self._fitted("forest_")
        n_in = forest.n_features_in_
        model = to_onnx(forest, initial_types=[("forest_in", FloatTensorType([None, n_in]))],
                        options={id(forest): {"zipmap": False}}, target_opset={"": OPSET, "ai.onnx.ml": ML_OPSET})
        g = Graph()
        x = "features" if self.stats_ is None else stats_graph(g, "features", self.stats_, self.n_features_in_)
        g.nodes.append(helper.make_node("Cast", [x], ["forest_in"], to=TensorProto.FLOAT, name="forest_in"))
        graph = model.graph
        nodes = g.nodes + list(graph.node)
        del graph.node[:], graph.input[:]
        graph.node.extend(nodes)
        graph.initializer.extend(g.initializers)
        graph.input.append(helper.make_tensor_value_info("features", TensorProto.DOUBLE, ["n", self.n_features_in_]))
        only_probabilities(graph)
        onnx.checker.check_model(model, full_check=True)
        data = model.SerializeToString()
        self.onnx_max_diff_ = check_conversion(self, data, self.training_samples_, tolerance, "random forest", "training samples")
        return data


def stats_graph(g: Any, x: str, stats: WindowStats, n_values: int) -> str:
    """:meth:`WindowStats.transform` of the float64 value ``x`` (n, ``n_values``) in ONNX operators;
    the name of its float64 output (n, ``stats.n_features()``)."""
    eta, c = stats.frames(n_values), stats.channels
    series = g.op("Reshape", x, g.ints(-1, eta, c))
    sources = [(series, eta)]
    if stats.diff:
        later = g.op("Slice", series, g.ints(1), g.ints(eta), g.ints(1))
        sources.append((g.op("Sub", later, g.op("Slice", series, g.ints(0), g.ints(eta - 1), g.ints(1))), eta - 1))
    blocks = []
    for s, frames in sources:
        axis = g.ints(1)
        mean = g.op("ReduceMean", s, axis, keepdims=1)
        deviation = g.op("Sub", s, mean)
        sd = g.op("Sqrt", g.op("ReduceMean", g.op("Mul", deviation, deviation), axis, keepdims=0))
        ordered = g.op("TopK", s, g.ints(frames), outputs=2, axis=1, largest=0, sorted=1)
        picked = g.op("Gather", ordered, g.ints(*stats.order_indices(frames)), axis=1)  # (n, percentiles, c)
        blocks += [g.op("Reshape", mean, g.ints(-1, c)), sd, g.op("Reshape", picked, g.ints(-1, len(stats.percentiles) * c))]
    blocks += [g.op("ReduceMean", g.op("Slice", series, g.ints(start), g.ints(stop), g.ints(1)), g.ints(1), keepdims=0)
               for start, stop in stats.parts(eta)]
    return g.op("Concat", *blocks, axis=1)
