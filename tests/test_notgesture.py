"""Not a gesture: blocks of work become ``none`` samples, and a ``none`` block is never emitted live.

One short shift of subject C (calibration, 40 s of four work activities, then SG7 and DG1) is
recorded and its own thresholds calibrated once per module (a small GA: any thresholds do, the
tests compare the samples with the segmentation they come from).
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

import test_recognizer_gates as gates
from conftest import invoke_hri, simulate
from pipeline import datasets
from pipeline.datasets import NONE, none_blocks
from pipeline.evaluation import classification
from pipeline.protocol import expand
from pipeline.recording.reader import Recording, read_recording
from pipeline.runtime.tasks import load_mapping
from pipeline.segmentation.session import Calibration, MotionParams, calibrate, segment
from pipeline.segmentation.store import save_calibration
from pipeline.training import TrainParams
from pipeline.workspace import Workspace

SHIFT = expand({"name": "short-shift", "sections": [
    {"calibration": {"static_s": 5, "motion_s": 5}},
    {"work": {"seconds": 40, "activities": ["bins", "screw", "talk", "scratch"]}},
    {"gestures": {"labels": ["SG7", "DG1"], "repetitions": 1, "ready_s": 2.0}}]})


@pytest.fixture(scope="module")
def shift(tmp_path_factory) -> tuple[Recording, Calibration]:
    rec = read_recording(simulate(tmp_path_factory.mktemp("ws") / "recordings/C/shift.mcap", "C", SHIFT))
    return rec, calibrate([rec], "experts", MotionParams(population=20, generations=3))


def test_the_none_blocks_cover_what_the_live_recognizer_may_classify(deploy_workspace):
    """Wider than the default gates and the ones a bundle of the experts fits."""
    from pipeline.bundle.gates import DEFAULT_GATES
    from pipeline.bundle.load import load

    fitted = load(deploy_workspace / "artifacts" / "bundles" / "hri-1.0.0.onnx").manifest["gates"]
    for gates in (DEFAULT_GATES, fitted):
        assert datasets.NONE_STATIC_MIN_S <= gates["sg_min_s"]
        assert datasets.NONE_DYNAMIC_S[0] <= gates["dg_min_s"] and gates["dg_max_s"] <= datasets.NONE_DYNAMIC_S[1]


def test_every_classifiable_block_of_work_and_every_transition_is_a_none_sample_and_nothing_else(shift):
    """Inside work: every static block held 0.4 s and dynamic block of 1-8 s. Elsewhere: every
    dynamic block of 1-8 s that overlaps no DG step (the calibration's motion, the moves into
    and out of SG7)."""
    rec, cal = shift
    sg, dg = datasets.build([rec], mode="motion", calibrations=lambda s: cal, none=True)
    table, blocks = segment(rec, cal)
    (w0, w1), = [(min(a.start_ns for a in rec.annotations if a.kind == "work"),
                  max(a.stop_ns for a in rec.annotations if a.kind == "work"))]
    (d0, d1), = [(a.start_ns, a.stop_ns) for a in rec.annotations if a.kind == "dg"]
    stamp = table.stamp_ns
    spans = [(int(stamp[a]), int(stamp[min(b, len(stamp) - 1)]), bool(d)) for a, b, d in zip(blocks.start, blocks.stop, blocks.dynamic)]
    work = [(a, b, d) for a, b, d in spans if w0 <= a and b <= w1]
    moves = [(a, b) for a, b, d in spans if d and 1e9 <= b - a <= 8e9 and not (w0 <= a and b <= w1) and (b <= d0 or a >= d1)]
    want_sg = [(a, b) for a, b, d in work if not d and b - a >= 0.4e9]
    want_dg = sorted([(a, b) for a, b, d in work if d and 1e9 <= b - a <= 8e9] + moves)
    for ds, want in ((sg, want_sg), (dg, want_dg)):
        got = sorted((a, b) for a, b, lb in zip(ds.columns["start_ns"], ds.columns["stop_ns"], ds.columns["label"]) if lb == NONE)
        assert got == want and want
        origins = {(o, lb == NONE) for o, lb in zip(ds.columns["origin"], ds.columns["label"])}
        assert origins == ({("work", True), ("command", False)} | ({("transition", True)} if ds.kind == "dg" else set()))
        assert sorted(lb for lb in ds.columns["label"] if lb != NONE) == (["SG7"] if ds.kind == "sg" else ["DG1"])
    assert (len(want_sg), len(want_dg) - len(moves), len(moves) > 0) == (7, 5, True)  # this recording and calibration, exactly


def test_without_none_the_datasets_are_the_gesture_rows_alone_and_builds_are_byte_identical(shift, tmp_path):
    rec, cal = shift
    with_none = datasets.build([rec], mode="motion", calibrations=lambda s: cal, none=True)
    without = datasets.build([rec], mode="motion", calibrations=lambda s: cal)
    for a, b in zip(with_none, without):
        keep = np.asarray(a.columns["label"]) != NONE
        assert np.array_equal(a.x[keep], b.x) and a.rows(keep).columns == b.columns
    again = datasets.build([rec], mode="motion", calibrations=lambda s: cal, none=True)
    for a, b in zip(with_none, again):
        assert datasets.write(a, tmp_path / "a.parquet").read_bytes() == datasets.write(b, tmp_path / "b.parquet").read_bytes()


def test_a_recording_without_work_or_prompts_gives_no_none_blocks_and_without_work_only_transitions(shift):
    rec, cal = shift
    plain = dataclasses.replace(rec, annotations=tuple(a for a in rec.annotations if a.kind != "work"))
    assert {b.origin for b in none_blocks(plain, cal)} == {"transition"}
    bare = dataclasses.replace(rec, annotations=())
    assert none_blocks(bare, cal) == []


def test_none_needs_the_motion_segmentation(shift):
    rec, _ = shift
    with pytest.raises(datasets.UserError, match="motion"):
        datasets.build([rec], mode="oracle", none=True)


def test_hri_dataset_build_adds_none_by_default_and_not_with_no_none(shift):
    rec, cal = shift
    ws = rec.path.parents[2]
    save_calibration(Workspace(ws), cal)
    code, out, err = invoke_hri("dataset", "build", "--subjects", "C", cwd=ws)
    assert code == 0 and "7 of them none" in out and "6 of them none" in out, err
    code, out, err = invoke_hri("dataset", "build", "--subjects", "C", "--no-none", cwd=ws)
    assert code == 0 and "none" not in out, err
    assert datasets.load(ws / "artifacts/datasets/sg.parquet").columns["label"] == ["SG7"]
    code, _, err = invoke_hri("dataset", "build", "--subjects", "C", "--segmentation", "oracle", "--none", cwd=ws)
    assert code == 1 and len(err.strip().splitlines()) == 1 and "motion" in err


class _Heads(gates.FakeBundle):
    """A stand-in bundle answering ``labels[kind]`` for each head."""

    def __init__(self, sg: str, dg: str = "DG1"):
        super().__init__()
        self.answers = {"sg": sg, "dg": dg}

    def predict(self, kind: str, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        return np.array([self.answers[kind]]), np.array([0.99])


def _run(bundle, moving: list[bool]) -> tuple[list, object]:
    r = gates.Recognizer(bundle, gates.LAYOUT, {n: 0.1 for n in gates.feature_names(gates.LAYOUT)}, gates.W, 3.0)
    return [g for b in gates.batches(moving) for g in r.push(b)], r


#: A DG of 3 s, its end pose 1 s, a transition of 0.4 s, then a pose of 1.2 s ended by motion.
COMPOSED = gates.motion(gates.frames_of(3.0))[:-gates.W - 5] + [False] * (gates.W + 25) + [True] * 10 + [False] * 30 + [True] * 5


@pytest.mark.parametrize("moving", [gates.pose_then_motion(gates.frames_of(1.0)), gates.motion(gates.frames_of(3.0))], ids=["sg", "dg"])
def test_a_block_classified_none_is_never_emitted(moving):
    gestures, r = _run(_Heads(NONE, NONE), moving)
    assert gestures == [] and r.counters.not_gesture == 1 and r.counters.recognised == 0


@pytest.mark.parametrize("sg, labels", [("SG1", ["DG1", "DG1+SG1"]), (NONE, ["DG1"])])
def test_a_composed_gesture_ending_in_none_is_dropped_and_its_dg_kept(sg, labels):
    gestures, r = _run(_Heads(sg), COMPOSED)
    assert [g.label for g in gestures] == labels and r.counters.not_gesture == (sg == NONE)


def test_a_dg_classified_none_starts_no_composed_gesture():
    """After a none DG the next pose is an SG of its own, not the end pose of a composed one."""
    gestures, r = _run(_Heads("SG1", NONE), COMPOSED)
    assert [g.label for g in gestures] == ["SG1", "SG1"] and r.counters.not_gesture == 1


def test_the_gesture_mapping_check_ignores_none_and_still_names_a_missing_gesture():
    mapping = load_mapping("default")
    labels = {"sg": [f"SG{i}" for i in range(1, 9)] + [NONE], "dg": [f"DG{i}" for i in range(1, 5)] + [NONE]}
    mapping.check(labels, "bundle")
    used = sorted({p for g in mapping.commands.values() for p in g.split("+") if p.startswith("SG")})
    with pytest.raises(datasets.UserError, match=used[0]):
        mapping.check({**labels, "sg": [lb for lb in labels["sg"] if lb != used[0]]}, "bundle")


def test_table2_leaves_out_the_shift_sessions_samples_and_says_how_many():
    labels = ["SG1", "SG2", "SG2", NONE] * 6
    origins = ["step", "step", "command", "work"] * 6
    offset = {"SG1": 0.0, "SG2": 5.0, NONE: -5.0}
    x = np.random.default_rng(0).normal(size=(len(labels), 3)) + np.array([offset[lb] for lb in labels])[:, None]
    cols = {"label": labels, "subject": (["A"] * 4 + ["C"] * 4) * 3, "repetition": [1] * 8 + [2] * 8 + [1] * 8, "origin": origins}
    ds = datasets.Dataset("sg", ("a", "b", "c"), x, cols, {"eta": 42})
    result = classification.table2({"sg": ds}, ["A"], params=TrainParams(), baselines=False, methods=("svm",))
    cells = result["cells"]["sg"]["svm"]
    rows = list(zip(origins, cols["subject"], cols["repetition"]))
    assert cells["A"]["n"] == sum(o == "step" and s == "A" and r % 2 == 0 for o, s, r in rows) == 2  # A: its even repetitions
    assert cells["C"]["n"] == sum(o == "step" and s == "C" for o, s, r in rows) == 6
    assert all(set(c["per_class"]) == {"SG1", "SG2"} for c in cells.values())
    assert result["notes"] == ["SG: the 6 none samples (blocks of work and transitions, not a gesture) and 6 commands of "
                               "shift sessions are left out: the table scores the paper's sessions and classes"]
