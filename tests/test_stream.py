"""``hri eval stream``: the live recognizer replayed on recordings, scored; and the bundles it makes
without a subject for leave-subject-out."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import pytest

from tests.conftest import invoke_hri, simulate

#: A short session of C: two commands, a stretch of work, a composed gesture, a Stop.
SHORT = {"name": "short", "seed": 3, "sections": [
    {"gestures": {"labels": ["SG2", "DG1"], "repetitions": 1, "sg_s": 3.0, "dg_s": 5.0, "rest_s": 1.0}},
    {"work": {"seconds": 20, "activities": ["bins", "screw"]}},
    {"composed": {"sequences": [["DG3", "SG7"]], "repetitions": 1, "step_s": 12}},
    {"gestures": {"labels": ["SG4"], "repetitions": 1, "sg_s": 3.0, "dg_s": 5.0, "rest_s": 1.0}}]}


@pytest.fixture(scope="module")
def stream_ws(deploy_workspace: Path, tmp_path_factory) -> tuple[Path, Path]:
    """A copy of the deploy workspace and a short session of C recorded into it."""
    from pipeline.protocol import expand

    ws = Path(shutil.copytree(deploy_workspace, tmp_path_factory.mktemp("stream") / "ws"))
    rec = simulate(ws / "recordings" / "C" / "20260106T090000Z.mcap", "C", expand(SHORT))
    return ws, rec


def test_eval_stream_scores_a_replayed_session_and_writes_its_reports(stream_ws) -> None:
    ws, rec = stream_ws
    code, out, err = invoke_hri("eval", "stream", rec, cwd=ws)
    assert code == 0, err
    reports = ws / "artifacts" / "reports"
    result = json.loads((reports / "stream.json").read_text())
    (only,) = result["recordings"]
    score = only["score"]
    assert only["subject"] == "C" and only["truth"] == "steps"
    assert score["truth"] == 4  # SG2, DG1, DG3+SG7, SG4: every step with its truth block
    assert score["hits"] + score["misses"] == score["truth"]
    assert score["hits"] + score["fps"] == score["emitted"] == sum(g["scored"] for g in only["gestures"])
    assert score["work_s"] == pytest.approx(20.0, abs=0.1)
    pooled = result["summary"]["pooled"]
    assert pooled["hits"] == score["hits"] and pooled["false_activations"]["k"] == score["false_activations"]
    metrics = json.loads((reports / "stream-metrics.json").read_text())
    assert metrics["stream.f1.value"] == pooled["f1"]["value"]
    assert (reports / "stream" / f"C-{rec.stem}.png").stat().st_size > 1000
    assert "| C | 1 |" in (reports / "stream.md").read_text() and out.rstrip().endswith("artifacts/reports/stream.md")


def test_eval_stream_and_deploy_from_the_replay_emit_the_same_gestures(stream_ws, tmp_path: Path) -> None:
    ws, rec = stream_ws
    code, _, err = invoke_hri("eval", "stream", rec, "--no-timelines", cwd=ws)
    assert code == 0, err
    streamed = json.loads((ws / "artifacts" / "reports" / "stream.json").read_text())["recordings"][0]["gestures"]
    log = tmp_path / "replay.jsonl"
    code, _, err = invoke_hri("deploy", "artifacts/bundles/hri-1.0.0.onnx", "--source", f"replay:{rec}", "--robot", "dry",
                              "--screen", "none", "--speech", "none", "--fast", "--log", log, cwd=ws)
    assert code == 0, err
    deployed = [json.loads(line) for line in log.read_text().splitlines()]
    deployed = [e for e in deployed if e["type"] == "gesture"]
    assert streamed, "the session's gestures were recognised"
    assert [(g["label"], g["kind"], g["confidence"]) for g in streamed] == \
        [(e["gesture"], e["gesture_kind"], e["confidence"]) for e in deployed]


def test_a_recording_without_steps_needs_its_order(stream_ws, tmp_path: Path) -> None:
    from pipeline.protocol import expand

    ws, _ = stream_ws
    bare = simulate(tmp_path / "bare.mcap", "C", expand({"name": "bare", "seed": 0, "sections": [
        {"work": {"seconds": 4, "activities": ["bins"]}}]}))
    before = sorted(p.name for p in (ws / "artifacts" / "reports").glob("*"))
    code, _, err = invoke_hri("eval", "stream", bare, cwd=ws)
    assert code == 1 and err.count("\n") == 1 and "has no gesture steps" in err and "--order" in err
    assert sorted(p.name for p in (ws / "artifacts" / "reports").glob("*")) == before


def test_a_held_out_bundle_never_saw_the_subject(stream_ws, tmp_path: Path) -> None:
    """Held out C: the experts' calibration (A, B) stays, the heads train on A and B. Held out A:
    the calibration is fitted again on B's recordings alone and the datasets rebuilt with it."""
    from pipeline.bundle.load import load
    from pipeline.evaluation.heldout import Recipe, bundle_without, calibration_recordings
    from pipeline.segmentation.store import load_calibration
    from pipeline.training import TrainParams
    from pipeline.workspace import Workspace

    ws = Workspace.resolve(stream_ws[0])
    recipe = Recipe("mlp", TrainParams(seed=0), "experts")
    experts = load_calibration(ws.artifacts / "calibration" / "experts.json")
    assert {rec.subject for rec in calibration_recordings(ws, experts)} == {"A", "B"}
    without_c = load(bundle_without(ws, "C", recipe, tmp_path / "C").path).manifest
    assert without_c["training"]["subjects"] == ["A", "B"]
    assert without_c["segmentation"]["thresholds"] == dict(zip(experts.features, experts.thresholds))
    without_a = load(bundle_without(ws, "A", recipe, tmp_path / "A").path).manifest
    assert without_a["training"]["subjects"] == ["B", "C"]
    assert without_a["segmentation"]["calibration"] == "experts-without-A"
    assert without_a["segmentation"]["thresholds"] != without_c["segmentation"]["thresholds"]
