"""The SVM (and its ONNX form) and the Table 2 baselines: accuracy on synthetic SG and DG
gestures, the argmax rule, determinism and the fit time, input rules, cheap imports."""

from __future__ import annotations

import subprocess
import sys
import time
from collections.abc import Callable
from functools import cache
from typing import Any

import numpy as np
import pytest

from pipeline.errors import UserError
from pipeline.features.resample import flatten
from pipeline.models.baselines import (
    DtwNearestNeighbour,
    MiniRocket,
    as_series,
)
from pipeline.models.forest import RandomForest
from pipeline.models.svm import GestureSVM, OnnxClassifier

SG_LABELS = np.array(["stop", "abort", "select", "attention", "validate", "init", "left", "right"], dtype=object)
DG_LABELS = np.array(["circle", "wave", "push", "pull"])
SG_D, CHANNELS, ETA = 30, 12, 42

Data = tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]


def sg_data(n_train: int, n_test: int, seed: int = 0) -> Data:
    """8 Gaussian classes in 30-d, means N(0, 1) apart, unit noise: train and test, per class."""
    rng = np.random.default_rng(seed)
    means = rng.normal(size=(len(SG_LABELS), SG_D))

    def draw(n: int) -> tuple[np.ndarray, np.ndarray]:
        c = np.repeat(np.arange(len(SG_LABELS)), n)
        return means[c] + rng.normal(size=(len(c), SG_D)), SG_LABELS[c]

    return *draw(n_train), *draw(n_test)


def dg_data(n_train: int, n_test: int, seed: int = 0) -> Data:
    """4 classes of 12-channel x 42-frame curves, flattened frame-major. Each channel is two
    sinusoids shared by all classes up to N(0, 0.45) phase shifts per class; every sample gets
    a monotone time warp t + w sin(pi t) / pi, |w| < 0.8, a 10 % gain and N(0, 0.5) noise."""
    rng = np.random.default_rng(seed)
    k = len(DG_LABELS)
    freq = rng.uniform(0.5, 1.5, (CHANNELS, 2))
    amp = rng.uniform(0.3, 1.0, (CHANNELS, 2))
    phase = rng.uniform(0, 2 * np.pi, (CHANNELS, 2)) + rng.normal(0, 0.45, (k, CHANNELS, 2))
    t = np.linspace(0.0, 1.0, ETA)

    def draw(n: int) -> tuple[np.ndarray, np.ndarray]:
        c = np.repeat(np.arange(k), n)
        tau = t + rng.uniform(-0.8, 0.8, (len(c), 1)) * np.sin(np.pi * t) / np.pi
        waves = amp[..., None] * np.sin(2 * np.pi * freq[..., None] * tau[:, None, None, :] + phase[c][..., None])
        x = waves.sum(axis=2) * rng.normal(1.0, 0.1, (len(c), 1, 1)) + rng.normal(0.0, 0.5, (len(c), CHANNELS, ETA))
        return x.transpose(0, 2, 1).reshape(len(c), -1), DG_LABELS[c]

    return *draw(n_train), *draw(n_test)


#: name -> (factory, data kind)
MODELS: dict[str, tuple[Callable[[], Any], str]] = {
    "svm-sg": (GestureSVM, "sg"),
    "svm-dg": (GestureSVM, "dg"),
    "rf-sg": (RandomForest, "sg"),
    "dtw-dg": (DtwNearestNeighbour, "dg"),
    "minirocket-dg": (MiniRocket, "dg"),
}
CLASSES = [GestureSVM, RandomForest, DtwNearestNeighbour, MiniRocket]


@cache
def data(kind: str) -> Data:
    return sg_data(30, 50) if kind == "sg" else dg_data(30, 50)


@cache
def fitted(name: str) -> Any:
    factory, kind = MODELS[name]
    x, y, _, _ = data(kind)
    return factory().fit(x, y)


@pytest.mark.parametrize("name", MODELS)
def test_held_out_accuracy_above_90_percent(name):
    _, _, xt, yt = data(MODELS[name][1])
    accuracy = np.mean(fitted(name).predict(xt) == yt)
    assert accuracy > 0.9, f"{name}: {accuracy:.3f}"


@pytest.mark.parametrize("name", MODELS)
def test_probabilities_and_the_argmax_rule(name):
    model = fitted(name)
    _, y, xt, _ = data(MODELS[name][1])
    proba = model.predict_proba(xt)
    assert proba.dtype == np.float64 and proba.shape == (len(xt), len(model.classes_))
    assert (proba >= 0).all() and np.allclose(proba.sum(axis=1), 1.0)
    np.testing.assert_array_equal(model.predict(xt), model.classes_[proba.argmax(axis=1)])
    np.testing.assert_array_equal(model.classes_, np.unique(y))


@pytest.mark.parametrize("name", MODELS)
def test_same_seed_same_output_and_the_fit_timed(name):
    factory, kind = MODELS[name]
    x, y, xt, _ = data(kind)
    start = time.perf_counter()
    model = factory().fit(x, y)
    elapsed = time.perf_counter() - start
    np.testing.assert_array_equal(model.predict_proba(xt), fitted(name).predict_proba(xt))
    assert 0 < model.fit_seconds_ <= elapsed  # this fit's own time, inside the call that made it


@pytest.mark.parametrize("cls", CLASSES)
def test_two_classes(cls):
    x, y, xt, yt = data("sg" if cls in (GestureSVM, RandomForest) else "dg")
    train, test = np.isin(y, y[[0, -1]]), np.isin(yt, y[[0, -1]])
    model = (MiniRocket(n_kernels=840) if cls is MiniRocket else cls()).fit(x[train], y[train])
    proba = model.predict_proba(xt[test])
    assert proba.shape == (test.sum(), 2) and np.allclose(proba.sum(axis=1), 1.0)
    assert np.mean(model.predict(xt[test]) == yt[test]) > 0.9
    if cls is MiniRocket:
        features = model.scaler_.transform(model.transform_.transform(as_series(xt[test], CHANNELS)))
        np.testing.assert_array_equal(model.predict(xt[test]), model.classes_[model.ridge_.predict(features)])


def test_the_seed_matters():
    x, y, xt, _ = data("sg")
    assert not np.array_equal(RandomForest(seed=1).fit(x, y).predict_proba(xt), fitted("rf-sg").predict_proba(xt))


def test_svm_is_the_medium_gaussian():
    svc = fitted("svm-dg").svc_
    assert svc.kernel == "rbf" and svc.C == 1.0 and svc.gamma == pytest.approx(1 / (CHANNELS * ETA))


@pytest.mark.parametrize("name", ["svm-sg", "svm-dg"])
def test_onnx_matches_scikit_learn(name):
    svm = fitted(name)
    _, _, xt, _ = data(MODELS[name][1])
    onnx = OnnxClassifier(svm.to_onnx(), svm.classes_)
    expected, got = svm.predict_proba(xt), onnx.predict_proba(xt)
    assert got.dtype == np.float64 and np.allclose(got.sum(axis=1), 1.0)
    np.testing.assert_allclose(got, expected, atol=1e-5)
    np.testing.assert_array_equal(got.argmax(axis=1), expected.argmax(axis=1))
    np.testing.assert_array_equal(onnx.predict(xt), svm.predict(xt))
    assert svm.to_onnx() == svm.to_onnx()


def test_onnx_classifier_rules():
    svm = fitted("svm-sg")
    model = svm.to_onnx()
    with pytest.raises(UserError, match="not a readable ONNX model"):
        OnnxClassifier(b"not onnx", svm.classes_)
    with pytest.raises(UserError, match="8 probabilities for 3 classes"):
        OnnxClassifier(model, ["a", "b", "c"])
    with pytest.raises(UserError, match="trained on 30 features"):
        OnnxClassifier(model, svm.classes_).predict_proba(np.zeros((2, 31)))


def good(cls: type) -> tuple[np.ndarray, np.ndarray]:
    x, y, _, _ = data("sg" if cls in (GestureSVM, RandomForest) else "dg")
    return x[::10], y[::10]


@pytest.mark.parametrize("cls", CLASSES)
def test_bad_training_input(cls):
    x, y = good(cls)
    with pytest.raises(UserError, match="expected"):
        cls().fit(x, y[:-1])
    with pytest.raises(UserError, match="at least 2 classes"):
        cls().fit(x, np.full(len(x), "stop"))
    nan = x.copy()
    nan[3, 5] = np.nan
    with pytest.raises(UserError, match="NaN or inf"):
        cls().fit(nan, y)
    with pytest.raises(UserError, match="non-empty"):
        cls().fit(x[:0], y[:0])


@pytest.mark.parametrize("cls", CLASSES)
def test_bad_prediction_input(cls):
    x, y = good(cls)
    model = cls().fit(x, y)
    nan = x.copy()
    nan[0, 0] = np.inf
    with pytest.raises(UserError, match="NaN or inf"):
        model.predict(nan)
    with pytest.raises(UserError, match="trained on"):
        model.predict_proba(x[:, :-CHANNELS])
    with pytest.raises(RuntimeError, match="not fitted"):
        cls().predict(x)


def test_dg_vectors_are_read_back_as_series():
    frames = np.random.default_rng(0).normal(size=(2, ETA, CHANNELS))
    flat = np.stack([flatten(z) for z in frames])
    np.testing.assert_array_equal(as_series(flat, CHANNELS), frames.transpose(0, 2, 1))


@pytest.mark.parametrize("cls", [DtwNearestNeighbour, MiniRocket])
def test_dg_vectors_are_whole_frames(cls):
    x, y = good(cls)
    with pytest.raises(UserError, match="whole number of 12-channel frames"):
        cls().fit(x[:, :-1], y)


def test_dg_parameters():
    x, y = good(MiniRocket)
    with pytest.raises(UserError, match="MiniRocket needs at least 9 frames"):
        MiniRocket().fit(x[:, :8 * CHANNELS], y)
    with pytest.raises(UserError, match="DTW window"):
        DtwNearestNeighbour(window=1.5).fit(x, y)


def test_imports_are_cheap():
    """The runtime loads a stored SVM without scikit-learn; aeon and scikit-learn are imported when used."""
    code = ("import sys, pipeline.models.svm, pipeline.models.baselines; "
            "assert not {'sklearn', 'skl2onnx', 'onnxruntime', 'aeon'} & set(sys.modules)")
    subprocess.run([sys.executable, "-c", code], check=True)

