"""Classification metrics (Wilson, cells, composed gestures) and the Table 2 report."""

import json

import pytest

from pipeline.evaluation.metrics import cell, composed_accuracy, mcnemar, wilson
from pipeline.evaluation.report import (
    PAPER_TABLE2,
    confusion_figure,
    confusion_records,
    confusion_records_from_matrix,
    markdown,
    metrics_json,
)

SUBJECTS = list("ABCDEFG")


def test_wilson_known_values_and_edges():
    assert wilson(8, 10) == pytest.approx((0.4902, 0.9433), abs=5e-4)
    assert wilson(475, 480) == pytest.approx((0.9759, 0.9955), abs=5e-4)
    assert wilson(0, 0) == (0.0, 1.0)
    low, high = wilson(0, 10)
    assert low == 0.0 and high == pytest.approx(0.2775, abs=5e-4)
    low, high = wilson(10, 10)
    assert low == pytest.approx(0.7225, abs=5e-4) and high == 1.0


def test_cell_on_a_hand_made_case():
    y_true = ["a", "a", "a", "b", "b", "c"]
    y_pred = ["a", "a", "b", "b", "a", "a"]
    c = cell(y_true, y_pred, ["a", "b", "c"], fit_seconds=2.5, predict_seconds=0.003)
    assert c["confusion"] == [[2, 1, 0], [1, 1, 0], [1, 0, 0]]
    assert (c["n"], c["correct"], c["accuracy"]) == (6, 3, 0.5)
    assert c["wilson"] == pytest.approx(list(wilson(3, 6)))
    a, b, cc = (c["per_class"][k] for k in "abc")
    assert a == pytest.approx({"precision": 0.5, "recall": 2 / 3, "f1": 4 / 7, "support": 3})
    assert b == pytest.approx({"precision": 0.5, "recall": 0.5, "f1": 0.5, "support": 2})
    assert cc == {"precision": 0.0, "recall": 0.0, "f1": 0.0, "support": 1}
    assert c["fit_s"] == 2.5 and c["per_sample_ms"] == pytest.approx(0.5)
    assert json.loads(json.dumps(c)) == c


def test_composed_accuracy_needs_both_halves():
    truth = [("DG1", "SG1"), ("DG2", "SG2"), ("DG3", "SG3"), ("DG4", "SG4")]
    pred = [("DG1", "SG1"), ("DG2", "SG3"), ("DG1", "SG3"), ("DG4", "SG4")]
    c = composed_accuracy(truth, pred)
    assert (c["n"], c["correct"], c["accuracy"], c["dg_accuracy"], c["sg_accuracy"]) == (4, 2, 0.5, 0.75, 0.75)
    assert composed_accuracy([], [])["accuracy"] == 0.0


def _result(mode="table2"):
    sg, dg = [f"SG{i}" for i in range(1, 9)], [f"DG{i}" for i in range(1, 5)]

    def made(labels, wrong):
        y_true = [label for label in labels for _ in range(10)]
        y_pred = list(y_true)
        y_pred[:wrong] = [labels[2]] * wrong  # label 1 taken for label 3
        return cell(y_true, y_pred, labels, fit_seconds=1.0, predict_seconds=0.01)

    cells = {head: {m: {s: made(labels, i + 1) for i, s in enumerate(SUBJECTS)} for m in ("mlp", "svm", "rf")}
             for head, labels in (("sg", sg), ("dg", dg))}
    composed = {"mlp": {s: composed_accuracy([("DG1", "SG1")] * 4, [("DG1", "SG1")] * 3 + [("DG2", "SG1")])
                        for s in SUBJECTS}}
    return {"mode": mode, "train_subjects": ["A", "B"], "subjects": SUBJECTS, "cells": cells,
            "composed": composed, "notes": ["synthetic"]}


@pytest.mark.parametrize("mode", ["table2", "leave-subject-out"])
def test_markdown_has_the_paper_every_subject_and_the_confusions(mode):
    text = markdown(_result(mode))
    for values in PAPER_TABLE2.values():
        assert all(f"{v:.1f}" in text for v in values.values())
    assert all(f"| {s} " in text or f" {s} |" in text for s in SUBJECTS)
    assert "SG1 → SG3: 28" in text and "DG1 → DG3: 28" in text  # 1 + 2 + ... + 7
    assert "| SG RF |" in text and "composed" in text.lower() and "synthetic" in text
    if mode == "table2":
        lines = text.splitlines()
        assert lines[lines.index(next(ln for ln in lines if ln.startswith("| SG MLP |"))) + 1].startswith("| paper |")


def test_free_text_training_subjects():
    result = _result("leave-subject-out") | {"train_subjects": "all others"}
    assert "mean unseen" not in markdown(result).split("## Paper")[0]
    assert "sg.mlp.unseen_mean_accuracy" not in metrics_json(result)


def test_metrics_json_is_flat():
    metrics = metrics_json(_result())
    assert metrics["sg.mlp.C.accuracy"] == pytest.approx(77 / 80)
    assert metrics["dg.svm.A.accuracy"] == pytest.approx(39 / 40)
    for key in ("sg.mlp.mean_accuracy", "sg.mlp.unseen_mean_accuracy", "dg.rf.fit_s", "dg.rf.per_sample_ms",
                "composed.mlp.mean_accuracy", "composed.mlp.G.accuracy"):
        assert key in metrics
    assert len([k for k in metrics if k.endswith(".accuracy")]) == (2 * 3 + 1) * 7
    assert all(isinstance(v, float) for v in metrics.values())


def test_confusion_records_and_figure():
    records = confusion_records(["SG1", "SG2", "SG3"], ["SG1", "SG3", "SG3"])
    assert len(records) == 3 and records[1] == {"actual": "SG2", "predicted": "SG3"}
    rebuilt = confusion_records_from_matrix([[1, 0, 0], [0, 0, 1], [0, 0, 1]], ["SG1", "SG2", "SG3"])
    assert sorted(rebuilt, key=str) == sorted(records, key=str)
    fig = confusion_figure({"C": [[5, 1], [0, 0]], "D": [[3, 0], [1, 2]], "all": [[8, 1], [1, 2]]}, ["SG1", "SG2"], "test")
    assert [ax.get_title() for ax in fig.axes[:3]] == ["C: 83.3 %", "D: 83.3 %", "all: 83.3 %"]
    assert [len(ax.texts) for ax in fig.axes[:3]] == [2, 3, 4]  # zero counts are left blank


def test_mcnemar_counts_discordant_pairs_only():
    a = [True, True, True, False, True, False]
    b = [True, False, False, False, True, True]
    assert mcnemar(a, b) == {"a_only": 2, "b_only": 1, "p": 1.0}
    assert mcnemar([True] * 3, [True] * 3)["p"] == 1.0
    assert mcnemar([True] * 12, [False] * 12)["p"] < 0.001


def test_dg_only_methods_are_asked_of_the_dgs_alone():
    """``hri eval --methods mlp,cnn`` on SG and DG datasets: the SGs get the MLP, the DGs both (no refusal)."""
    from pipeline.evaluation.classification import _methods

    assert _methods("sg", ["mlp", "cnn", "rocket"], True) == ("mlp", "rf")
    assert _methods("dg", ["mlp", "cnn"], True) == ("mlp", "cnn", "rf", "dtw", "minirocket")
    assert _methods("sg", ["cnn"], False) == ()
