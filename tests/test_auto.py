"""hri train --model auto: the head chosen by nested leave-subject-out on the training subjects,
stored with its choice, and shipped per kind by hri export (mixed methods included)."""

from __future__ import annotations

import json
import shutil
from types import SimpleNamespace

import numpy as np
import pytest
from conftest import invoke_hri

from pipeline import selection
from pipeline.bundle.load import load, read_manifest
from pipeline.bundle.schema import check as check_manifest
from pipeline.datasets import Dataset
from pipeline.errors import UserError
from pipeline.runtime import load_bundle
from pipeline.selection import HeadChoice, candidates
from pipeline.training import TrainParams

SUBJECTS = ("A", "B", "C")


def coded(sizes: dict[str, int], shift: int = 0, kind: str = "sg") -> Dataset:
    """Samples whose first column is the subject's index, the second the label's (0 or 1) and the
    third 1 for the ``shift`` samples of each subject (a shift session's work, to be left out)."""
    rows, cols = [], {"subject": [], "label": [], "origin": [], "repetition": []}
    for i, (s, n) in enumerate(sizes.items()):
        for j in range(n + shift):
            rows.append([i, j % 2, float(j >= n)])
            cols["subject"].append(s)
            cols["label"].append(f"G{j % 2}")
            cols["origin"].append("work" if j >= n else "")
            cols["repetition"].append(j // 2 + 1)
    return Dataset(kind, ("subject", "label", "shift"), np.array(rows, float), cols, {"eta": 1})


class Spy:
    """``fit_head`` stand-in: heads right on the subjects ``right[method]`` names, wrong elsewhere;
    every fit's and every test's samples recorded."""

    def __init__(self, right: dict[str, set[int]]):
        self.right, self.fits, self.tests = right, [], []

    def __call__(self, kind, method, x, y, params, eta):
        self.fits.append((method, x.copy()))

        def predict(test):
            self.tests.append((method, test.copy()))
            truth = np.where(test[:, 1] == 1, "G1", "G0")
            wrong = np.where(test[:, 1] == 1, "G0", "G1")
            return np.where(np.isin(test[:, 0], list(self.right[method])), truth, wrong)
        return SimpleNamespace(predict=predict)


def test_the_pooled_best_wins_not_the_mean_of_subjects(monkeypatch):
    # svm is right on A alone (90 of 100 samples), mlp on B and C (10): the mean of the subjects'
    # accuracies would pick mlp (2/3), the pooled accuracy picks svm (0.9)
    spy = Spy({"mlp": {1, 2}, "svm": {0}})
    monkeypatch.setattr(selection, "fit_head", spy)
    ds = coded({"A": 90, "B": 6, "C": 4})
    choice = HeadChoice(candidates=("mlp", "svm")).fit(ds, list(SUBJECTS))
    assert choice.winner_ == "svm" and choice.margin_ == ("mlp", pytest.approx(0.8))
    assert choice.scores_ == {"mlp": pytest.approx(0.1), "svm": pytest.approx(0.9)}
    assert choice.per_subject_["mlp"] == {"A": 0.0, "B": 1.0, "C": 1.0}
    assert choice.record()["subjects"] == list(SUBJECTS) and choice.seconds_ >= 0


def test_a_tie_goes_to_the_earlier_candidate(monkeypatch):
    monkeypatch.setattr(selection, "fit_head", Spy({"rf": {0, 1}, "svm": {0, 1}, "mlp": {0, 1}}))
    ds = coded({"A": 4, "B": 4})
    assert HeadChoice(candidates=("rf", "svm")).fit(ds, ["A", "B"]).winner_ == "rf"
    assert HeadChoice().fit(ds, ["A", "B"]).winner_ == "mlp"  # the default order: STORABLE's, the paper's MLP first


def test_no_fold_tests_a_subject_it_trained_on_and_shift_sessions_are_left_out(monkeypatch):
    spy = Spy({"mlp": {0}, "svm": {1}})
    monkeypatch.setattr(selection, "fit_head", spy)
    ticks = []
    choice = HeadChoice(candidates=("mlp", "svm")).fit(coded({"A": 6, "B": 4, "C": 8}, shift=3), list(SUBJECTS),
                                                       lambda what, total: ticks.append(total))
    assert ticks == [6] * 6  # candidates x folds
    assert choice.folds_ == [(["A"], ["B", "C"]), (["B"], ["A", "C"]), (["C"], ["A", "B"])]
    assert len(spy.fits) == len(spy.tests) == 6
    for (method, train), (tested_by, test) in zip(spy.fits, spy.tests):
        assert method == tested_by
        (held,) = set(test[:, 0])
        assert held not in set(train[:, 0]) and len(set(train[:, 0])) == 2
        assert not train[:, 2].any() and not test[:, 2].any()  # the shift sessions' samples are never used
    assert choice.per_subject_["svm"] == {"A": 0.0, "B": 1.0, "C": 0.0}


def test_one_training_subject_is_refused():
    with pytest.raises(UserError, match="at least two subjects"):
        HeadChoice().fit(coded({"A": 4, "B": 4}), ["A"])
    with pytest.raises(UserError, match="got A: give at least two"):  # B has no samples of this kind
        HeadChoice().fit(coded({"A": 4}), ["A", "B"])


def test_candidates_are_the_storable_methods_the_kind_takes(monkeypatch):
    assert candidates("sg") == ("mlp", "svm", "rf")  # cnn and rocket are for DGs
    assert candidates("dg") == ("mlp", "svm", "cnn", "rf", "rocket")
    monkeypatch.setattr(selection, "STORABLE", selection.STORABLE + ("minirocket",))  # a method stored later is a candidate
    assert candidates("dg")[-1] == "minirocket"


def test_real_heads_choose_the_svm_over_an_mlp_given_one_iteration():
    """Two rings: an RBF SVM separates them, an MLP stopped after one iteration does not."""
    rng = np.random.default_rng(0)
    n = 120
    radius = np.where(np.arange(n) % 2 == 0, 1.0, 3.0)
    angle = rng.uniform(0, 2 * np.pi, n)
    x = np.c_[radius * np.cos(angle), radius * np.sin(angle), rng.normal(0, 0.05, (n, 2))]
    cols = {"subject": [SUBJECTS[i % 3] for i in range(n // 2) for _ in (0, 1)], "label": [f"R{int(r)}" for r in radius],
            "repetition": [i // 6 + 1 for i in range(n)]}
    ds = Dataset("sg", ("a", "b", "c", "d"), x, cols, {})
    choice = HeadChoice(candidates=("mlp", "svm"), params=TrainParams(max_iter=1, sg_hidden=(2,))).fit(ds, list(SUBJECTS))
    assert choice.winner_ == "svm" and choice.scores_["svm"] > 0.9 > 0.6 > choice.scores_["mlp"]


@pytest.fixture
def ws(trained_workspace, tmp_path):
    """A copy of the workspace ``hri train --subjects A,B`` trained: MLP and SVM heads, no choice."""
    root = tmp_path / "ws"
    shutil.copytree(trained_workspace, root)
    return root


def _bundle_methods(path) -> dict[str, str]:
    return {kind: h["method"] for kind, h in read_manifest(path)["heads"].items()}


def test_train_auto_stores_only_the_winners_and_export_ships_them(gesture_workspace, tmp_path, monkeypatch):
    root = tmp_path / "ws"
    shutil.copytree(gesture_workspace, root)
    monkeypatch.setattr(selection, "STORABLE", ("mlp", "svm"))  # two candidates: a few seconds
    code, out, err = invoke_hri("train", "--subjects", "A,B", "--model", "auto", cwd=root)
    assert code == 0, err
    record = json.loads((root / "artifacts/models/training.json").read_text())
    choice = record["choice"]
    assert set(choice) == {"sg", "dg"} and all(c["subjects"] == ["A", "B"] for c in choice.values())
    assert {(h["kind"], h["method"]) for h in record["heads"]} == {(k, c["winner"]) for k, c in choice.items()}
    for kind, c in choice.items():
        assert c["winner"] == max(("mlp", "svm"), key=lambda m: c["scores"][m])
        assert f"{kind.upper()}: nested leave-subject-out on A,B" in out
        tied = c["scores"]["mlp"] == c["scores"]["svm"]  # a tie is said: the subjects could not tell the heads apart
        assert (f"hri: warning: {kind.upper()}: mlp, svm tie at" in err) == tied, err
    code, out, err = invoke_hri("export", cwd=root)
    assert code == 0, err
    path = root / "artifacts/bundles/hri-1.0.0.onnx"
    assert _bundle_methods(path) == {k: c["winner"] for k, c in choice.items()}
    assert read_manifest(path)["training"]["choice"] == choice
    code, out, _ = invoke_hri("bundle", "inspect", path, cwd=root)
    assert code == 0 and f"SG {choice['sg']['winner']} {100 * choice['sg']['scores'][choice['sg']['winner']]:.1f} %" in out
    loser = next(m for m in ("mlp", "svm") if m != choice["sg"]["winner"])
    code, _, err = invoke_hri("export", "--model", loser, cwd=root)
    assert code == 1 and err.strip() == f"hri: error: no trained {loser} head for SG" + (
        ", DG" if choice["dg"]["winner"] != loser else "") + f" (run hri train --model {loser})"


def test_one_subject_auto_is_one_line(ws):
    code, _, err = invoke_hri("train", "--subjects", "A", "--model", "auto", cwd=ws)
    assert code == 1 and len(err.strip().splitlines()) == 1 and "give at least two subjects" in err


def test_mixed_methods_bundle_loads_and_verifies(ws):
    folder = ws / "artifacts/models"
    record = json.loads((folder / "training.json").read_text())
    record["choice"] = {"sg": {"winner": "svm", "scores": {"mlp": 0.9, "svm": 0.95}, "per_subject": {}, "subjects": ["A", "B"]},
                        "dg": {"winner": "mlp", "scores": {"mlp": 0.97, "svm": 0.96}, "per_subject": {}, "subjects": ["A", "B"]}}
    (folder / "training.json").write_text(json.dumps(record))
    code, out, err = invoke_hri("export", "--model", "auto", cwd=ws)
    assert code == 0, err
    assert "SG svm: ONNX Runtime = the stored ONNX head" in out and "DG mlp: ONNX Runtime = torch" in out
    path = ws / "artifacts/bundles/hri-1.0.0.onnx"
    assert _bundle_methods(path) == {"sg": "svm", "dg": "mlp"}
    bundle = load_bundle(path)
    assert set(bundle.verify()) == {"sg", "dg"}
    code, out, err = invoke_hri("bundle", "verify", path, cwd=ws)
    assert code == 0 and ": ok (" in out, err
    code, out, _ = invoke_hri("bundle", "inspect", path, cwd=ws)
    assert "SG svm 95.0 % (then mlp 90.0 %); DG mlp 97.0 % (then svm 96.0 %), nested leave-subject-out on A,B" in out
    manifest = read_manifest(path)
    bad = {**manifest, "training": {**manifest["training"], "choice": {"sg": {"winner": "knn", "scores": {}}}}}
    with pytest.raises(UserError, match=r"manifest field 'training.choice.sg.winner': one of mlp, svm, cnn, rf"):
        check_manifest(bad, "b.onnx", ("sg", "dg"))


def test_a_record_without_choice_exports_as_before(ws):
    code, _, err = invoke_hri("export", "--model", "auto", cwd=ws)
    assert code == 1 and "hold no choice for SG, DG: run hri train --model auto" in err
    code, _, err = invoke_hri("export", "--model", "rf", cwd=ws)
    assert code == 1 and "no trained rf head for SG, DG (run hri train --model rf)" in err
    code, out, err = invoke_hri("export", cwd=ws)
    assert code == 0, err
    manifest = load(ws / "artifacts/bundles/hri-1.0.0.onnx").manifest
    assert _bundle_methods(ws / "artifacts/bundles/hri-1.0.0.onnx") == {"sg": "mlp", "dg": "mlp"}  # params.yaml export.model
    assert "choice" not in manifest["training"]
    code, out, _ = invoke_hri("bundle", "inspect", ws / "artifacts/bundles/hri-1.0.0.onnx", cwd=ws)
    assert code == 0 and "│ choice " not in out and "│ training " in out
