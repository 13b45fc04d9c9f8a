"""Unannotated device recordings: headerless tables, batch import, block-count calibration,
labels by order, and datasets and bundles of one kind only."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import yaml
from conftest import invoke_hri
from hypothesis import given, settings
from hypothesis import strategies as st

from pipeline.errors import UserError
from pipeline.layout import Layout, load_layout
from pipeline.recording import tables
from pipeline.segmentation.blocks import blocks_from_motion
from pipeline.segmentation.calibration import BlockCount, dynamic_counts
from pipeline.segmentation.motion import OfflineMotion

ROOT = Path(__file__).resolve().parents[1]
EAAI = ROOT.parent / "shared" / "datasets" / "eaai-inertial-gestures"
RATE = 62.5
GESTURES = 4

DEVICE = """name: device
rate_hz: 62.5
table:
  columns: [w.acc.x, w.acc.y, w.acc.z, -, w.gyr.x, w.gyr.z, time]
  time_scale: 0.001
sites:
  w:
    acc: {axes: xyz, scale: 0.06, offset: -20.0}
    gyr: {axes: xz, scale: 0.01, offset: -2.8}
"""
DEVICE_LAYOUT = Layout.from_dict(yaml.safe_load(DEVICE), "device.yaml")


def device_csv(path: Path, seed: int, gestures: int = GESTURES) -> Path:
    """Raw counts: rest, then ``gestures`` shaking bursts of 1.2 s with 2.5 s pauses, as a device writes them."""
    rng = np.random.default_rng(seed)
    pause, burst = int(2.5 * RATE), int(1.2 * RATE)
    n = pause + gestures * (burst + pause)
    moving = np.zeros(n, bool)
    for g in range(gestures):
        moving[pause + g * (burst + pause):][:burst] = True
    t = np.arange(n)
    acc = 333 + 2 * rng.normal(size=(n, 3)) + np.where(moving, 60, 0)[:, None] * np.sin(t[:, None] * 0.9 + np.arange(3))
    acc[:, 2] += 163  # gravity on z
    gyr = 280 + 1.5 * rng.normal(size=(n, 2)) + np.where(moving, 90, 0)[:, None] * np.cos(t * 0.7)[:, None]
    rows = np.column_stack([acc, np.full(n, 7), gyr, 16 * t + 5]).round()
    np.savetxt(path, rows, fmt="%d", delimiter=",")
    return path


def test_a_layout_table_section_reads_headerless_device_csv(tmp_path: Path) -> None:
    layout = DEVICE_LAYOUT
    assert Layout.from_dict(layout.to_dict()) == layout
    path = device_csv(tmp_path / "take.csv", 0)
    batch = tables.import_table(path, layout)
    raw = np.loadtxt(path, delimiter=",")
    imu = batch.imu[0]
    np.testing.assert_allclose(imu.stamp_ns, raw[:, 6] * 1e6)
    np.testing.assert_allclose(imu.acc[:, 1], raw[:, 1] * 0.06 - 20.0)
    np.testing.assert_allclose(imu.gyr[:, 2], raw[:, 5] * 0.01 - 2.8)
    assert np.isnan(imu.gyr[:, 1]).all()


@pytest.mark.parametrize("table, why", [
    ({"columns": ["w.acc.x", "time"]}, "'w.acc.y' has no column"),
    ({"columns": ["w.acc.x", "w.acc.x", "time"]}, "named twice"),
    ({"columns": ["w.acc.q", "time"]}, "'w.acc.q' is not"),
    ({"columns": ["w.acc.x", "w.acc.y", "time"], "time_scale": 0}, "must be positive"),
    ({"rows": 3}, "table.rows"),
])
def test_bad_table_sections_name_the_field(table: dict, why: str) -> None:
    with pytest.raises(UserError, match=why):
        Layout.from_dict({"name": "x", "rate_hz": 10, "sites": {"w": {"acc": "xy"}}, "table": table})


def test_a_device_csv_with_other_columns_is_refused(tmp_path: Path) -> None:
    layout = DEVICE_LAYOUT
    (tmp_path / "short.csv").write_text("1,2,3\n4,5,6\n")
    with pytest.raises(UserError, match="short.csv: 3 columns, but layout 'device' describes 7"):
        tables.read_table(tmp_path / "short.csv", layout)


@settings(max_examples=60, deadline=None)
@given(st.lists(st.booleans(), min_size=1, max_size=120), st.integers(1, 12), st.integers(0, 8))
def test_dynamic_counts_equal_the_block_table(hits: list[bool], w: int, min_frames: int) -> None:
    """The GA's vectorised count is the number of dynamic blocks ``hri segment`` writes."""
    features = np.where(np.array(hits), 5.0, 0.0)[:, None]
    thresholds = np.array([[1.0], [10.0]])  # the second never fires
    counted = dynamic_counts(features, thresholds, w, 1.0, min_frames)
    blocks = blocks_from_motion(OfflineMotion(thresholds[0], w, 1.0).transform(features), w)
    assert counted[0] == int((blocks.dynamic & (blocks.stop - blocks.start >= min_frames)).sum())
    assert counted[1] == 0


def test_block_count_fitness_scores_recordings_and_learns_the_window() -> None:
    quiet = np.zeros((30, 1))
    burst = np.ones((10, 1))
    rec = np.vstack([quiet, burst, quiet[:5], burst, quiet, burst, quiet])  # 3 bursts, two 5 frames apart
    fitness = BlockCount((rec,), expected=2, k_s=1.0, w_bounds=(2, 20))
    genes = np.array([[0.5, 3.0], [0.5, 12.0], [2.0, 12.0]])  # w 3: three blocks; w 12: two; too high: none
    assert fitness.counts(genes)[:, 0].tolist() == [3, 2, 0]
    scores = fitness(genes)
    assert scores[1] < 0.5 and min(scores[0], scores[2]) >= 1  # the tie-break stays below one recording
    with pytest.raises(UserError, match="at least 1"):
        BlockCount((rec,), expected=0)


@pytest.fixture(scope="module")
def device_workspace(tmp_path_factory) -> Path:
    """Three subjects x two takes of a four-gesture device recording, imported as a batch."""
    work = tmp_path_factory.mktemp("device")
    (work / "device.yaml").write_text(DEVICE)
    raw = work / "raw"
    raw.mkdir()
    for s in (1, 2, 3):
        for m in (1, 2):
            device_csv(raw / f"person{s}_take{m}.csv", 10 * s + m)
    code, out, err = invoke_hri("--workspace", work, "recordings", "import", *sorted(raw.glob("*.csv")), "--layout", work / "device.yaml",
                             "--match", r"person(?P<p>\d+)_", "--subject", "P{p:0>2}", cwd=work)
    assert code == 0, err
    assert "imported 6 tables" in out
    return work


def test_batch_import_names_recordings_after_their_tables_and_skips_them_on_rerun(device_workspace: Path) -> None:
    made = sorted(p.relative_to(device_workspace / "recordings").as_posix() for p in (device_workspace / "recordings").glob("*/*.mcap"))
    assert made == [f"P0{s}/person{s}_take{m}.mcap" for s in (1, 2, 3) for m in (1, 2)]
    before = {p: p.stat().st_mtime_ns for p in (device_workspace / "recordings").glob("*/*.mcap")}
    code, out, err = invoke_hri("--workspace", device_workspace, "recordings", "import", *sorted((device_workspace / "raw").glob("*.csv")),
                             "--layout", device_workspace / "device.yaml", "--match", r"person(?P<p>\d+)_", "--subject", "P{p:0>2}",
                             cwd=device_workspace)
    assert code == 0, err
    assert "imported 0 tables" in out and "6 were imported before (skipped)" in out
    assert {p: p.stat().st_mtime_ns for p in before} == before
    code, _, err = invoke_hri("--workspace", device_workspace, "recordings", "import", device_workspace / "raw" / "person1_take1.csv",
                           "--layout", device_workspace / "device.yaml", "--match", r"nobody(?P<p>\d+)", "--subject", "P{p}")
    assert code != 0 and "does not match the file name" in err and "Traceback" not in err


def test_block_count_calibration_order_labels_and_a_dg_only_cnn_bundle(device_workspace: Path) -> None:
    ws = device_workspace
    code, out, err = invoke_hri("--workspace", ws, "calibrate", "--subject", "dev", "--from", "P01,P02", "--blocks", str(GESTURES),
                             "--w-range", "10:60", "--generations", "8", "--population", "30", cwd=ws)
    assert code == 0, err
    cal = json.loads((ws / "artifacts" / "calibration" / "dev.json").read_text())
    assert cal["fitness"] == f"block-count:{GESTURES}" and cal["error"] == 0.0 and 10 <= cal["params"]["w"] <= 60
    order = ",".join(f"D{i}" for i in range(1, GESTURES + 1))
    code, out, err = invoke_hri("--workspace", ws, "dataset", "build", "--subjects", "P01,P02,P03", "--segmentation", "order",
                             "--order", order, "--dg", "channels", "--eta", "16", "--calibration", ws / "artifacts" / "calibration" / "dev.json",
                             cwd=ws)
    assert code == 0, err
    assert "6 of 6 recordings were cut into exactly 4" in out
    assert not (ws / "artifacts" / "datasets" / "sg.parquet").exists()
    from pipeline import datasets

    dg = datasets.load(ws / "artifacts" / "datasets" / "dg.parquet")
    assert dg.columns["label"] == [f"D{i}" for i in range(1, GESTURES + 1)] * 6 and dg.x.shape == (24, 16 * 5)  # acc xyz + gyr xz
    code, out, err = invoke_hri("--workspace", ws, "train", "--subjects", "P01,P02,P03", "--model", "cnn", cwd=ws)
    assert code == 0, err
    assert (ws / "artifacts" / "models" / "dg-cnn.pt").is_file() and not (ws / "artifacts" / "models" / "sg-cnn.pt").exists()
    code, out, err = invoke_hri("--workspace", ws, "export", "--model", "cnn", "--version", "1.0.0", cwd=ws)
    assert code == 0, err
    bundle = out.strip().splitlines()[-1]
    code, out, err = invoke_hri("--workspace", ws, "bundle", "verify", bundle, cwd=ws)
    assert code == 0 and "DG max" in out and "SG" not in out.split("reproduced")[1], err
    code, out, err = invoke_hri("--workspace", ws, "bundle", "inspect", bundle, cwd=ws)
    assert code == 0 and "DG head" in out and "SG head" not in out, err
    from pipeline.bundle.load import load

    gates = load(ws / bundle).manifest["gates"]  # the live gates of its one head, from its 24 blocks
    assert set(gates) == {"blocks", "dg_min_s", "dg_max_s"} and gates["blocks"]["dg"]["n"] == 24


def test_order_labels_need_their_option(device_workspace: Path) -> None:
    code, _, err = invoke_hri("--workspace", device_workspace, "dataset", "build", "--subjects", "P01", "--segmentation", "order",
                           cwd=device_workspace)
    assert code != 0 and "--order" in err and "Traceback" not in err


@pytest.mark.skipif(not EAAI.is_dir(), reason="the shared EAAI dataset is not here")
def test_the_shipped_eaai_layout_reads_the_real_files() -> None:
    layout = load_layout(ROOT / "layouts" / "eaai.yaml")
    batch = tables.import_table(EAAI / "subject1_measurement1.csv", layout)
    wrist = batch.imu[0]
    assert [b.site for b in batch.imu] == ["wrist", "finger"] and len(wrist) == 2064
    assert np.median(np.diff(wrist.stamp_ns)) == 16_000_000
    still = np.linalg.norm(wrist.acc, axis=1)
    assert 0.7 * 9.81 < np.median(still) < 1.5 * 9.81  # gravity, within the parts' tolerance
    assert abs(np.nanmedian(wrist.gyr[:, [0, 2]])) < 0.2  # the datasheet zero-rate offset is taken out


@settings(max_examples=40, deadline=None)
@given(st.lists(st.integers(1, 40), min_size=1, max_size=8), st.integers(0, 2**31 - 1), st.booleans())
def test_raw_site_features_fed_in_pieces_equal_one_call(cuts: list[int], seed: int, with_nan: bool) -> None:
    """The live recognizer feeds frames in small batches: the gravity and gyro-offset filters of a
    raw site must give what one call over the whole stream gives, NaN frames included."""
    from pipeline.frames import ImuBatch
    from pipeline.segmentation.features import SiteFeatures

    layout = DEVICE_LAYOUT
    rng = np.random.default_rng(seed)
    n = sum(cuts)
    acc, gyr = rng.normal(size=(n, 3)) + [0, 0, 9.81], np.c_[rng.normal(size=n), np.full(n, np.nan), rng.normal(size=n)]
    if with_nan:
        acc[rng.integers(n)] = np.nan
    stamps = np.arange(n, dtype=np.int64) * 16_000_000
    whole = SiteFeatures(layout, "w")(ImuBatch("w", stamps, stamps, None, gyr, acc, None))
    live, pieces, at = SiteFeatures(layout, "w"), [], 0
    for k in cuts:
        part = slice(at, at + k)
        pieces.append(live(ImuBatch("w", stamps[part], stamps[part], None, gyr[part], acc[part], None)))
        at += k
    for name, column in whole.items():
        np.testing.assert_allclose(np.concatenate([p[name] for p in pieces]), column, rtol=1e-12, atol=1e-12)
        assert np.isfinite(column[-1]) or not np.isfinite(acc[-1]).all()
