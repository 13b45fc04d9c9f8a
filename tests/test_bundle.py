"""Bundles: export with parity, manifest and versions, inspect/verify, refusals, a runtime without training."""

import json
import shutil
import subprocess
import sys

import numpy as np
import onnx
import pytest
from conftest import FLOAT32_ROUNDING, ROOT, invoke_hri

from pipeline import datasets
from pipeline.bundle import export
from pipeline.bundle import manifest as mf
from pipeline.bundle.load import load, read_manifest
from pipeline.errors import UserError
from pipeline.fileio import sha256_file
from pipeline.models import store
from pipeline.training import labels


@pytest.fixture(scope="module")
def ws(trained_workspace, tmp_path_factory):
    root = tmp_path_factory.mktemp("bundle") / "ws"
    shutil.copytree(trained_workspace, root)
    code, out, err = invoke_hri("export", cwd=root)
    assert code == 0, err
    assert out.strip().splitlines()[-1].endswith("hri-1.0.0.onnx")
    return root


@pytest.fixture(scope="module")
def bundle_path(ws):
    return ws / "artifacts/bundles/hri-1.0.0.onnx"


def test_one_graph_two_heads_with_dynamic_batch_and_onnx_metadata(bundle_path):
    model = onnx.load(bundle_path)
    onnx.checker.check_model(model, full_check=True)
    inputs = {i.name: [d.dim_param or d.dim_value for d in i.type.tensor_type.shape.dim] for i in model.graph.input}
    outputs = {o.name: [d.dim_param or d.dim_value for d in o.type.tensor_type.shape.dim] for o in model.graph.output}
    assert set(inputs) == {"sg_features", "dg_features"} and inputs["sg_features"][1] == 30 and inputs["dg_features"][1] == 504
    assert isinstance(inputs["sg_features"][0], str)  # dynamic batch
    assert set(outputs) == {"sg_probabilities", "dg_probabilities"} and outputs["sg_probabilities"][1] == 8
    assert model.model_version == 1_000_000 and model.producer_name == "hri" and "SG" in model.doc_string
    assert {p.key for p in model.metadata_props} == {mf.KEY}


def test_manifest_describes_the_bundle(ws, bundle_path):
    m = read_manifest(bundle_path)
    assert m["format"] == "hri-bundle" and m["format_version"] == mf.FORMAT_VERSION and m["version"] == "1.0.0"
    assert m["heads"]["sg"]["labels"] == [f"SG{i}" for i in range(1, 9)] and m["heads"]["dg"]["method"] == "mlp"
    sg = datasets.load(ws / "artifacts/datasets/sg.parquet")
    assert m["layout"] == sg.meta["layout"] and m["feature_spec"]["eta"] == 42
    assert m["training"]["subjects"] == ["A", "B"]
    assert m["training"]["datasets"]["sg"] == sha256_file(ws / "artifacts/datasets/sg.parquet")
    assert m["segmentation"]["w"] == 20 and m["segmentation"]["k_s"] == 3.0
    assert {"hri", "torch", "onnxruntime"} <= set(m["producer"])
    assert len(m["reference"]["sg"]["inputs"]) == 8 and len(m["reference"]["dg"]["probabilities"]) == 4
    assert m["parity"]["sg"]["samples"] == len(sg.x) - int(np.isin(sg.columns["subject"], ["A", "B"]).sum())
    assert m["parity"]["sg"]["max_abs_diff"] <= export.PARITY_TOLERANCE
    assert len(m[mf.HASH_FIELD]) == 64


def test_runtime_gives_the_heads_probabilities_and_decisions(ws, bundle_path):
    heads, _ = store.load(ws / "artifacts/models")
    bundle = load(bundle_path)
    for kind in ("sg", "dg"):
        ds = datasets.load(ws / f"artifacts/datasets/{kind}.parquet")
        x = ds.x.astype(np.float32)
        want = heads[(kind, "mlp")].predict_proba(x.astype(np.float64))
        got = bundle.predict_proba(kind, x)
        assert np.abs(got - want).max() <= FLOAT32_ROUNDING  # float64 inside, as trained: only the output's rounding
        predicted, confidence = bundle.predict(kind, x)
        assert (predicted == heads[(kind, "mlp")].predict(x.astype(np.float64))).all()
        assert np.allclose(confidence, got.max(axis=1))
        assert (predicted == labels(ds)).mean() > 0.8
        one, _ = bundle.predict(kind, x[0])  # a single vector is a batch of one
        assert one[0] == predicted[0]
    with pytest.raises(UserError, match="takes 30 features"):
        bundle.predict_proba("sg", np.zeros((1, 29)))


def test_versions_bump_and_nothing_is_overwritten(ws):
    before = sha256_file(ws / "artifacts/bundles/hri-1.0.0.onnx")
    code, out, err = invoke_hri("export", "--model", "svm", cwd=ws)
    assert code == 0, err
    assert out.strip().endswith("hri-1.0.1.onnx") and read_manifest(ws / "artifacts/bundles/hri-1.0.1.onnx")["heads"]["sg"]["method"] == "svm"
    code, _, err = invoke_hri("export", "--version", "1.0.0", cwd=ws)
    assert code == 1 and "exists" in err and len(err.strip().splitlines()) == 1
    assert sha256_file(ws / "artifacts/bundles/hri-1.0.0.onnx") == before
    code, _, err = invoke_hri("export", "--version", "v2", cwd=ws)
    assert code == 1 and "MAJOR.MINOR.PATCH" in err
    folder = ws / "artifacts/bundles"
    draft = read_manifest(folder / "hri-1.0.0.onnx")
    assert mf.next_version(folder, draft, read_manifest) == "1.0.2"
    changed = {**draft, "layout": {**draft["layout"], "rate_hz": 50.0}}
    assert mf.next_version(folder, changed, read_manifest) == "1.1.0"  # a new interface is a minor bump


def test_inspect_and_verify(ws, bundle_path):
    code, out, err = invoke_hri("bundle", "inspect", bundle_path, cwd=ws)
    assert code == 0, err
    assert "hri bundle 1.0.0" in out and "SG1" in out and "technaid-5" in out and "eta' = 42" in out
    code, out, err = invoke_hri("bundle", "inspect", bundle_path, "--json", cwd=ws)
    assert code == 0 and json.loads(out) == read_manifest(bundle_path)
    code, out, err = invoke_hri("bundle", "verify", bundle_path, cwd=ws)
    assert code == 0 and "ok" in out and "content hash matches" in out, err


def _rewrite(src, dst, change):
    """A copy of a bundle with its manifest changed by ``change`` and the hash made consistent again."""
    model = onnx.load(src)
    m = json.loads(model.metadata_props[0].value)
    change(m)
    model.metadata_props[0].value = mf.canonical({**m, mf.HASH_FIELD: ""})
    model.metadata_props[0].value = mf.canonical({**m, mf.HASH_FIELD: mf.content_hash(model)})
    dst.write_bytes(model.SerializeToString())
    return dst


def test_a_changed_byte_anywhere_is_refused(bundle_path, tmp_path):
    data = bundle_path.read_bytes()
    text_at = data.index(b'"format":"hri-bundle"')
    weights_at = len(data) // 3
    offsets = [0, 5, weights_at, text_at + 3, len(data) - 10] + list(np.random.default_rng(0).integers(0, len(data), 25))
    for offset in offsets:
        broken = bytearray(data)
        broken[offset] ^= 0x20
        path = tmp_path / f"flip-{offset}.onnx"
        path.write_bytes(bytes(broken))
        with pytest.raises(UserError, match=r"flip-\d+\.onnx"):
            load(path).verify()
    code, _, err = invoke_hri("bundle", "verify", tmp_path / f"flip-{weights_at}.onnx")
    assert code == 1 and "content hash mismatch" in err and len(err.strip().splitlines()) == 1


def test_unknown_format_version_and_a_wrong_reference_are_refused(bundle_path, tmp_path):
    future = _rewrite(bundle_path, tmp_path / "future.onnx", lambda m: m.update(format_version=99))
    with pytest.raises(UserError, match="format version 99 is not supported"):
        load(future)
    def poison(m):
        m["reference"]["dg"]["probabilities"][0] = [0.25] * 4
    wrong = _rewrite(bundle_path, tmp_path / "wrong.onnx", poison)
    with pytest.raises(UserError, match="does not reproduce its reference outputs"):
        load(wrong).verify()


def test_files_that_are_not_bundles_are_refused(ws, tmp_path, technaid_file):
    text = tmp_path / "notes.onnx"
    text.write_text("these are not the weights you are looking for\n")
    empty = tmp_path / "empty.onnx"
    empty.write_bytes(b"")
    for path, needle in [(text, "not an ONNX model"), (empty, "not an ONNX model"), (technaid_file.path, "not an ONNX model"),
                         (ws / "artifacts/models/sg-svm.onnx", "not an hri bundle"), (tmp_path / "missing.onnx", "not found")]:
        with pytest.raises(UserError, match=needle):
            load(path)
        code, _, err = invoke_hri("bundle", "verify", path)
        assert code == 1 and needle in err and len(err.strip().splitlines()) == 1


def test_a_source_with_another_layout_is_refused(bundle_path):
    from pipeline.layout import load_layout

    bundle = load(bundle_path)
    bundle.check_layout(load_layout("technaid-5").to_dict(), "the simulator")
    other = {**bundle.manifest["layout"], "name": "wrist", "rate_hz": 62.5}
    with pytest.raises(UserError, match="trained on layout 'technaid-5', but replay:x.mcap has layout 'wrist'.*rate_hz"):
        bundle.check_layout(other, "replay:x.mcap")


def test_export_refuses_a_bundle_that_disagrees_with_its_heads(ws):
    heads, _ = store.load(ws / "artifacts/models")
    chosen = {k: heads[(k, "mlp")] for k in ("sg", "dg")}
    ds = {k: datasets.load(ws / f"artifacts/datasets/{k}.parquet") for k in ("sg", "dg")}
    held_out = {k: (d.x[:20], labels(d)[:20]) for k, d in ds.items()}
    info = {"layout": ds["sg"].meta["layout"], "feature_spec": ds["sg"].meta["spec"]}
    data, m = export.build(chosen, held_out, info, "3.0.0")
    assert m["parity"]["dg"]["samples"] == 20
    honest = chosen["dg"].predict_proba
    chosen["dg"].predict_proba = lambda x: honest(x) + np.array([1e-3, -1e-3, 0, 0])  # torch says otherwise
    with pytest.raises(UserError, match="export refused: the DG mlp head differs in ONNX Runtime by up to 1.00e-03"):
        export.build(chosen, held_out, info, "3.0.1")


def test_the_runtime_runs_a_bundle_without_the_training_stack(bundle_path):
    code = ("import sys; from pipeline.runtime import load_bundle; b = load_bundle(sys.argv[1]); b.verify(); "
            "import numpy as np; print(b.predict('dg', np.zeros((2, 504)))[0].tolist()); "
            "heavy = {'torch', 'sklearn', 'deap', 'pandas', 'skl2onnx', 'aeon'} & set(sys.modules); "
            "assert not heavy, heavy")
    proc = subprocess.run([sys.executable, "-c", code, str(bundle_path)], capture_output=True, text=True, cwd=ROOT, timeout=120)
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.startswith("['DG")


def test_every_head_hri_stores_is_a_method_a_bundle_may_hold():
    """The bundle schema (light: the runtime reads it) lists its methods apart from pipeline.training."""
    from pipeline.bundle.schema import METHODS
    from pipeline.models.store import ONNX, TORCH
    from pipeline.training import STORABLE

    assert set(METHODS) == set(STORABLE) == set(TORCH + ONNX)
