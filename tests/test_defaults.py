"""Defaults that fit the workspace (issue 20, point 3): dataset build takes the subjects recorded
and a feature spec that fits their layout, segment falls back to the experts' calibration, and
train on a workspace of recordings alone makes its calibration and datasets, then reuses them."""

from __future__ import annotations

import shutil
from pathlib import Path

import pytest
from conftest import PARTIAL_LAYOUT, invoke_hri, simulate
from hypothesis import given, settings
from hypothesis import strategies as st
import test_real_data

from pipeline import datasets
from pipeline.errors import UserError
from pipeline.features.spec import FeatureSpec, layout_spec
from pipeline.layout import Layout, load_layout
from pipeline.params import Params
from pipeline.prepare import training_steps
from pipeline.workspace import Workspace

ORDER = "D1,D2,D3,D4"
EAAI = load_layout(Path(__file__).parents[1] / "layouts" / "eaai.yaml")  # acc and gyr only
device_workspace = test_real_data.device_workspace  # its imported device takes, a fixture of this module too
#: A quick GA: these tests check what is made and when, not how well.
QUICK = "segmentation: {ga: {generations: 4, population: 12}}\n"


@pytest.fixture(scope="module")
def device(device_workspace) -> Path:
    """Imported takes of a wrist device with acc and gyr only (subjects P01-P03: not in params.yaml's
    lists) and the experts' block-count calibration made from two of them."""
    code, _, err = invoke_hri("calibrate", "--subject", "experts", "--from", "P01,P02", "--blocks", "4", "--w-range", "10:40",
                              "--generations", "4", "--population", "12", cwd=device_workspace)
    assert code == 0, err
    return device_workspace


def test_dataset_build_takes_the_subjects_recorded_and_features_that_fit_their_layout(device):
    code, out, err = invoke_hri("dataset", "build", "--segmentation", "order", "--order", ORDER, "--eta", "16", cwd=device)
    assert code == 0, err  # no --subjects, --dg or --calibration: params.yaml's A-G, arm vectors and Euler angles do not fit
    dg = datasets.load(device / "artifacts/datasets/dg.parquet")
    assert set(dg.columns["subject"]) == {"P01", "P02", "P03"} and set(dg.columns["calibration"]) == {"experts"}
    assert dg.meta["spec"]["dg"] == "channels" and dg.meta["spec"]["sg"] == ["acc", "gyr"]
    assert dg.x.shape[1] == 16 * 5 and len(dg.x) > 0  # acc xyz + gyr xz, 16 frames
    code, _, err = invoke_hri("dataset", "build", "--subjects", "P01,Q", "--segmentation", "order", "--order", ORDER, cwd=device)
    assert code == 1 and "no subject 'Q' under recordings/" in err


def test_an_explicit_dg_the_layout_lacks_still_fails_in_one_line(device):
    code, _, err = invoke_hri("dataset", "build", "--segmentation", "order", "--order", ORDER, "--dg", "arm_vectors", cwd=device)
    assert code == 1 and "dg arm_vectors needs site" in err and "'device'" in err and len(err.strip().splitlines()) == 1


def test_the_default_spec_follows_the_layout():
    configured = FeatureSpec()  # params.yaml's: acc + euler, arm vectors
    assert layout_spec(load_layout("technaid-5"), configured) == configured
    eaai = layout_spec(EAAI, configured)
    assert eaai.sg == ("acc", "gyr") and eaai.dg == "channels" and eaai.eta == configured.eta
    partial = layout_spec(Layout.from_dict(PARTIAL_LAYOUT), configured)  # orientations, but not the arm model's sites
    assert partial.sg == ("acc", "euler") and partial.dg == "channels"
    kept = layout_spec(EAAI, configured, ("sg", "dg"))
    assert kept == configured  # given on the command line: kept, and check() says what is missing
    with pytest.raises(UserError, match="field 'sg': euler needs a site with an orientation"):
        kept.check(EAAI)


QUANTITIES = {"acc": "xyz", "gyr": "xz", "quat": "wxyz", "euler": "xyz", "mag": "xyz"}
#: A site: some of acc, gyr and mag, and no orientation, quat or euler (not both).
SITES = st.tuples(st.sets(st.sampled_from(["acc", "gyr", "mag"])), st.sampled_from([(), ("quat",), ("euler",)])).map(
    lambda t: t[0] | set(t[1])).filter(bool)


@settings(max_examples=60, deadline=None)
@given(st.lists(SITES, min_size=1, max_size=4))
def test_any_layout_with_acc_or_gyr_gets_a_spec_it_can_provide(sites):
    layout = Layout.from_dict({"name": "any", "rate_hz": 50,
                               "sites": {f"s{i}": {q: QUANTITIES[q] for q in qs} for i, qs in enumerate(sites)}})
    spec = layout_spec(layout, FeatureSpec())
    if any({"acc", "gyr"} & qs for qs in sites):
        spec.check(layout)
        oriented = any({"quat", "euler"} & qs for qs in sites)
        assert spec.sg == (("acc", "euler") if oriented and any("acc" in qs for qs in sites) else
                           tuple(q for q in ("acc", "gyr") if any(q in qs for qs in sites)))
        assert spec.dg == "channels"  # no layout here has the arm model's sites
    else:
        assert spec == FeatureSpec()  # nothing to fall back to: check() names what is missing


def test_segment_falls_back_to_the_experts_calibration_and_says_so(device, tmp_path):
    rec = sorted((device / "recordings/P01").glob("*.mcap"))[0]
    code, out, err = invoke_hri("segment", rec, cwd=device)
    assert code == 0, err
    said = (out + err).replace("\n", " ")
    assert "with artifacts/calibration/experts.json, as P01 has no calibration of their own" in said
    assert (device / "artifacts/segments/P01" / f"{rec.stem}.parquet").is_file()
    bare = tmp_path / "bare"
    shutil.copytree(device / "recordings", bare / "recordings")
    code, _, err = invoke_hri("segment", cwd=bare)
    assert code == 1 and len(err.strip().splitlines()) == 1
    assert "no calibration for subject P01: neither artifacts/calibration/P01.json nor artifacts/calibration/experts.json exists" in err
    code, _, err = invoke_hri("dataset", "build", "--segmentation", "order", "--order", ORDER, cwd=bare)
    assert code == 1 and "subjects.experts A, B are not all recorded (make it from others with: " \
                         "hri calibrate --subject experts --from P01,P02,P03" in err


@pytest.fixture(scope="module")
def recorded(gesture_workspace, tmp_path_factory) -> Path:
    """Recordings alone: the small gesture sessions of A, B and C, and a calibration session of A
    and B (the experts), with quick GA and MLP parameters."""
    ws = tmp_path_factory.mktemp("recorded")
    shutil.copytree(gesture_workspace / "recordings", ws / "recordings")
    for subject in ("A", "B"):
        simulate(ws / "recordings" / subject / "20260105T080000Z.mcap", subject, "calibration")
    (ws / "params.yaml").write_text(QUICK)
    return ws


def test_train_on_recordings_alone_builds_the_calibration_and_datasets_then_reuses_them(recorded, tmp_path):
    ws = Path(shutil.copytree(recorded, tmp_path / "ws"))
    code, _, err = invoke_hri("train", "--subjects", "A,Bb", cwd=ws)
    assert code == 1 and "no subject 'Bb' under recordings/" in err and not (ws / "artifacts").exists()
    code, out, err = invoke_hri("train", "--subjects", "A,B", "--model", "svm", cwd=ws)
    assert code == 0, err
    said = out.replace("\n", " ")
    assert "no calibration experts yet: making artifacts/calibration/experts.json from the calibration blocks of A, B" in said
    assert "no datasets yet: building them from A, B, C (hri dataset build) ..." in said
    made = {p: p.stat().st_mtime_ns for folder in ("calibration", "datasets") for p in (ws / "artifacts" / folder).iterdir()}
    assert {p.name for p in made} >= {"experts.json", "sg.parquet", "dg.parquet"}
    assert (ws / "artifacts/models/sg-svm.onnx").is_file() and (ws / "artifacts/models/dg-svm.onnx").is_file()
    code, out, err = invoke_hri("train", "--subjects", "A,B", "--model", "svm", cwd=ws)
    assert code == 0 and "yet" not in out, err
    assert {p: p.stat().st_mtime_ns for p in made} == made  # reused, not built again
    built = {k: (ws / f"artifacts/datasets/{k}.parquet").read_bytes() for k in ("sg", "dg")}
    code, _, err = invoke_hri("dataset", "build", cwd=ws)  # what train said it ran gives the same files
    assert code == 0, err
    assert {k: (ws / f"artifacts/datasets/{k}.parquet").read_bytes() for k in ("sg", "dg")} == built


def test_without_the_experts_recordings_each_subject_is_segmented_with_their_own(recorded, tmp_path):
    ws = tmp_path / "ws"
    for subject in ("A", "B"):  # C has no calibration blocks of their own
        shutil.copytree(recorded / "recordings" / subject, ws / "recordings" / subject)
    (ws / "params.yaml").write_text(QUICK + "subjects: {experts: [X, Y]}\n")
    steps = training_steps(Workspace(ws), Params.load(ws))
    assert [s.says.split(":")[0] for s in steps] == ["no calibration A yet", "no calibration B yet", "no datasets yet"]
    assert "(hri dataset build with params.yaml dataset.calibration: own, each subject's own calibration, " \
           "as subjects.experts X, Y are not all recorded)" in steps[-1].says
    code, out, err = invoke_hri("train", "--subjects", "A", "--model", "svm", cwd=ws)
    assert code == 0, err
    sg = datasets.load(ws / "artifacts/datasets/sg.parquet")
    assert dict(zip(sg.columns["subject"], sg.columns["calibration"])) == {"A": "A", "B": "B"}


def test_without_params_yaml_a_workspace_of_other_subjects_trains_on_all_of_them(tmp_path, monkeypatch, capsys):
    """``hri record --subject H`` then plain ``hri train``: the paper's default A,B name nobody there."""
    from cli import common

    monkeypatch.setattr(common.State, "workspace", tmp_path)  # no params.yaml
    assert common.known_subject_list(None, "--subjects", "subjects.train", ["H", "J", "H"], "in the datasets") == ["H", "J"]
    assert "--subjects: H, J, every subject in the datasets (no params.yaml names subjects.train)" in capsys.readouterr().out
    with pytest.raises(UserError, match="params.yaml subjects.train: no subject 'B' in the datasets"):  # A is there: a typo?
        common.known_subject_list(None, "--subjects", "subjects.train", ["A", "H"], "in the datasets")
    (tmp_path / "params.yaml").write_text("subjects: {train: [A, B]}\n")  # named on purpose: checked as ever
    with pytest.raises(UserError, match="no subject 'A'"):
        common.known_subject_list(None, "--subjects", "subjects.train", ["H"], "in the datasets")
