"""params.yaml: the repository's file equals the defaults, bad files are refused, and commands obey it."""

import json
import shutil
from pathlib import Path

import pytest
import yaml
from conftest import invoke_hri

from pipeline.errors import UserError
from pipeline.params import DEFAULTS, Params

ROOT = Path(__file__).resolve().parents[1]


def test_the_repositorys_params_are_the_defaults():
    assert yaml.safe_load((ROOT / "params.yaml").read_text()) == DEFAULTS
    assert Params.load(ROOT).values == DEFAULTS


@pytest.mark.parametrize("text, needle", [
    ("train: {dg: {hiden: 40}}", "unknown parameter 'train.dg.hiden'"),
    ("segmentation: {w: twenty}", "'segmentation.w' must be like 20"),
    ("segmentation: {w: 20.5}", "whole number"),
    ("train: {sg: {hidden: [50, 0]}}", "positive whole number"),
    ("eval: {baselines: 1}", "'eval.baselines' must be like True"),
    ("subjects: [A, B]", "'subjects' is a mapping"),
])
def test_bad_params_name_the_key(tmp_path, text, needle):
    (tmp_path / "params.yaml").write_text(text)
    with pytest.raises(UserError, match=needle):
        Params.load(tmp_path)


def test_a_partial_file_keeps_the_other_defaults_and_options_win(tmp_path):
    (tmp_path / "params.yaml").write_text("train: {dg: {hidden: 40}}\nsegmentation: {k_s: 2}\n")
    p = Params.load(tmp_path)
    assert p.get("train.dg.hidden") == 40 and p.get("train.sg.hidden") == 50
    assert p.get("segmentation.k_s") == 2.0 and isinstance(p.get("segmentation.k_s"), float)
    assert p.pick(None, "segmentation.w") == 20 and p.pick(10, "segmentation.w") == 10


def test_train_and_eval_take_their_architecture_from_params(gesture_workspace, tmp_path):
    ws = tmp_path / "ws"
    shutil.copytree(gesture_workspace, ws)
    (ws / "params.yaml").write_text("train: {dg: {hidden: [7, 5]}, sg: {hidden: 9}}\nsubjects: {train: [A]}\n")
    code, _, err = invoke_hri("train", "--model", "mlp", cwd=ws)
    assert code == 0, err
    record = json.loads((ws / "artifacts/models/training.json").read_text())
    assert record["subjects"] == ["A"] and record["params"]["dg_hidden"] == [7, 5] and record["params"]["sg_hidden"] == [9]
    code, _, err = invoke_hri("train", "--subjects", "A,B", "--model", "mlp", cwd=ws)  # the option wins
    assert code == 0 and json.loads((ws / "artifacts/models/training.json").read_text())["subjects"] == ["A", "B"], err


def test_dvc_stages_name_known_params_and_run_hri_commands():
    import subprocess

    stages = yaml.safe_load((ROOT / "dvc.yaml").read_text())["stages"]
    for name, stage in stages.items():
        stage = stage.get("do", stage)
        for key in stage.get("params", []):
            Params.load(ROOT).get(key)  # KeyError if dvc.yaml names a parameter params.yaml lacks
        assert stage["cmd"].startswith("hri "), name
    listed = {p.split("/")[1] for p in stages["dataset"]["deps"] if p.startswith("recordings/")}
    assert listed == set(DEFAULTS["subjects"]["all"])  # dvc.yaml's file lists follow subjects.all
    dvc = Path(__import__("sys").executable).with_name("dvc")
    if dvc.exists():
        proc = subprocess.run([dvc, "dag", "--md"], cwd=ROOT, capture_output=True, text=True, timeout=120, check=False)
        assert proc.returncode == 0 and "export" in proc.stdout, proc.stderr
