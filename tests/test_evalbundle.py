"""``hri eval --bundle``: the deployed file's own heads scored; the manifest's evaluation is theirs."""

import json
import shutil

import numpy as np
import onnx
import onnxruntime as ort
import pytest
from conftest import invoke_hri
from onnx import helper

from pipeline import datasets
from pipeline.bundle import manifest as mf
from pipeline.bundle.load import load, read_manifest
from pipeline.evaluation import bundled
from pipeline.errors import UserError
from pipeline.evaluation.metrics import confusion, wilson
from pipeline.training import labels, select


@pytest.fixture(scope="module")
def ws(trained_workspace, tmp_path_factory):
    """The trained workspace (A, B trained; C held out) with its MLP bundle hri-1.0.0.onnx."""
    root = tmp_path_factory.mktemp("evalbundle") / "ws"
    shutil.copytree(trained_workspace, root)
    code, out, err = invoke_hri("export", "--version", "1.0.0", cwd=root)
    assert code == 0, err
    assert "evaluation: bundle heads on held-out subjects C: SG" in out
    return root


BUNDLE = "artifacts/bundles/hri-1.0.0.onnx"


def _eval(ws, *args):
    code, out, err = invoke_hri("eval", "--bundle", BUNDLE, *args, cwd=ws)
    assert code == 0, err
    return json.loads((ws / "artifacts/reports/eval-bundle-1.0.0.json").read_text()), out, err


def test_the_figures_are_the_bundle_graphs_own(ws):
    result, out, err = _eval(ws, "--subjects", "C")
    assert result["mode"] == "bundle" and result["subjects"] == ["C"] and err == ""
    assert out.startswith(f"bundle 1.0.0 ({BUNDLE}, sha256 {read_manifest(ws / BUNDLE)['content_sha256'][:16]}…)")
    session = ort.InferenceSession(str(ws / BUNDLE), providers=["CPUExecutionProvider"])  # the file, not hri's loader
    x = {k: datasets.load(ws / f"artifacts/datasets/{k}.parquet") for k in ("sg", "dg")}
    rows = {k: select(ds, ["C"]) for k, ds in x.items()}
    probabilities = session.run(None, {f"{k}_features": ds.x[rows[k]].astype(np.float32) for k, ds in x.items()})
    for (kind, ds), p in zip(x.items(), probabilities):
        names = read_manifest(ws / BUNDLE)["heads"][kind]["labels"]
        truth, decided = labels(ds)[rows[kind]], np.asarray(names)[p.argmax(axis=1)]
        c = result["cells"][kind]["mlp"]["C"]
        right = int((truth == decided).sum())
        assert (c["n"], c["correct"]) == (len(truth), right) and c["wilson"] == list(wilson(right, len(truth)))
        assert c["confusion"] == confusion(list(truth), list(decided), names).tolist()
        assert result["pooled"][kind]["mlp"]["correct"] == right  # one subject: pooled is its cell
    md = (ws / "artifacts/reports/eval-bundle-1.0.0.md").read_text()
    assert "| | C | pooled | mean |" in md and "no model is trained" in md
    assert not (ws / "artifacts/reports/eval.md").exists()  # replaces nothing of hri eval's


def test_a_training_subject_is_warned_of_and_pooled_counts_every_sample(ws):
    result, out, err = _eval(ws, "--subjects", "A,C")
    assert err == "hri: warning: A trained this bundle's heads: their figures are training figures, not a test\n"
    for kind in ("sg", "dg"):
        cells, pooled = result["cells"][kind]["mlp"], result["pooled"][kind]["mlp"]
        assert pooled["n"] == cells["A"]["n"] + cells["C"]["n"] and pooled["correct"] == cells["A"]["correct"] + cells["C"]["correct"]
    assert any("A trained the bundle's heads" in note for note in result["notes"])
    code, _, err = invoke_hri("eval", "--bundle", BUNDLE, "--subjects", "C,Q", cwd=ws)
    assert code == 1 and "Q" in err and len(err.strip().splitlines()) == 1


@pytest.mark.parametrize("option", [("--train", "A,B"), ("--leave-subject-out",), ("--methods", "mlp"), ("--no-baselines",), ("--seed", "1")])
def test_options_that_train_models_do_not_go_with_bundle(ws, option):
    code, out, err = invoke_hri("eval", "--bundle", BUNDLE, *option, cwd=ws)
    flag = option[0].replace("--no-", "--")
    assert code == 1 and err.strip() == f"hri: error: --bundle evaluates the bundle's own heads, trained already: it does not go with {flag}"


def test_the_manifest_holds_what_eval_bundle_finds_on_the_held_out_subjects(ws):
    result, _, _ = _eval(ws)  # default: every subject in the datasets
    assert result["subjects"] == ["A", "B", "C"]
    evaluation = read_manifest(ws / BUNDLE)["evaluation"]
    assert evaluation["method"] == "bundle heads on held-out subjects C"
    held_out, _, _ = _eval(ws, "--subjects", "C")
    for kind in ("sg", "dg"):
        pooled = held_out["pooled"][kind]["mlp"]
        assert evaluation["heads"][kind] == {"accuracy": pooled["accuracy"], "wilson": pooled["wilson"], "n": pooled["n"],
                                             "correct": pooled["correct"], "subjects": ["C"]}
    code, out, _ = invoke_hri("bundle", "inspect", BUNDLE, cwd=ws)
    assert code == 0 and "bundle heads on held-out subjects C: SG" in out


def test_without_matching_datasets_the_recordings_give_the_same_samples(ws, tmp_path):
    other = shutil.copytree(ws, tmp_path / "ws")
    for kind in ("sg", "dg"):  # the heads' datasets gone: cut again from the recordings (oracle, as they were built)
        (other / f"artifacts/datasets/{kind}.parquet").unlink()
    result, _, _ = _eval(other, "--subjects", "C")
    assert "recordings" in result["notes"][1]
    want, _, _ = _eval(ws, "--subjects", "C")
    assert result["cells"] == {k: {"mlp": {"C": {**c, "per_sample_ms": result["cells"][k]["mlp"]["C"]["per_sample_ms"]}}}
                               for k, c in ((k, want["cells"][k]["mlp"]["C"]) for k in ("sg", "dg"))}


def test_a_bundle_of_heads_trained_on_every_subject_says_so(ws, tmp_path):
    other = shutil.copytree(ws, tmp_path / "ws")
    record = other / "artifacts/models/training.json"
    record.write_text(json.dumps({**json.loads(record.read_text()), "subjects": ["A", "B", "C"]}))
    code, out, err = invoke_hri("export", "--version", "2.0.0", cwd=other)
    assert code == 0, err
    assert err == "hri: warning: not evaluated: every subject in the datasets (A,B,C) trained the heads (the manifest holds no figure)\n"
    m = read_manifest(other / "artifacts/bundles/hri-2.0.0.onnx")
    assert m["evaluation"] == {"method": "not evaluated: every subject in the datasets (A,B,C) trained the heads", "heads": {}}


def _with_evaluation(ws, path, version: int, evaluation) -> None:
    """The workspace's bundle as format ``version`` with ``evaluation``, re-hashed, at ``path``."""
    model = onnx.load(ws / BUNDLE)
    old = {**read_manifest(ws / BUNDLE), "format_version": version, "evaluation": evaluation, mf.HASH_FIELD: ""}
    helper.set_model_props(model, {mf.KEY: mf.canonical(old)})
    helper.set_model_props(model, {mf.KEY: mf.canonical({**old, mf.HASH_FIELD: mf.content_hash(model)})})
    onnx.save(model, path)


def test_an_older_bundle_with_hri_eval_metrics_still_inspects_verifies_and_loads(ws, tmp_path):
    path = tmp_path / "hri-0.9.0.onnx"
    _with_evaluation(ws, path, 2, {"sg.mlp.mean_accuracy": 0.9, "sg.mlp.C.accuracy": 0.8})
    assert load(path).verify()
    code, out, err = invoke_hri("bundle", "inspect", path, cwd=ws)
    assert code == 0 and "sg.mlp.mean_accuracy 90.0 % (of hri eval's own models, not these heads: an older export)" in out
    assert invoke_hri("bundle", "verify", path, cwd=ws)[0] == 0
    assert bundled.describe({}) == "none"


def test_each_format_version_has_its_own_evaluation_shape(ws, tmp_path):
    """A version 3 manifest with hri eval's flat metrics (or version 2 with the heads' figures) is refused."""
    flat, figures = {"sg.mlp.mean_accuracy": 0.9}, read_manifest(ws / BUNDLE)["evaluation"]
    for version, evaluation in ((3, flat), (2, figures)):
        path = tmp_path / f"v{version}.onnx"
        _with_evaluation(ws, path, version, evaluation)
        with pytest.raises(UserError, match="manifest field 'evaluation"):
            load(path)


def test_a_second_evaluation_of_the_same_bundle_keeps_the_first_report(ws, tmp_path):
    root = tmp_path / "ws"
    shutil.copytree(ws, root, ignore=shutil.ignore_patterns("previous", "eval-bundle-*"))  # none of the module's earlier runs
    _eval(root, "--subjects", "C")
    first = (root / "artifacts/reports/eval-bundle-1.0.0.json").read_bytes()
    _, out, _ = _eval(root, "--subjects", "C,A")
    kept = list((root / "artifacts/previous").glob("*-eval-bundle/reports/eval-bundle-1.0.0.json"))
    assert len(kept) == 1 and kept[0].read_bytes() == first and "the previous run is in artifacts/previous/" in out
