"""Segmentation on recordings: GA calibration, block tables, Table 1, and bad input."""

import json

import numpy as np
import pytest
from conftest import invoke_hri, simulate
from pipeline.recording.synthetic import write_recording

from pipeline.errors import UserError
from pipeline.protocol import expand
from pipeline.recording.reader import read_recording
from pipeline.segmentation.features import motion_features
from pipeline.segmentation.session import Calibration, MotionParams, calibrate, calibration_blocks, segment

FAST = MotionParams(generations=15)


@pytest.fixture(scope="module")
def workspace(tmp_path_factory):
    ws = tmp_path_factory.mktemp("ws")
    for subject in ("A", "C"):
        simulate(ws / "recordings" / subject / "20260105T090000Z.mcap", subject)
    return ws


def _rec(ws, subject):
    return read_recording(next((ws / "recordings" / subject).glob("*.mcap")))


def test_calibration_is_reproducible_bounded_and_segments_an_expert_well(workspace):
    rec = _rec(workspace, "A")
    cal = calibrate([rec], "A", FAST)
    again = calibrate([rec], "A", FAST)
    assert cal.thresholds == again.thresholds and len(cal.history) == FAST.generations + 1
    assert all(b <= a + 1e-12 for a, b in zip(cal.history, cal.history[1:]))  # elitist: never worse
    static, motion = calibration_blocks(rec, motion_features(rec))
    both = np.vstack([static, motion])
    assert (np.asarray(cal.thresholds) >= both.min(axis=0) - 1e-12).all()
    assert (np.asarray(cal.thresholds) <= both.max(axis=0) + 1e-12).all()
    assert cal.error < 0.05
    restored = Calibration.from_json(json.loads(json.dumps(cal.to_json())), "c.json")
    assert restored == cal
    table, blocks = segment(rec, cal)
    assert blocks.dynamic.sum() > 20 and blocks.stop[-1] == len(table.stamp_ns)


def test_cli_calibrate_segment_and_plot(workspace):
    code, out, err = invoke_hri("calibrate", "-s", "C", "--plot", "--generations", "10", cwd=workspace)
    assert code == 0, err
    cal = json.loads((workspace / "artifacts/calibration/C.json").read_text())
    assert set(cal["thresholds"]) == {f"{s}.{q}" for s in ("torso", "right_upper_arm", "right_forearm", "left_upper_arm", "left_forearm") for q in ("gyr", "acc")}
    assert cal["params"]["w"] == 20 and cal["params"]["k_s"] == 3.0 and cal["params"]["population"] == 100
    assert len(cal["history"]) == 11 and len(cal["recordings"][0]["sha256"]) == 64
    assert (workspace / "artifacts/calibration/C.png").stat().st_size > 1000
    code, out, err = invoke_hri("segment", "-c", "artifacts/calibration/C.json", cwd=workspace)
    assert code == 0, err
    import pandas as pd

    table = pd.read_parquet(workspace / "artifacts/segments/C/20260105T090000Z.parquet")
    assert list(table.columns) == ["recording", "start_frame", "stop_frame", "start_s", "stop_s", "detected_stop_s", "kind"]
    assert set(table.kind) == {"static", "dynamic"} and (table.stop_frame > table.start_frame).all()
    code, out, err = invoke_hri("plot", "segments", "recordings/C/20260105T090000Z.mcap", cwd=workspace)
    assert code == 0 and (workspace / "artifacts/plots/20260105T090000Z-segments.png").exists(), err


def test_cli_table1_writes_markdown_json_and_sweep(workspace):
    code, out, err = invoke_hri("eval", "segmentation", "--subjects", "A,C", "--experts", "A", cwd=workspace)
    assert code == 0, err
    result = json.loads((workspace / "artifacts/reports/segmentation.json").read_text())
    for mode in ("experts", "per_user"):
        for method in ("unsupervised", "ann", "lstm"):
            for subject in ("A", "C"):
                row = result["modes"][mode][method][subject]
                assert 0 <= row["error"] <= 1 and row["composed"] == 10
    assert result["modes"]["per_user"]["unsupervised"]["A"]["error"] < 0.3
    assert set(result["sweep"]) == {"5", "10", "15", "20", "25", "30", "40"}
    md = (workspace / "artifacts/reports/segmentation.md").read_text()
    assert "| Proposed solution (unsupervised) |" in md and "Window sweep" in md
    assert (workspace / "artifacts/reports/segmentation-sweep.png").stat().st_size > 1000


def test_missing_and_one_sided_calibration_blocks(tmp_path):
    rec = read_recording(simulate(tmp_path / "c.mcap", "A", "composed"))
    with pytest.raises(UserError, match="no calibration blocks.*--protocol calibration"):
        calibration_blocks(rec, motion_features(rec))
    one = expand({"name": "half", "sections": [{"calibration": {"static_s": 4, "motion_s": 4}}]})
    one = type(one)(one.name, tuple(s for s in one.steps if s.kind != "calibration-motion"))
    rec = read_recording(simulate(tmp_path / "h.mcap", "A", one))
    with pytest.raises(UserError, match="no calibration-motion block"):
        calibration_blocks(rec, motion_features(rec))


def test_unequal_calibration_blocks(tmp_path):
    proto = expand({"name": "uneq", "sections": [{"calibration": {"static_s": 4, "motion_s": 6}}]})
    rec = read_recording(simulate(tmp_path / "u.mcap", "A", proto))
    with pytest.raises(UserError, match="unequal length"):
        calibration_blocks(rec, motion_features(rec))


def test_layout_without_motion_features_and_mismatched_calibration(tmp_path, workspace):
    layout = {"name": "orientation-only", "rate_hz": 25, "sites": {"wrist": {"quat": "wxyz"}}}
    rec = read_recording(write_recording(tmp_path / "q.mcap", layout, seconds=3).path)
    with pytest.raises(UserError, match="no acc or gyr channels"):
        motion_features(rec)
    wrist = {"name": "wrist", "rate_hz": 25, "sites": {"wrist": {"acc": "xyz", "gyr": "xyz"}}}
    other = read_recording(write_recording(tmp_path / "w.mcap", wrist, seconds=3).path)
    cal = calibrate([_rec(workspace, "A")], "A", FAST)
    with pytest.raises(UserError, match="calibration of subject A was made for"):
        segment(other, cal)


def test_bad_calibration_files_are_one_line_errors(tmp_path, workspace):
    rec = "recordings/A/20260105T090000Z.mcap"
    bad = tmp_path / "bad.json"
    bad.write_text("{not json")
    wrong = tmp_path / "wrong.json"
    wrong.write_text(json.dumps({"format": 1, "subject": "A"}))
    for path, needle in [(bad, "not valid JSON"), (wrong, "not a calibration file"), (tmp_path / "none.json", "calibration not found")]:
        code, _, err = invoke_hri("segment", rec, "-c", path, cwd=workspace)
        assert code == 1 and needle in err and len(err.strip().splitlines()) == 1, err
    code, _, err = invoke_hri("calibrate", "-s", "Z", cwd=workspace)
    assert code == 1 and "--protocol segmentation" in err
