"""Issue 20, point 2: nothing is overwritten silently, and the steps work on the kinds there are.

A command that replaces models, reports, datasets, calibrations or segments keeps the previous
files in ``artifacts/previous/<UTC time>-<command>/`` and says so in one line; a file rewritten
with the same bytes needs no copy. A dataset kind without samples is not written (and an older
file of that kind is moved aside with the run it came from); train, eval and export then work on
the one kind there is. Before, ``hri train`` replaced the models without a word and ``hri eval
--subjects Q`` replaced the reports with an empty table.
"""

from __future__ import annotations

import contextlib
import hashlib
import re
import shutil
import tempfile
from pathlib import Path

import numpy as np
import pytest
from conftest import GESTURE_LABELS, invoke_hri, run_steps, simulate
from hypothesis import given, settings
from hypothesis import strategies as st

from pipeline import datasets
from pipeline.errors import UserError
from pipeline.evaluation.outputs import report_outputs, write_reports
from pipeline.fileio import write_atomic
from pipeline.history import keeping


def _hashes(folder: Path) -> dict[str, str]:
    return {str(p.relative_to(folder)): hashlib.sha256(p.read_bytes()).hexdigest() for p in sorted(folder.rglob("*")) if p.is_file()}


def _put(path: Path, data: bytes) -> None:
    write_atomic(path, lambda tmp: tmp.write_bytes(data))


# What the body does with each previous file: rewrite it with other bytes, with the same bytes,
# remove it, or leave it alone.
fates = st.sampled_from(["other", "same", "removed", "untouched"])


@settings(max_examples=30, deadline=None)
@given(st.dictionaries(st.from_regex(r"[a-z]{1,6}", fullmatch=True), st.tuples(st.binary(max_size=40), fates), min_size=1, max_size=6),
       st.booleans())
def test_a_run_keeps_exactly_what_it_replaced_removed_or_did_not_make(files, fails):
    with tempfile.TemporaryDirectory() as tmp:
        root = Path(tmp)
        out = root / "artifacts" / "models"
        for name, (data, _) in files.items():
            _put(out / name, data)
        with pytest.raises(RuntimeError) if fails else contextlib.nullcontext(), keeping(root, "train", [out]) as kept:
            for name, (data, fate) in files.items():
                if fate in ("other", "same"):
                    _put(out / name, data + b"!" if fate == "other" else data)
                elif fate == "removed":
                    (out / name).unlink()
            if fails:
                raise RuntimeError("the command failed half-way")
        changed = {n for n, (_, f) in files.items() if f in ("other", "removed")}
        aside = set() if fails else {n for n, (_, f) in files.items() if f == "untouched"}
        held = {p.name: p.read_bytes() for p in kept.folder.rglob("*") if p.is_file()} if kept.folder.exists() else {}
        assert held == {n: files[n][0] for n in changed | aside}  # byte-identical to the previous run
        assert {p.name for p in out.iterdir()} == {n for n, (_, f) in files.items() if f != "removed"} - aside
        assert (kept.line() is None) == (not changed | aside)
        assert (root / "artifacts" / "previous").exists() == bool(changed | aside)  # no empty run folder left


@pytest.fixture
def trained(trained_workspace, tmp_path) -> Path:
    return Path(shutil.copytree(trained_workspace, tmp_path / "ws"))


def test_train_again_keeps_the_models_it_replaces_and_says_so(trained):
    models = trained / "artifacts" / "models"
    before = _hashes(models)
    code, out, err = invoke_hri("train", "--subjects", "A,B", "--model", "svm", cwd=trained)
    assert code == 0, err
    line = next(ln for ln in out.splitlines() if ln.startswith("replaced"))
    run = re.search(r"the previous run is in (artifacts/previous/\d{8}T\d{6}Z-train)/$", line)
    assert run and line.startswith("replaced artifacts/models/ and moved ") and " on A,B)" in line, line
    now = _hashes(models)
    kept = _hashes(trained / run.group(1) / "models")
    assert kept == {k: v for k, v in before.items() if now.get(k) != v}  # byte-identical, and only what changed
    assert {"training.json", "sg-mlp.pt", "dg-mlp.pt"} <= set(kept)  # replaced, and the MLPs this run did not make
    assert "sg-svm.scaler.json" not in kept and now["sg-svm.scaler.json"] == before["sg-svm.scaler.json"]  # same bytes: no copy
    assert not (models / "sg-mlp.pt").exists()


def test_an_evaluation_with_nothing_to_report_writes_nothing(tmp_path):
    result = {"cells": {"sg": {}, "dg": {}}, "subjects": ["C"], "composed": {}, "paired": {}, "notes": []}
    with pytest.raises(UserError, match=r"^nothing to report: no test samples of C in the SG or DG dataset"):
        write_reports(result, tmp_path / "reports", False)
    assert not (tmp_path / "reports").exists()
    assert report_outputs(tmp_path / "reports", False)[:3] == [tmp_path / "reports" / n for n in ("eval.md", "eval.json", "metrics.json")]


@pytest.mark.parametrize(("kind", "other"), [("sg", "missing"), ("dg", "empty")])
def test_train_eval_and_export_work_on_the_one_kind_there_is(gesture_workspace, tmp_path, kind, other):
    """The other kind's dataset missing, or without samples (as older builds of DG-only recordings wrote it)."""
    root = Path(shutil.copytree(gesture_workspace, tmp_path / kind))
    path = root / "artifacts" / "datasets" / f"{'dg' if kind == 'sg' else 'sg'}.parquet"
    if other == "missing":
        path.unlink()
    else:
        ds = datasets.load(path)
        datasets.write(ds.rows(np.zeros(len(ds.x), bool)), path)
    run_steps(root, ("train", "--subjects", "A,B", "--model", "svm"), ("eval", "--no-baselines", "--methods", "svm"),
              ("export", "--model", "svm", "--version", "1.0.0"))
    assert f"| {kind.upper()} SVM" in (root / "artifacts" / "reports" / "eval.md").read_text()
    code, out, _ = invoke_hri("bundle", "inspect", "artifacts/bundles/hri-1.0.0.onnx", cwd=root)
    other = "DG" if kind == "sg" else "SG"
    assert code == 0 and f"{kind.upper()} head" in out and f"{other} head" not in out, out


def test_a_kind_without_samples_is_not_written_and_an_older_one_is_moved_aside(gesture_workspace, tmp_path):
    from pipeline.protocol import expand

    root = tmp_path / "dg-only"
    (root / "artifacts").mkdir(parents=True)
    shutil.copytree(gesture_workspace / "artifacts" / "datasets", root / "artifacts" / "datasets")  # an older build's sg and dg
    old_sg = (root / "artifacts" / "datasets" / "sg.parquet").read_bytes()
    proto = expand({"name": "dg-only", "seed": 0, "sections": [
        {"gestures": {"labels": [lb for lb in GESTURE_LABELS if lb.startswith("DG")], "repetitions": 2, "dg_s": 4.0, "rest_s": 1.0}}]})
    simulate(root / "recordings" / "A" / "20260105T090000Z.mcap", "A", proto)
    code, out, err = invoke_hri("dataset", "build", "--subjects", "A", "--segmentation", "oracle", cwd=root)
    assert code == 0, err
    assert "sg: no samples (the recordings have no SG steps); not written" in out
    assert not (root / "artifacts" / "datasets" / "sg.parquet").exists()
    run = re.search(r"the previous run is in (artifacts/previous/\S+-dataset-build)/$", out.strip().splitlines()[-1])
    assert run and "moved artifacts/datasets/sg.parquet aside" in out
    assert (root / run.group(1) / "datasets" / "sg.parquet").read_bytes() == old_sg
