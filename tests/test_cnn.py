"""The DG convolutional network: learning a separable toy problem, determinism, persistence,
input rules and ONNX export through the bundle's MLP graph."""

from __future__ import annotations

import io

import numpy as np
import onnxruntime as ort
import pytest
import torch
from conftest import FLOAT32_ROUNDING

from pipeline.errors import UserError
from pipeline.features.scaling import RangeScaler
from pipeline.models.cnn import GestureCNN
from pipeline.training import Head

ETA, CHANNELS = 16, 3
LABELS = np.array(["G1", "G2", "G3", "G4"])
FAST = {"channels": CHANNELS, "filters": 8, "max_epochs": 25, "patience": 5, "batch_size": 16, "lr": 1e-2}


def gestures(n_per_class: int, seed: int) -> tuple[np.ndarray, np.ndarray]:
    """Frame-major (n, ETA * CHANNELS) vectors: class c is a bump on channel c % 3, rising (c < 3) or
    a dip on every channel (c == 3), at a jittered time, with an offset and noise."""
    rng = np.random.default_rng(seed)
    t = np.arange(ETA)
    rows, labels = [], []
    for c, label in enumerate(LABELS):
        for _ in range(n_per_class):
            centre = ETA / 2 + rng.uniform(-2, 2)
            bump = np.exp(-0.5 * ((t - centre) / 2.0) ** 2)
            series = rng.normal(scale=0.2, size=(ETA, CHANNELS)) + rng.normal(size=CHANNELS)
            if c < 3:
                series[:, c] += 3 * bump
            else:
                series -= 3 * bump[:, None]
            rows.append(series.reshape(-1))
            labels.append(label)
    return np.array(rows), np.array(labels)


@pytest.fixture(scope="module")
def data():
    x, y = gestures(30, seed=0)
    xt, yt = gestures(15, seed=1)
    scaler = RangeScaler().fit(x)
    return scaler, scaler.transform(x), y, scaler.transform(xt), yt


@pytest.fixture(scope="module")
def fitted(data):
    _, x, y, _, _ = data
    return GestureCNN(**FAST).fit(x, y)


def test_learns_a_separable_problem(data, fitted):
    _, _, _, xt, yt = data
    assert np.mean(fitted.predict(xt) == yt) >= 0.95
    assert list(fitted.classes_) == list(LABELS)
    proba = fitted.predict_proba(xt)
    assert proba.shape == (len(xt), len(LABELS)) and proba.dtype == np.float64
    np.testing.assert_allclose(proba.sum(axis=1), 1.0)
    assert fitted.n_iter_ >= 1 and fitted.fit_seconds_ > 0


def test_the_network_maps_flat_scaled_vectors_to_logits(data, fitted):
    _, _, _, xt, _ = data
    with torch.inference_mode():
        logits = fitted.network_(torch.from_numpy(xt))
    assert isinstance(fitted.network_, torch.nn.Module) and logits.dtype == torch.float64
    np.testing.assert_allclose(torch.softmax(logits, dim=1).numpy(), fitted.predict_proba(xt))


def test_the_same_seed_gives_the_same_probabilities(data, fitted):
    _, x, y, xt, _ = data
    again = GestureCNN(**FAST).fit(x, y)
    np.testing.assert_array_equal(again.predict_proba(xt), fitted.predict_proba(xt))
    assert again.history_ == fitted.history_


def test_an_ensemble_averages_its_members(data):
    _, x, y, xt, _ = data
    model = GestureCNN(**{**FAST, "max_epochs": 8, "ensemble": 2}).fit(x, y)
    assert len(model.network_.members) == 2 and len(model.best_iter_) == 2
    assert model.predict_proba(xt).shape == (len(xt), len(LABELS))


def test_state_dict_round_trip(data, fitted):
    _, _, _, xt, _ = data
    buffer = io.BytesIO()
    torch.save(fitted.state_dict(), buffer)
    buffer.seek(0)
    loaded = GestureCNN().load_state_dict(torch.load(buffer, weights_only=True))
    np.testing.assert_array_equal(loaded.predict_proba(xt), fitted.predict_proba(xt))
    assert list(loaded.classes_) == list(fitted.classes_) and loaded.get_params() == fitted.get_params()
    with pytest.raises(UserError, match="not a GestureCNN state"):
        GestureCNN().load_state_dict({"params": {}})


def test_bad_input_is_a_user_error(data, fitted):
    _, x, y, xt, _ = data
    with pytest.raises(UserError, match="trained on"):
        fitted.predict_proba(xt[:, :-CHANNELS])
    with pytest.raises(UserError, match="whole number"):
        GestureCNN(**FAST).fit(x[:, :-1], y)
    with pytest.raises(UserError, match="kernel"):
        GestureCNN(**{**FAST, "kernel": 4}).fit(x, y)
    with pytest.raises(UserError, match="NaN"):
        fitted.predict(np.full_like(xt, np.nan))
    with pytest.raises(RuntimeError, match="not fitted"):
        GestureCNN().predict(xt)


def test_onnx_export_matches_predict_proba(data, fitted):
    from pipeline.bundle import export

    torch_graph = export._torch_graph  # the exporter of torch heads

    scaler, _, _, _, _ = data
    raw, _ = gestures(5, seed=2)
    head = Head("dg", "cnn", scaler, fitted)
    model = torch_graph(head)
    session = ort.InferenceSession(model.SerializeToString(), providers=["CPUExecutionProvider"])
    x32 = raw.astype(np.float32)
    got = session.run(None, {"features": x32})[0]
    want = head.predict_proba(x32.astype(np.float64))
    assert np.abs(got - want).max() <= FLOAT32_ROUNDING  # float64 inside: only the output's rounding
    assert (got.argmax(axis=1) == want.argmax(axis=1)).all()
