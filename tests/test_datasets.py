"""Datasets: 60 samples per gesture per subject, provenance, determinism, and refusals."""

import hashlib

import numpy as np
import pytest
from conftest import invoke_hri, simulate

from pipeline import datasets
from pipeline.errors import UserError
from pipeline.features.spec import FeatureSpec
from pipeline.protocol import expand
from pipeline.recording.reader import read_recording
from pipeline.recording.writer import RecordingWriter

LABELS = [f"SG{i}" for i in range(1, 9)] + [f"DG{i}" for i in range(1, 5)]


def _session(path, subject, reps):
    proto = expand({"name": "gestures", "seed": 0, "sections": [
        {"calibration": {"static_s": 6, "motion_s": 6}},
        {"gestures": {"labels": LABELS, "repetitions": reps, "sg_s": 3.0, "dg_s": 5.0, "rest_s": 1.0}}]})
    return simulate(path, subject, proto)


@pytest.fixture(scope="module")
def ws(tmp_path_factory):
    root = tmp_path_factory.mktemp("ws")
    for subject in ("A", "C"):
        _session(root / "recordings" / subject / "20260105T090000Z.mcap", subject, reps=6)
    return root


def _recs(ws):
    return [read_recording(p) for p in sorted((ws / "recordings").glob("*/*.mcap"))]


def test_every_repetition_gives_a_finite_sample_with_provenance(ws):
    sg, dg = datasets.build(_recs(ws))
    assert sg.x.shape == (2 * 8 * 6, 30) and dg.x.shape == (2 * 4 * 6, 504)
    for ds in (sg, dg):
        counts = ds.counts()
        assert set(counts) == {"A", "C"} and all(n == 6 for v in counts.values() for n in v.values())
        assert np.isfinite(ds.x).all()
    assert (np.abs(dg.x) <= 1 + 1e-9).all()  # unit vectors
    acc = sg.x[:, :15]
    assert (np.abs(acc) < 30).all()
    euler = sg.x[:, 15:]
    assert (np.abs(euler) <= np.pi + 1e-9).all()
    for path, sha in set(zip(sg.columns["recording"], sg.columns["sha256"])):
        assert hashlib.sha256(open(path, "rb").read()).hexdigest() == sha
    assert all(30 <= n <= 90 for n in dg.columns["frames"])  # 42-68 at nominal speed; first-timers vary
    assert all(a < b for a, b in zip(sg.columns["start_ns"], sg.columns["stop_ns"]))


def test_same_inputs_give_byte_identical_parquet_and_load_round_trips(ws, tmp_path):
    a, b = datasets.build(_recs(ws)), datasets.build(_recs(ws))
    for x, y in zip(a, b):
        pa, pb = datasets.write(x, tmp_path / f"a-{x.kind}.parquet"), datasets.write(y, tmp_path / f"b-{y.kind}.parquet")
        assert pa.read_bytes() == pb.read_bytes()
        back = datasets.load(pa)
        assert np.array_equal(back.x, x.x) and back.columns["label"] == x.columns["label"]
        assert back.meta["schema_version"] == datasets.SCHEMA_VERSION and back.names == x.names


def test_auto_eta_is_the_shortest_dg(ws):
    _, dg = datasets.build(_recs(ws), FeatureSpec(eta="auto"))
    assert dg.meta["eta"] == min(dg.columns["frames"]) and dg.x.shape[1] == 12 * dg.meta["eta"]


def test_motion_segmentation_finds_most_gestures(ws):
    from pipeline.segmentation.session import MotionParams, calibrate

    recs = _recs(ws)
    cals = {r.subject: calibrate([r], r.subject, MotionParams(generations=10)) for r in recs}
    sg, dg = datasets.build(recs, mode="motion", calibrations=cals.__getitem__)
    assert len(sg.x) >= 0.9 * 96 and len(dg.x) >= 0.9 * 48


def test_cli_pooled_calibration_segments_everyone(ws):
    """The paper's protocol: thresholds from the experts' calibration, no calibration of C."""
    code, out, err = invoke_hri("calibrate", "--subject", "experts", "--from", "A", "--generations", "5", cwd=ws)
    assert code == 0, err
    cal = ws / "artifacts/calibration/experts.json"
    code, out, err = invoke_hri("dataset", "build", "--subjects", "A,C", "--segmentation", "motion", "--calibration", cal,
                             cwd=ws)
    assert code == 0, err
    sg = datasets.load(ws / "artifacts/datasets/sg.parquet")
    assert sg.meta["mode"] == "motion" and set(sg.columns["calibration"]) == {"experts"}
    assert set(sg.columns["subject"]) == {"A", "C"} and not (ws / "artifacts/calibration/C.json").exists()
    code, _, err = invoke_hri("calibrate", "--subject", "x", "--from", "A", "--recording", cal, cwd=ws)
    assert code == 1 and "not both" in err


def test_cli_build_info_and_plot(ws):
    code, out, err = invoke_hri("dataset", "build", "--subjects", "A,C", "--segmentation", "oracle", cwd=ws)
    assert code == 0, err
    assert (ws / "artifacts/datasets/sg.parquet").exists() and (ws / "artifacts/datasets/dg.parquet").exists()
    code, out, err = invoke_hri("dataset", "info", cwd=ws)
    assert code == 0 and "SG8" in out and "DG4" in out, err
    code, out, err = invoke_hri("plot", "dg", "--label", "DG2", "--subject", "C", cwd=ws)
    assert code == 0 and (ws / "artifacts/plots/DG2.png").stat().st_size > 1000, err


def test_foreign_and_corrupt_datasets_are_refused(tmp_path, ws):
    import pandas as pd

    foreign = tmp_path / "foreign.parquet"
    pd.DataFrame({"a": [1, 2]}).to_parquet(foreign)
    corrupt = tmp_path / "corrupt.parquet"
    corrupt.write_bytes(b"PAR1 not really")
    for path, needle in [(foreign, "not an hri dataset"), (corrupt, "not a readable Parquet"), (tmp_path / "no.parquet", "not found")]:
        with pytest.raises(UserError, match=needle):
            datasets.load(path)
        code, _, err = invoke_hri("dataset", "info", path, cwd=ws)
        assert code == 1 and needle in err and len(err.strip().splitlines()) == 1


def test_subject_without_gesture_recordings_and_dg_without_truth(ws, tmp_path):
    code, _, err = invoke_hri("dataset", "build", "--subjects", "Q", "--segmentation", "oracle", cwd=ws)
    assert code == 1 and "no subject 'Q' under recordings/" in err  # issue 20: checked first (tests/test_subjects.py)
    with pytest.raises(UserError, match="unknown segmentation"):
        datasets.gesture_blocks(_recs(ws)[0], "psychic")


def test_a_wrist_only_import_builds_sg_from_raw_channels(tmp_path):
    """Imported data without orientation: SG vectors from acc and gyr; DG blocks need motion."""
    from pipeline.frames import Annotation, Batch, ImuBatch
    from pipeline.layout import Layout

    layout = Layout.from_dict({"name": "wrist", "rate_hz": 50, "sites": {"wrist": {"acc": "xyz", "gyr": "xz"}}})
    n = 50 * 12
    stamp = 1_767_600_000_000_000_000 + np.arange(n, dtype=np.int64) * 20_000_000
    acc = np.tile([0.0, 0.0, 9.81], (n, 1))
    acc[300:450] = [0.0, 9.81, 0.0]  # a second pose
    gyr = np.zeros((n, 3))
    gyr[:, 1] = np.nan
    steps = [Annotation("SG1", "sg", 1, int(stamp[50]), int(stamp[250])),
             Annotation("SG2", "sg", 1, int(stamp[300]), int(stamp[450]))]
    with RecordingWriter(tmp_path / "w.mcap", layout, {"subject": "W1"}) as w:
        w.write(Batch(imu=(ImuBatch("wrist", stamp, stamp, None, gyr, acc),)))
        for a in steps:
            w.annotate(a)
    rec = read_recording(tmp_path / "w.mcap")
    spec = FeatureSpec(sg=("acc", "gyr"), dg="channels")
    sg, dg = datasets.build([rec], spec)
    assert sg.names == ("wrist.acc.x", "wrist.acc.y", "wrist.acc.z", "wrist.gyr.x", "wrist.gyr.z")
    assert np.allclose(sg.x[0], [0, 0, 9.81, 0, 0]) and np.allclose(sg.x[1], [0, 9.81, 0, 0, 0])
    assert len(dg.x) == 0
    with pytest.raises(UserError, match="cannot|needs quat|orientation|euler"):
        datasets.build([rec], FeatureSpec())  # the default spec wants Euler angles and arm vectors
