"""The random forest head: window statistics (numpy and ONNX), the forest's ONNX form stored and
loaded, exported into a bundle with parity, and its rows in hri eval."""

from __future__ import annotations

import shutil

import numpy as np
import onnx
import onnxruntime as ort
import pytest
from conftest import invoke_hri, run_steps
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays
from onnx import TensorProto, helper

from pipeline import datasets
from pipeline.bundle.load import load, read_manifest
from pipeline.errors import UserError
from pipeline.evaluation.classification import _methods
from pipeline.features.stats import PERCENTILES, WindowStats
from pipeline.models import store
from pipeline.models.forest import stats_graph
from pipeline.models.onnxgraph import Graph
from pipeline.training import TrainParams, fit_head, labels

finite = st.floats(-1e3, 1e3, allow_nan=False, width=64)


def literal(x: np.ndarray, channels: int, diff: bool, segments: int) -> np.ndarray:
    """WindowStats spelled out: one sample, one channel, one statistic at a time."""
    rows = []
    for sample in x:
        frames = sample.reshape(-1, channels)
        sources = [frames, frames[1:] - frames[:-1]] if diff else [frames]
        row = []
        for s in sources:
            columns = [s[:, c] for c in range(channels)]
            row += [v.sum() / len(v) for v in columns]
            row += [np.sqrt(((v - v.sum() / len(v)) ** 2).sum() / len(v)) for v in columns]
            for q in PERCENTILES:
                row += [np.percentile(v, q, method="nearest") for v in columns]
        for part in np.array_split(frames, segments):
            row += [part[:, c].sum() / len(part) for c in range(channels)]
        rows.append(row)
    return np.array(rows)


@st.composite
def vectors(draw) -> tuple[np.ndarray, int]:
    channels, frames, n = draw(st.integers(1, 4)), draw(st.integers(6, 12)), draw(st.integers(1, 4))
    return draw(arrays(np.float64, (n, frames * channels), elements=finite)), channels


@given(vectors(), st.booleans(), st.integers(1, 6))
@settings(max_examples=40, deadline=None)
def test_window_stats_are_the_literal_statistics(data, diff, segments):
    x, channels = data
    stats = WindowStats(channels, diff=diff, segments=segments)
    got = stats.fit_transform(x)
    assert got.shape == (len(x), stats.n_features())
    assert np.allclose(got, literal(x, channels, diff, segments), rtol=1e-12, atol=1e-9)


def test_window_stats_refuse_partial_frames_and_a_single_frame():
    with pytest.raises(UserError, match="whole number of 3-channel frames"):
        WindowStats(3).fit(np.zeros((2, 7)))
    with pytest.raises(UserError, match=r"need at least 6 frames \(6 parts, a first difference\), got 5"):
        WindowStats(3).fit(np.zeros((2, 15)))
    with pytest.raises(UserError, match="need at least 2 frames"):
        WindowStats(3, segments=1).fit(np.zeros((2, 3)))
    assert WindowStats(3, diff=False, segments=1).fit_transform(np.ones((2, 3))).shape == (2, 30)


def _run_stats_graph(stats: WindowStats, x: np.ndarray) -> np.ndarray:
    g = Graph()
    out = stats_graph(g, "x", stats, x.shape[1])
    graph = helper.make_graph(g.nodes, "stats", [helper.make_tensor_value_info("x", TensorProto.DOUBLE, ["n", x.shape[1]])],
                              [helper.make_tensor_value_info(out, TensorProto.DOUBLE, ["n", stats.n_features()])], g.initializers)
    model = helper.make_model(graph, opset_imports=[helper.make_opsetid("", 21)])
    onnx.checker.check_model(model, full_check=True)
    session = ort.InferenceSession(model.SerializeToString(), providers=["CPUExecutionProvider"])
    return session.run(None, {"x": x})[0]


@given(vectors(), st.booleans(), st.integers(1, 6))
@settings(max_examples=15, deadline=None)
def test_the_onnx_statistics_are_window_stats(data, diff, segments):
    x, channels = data
    stats = WindowStats(channels, diff=diff, segments=segments)
    assert np.abs(_run_stats_graph(stats, x) - stats.transform(x)).max() <= 1e-9


def synthetic(kind: str, n: int = 160, seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """Four classes told apart by the level of one channel (SG: one feature) for DGs of 42 x 6."""
    rng = np.random.default_rng(seed)
    y = np.array(["G1", "G2", "G3", "G4"])[np.arange(n) % 4]
    x = rng.normal(size=(n, 30 if kind == "sg" else 42 * 6))
    x[:, slice(0, 1) if kind == "sg" else slice(0, None, 6)] += 4.0 * (np.arange(n) % 4)[:, None]
    return x, y


@pytest.mark.parametrize("kind", ["sg", "dg"])
def test_a_stored_forest_is_onnx_and_gives_the_fitted_ones_probabilities(kind, tmp_path):
    x, y = synthetic(kind)
    head = fit_head(kind, "rf", x, y, TrainParams(seed=3), eta=42)
    store.save([head], tmp_path, {"subjects": ["A"]})
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted([f"{kind}-rf.onnx", f"{kind}-rf.scaler.json", "training.json"])
    loaded, record = store.load(tmp_path)
    assert record["heads"][0]["onnx_max_diff"] <= 1e-5
    xt, yt = synthetic(kind, 80, seed=1)
    want, got = head.predict_proba(xt), loaded[(kind, "rf")].predict_proba(xt)
    assert np.abs(got - want).max() <= 1e-5
    assert (loaded[(kind, "rf")].predict(xt) == head.predict(xt)).all() and (head.predict(xt) == yt).mean() > 0.9
    assert not np.array_equal(fit_head(kind, "rf", x, y, TrainParams(seed=4), eta=42).predict_proba(xt), want)  # seeded


def test_the_conversion_check_refuses_a_differing_forest():
    x, y = synthetic("dg", 40)
    head = fit_head("dg", "rf", x, y, TrainParams(), eta=42)
    with pytest.raises(UserError, match="the random forest's ONNX form differs from scikit-learn by .* on its training samples"):
        head.model.to_onnx(tolerance=-1.0)


def test_rf_is_a_head_and_a_baseline_once():
    assert _methods("dg", ("mlp", "rf"), True) == ("mlp", "rf", "dtw", "minirocket")
    assert _methods("sg", ("rf",), True) == ("rf",) and _methods("dg", ("rf",), False) == ("rf",)


@pytest.fixture(scope="module")
def forest_ws(gesture_workspace, tmp_path_factory):
    root = tmp_path_factory.mktemp("forest") / "ws"
    shutil.copytree(gesture_workspace, root)
    run_steps(root, ("train", "--subjects", "A,B", "--model", "rf"), ("export", "--model", "rf"))
    return root


def test_the_bundle_runs_the_stored_forests(forest_ws):
    path = forest_ws / "artifacts/bundles/hri-1.0.0.onnx"
    manifest = read_manifest(path)
    assert {k: h["method"] for k, h in manifest["heads"].items()} == {"sg": "rf", "dg": "rf"}
    assert all(p["max_abs_diff"] <= 1e-5 for p in manifest["parity"].values())
    heads, _ = store.load(forest_ws / "artifacts/models")
    bundle = load(path)
    bundle.verify()
    for kind in ("sg", "dg"):
        ds = datasets.load(forest_ws / f"artifacts/datasets/{kind}.parquet")
        x = ds.x.astype(np.float32)
        want = heads[(kind, "rf")].predict_proba(x.astype(np.float64))
        assert np.abs(bundle.predict_proba(kind, x) - want).max() <= 1e-5
        predicted, _ = bundle.predict(kind, x)
        assert (predicted == heads[(kind, "rf")].predict(x.astype(np.float64))).all()
        assert (predicted == labels(ds)).mean() > 0.8


def test_eval_has_rf_rows_for_both_kinds(forest_ws):
    code, out, err = invoke_hri("eval", "--methods", "rf", "--no-baselines", "--train", "A,B", cwd=forest_ws)
    assert code == 0, err
    report = (forest_ws / "artifacts/reports/eval.md").read_text()
    accuracy = report.split("## Accuracy")[1].split("##")[0]
    assert [line.split("|")[1].strip() for line in accuracy.splitlines() if line.startswith("| ") and "RF" in line] == ["SG RF", "DG RF"]
    assert "RF: a random forest on the SG vector as it is" in report
