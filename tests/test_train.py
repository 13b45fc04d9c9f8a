"""hri train and hri eval: heads stored without pickle, Table 2 and leave-subject-out reports."""

import json
import shutil

import numpy as np
import pytest
from conftest import invoke_hri

from pipeline import datasets
from pipeline.errors import UserError
from pipeline.models import store
from pipeline.training import TrainParams, fit_head, labels, select

@pytest.fixture(scope="module")
def ws(trained_workspace, tmp_path_factory):
    """A copy of the workspace that ``hri train --subjects A,B`` trained (it asserted exit 0)."""
    root = tmp_path_factory.mktemp("ws") / "ws"
    shutil.copytree(trained_workspace, root)
    return root


def test_train_stores_heads_that_load_and_predict_the_same(ws):
    folder = ws / "artifacts" / "models"
    assert {p.name for p in folder.iterdir()} >= {"sg-mlp.pt", "dg-mlp.pt", "sg-svm.onnx", "dg-svm.onnx", "training.json",
                                                   "sg-mlp.scaler.json", "dg-svm.scaler.json"}
    record = json.loads((folder / "training.json").read_text())
    assert record["subjects"] == ["A", "B"] and len(record["datasets"]["sg"]) == 64
    assert all(len(h["history"]["train"]) >= 2 for h in record["heads"] if h["method"] == "mlp")
    heads, _ = store.load(folder)
    sg = datasets.load(ws / "artifacts/datasets/sg.parquet")
    rows = select(sg, ["A", "B"])
    fresh = fit_head("sg", "mlp", sg.x[rows], labels(sg)[rows], TrainParams())
    assert np.array_equal(heads[("sg", "mlp")].predict_proba(sg.x), fresh.predict_proba(sg.x))  # deterministic, exact
    svm = fit_head("sg", "svm", sg.x[rows], labels(sg)[rows], TrainParams())
    assert np.abs(heads[("sg", "svm")].predict_proba(sg.x) - svm.predict_proba(sg.x)).max() < 1e-5
    assert (heads[("sg", "svm")].predict(sg.x) == svm.predict(sg.x)).all()


def test_eval_table2_and_leave_subject_out(ws):
    code, out, err = invoke_hri("eval", "--no-baselines", cwd=ws)
    assert code == 0, err
    result = json.loads((ws / "artifacts/reports/eval.json").read_text())
    for kind in ("sg", "dg"):
        for method in ("mlp", "svm"):
            for s in ("A", "B", "C"):
                c = result["cells"][kind][method][s]
                assert 0 <= c["wilson"][0] <= c["accuracy"] <= c["wilson"][1] <= 1
                ds = datasets.load(ws / f"artifacts/datasets/{kind}.parquet")
                rows = select(ds, [s], "even" if s in "AB" else None)  # A, B: tested on their even repetitions only
                assert c["n"] == rows.sum() and (s not in "AB" or rows.sum() < select(ds, [s]).sum())
    assert result["composed"]["mlp"]["C"]["n"] == 4
    assert result["composed"]["mlp"]["A"]["n"] == 2  # the experts' composed gestures: the even (held-out) repetitions only
    metrics = json.loads((ws / "artifacts/reports/metrics.json").read_text())
    assert "sg.mlp.C.accuracy" in metrics and "dg.mlp_vs_svm.p" in metrics
    paired = result["paired"]["sg"]["unseen"]  # only C is unseen: the pooled test is C's
    assert paired == result["paired"]["sg"]["C"] and 0 <= paired["p"] <= 1
    md = (ws / "artifacts/reports/eval.md").read_text()
    assert "| paper | 99.0 | 98.5 |" in md
    assert (ws / "artifacts/reports/confusion/eval-sg-mlp.png").stat().st_size > 1000
    records = json.loads((ws / "artifacts/reports/confusion/eval-sg-mlp.json").read_text())
    assert len(records) == sum(result["cells"]["sg"]["mlp"][s]["n"] for s in "ABC")
    code, out, err = invoke_hri("eval", "--leave-subject-out", "--no-baselines", cwd=ws)
    assert code == 0, err
    loso = json.loads((ws / "artifacts/reports/eval-loso.json").read_text())
    assert loso["mode"] == "leave-subject-out" and set(loso["cells"]["dg"]["mlp"]) == {"A", "B", "C"}


def test_missing_or_damaged_models_and_datasets_are_one_line_errors(ws, tmp_path):
    with pytest.raises(UserError, match="no trained models"):
        store.load(tmp_path)
    (tmp_path / "training.json").write_text('{"heads": [{"kind": "sg", "method": "mlp"}]}')
    with pytest.raises(UserError, match="incomplete or damaged"):
        store.load(tmp_path)
    code, _, err = invoke_hri("train", cwd=tmp_path)
    assert code == 1 and "hri dataset build" in err and "Traceback" not in err
    code, _, err = invoke_hri("train", "--model", "forest", cwd=ws)
    assert code == 1 and "--model" in err


def test_composed_gestures_add_their_dg_and_sg_as_samples(ws):
    """A DG from a held start pose is cut without the transition before it; both kinds are trained on."""
    for kind in ("sg", "dg"):
        ds = datasets.load(ws / f"artifacts/datasets/{kind}.parquet")
        origin = np.asarray(ds.columns["origin"])
        subjects = np.asarray(ds.columns["subject"])
        assert all((origin[subjects == s] == "composed").sum() == 4 for s in "ABC")  # 4 composed repetitions
        labels_ = set(np.asarray(ds.columns["label"])[origin == "composed"])
        assert labels_ == ({"DG1", "DG3"} if kind == "dg" else {"SG2", "SG7"})
