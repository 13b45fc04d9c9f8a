"""``hri eval stream --leave-subject-out --shots K``: each held-out bundle refit with K shots of its
subject from their earliest recordings in the datasets, which are then not replayed."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import pytest

from tests.conftest import GESTURE_LABELS, invoke_hri, simulate

#: One of each gesture: C's second gesture session, after the first's eight of each.
ONCE = {"name": "once", "seed": 5, "sections": [
    {"gestures": {"labels": GESTURE_LABELS, "repetitions": 1, "sg_s": 3.0, "dg_s": 5.0, "rest_s": 1.0}}]}
#: A session of C not in the datasets: replayed, never a shot.
SHORT = {"name": "short", "seed": 3, "sections": [
    {"gestures": {"labels": ["SG2", "DG1"], "repetitions": 1, "sg_s": 3.0, "dg_s": 5.0, "rest_s": 1.0}},
    {"work": {"seconds": 10, "activities": ["bins"]}}]}


@pytest.fixture(scope="module")
def shots_ws(deploy_workspace: Path, tmp_path_factory) -> tuple[Path, list[Path]]:
    """The deploy workspace with C's second gesture session in its datasets, then a third session
    recorded after the build: C's recordings, oldest first."""
    from pipeline.protocol import expand

    ws = Path(shutil.copytree(deploy_workspace, tmp_path_factory.mktemp("sshots") / "ws"))
    first = ws / "recordings" / "C" / "20260105T090000Z.mcap"
    second = simulate(ws / "recordings" / "C" / "20260106T090000Z.mcap", "C", expand(ONCE))
    code, _, err = invoke_hri("dataset", "build", "--subjects", "A,B,C", "--segmentation", "motion",
                              "--calibration", "artifacts/calibration/experts.json", cwd=ws)
    assert code == 0, err
    third = simulate(ws / "recordings" / "C" / "20260107T090000Z.mcap", "C", expand(SHORT))
    return ws, [first, second, third]


def load_experts(ws: Path):
    from pipeline.segmentation.store import load_calibration

    return load_calibration(ws / "artifacts" / "calibration" / "experts.json")


def _shots(ws: Path, k: int):
    """C's ``k`` shots from the workspace's datasets, as a bundle without C (the experts' calibration kept) takes them."""
    from pipeline.artifacts import workspace_datasets
    from pipeline.evaluation.heldout import earliest_shots
    from pipeline.workspace import Workspace

    w = Workspace.resolve(ws)
    return w, earliest_shots(w, workspace_datasets(w), load_experts(ws), False, "C", k)


def test_the_shots_are_the_first_of_each_gesture_from_the_earliest_recordings(shots_ws) -> None:
    from pipeline.artifacts import workspace_datasets
    from pipeline.fileio import sha256_file
    from pipeline.training import labels

    ws, (first, second, _) = shots_ws
    w, two = _shots(ws, 2)
    assert two.recordings == (first,)  # eight of each there: the second is not needed
    dg = workspace_datasets(w)["dg"]
    rows = [i for i, sha in enumerate(dg.columns["sha256"]) if sha == sha256_file(first)]
    for label in ("DG1", "DG4"):
        mine = sorted((i for i in rows if dg.columns["label"][i] == label), key=lambda i: dg.columns["start_ns"][i])[:2]
        got = two.samples["dg"][0][two.samples["dg"][1] == label]
        np.testing.assert_array_equal(got, dg.x[mine])
    _, nine = _shots(ws, 9)
    assert nine.recordings == (first, second)
    for kind, (x, y) in nine.samples.items():
        counts = {c: int(np.sum(y == c)) for c in set(y)}
        assert set(counts.values()) == {9}, (kind, counts)
        assert set(y) == set(labels(workspace_datasets(w)[kind])) - {"none"}


def test_a_held_out_bundle_with_shots_has_other_heads(shots_ws, tmp_path: Path) -> None:
    from pipeline.bundle.load import load
    from pipeline.evaluation.heldout import Recipe, bundle_without
    from pipeline.training import TrainParams
    from pipeline.workspace import Workspace

    ws, (first, _, _) = shots_ws
    w = Workspace.resolve(ws)
    plain = bundle_without(w, "C", Recipe("mlp", TrainParams(seed=0), "experts"), tmp_path / "0")
    adapted = bundle_without(w, "C", Recipe("mlp", TrainParams(seed=0), "experts", shots=2), tmp_path / "2")
    assert plain.shots == () and adapted.shots == (first,)
    a, b = load(plain.path), load(adapted.path)
    assert b.manifest["training"]["subjects"] == ["A", "B"]
    x = np.asarray(b.manifest["reference"]["dg"]["inputs"], dtype=np.float32)
    assert not np.allclose(a.predict_proba("dg", x), b.predict_proba("dg", x))


def test_eval_stream_with_shots_does_not_replay_the_shot_recordings(shots_ws) -> None:
    ws, (first, second, third) = shots_ws
    code, out, err = invoke_hri("eval", "stream", "--leave-subject-out", "--model", "mlp", "--seed", "0", "--shots", "2",
                                "--no-timelines", first, second, third, cwd=ws)
    assert code == 0, err
    result = json.loads((ws / "artifacts" / "reports" / "stream-loso.json").read_text())
    assert [Path(r["recording"]) for r in result["recordings"]] == [second, third]
    assert result["shots"] == {"C": [str(first)]}
    text = (ws / "artifacts" / "reports" / "stream-loso.md").read_text()
    assert "2 recordings replayed" in text and "2 shots of each gesture" in text and f"C {first.name}" in text


@pytest.mark.parametrize(("shots", "given", "says"), [
    (50, (0, 1, 2), "do not give 50 shots"),
    (9, (0, 1), "none is left to replay"),
])
def test_shots_the_recordings_cannot_spare_are_one_line(shots_ws, shots: int, given: tuple[int, ...], says: str) -> None:
    ws, recs = shots_ws
    report = ws / "artifacts" / "reports" / "stream-loso.json"
    before = report.read_bytes() if report.exists() else None
    code, _, err = invoke_hri("eval", "stream", "--leave-subject-out", "--model", "mlp", "--shots", str(shots),
                              "--no-timelines", *(recs[i] for i in given), cwd=ws)
    assert code == 1 and err.count("\n") == 1 and "subject C" in err and says in err
    assert (report.read_bytes() if report.exists() else None) == before


def test_shots_go_with_leave_subject_out(shots_ws) -> None:
    ws, recs = shots_ws
    code, _, err = invoke_hri("eval", "stream", "--shots", "1", recs[2], cwd=ws)
    assert code == 1 and "--leave-subject-out" in err and err.count("\n") == 1


def test_shots_are_cut_again_with_the_thresholds_the_others_were_rebuilt_with(shots_ws) -> None:
    """When the held-out bundle's calibration was fitted again without the subject, their shots are
    cut with it too, not taken from the workspace's datasets."""
    from dataclasses import replace

    from pipeline.artifacts import workspace_datasets
    from pipeline.evaluation.heldout import earliest_shots

    ws, (first, _, _) = shots_ws
    w, kept = _shots(ws, 2)
    cal = load_experts(ws)
    stricter = replace(cal, thresholds=tuple(1.6 * t for t in cal.thresholds))
    again = earliest_shots(w, workspace_datasets(w), stricter, True, "C", 2)
    assert again.recordings == kept.recordings == (first,)
    assert again.samples["sg"][0].shape == kept.samples["sg"][0].shape
    assert not np.allclose(again.samples["sg"][0], kept.samples["sg"][0])
