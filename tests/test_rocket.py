"""The MiniRocket head: its ONNX transform against aeon's, its probabilities against the scikit-learn
pipeline, stored, exported and run from a bundle without aeon or scikit-learn, and refused for SGs."""

from __future__ import annotations

import shutil
import subprocess
import sys

import numpy as np
import onnxruntime as ort
import pytest
from aeon.transformations.collection.convolution_based import MiniRocket as Transform
from conftest import ROOT, invoke_hri, run_steps
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays
from onnx import TensorProto, helper

from pipeline import datasets
from pipeline.bundle.load import load, read_manifest
from pipeline.errors import UserError
from pipeline.models import store
from pipeline.models.baselines import MiniRocket, as_series
from pipeline.models.onnxgraph import Graph
from pipeline.models.rocket import KERNEL, features_graph
from pipeline.models.svm import OnnxClassifier
from pipeline.training import TrainParams, labels, make_model

SMALL = 84 * 4  # kernels: four features per kernel, over up to four dilations


def onnx_features(transform: Transform, x: np.ndarray, eta: int, channels: int) -> np.ndarray:
    """:func:`features_graph` alone, run by ONNX Runtime on the frame-major vectors ``x``."""
    g = Graph()
    out = features_graph(g, "features", transform.parameters, transform._indices, eta, channels)
    graph = helper.make_graph(g.nodes, "features", [helper.make_tensor_value_info("features", TensorProto.DOUBLE, ["n", eta * channels])],
                              [helper.make_tensor_value_info(out, TensorProto.DOUBLE, None)], g.initializers)
    model = helper.make_model(graph, opset_imports=[helper.make_opsetid("", 21)])
    return ort.InferenceSession(model.SerializeToString(), providers=["CPUExecutionProvider"]).run(None, {"features": x})[0]


def lengths(transform: Transform, eta: int) -> np.ndarray:
    """Each feature's count of convolution values (L): all eta, or the middle only (aeon's alternating padding)."""
    _, _, dilations, per_dilation, _ = transform.parameters
    out = []
    for j, (d, n_f) in enumerate(zip(dilations, per_dilation)):
        for k in range(84):
            out += [eta - (KERNEL - 1) * d if (j + k) % 2 else eta] * n_f
    return np.array(out, dtype=float)


@st.composite
def series(draw) -> tuple[np.ndarray, int, int]:
    channels, eta, n = draw(st.integers(1, 4)), draw(st.integers(9, 20)), draw(st.integers(2, 5))
    # a few values only, zeros and repeats among them: constant stretches make the convolutions equal to biases (ties)
    values = st.one_of(st.sampled_from([0.0, 1.0, -0.5, 0.25]), st.floats(-1, 1, allow_nan=False, width=32))
    return draw(arrays(np.float64, (n, eta * channels), elements=values)), eta, channels


@given(series(), st.integers(0, 3))
@settings(max_examples=25, deadline=None)
def test_the_onnx_features_are_aeons(data, seed):
    x, eta, channels = data
    transform = Transform(n_kernels=SMALL, n_jobs=1, random_state=seed).fit(as_series(x, channels))
    want = transform.transform(as_series(x, channels)).astype(np.float64)
    got = onnx_features(transform, x, eta, channels)
    assert got.shape == want.shape == (len(x), transform.parameters[-1].size)
    # the sums are aeon's, in float32 and aeon's order (bit for bit on the CPUs tried); a tie decided
    # otherwise (a convolution value on a bias) would move a feature by one count, 1 / L, and only rarely
    moved = np.abs(got - want) * lengths(transform, eta)
    assert np.allclose(moved[moved > 0], 1.0) and (moved > 0).mean() <= 0.01


def gestures(n: int, k: int, seed: int, eta: int = 12, channels: int = 3) -> tuple[np.ndarray, np.ndarray]:
    """Noisy sines of ``k`` frequencies, one class each."""
    rng = np.random.default_rng(seed)
    y = rng.integers(0, k, n)
    t = np.linspace(0, 1, eta)[:, None]
    x = np.stack([np.sin(2 * np.pi * (c + 1) * t + rng.normal(0, 0.3, channels)) + rng.normal(0, 0.2, (eta, channels))
                  for c in y]).reshape(n, -1)
    return x, np.array([f"G{c}" for c in y])


@pytest.mark.parametrize("k", [2, 3])
def test_the_onnx_head_gives_the_pipelines_probabilities(k):
    x, y = gestures(40, k, seed=0)
    xt, _ = gestures(30, k, seed=1)
    model = MiniRocket(n_kernels=SMALL, eta_channels=3).fit(x, y)
    onnx = OnnxClassifier(model.to_onnx(), model.classes_)
    want = model.predict_proba(xt)
    assert want.shape == (30, k) and model.onnx_max_diff_ <= 1e-6
    np.testing.assert_allclose(onnx.predict_proba(xt), want, rtol=0, atol=1e-6)
    assert (onnx.predict(xt) == model.predict(xt)).all()
    assert len(set(model.predict(xt))) == k  # it is not one class everywhere


def test_a_rocket_head_is_for_dgs_only(gesture_workspace, tmp_path):
    with pytest.raises(UserError, match="rocket heads classify DG series"):
        make_model("sg", "rocket", TrainParams())
    shutil.copytree(gesture_workspace, tmp_path / "ws")
    code, out, err = invoke_hri("train", "--subjects", "A,B", "--model", "rocket", cwd=tmp_path / "ws")
    errors = [line for line in err.splitlines() if "error" in line or "Traceback" in line]
    assert code == 1 and errors == ["hri: error: rocket heads classify DG series; use mlp or svm for SGs"]


@pytest.fixture(scope="module")
def rocket_ws(gesture_workspace, tmp_path_factory):
    root = tmp_path_factory.mktemp("rocket") / "ws"
    shutil.copytree(gesture_workspace, root)
    (root / "artifacts/datasets/sg.parquet").unlink()  # a DG workspace: rocket heads are for DGs
    run_steps(root, ("train", "--subjects", "A,B", "--model", "rocket"), ("export", "--model", "rocket"))
    return root


def test_the_bundle_runs_the_stored_rocket_head(rocket_ws):
    path = rocket_ws / "artifacts/bundles/hri-1.0.0.onnx"
    manifest = read_manifest(path)
    assert manifest["heads"]["dg"]["method"] == "rocket" and manifest["parity"]["dg"]["max_abs_diff"] <= 1e-5
    heads, _ = store.load(rocket_ws / "artifacts/models")
    head = heads[("dg", "rocket")]
    assert isinstance(head.model, OnnxClassifier)  # stored as ONNX, run by ONNX Runtime
    bundle = load(path)
    bundle.verify()
    ds = datasets.load(rocket_ws / "artifacts/datasets/dg.parquet")
    x = ds.x.astype(np.float32)
    np.testing.assert_allclose(bundle.predict_proba("dg", x), head.predict_proba(x.astype(np.float64)), rtol=0, atol=1e-5)
    predicted, _ = bundle.predict("dg", x)
    assert (predicted == head.predict(x.astype(np.float64))).all() and (predicted == labels(ds)).mean() > 0.8


def test_the_runtime_runs_a_rocket_bundle_without_aeon_or_scikit_learn(rocket_ws):
    blocked = "; ".join(f"sys.modules[{m!r}] = None" for m in ("aeon", "sklearn", "skl2onnx", "numba", "torch"))
    code = (f"import sys; {blocked}\nfrom pipeline.runtime import load_bundle\n"
            f"b = load_bundle({str(rocket_ws / 'artifacts/bundles/hri-1.0.0.onnx')!r}); print(b.verify()['dg'] <= 1e-5)")
    proc = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True, check=False, timeout=60,
                          env={"PYTHONPATH": str(ROOT), "PATH": "/usr/bin:/bin"})
    assert proc.returncode == 0 and proc.stdout == "True\n", proc.stderr
