"""Any bundle runs live: one head or two, any layout and labels, with the length gates its
export fitted to the training blocks; a gesture mapping the bundle cannot serve is one line."""

from __future__ import annotations

import json
import shutil
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest
from conftest import invoke_hri
from hypothesis import given, settings
from hypothesis import strategies as st
from test_real_data import DEVICE, device_csv
from test_recognizer_gates import LAYOUT, W, FakeBundle, batches, frames_of, motion, pose_then_motion

from pipeline.bundle import gates
from pipeline.bundle.gates import DEFAULT_GATES
from pipeline.bundle.schema import check as check_manifest
from pipeline.errors import UserError
from pipeline.runtime.recognizer import Recognizer, RecognizerConfig, live_config
from pipeline.runtime.tasks import load_mapping, parse_mapping
from pipeline.segmentation.features import feature_names

ORDER = [f"D{i}" for i in range(1, 5)]
SG8 = [f"SG{i}" for i in range(1, 9)]
G9 = [f"G{i}" for i in range(1, 10)]


def transcript(path: Path) -> list[dict]:
    return [json.loads(line) for line in path.read_text().splitlines()]


# -- a DG-only bundle of a raw-channel device, live ---------------------------------------------

@pytest.fixture(scope="module")
def device_bundle(tmp_path_factory) -> tuple[Path, Path, Path]:
    """A workspace of two imported device takes (four shakes each), a quick block-count
    calibration, order labels D1..D4 and a DG-only MLP bundle: (workspace, bundle, a recording)."""
    ws = tmp_path_factory.mktemp("anybundle")
    (ws / "device.yaml").write_text(DEVICE)
    (ws / "params.yaml").write_text("train: {max_iter: 60, dg: {hidden: 8}}\n")  # a small MLP, quickly
    raw = ws / "raw"
    raw.mkdir()
    for s in (1, 2):
        device_csv(raw / f"person{s}_take1.csv", 10 * s + 1)
    for args in (("recordings", "import", *sorted(raw.glob("*.csv")), "--layout", ws / "device.yaml",
                  "--match", r"person(?P<p>\d+)_", "--subject", "P{p:0>2}"),
                 ("calibrate", "--subject", "dev", "--from", "P01,P02", "--blocks", "4", "--w-range", "10:40",
                  "--generations", "4", "--population", "12"),
                 ("dataset", "build", "--subjects", "P01,P02", "--segmentation", "order", "--order", ",".join(ORDER),
                  "--dg", "channels", "--eta", "16", "--calibration", ws / "artifacts" / "calibration" / "dev.json"),
                 ("train", "--subjects", "P01,P02", "--model", "mlp"),
                 ("export", "--version", "1.0.0")):
        code, _, err = invoke_hri("--workspace", ws, *args, cwd=ws)
        assert code == 0, f"hri {args[0]}: {err}"
    (ws / "device-gestures.yaml").write_text("attention: D1\nselect: D2\nvalidation: D3\nstop: D4\n")
    return ws, ws / "artifacts" / "bundles" / "hri-1.0.0.onnx", sorted((ws / "recordings" / "P02").glob("*.mcap"))[0]


def test_a_dg_only_bundle_runs_in_hri_deploy_from_a_replayed_imported_recording(device_bundle):
    ws, bundle, rec = device_bundle
    log = ws / "dg-only.jsonl"
    code, out, err = invoke_hri("--workspace", ws, "deploy", bundle, "--source", f"replay:{rec}", "--robot", "dry",
                                "--gestures", ws / "device-gestures.yaml", "--fast", "--screen", "none", "--speech", "none",
                                "--log", log, cwd=ws)
    assert code == 0, err
    entries = transcript(log)
    gestures = [e for e in entries if e["type"] == "gesture"]
    assert [g["gesture"] for g in gestures] == ORDER and {g["gesture_kind"] for g in gestures} == {"dg"}
    assert gestures[0]["sent"] and any(e["type"] == "transition" for e in entries)  # D1 is attention: the PRTM answers
    assert "4 gestures" in out  # and the run ended with the recording


def test_the_bundle_ships_the_gates_of_its_training_blocks_and_inspect_shows_them(device_bundle):
    ws, bundle, _ = device_bundle
    from pipeline import datasets
    from pipeline.bundle.load import load

    ds = datasets.load(ws / "artifacts" / "datasets" / "dg.parquet")
    shipped = load(bundle).manifest["gates"]
    assert shipped == gates.fit({"dg": ds}, ["P01", "P02"]) and shipped["blocks"]["dg"]["n"] == 8
    code, out, err = invoke_hri("--workspace", ws, "bundle", "inspect", bundle, cwd=ws)
    assert code == 0 and f"dg_min_s {shipped['dg_min_s']:g}, dg_max_s {shipped['dg_max_s']:g}" in out and "DG n 8" in out, err


def test_a_mapping_the_bundle_cannot_serve_is_one_line_before_the_run(device_bundle):
    ws, bundle, rec = device_bundle
    code, out, err = invoke_hri("--workspace", ws, "deploy", bundle, "--source", f"replay:{rec}", "--robot", "dry", "--fast",
                                "--screen", "none", cwd=ws)
    assert code == 1 and err.strip() == ("hri: error: bundle hri-1.0.0.onnx cannot serve the gesture mapping default: attention is "
                                         "DG1, but the bundle has only a DG head (D1..D4); give --gestures with its labels")
    assert "unsigned" not in err and not (ws / "artifacts" / "deploy").exists()


def test_deploy_and_replay_take_the_same_gates_from_the_bundle(device_bundle):
    from pipeline.bundle.load import load
    from pipeline.runtime.deploy import Runtime
    from pipeline.runtime.replay import replay
    from pipeline.runtime.robots import open_robot
    from pipeline.runtime.tasks import load_tasks
    from pipeline.sources.replay import ReplaySource

    ws, path, rec = device_bundle
    b = load(path)
    seg, mapping = b.manifest["segmentation"], load_mapping(ws / "device-gestures.yaml")
    runtime = Runtime(b, ReplaySource(rec), open_robot("dry"), load_tasks(), mapping, seg["thresholds"], seg["w"], seg["k_s"])
    try:
        runtime.start()
    finally:
        runtime.close()
    replayed = replay(rec, b, seg["thresholds"], seg["w"], seg["k_s"], mapping)
    shipped = b.manifest["gates"]
    for config in (runtime.recognizer_config, runtime.recognizer.config, replayed.config):
        assert (config.dg_min_s, config.dg_max_s) == (shipped["dg_min_s"], shipped["dg_max_s"])
        assert config.sg_min_s == DEFAULT_GATES["sg_min_s"] and config.immediate == ("D4",)
    assert [g.label for g in replayed.gestures] == ORDER


# -- an SG-only bundle of the simulator, live ---------------------------------------------------

def test_an_sg_only_bundle_exported_with_heads_sg_runs_on_a_replayed_simulated_recording(deploy_workspace, tmp_path):
    ws = Path(shutil.copytree(deploy_workspace, tmp_path / "ws"))
    code, out, err = invoke_hri("export", "--heads", "sg", "--version", "2.0.0", cwd=ws)
    assert code == 0, err
    bundle = ws / "artifacts" / "bundles" / "hri-2.0.0.onnx"
    code, out, err = invoke_hri("bundle", "inspect", bundle, cwd=ws)
    assert code == 0 and "SG head" in out and "DG head" not in out and "sg_min_s" in out and "dg_min_s" not in out, err
    (ws / "sg.yaml").write_text("attention: SG3\nselect: SG7\nvalidation: SG2\nstop: SG4\nabort: SG5\n")
    rec = sorted((ws / "recordings" / "C").glob("*.mcap"))[0]
    log = ws / "sg-only.jsonl"
    code, out, err = invoke_hri("deploy", bundle, "--source", f"replay:{rec}", "--robot", "dry", "--gestures", ws / "sg.yaml",
                                "--fast", "--screen", "none", "--speech", "none", "--duration", "60", "--log", log, cwd=ws)
    assert code == 0, err
    gestures = [e for e in transcript(log) if e["type"] == "gesture"]
    assert len(gestures) >= 5 and {g["gesture_kind"] for g in gestures} == {"sg"}
    assert {g["gesture"] for g in gestures} <= set(SG8)


@pytest.mark.parametrize("heads, needle", [("sg,dg,xg", "--heads is sg, dg or sg,dg"), ("", "--heads is sg, dg or sg,dg")])
def test_export_heads_is_checked(deploy_workspace, heads, needle):
    code, _, err = invoke_hri("export", "--heads", heads, "--version", "9.0.0", cwd=deploy_workspace)
    assert code == 1 and needle in err and "Traceback" not in err


# -- the recognizer with one head ---------------------------------------------------------------

def one_head(kind: str) -> Recognizer:
    bundle = FakeBundle(kinds=(kind,))
    return Recognizer(bundle, LAYOUT, {name: 0.1 for name in feature_names(LAYOUT)}, W, 3.0,
                      RecognizerConfig(immediate=(f"{kind.upper()}1",)))


@pytest.mark.parametrize("kind, moving, found", [
    ("dg", pose_then_motion(frames_of(1.0)), []),  # a held pose is no gesture without an SG head, not even an immediate one
    ("dg", motion(frames_of(3.0)), ["DG1"]),
    ("sg", pose_then_motion(frames_of(1.0)), ["SG1"]),
    ("sg", motion(frames_of(3.0)), ["SG1"]),  # nor a motion without a DG head: only the pose held after it
])
def test_a_one_head_bundle_recognises_its_kind_only(kind, moving, found):
    r = one_head(kind)
    gestures = [g for b in batches(moving) for g in r.push(b)]
    assert [g.label for g in gestures] == found and {g.kind for g in gestures} <= {kind}


def test_a_dg_stop_counts_outside_the_zone_when_its_motion_ends():
    r = one_head("dg")  # DG1 is the Stop
    gestures = [g for b in batches(motion(frames_of(3.0)), uwb={}) for g in r.push(b)]
    assert [g.label for g in gestures] == ["DG1"] and gestures[0].stop_ns < gestures[0].detected_ns


# -- gates -------------------------------------------------------------------------------------

def dataset(seconds, subjects=None, labels=None) -> SimpleNamespace:
    """What ``gates.fit`` reads of a dataset: block spans, labels and subjects."""
    start = np.arange(len(seconds), dtype=np.int64) * 10**11
    return SimpleNamespace(x=np.zeros((len(seconds), 1)), columns={
        "start_ns": start.tolist(), "stop_ns": (start + np.round(np.asarray(seconds) * 1e9).astype(np.int64)).tolist(),
        "subject": subjects or ["A"] * len(seconds), "repetition": [1] * len(seconds),
        "label": labels or ["G1"] * len(seconds)})


def test_gates_are_the_factors_times_the_percentiles_of_the_training_blocks():
    dg = dataset(list(range(1, 102)) + [500.0], ["A"] * 101 + ["Z"])  # 1..101 s for A: p1 2 s, p99 100 s
    # 0.5..1.5 s: p1 0.51 s; the work blocks (none) of 0.05 s are no gesture's length
    sg = dataset([0.5 + 0.01 * i for i in range(101)] + [0.05] * 5, labels=["SG1"] * 101 + ["none"] * 5)
    got = gates.fit({"sg": sg, "dg": dg}, ["A"])
    assert got == {"sg_min_s": 0.17, "dg_min_s": 1.8, "dg_max_s": 125.0,
                   "blocks": {"sg": {"n": 101, "p1_s": 0.51}, "dg": {"n": 101, "p1_s": 2.0, "p99_s": 100.0}}}
    assert gates.fit({"dg": dg})["blocks"]["dg"]["n"] == 102  # Z's block counts when every subject trained


@settings(max_examples=50, deadline=None)
@given(st.lists(st.floats(0.05, 30.0), min_size=1, max_size=60))
def test_fitted_gates_are_ordered_and_bounded_by_the_blocks(seconds):
    got = gates.fit({"dg": dataset(seconds)})
    lo, hi = min(seconds), max(seconds)
    assert 0.9 * lo - 1e-3 <= got["dg_min_s"] <= got["dg_max_s"] <= 1.25 * hi + 1e-3


def test_the_manifest_schema_checks_the_gates(device_bundle):
    from pipeline.bundle import manifest as mf
    from pipeline.bundle.load import read_manifest

    m = read_manifest(device_bundle[1])
    with pytest.raises(UserError, match=r"manifest field 'gates.dg_min_s': at most dg_max_s"):
        check_manifest({**m, "gates": {**m["gates"], "dg_min_s": m["gates"]["dg_max_s"] + 1}}, "b.onnx", mf.KINDS)
    with pytest.raises(UserError, match=r"manifest field 'gates.dg_max_s': a finite positive number"):
        check_manifest({**m, "gates": {**m["gates"], "dg_max_s": -1}}, "b.onnx", mf.KINDS)


def test_a_bundle_without_gates_keeps_the_constants_and_an_explicit_gate_wins():
    bare = FakeBundle()
    assert RecognizerConfig().for_bundle(bare) == RecognizerConfig(**DEFAULT_GATES)
    shipped = FakeBundle(manifest={**bare.manifest, "gates": {"dg_min_s": 0.3, "dg_max_s": 1.9, "blocks": {}}})
    config = RecognizerConfig(dg_max_s=4.0).for_bundle(shipped)
    assert (config.sg_min_s, config.dg_min_s, config.dg_max_s) == (0.6, 0.3, 4.0)
    mapping = parse_mapping({"attention": "DG1", "select": "SG7", "validation": "SG2", "stop": "SG4"}, "m")
    live = live_config(RecognizerConfig(), mapping, False, shipped)
    assert (live.dg_min_s, live.dg_max_s, live.immediate, live.zone_m) == (0.3, 1.9, ("SG4",), float("inf"))


# -- the mapping against the bundle -------------------------------------------------------------

MAPPING = {"attention": "DG1", "select": "SG7", "validation": "SG2", "stop": "SG4"}


@pytest.mark.parametrize("mapping, labels, says", [
    ({**MAPPING, "attention": "G1", "stop": "SG4"}, {"dg": G9},
     "select is SG7, but the bundle has only a DG head (G1..G9)"),
    ({**MAPPING, "initialize": "DG3+SG6"}, {"sg": SG8},
     "attention is DG1, but the bundle has only an SG head (SG1..SG8)"),
    ({"attention": "SG1", "select": "SG7", "validation": "SG2", "stop": "SG4", "initialize": "DG3+SG6"}, {"sg": SG8},
     "initialize is DG3+SG6 (a DG label, then an SG label), but the bundle has only an SG head (SG1..SG8)"),
    ({**MAPPING, "initialize": "SG6+DG3"}, {"sg": SG8, "dg": ["DG1", "DG3"]},
     "initialize is SG6+DG3 (a DG label, then an SG label), but the bundle's DG head has no SG6 (SG: SG1..SG8; DG: DG1, DG3)"),
    ({**MAPPING, "abort": "SG9"}, {"sg": SG8, "dg": ["DG1", "DG3"]},
     "abort is SG9, but neither of the bundle's heads has SG9 (SG: SG1..SG8; DG: DG1, DG3)"),
])
def test_a_mapping_a_bundle_cannot_serve_says_what_is_missing_in_one_line(mapping, labels, says):
    with pytest.raises(UserError) as info:
        parse_mapping(mapping, "gestures.yaml").check(labels, "/b/hri-1.2.0.onnx")
    assert str(info.value) == f"bundle hri-1.2.0.onnx cannot serve the gesture mapping gestures.yaml: {says}; give --gestures with its labels"


def test_labels_belong_to_the_head_the_bundle_says_not_to_a_prefix():
    parse_mapping({"attention": "wave", "select": "point", "validation": "nod", "stop": "palm", "initialize": "swipe+palm"},
                  "m").check({"sg": ["palm", "point", "nod"], "dg": ["wave", "swipe"]}, "b.onnx")
    load_mapping("eaai").check({"dg": G9}, "b.onnx")
    assert load_mapping("eaai").commands["stop"] == "G7"
