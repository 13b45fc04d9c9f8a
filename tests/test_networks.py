"""Torch networks written as ONNX node by node (pipeline.bundle.networks): every shape the heads
take gives ONNX Runtime the network's own probabilities, to float32 rounding."""

from __future__ import annotations

import numpy as np
import onnxruntime as ort
import pytest
import torch
from conftest import FLOAT32_ROUNDING

from pipeline.bundle.networks import probabilities_graph
from pipeline.errors import UserError
from pipeline.models.cnn import Ensemble, Folded
from pipeline.models.mlp import _network


def _folded(channels: int, eta: int, n_out: int, kernel: int, layers: int, center: str, pool: int) -> Folded:
    net = Folded(channels, eta, n_out, 6, kernel, layers, center, pool)
    if center == "append":  # a trained edge is never zero
        with torch.no_grad():
            net.edge.normal_()
    return net.eval()


NETWORKS = {
    "mlp one hidden layer": (lambda: _network(12, (7,), 4, seed=0), 12),
    "mlp two hidden layers": (lambda: _network(12, (9, 5), 3, seed=1), 12),
    "cnn append, pool 2": (lambda: Ensemble([_folded(3, 16, 4, 5, 2, "append", 2)]), 48),
    "cnn none, pool 1, three layers": (lambda: Ensemble([_folded(3, 16, 4, 3, 3, "none", 1)]), 48),
    "cnn ensemble of two, odd length": (lambda: Ensemble([_folded(2, 15, 5, 5, 2, "append", 2),
                                                            _folded(2, 15, 5, 5, 2, "append", 2)]), 30),
}


@pytest.mark.parametrize("name", NETWORKS)
def test_the_graph_computes_the_network(name):
    make, d = NETWORKS[name]
    torch.manual_seed(3)
    network = make()
    rng = np.random.default_rng(4)
    scale, shift = rng.uniform(0.5, 2.0, d), rng.uniform(-0.3, 0.3, d)
    model = probabilities_graph(network, scale, shift, opset=21)
    session = ort.InferenceSession(model.SerializeToString(), providers=["CPUExecutionProvider"])
    x = rng.normal(size=(37, d)).astype(np.float32)
    got = session.run(None, {"features": x})[0]
    with torch.no_grad():
        want = torch.softmax(network(torch.from_numpy(x.astype(np.float64) * scale + shift)), dim=1).numpy()
    assert got.dtype == np.float32 and got.shape == want.shape
    assert np.abs(got - want).max() <= FLOAT32_ROUNDING  # float64 inside: only the output's rounding
    one = session.run(None, {"features": x[:1]})[0]  # any batch size, one row included
    assert np.abs(one - got[:1]).max() <= FLOAT32_ROUNDING


def test_a_network_of_another_shape_is_refused():
    with pytest.raises(UserError, match="no ONNX form for a ReLU network"):
        probabilities_graph(torch.nn.Sequential(torch.nn.Linear(3, 2, dtype=torch.float64), torch.nn.ReLU()),
                            np.ones(3), np.zeros(3), opset=21)
