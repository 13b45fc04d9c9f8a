"""Table import and export: round trips (hypothesis), through the real CLI, and bad input through its entry point."""

from __future__ import annotations

import tempfile
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
import yaml
from conftest import invoke_hri
from pipeline.recording.synthetic import write_recording
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from pipeline.errors import UserError
from pipeline.layout import Layout
from pipeline.recording import tables
from pipeline.recording.reader import read_recording
from pipeline.recording.writer import RecordingWriter

LAYOUTS = {
    "two-quat": {"name": "two-quat", "rate_hz": 25, "sites": {
        "left": {"quat": "wxyz", "acc": "xyz"},
        "right": {"quat": "wxyz", "gyr": "xyz"}}},
    "euler": {"name": "euler", "rate_hz": 100, "sites": {
        "head": {"euler": "xyz", "acc": "xyz"}}},
    "raw": {"name": "raw-counts", "rate_hz": 62.5, "sites": {
        "wrist": {"acc": {"axes": "xyz", "scale": 0.0287, "offset": -14.7},
                  "gyr": {"axes": "xz", "scale": [0.0019, 0.0021], "offset": [-2.4, -2.5]},
                  "mag": {"axes": "xyz", "scale": 1.5e-7, "offset": [0.0, 1e-6, -2e-6]}}}},
}
RTOL, ATOL = 2.0**-24, 1e-9  # float32 precision: its rounding (2^-24 relative); ATOL for angles and counts near zero
TIME_ATOL = 1e-6  # 1 us


# -- building tables -------------------------------------------------------------------------
def channel_values(layout: Layout, n: int, draw_block) -> dict[str, np.ndarray]:
    """Columns for every layout channel: unit quaternions, safe euler angles, raw counts, SI values.

    ``draw_block(rows, cols, lo, hi)`` supplies uniform-ish numbers (hypothesis or numpy).
    """
    out: dict[str, np.ndarray] = {}
    for site in layout.sites:
        for quantity in site.quantities:
            chans = [c for c in site.channels if c.quantity == quantity]
            if quantity == "quat":
                q = draw_block(n, 4, -1.0, 1.0)
                norm = np.linalg.norm(q, axis=1)
                q[norm < 0.1] = [1.0, 0.0, 0.0, 0.0]
                q /= np.linalg.norm(q, axis=1, keepdims=True)
                block = q
            elif quantity == "euler":  # roll, yaw within (-pi, pi); pitch away from gimbal lock
                block = draw_block(n, 3, -1.0, 1.0) * np.array([3.0, 1.4, 3.0])
            elif chans[0].scale != 1.0:  # raw ADC counts
                block = np.round(draw_block(n, len(chans), 0.0, 1.0) * 4095)
            else:
                block = draw_block(n, len(chans), -50.0, 50.0)
            for j, c in enumerate(chans):
                out[c.name] = block[:, c.index if quantity in ("quat", "euler") else j]
    return out


def write_input(df: pd.DataFrame, path: Path) -> Path:
    if path.suffix == ".csv":
        df.to_csv(path, index=False)  # pandas writes the shortest repr that round-trips
    else:
        df.to_parquet(path, index=False)
    return path


def read_output(path: Path) -> pd.DataFrame:
    return pd.read_csv(path) if path.suffix == ".csv" else pd.read_parquet(path)


def import_export(table: Path, layout: Layout, work: Path, ann: Path | None, out_suffix: str) -> tuple[pd.DataFrame, pd.DataFrame | None]:
    """What ``hri recordings import`` then ``hri recordings export`` do, through the library."""
    batch = tables.import_table(table, layout)
    stamp = batch.imu[0].stamp_ns
    annotations = tables.import_annotations(ann, int(stamp[0]), int(stamp[-1])) if ann else ()
    stem = table.name.replace(".", "-")
    mcap = work / f"{stem}.mcap"
    with RecordingWriter(mcap, layout, {"subject": "H", "protocol": "import", "source": f"table:{table.name}"}) as w:
        w.write(batch)
        for a in annotations:
            w.annotate(a)
    rec = read_recording(mcap)
    out = work / f"{stem}-out{out_suffix}"
    tables.write_table(tables.recording_table(rec), out)
    ann_out = None
    if ann:
        tables.write_table(tables.annotation_table(rec), work / f"{stem}-ann-out.csv")
        ann_out = pd.read_csv(work / f"{stem}-ann-out.csv", keep_default_na=False)
    return read_output(out), ann_out


def assert_same_table(got: pd.DataFrame, want: pd.DataFrame, layout: Layout) -> None:
    assert list(got.columns) == ["time", *(c.name for c in layout.channels)]
    assert len(got) == len(want)
    np.testing.assert_allclose(got["time"].to_numpy(), want["time"].to_numpy(), rtol=0, atol=TIME_ATOL)
    for c in layout.channels:
        np.testing.assert_allclose(got[c.name].to_numpy(float), want[c.name].to_numpy(float), rtol=RTOL, atol=ATOL,
                                   err_msg=c.name)


def assert_same_annotations(got: pd.DataFrame, want: pd.DataFrame) -> None:
    got = got.sort_values(["start", "stop"], kind="stable").reset_index(drop=True)
    want = want.sort_values(["start", "stop"], kind="stable").reset_index(drop=True)
    assert len(got) == len(want)
    np.testing.assert_allclose(got["start"], want["start"], rtol=0, atol=TIME_ATOL)
    np.testing.assert_allclose(got["stop"], want["stop"], rtol=0, atol=TIME_ATOL)
    assert got["label"].astype(str).tolist() == want["label"].astype(str).tolist()
    if "kind" in want:
        assert got["kind"].tolist() == want["kind"].tolist()
    else:
        assert got["kind"].tolist() == ["sg" if s.startswith("SG") else "dg" if s.startswith("DG") else "event" for s in want["label"]]
    if "repetition" in want:
        assert got["repetition"].tolist() == want["repetition"].tolist()


@st.composite
def sessions(draw, layout: Layout):
    n = draw(st.integers(1, 40))
    t0 = draw(st.floats(0.0, 2.0e9, allow_nan=False))
    steps = draw(arrays(np.float64, n - 1, elements=st.floats(1e-3, 0.5)))
    time = t0 + np.concatenate([[0.0], np.cumsum(steps)])

    def block(rows: int, cols: int, lo: float, hi: float) -> np.ndarray:
        return draw(arrays(np.float64, (rows, cols), elements=st.floats(lo, hi, width=32))).astype(float)

    values = channel_values(layout, n, block)
    df = pd.DataFrame({"time": time, **values})
    k = draw(st.integers(0, 3))
    spans = sorted(draw(st.lists(st.tuples(st.integers(0, n - 1), st.integers(0, n - 1)), min_size=k, max_size=k)))
    ann = pd.DataFrame({
        "start": [time[min(a, b)] for a, b in spans], "stop": [time[max(a, b)] for a, b in spans],
        "label": [draw(st.sampled_from(["SG1", "DG3", "BRING", "static"])) for _ in spans]})
    if draw(st.booleans()):
        ann["kind"] = [draw(st.sampled_from(["sg", "dg", "composed", "calibration-static"])) for _ in spans]
        ann["repetition"] = [draw(st.integers(0, 60)) for _ in spans]
    return df, ann


@pytest.mark.parametrize("name", list(LAYOUTS))
def test_round_trip_property(name: str) -> None:
    layout = Layout.from_dict(LAYOUTS[name])

    @settings(max_examples=25, deadline=None, derandomize=True, database=None,
              suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])
    @given(sessions(layout), st.sampled_from([".csv", ".parquet"]))
    def check(session, out_suffix: str) -> None:
        df, ann = session
        with tempfile.TemporaryDirectory() as d:
            work = Path(d)
            ann_path = None
            if len(ann):
                ann_path = work / "labels.csv"
                ann.to_csv(ann_path, index=False)
            for in_suffix in (".csv", ".parquet"):
                table = write_input(df, work / f"in{in_suffix}")
                got, got_ann = import_export(table, layout, work, ann_path, out_suffix)
                assert_same_table(got, df, layout)
                if len(ann):
                    assert_same_annotations(got_ann, ann)

    check()


def test_round_trip_through_the_cli(tmp_path: Path) -> None:
    layout = Layout.from_dict(LAYOUTS["raw"])
    (tmp_path / "raw.yaml").write_text(yaml.safe_dump(LAYOUTS["raw"]))
    rng = np.random.default_rng(4)
    n = 300
    time = 1_765_875_600.0 + np.arange(n) / 62.5 + rng.uniform(-1e-3, 1e-3, n)
    block = lambda rows, cols, lo, hi: rng.uniform(lo, hi, (rows, cols))
    df = pd.DataFrame({"time": time, **channel_values(layout, n, block)})
    df.to_csv(tmp_path / "wrist.csv", index=False)
    ann = pd.DataFrame({"start": time[[10, 100]], "stop": time[[60, 250]], "label": ["SG2", "DG1"]})
    ann.to_csv(tmp_path / "labels.csv", index=False)

    code, out, err = invoke_hri("recordings", "import", "wrist.csv", "--layout", "raw.yaml", "--subject", "S01",
                             "--annotations", "labels.csv", "--out", "S01.mcap", cwd=tmp_path)
    assert code == 0, err
    assert "imported 300 frames x 1 sites, 2 annotations" in out and out.strip().endswith("S01.mcap")
    code, out, err = invoke_hri("recordings", "export", "S01.mcap", "--out", "back.parquet", "--annotations", "back.csv", cwd=tmp_path)
    assert code == 0, err
    assert out.strip() == "back.parquet"
    assert_same_table(pd.read_parquet(tmp_path / "back.parquet"), df, layout)
    assert_same_annotations(pd.read_csv(tmp_path / "back.csv"), ann)
    rec = read_recording(tmp_path / "S01.mcap")
    assert rec.session["subject"] == "S01" and rec.session["source"] == "table:wrist.csv"
    # Import applied scale and offset: the recording holds SI values.
    np.testing.assert_allclose(rec.imu["wrist"].acc[:, 0], df["wrist.acc.x"] * 0.0287 - 14.7, rtol=1e-12)
    assert np.isnan(rec.imu["wrist"].gyr[:, 1]).all()


def test_times_closer_than_a_nanosecond_are_duplicates(tmp_path: Path) -> None:
    layout = Layout.from_dict({"name": "one", "rate_hz": 25, "sites": {"w": {"acc": "x"}}})
    pd.DataFrame({"time": [1.0, 1.0000000001, 1.04], "w.acc.x": [0.0, 1.0, 2.0]}).to_csv(tmp_path / "t.csv", index=False)
    with pytest.raises(UserError, match="duplicate times at line 3"):
        tables.import_table(tmp_path / "t.csv", layout)


# -- bad input through hri's entry point, in process --------------------------------------
WRIST = {"name": "wrist", "rate_hz": 25, "sites": {"wrist": {"acc": "xyz", "gyr": "xz"}}}


@pytest.fixture(scope="module")
def bad(tmp_path_factory) -> Path:
    """A directory of good and bad inputs; CSV line = row index + 2 (the header is line 1)."""
    d = tmp_path_factory.mktemp("bad")
    rng = np.random.default_rng(0)
    n = 50
    good = pd.DataFrame({"time": 1000 + np.arange(n) * 0.04})
    for ax in "xyz":
        good[f"wrist.acc.{ax}"] = rng.normal(size=n)
    for ax in "xz":
        good[f"wrist.gyr.{ax}"] = rng.normal(size=n)
    good.to_csv(d / "good.csv", index=False)
    good.to_parquet(d / "good.parquet")

    def variant(name: str, edit) -> None:
        df = good.copy()
        df = edit(df)
        write_input(df, d / name)

    def at(row, col, value):
        def edit(df):
            df = df.astype({col: object}) if isinstance(value, str) else df
            df.loc[row, col] = value
            if isinstance(value, str):
                df[col] = df[col].astype(str)
            return df
        return edit

    variant("backwards.csv", at(10, "time", 1000 + 8.5 * 0.04))
    variant("duplicate.csv", at(10, "time", 1000 + 9 * 0.04))
    variant("nan.csv", at(12, "wrist.acc.y", np.nan))
    variant("inf.csv", at(12, "wrist.acc.y", np.inf))
    variant("text.csv", at(7, "wrist.acc.x", "abc"))
    variant("nan.parquet", at(12, "wrist.acc.y", np.nan))
    variant("text.parquet", at(3, "wrist.gyr.z", "1,5"))
    variant("extra.csv", lambda df: df.assign(**{"wrist.mag.x": 0.0}))
    variant("lacks-axis.csv", lambda df: df.drop(columns=["wrist.gyr.z"]))
    pd.DataFrame({"start": [1000.1, 2000.0], "stop": [1000.5, 2001.0], "label": ["SG1", "SG2"]}).to_csv(d / "outside.csv", index=False)

    (d / "wrist.yaml").write_text(yaml.safe_dump(WRIST))
    two = {**WRIST, "sites": {**WRIST["sites"], "ankle": {"acc": "xyz"}}}
    (d / "two-sites.yaml").write_text(yaml.safe_dump(two))
    (d / "bad-axes.yaml").write_text("name: wrist\nrate_hz: 25\nsites:\n  wrist: {acc: xyz, gyr: {axes: xq}}\n")
    (d / "bad-rate.yaml").write_text("name: wrist\nrate_hz: fast\nsites:\n  wrist: {acc: xyz}\n")
    (d / "not-yaml.yaml").write_text("name: wrist\nrate_hz: [25\nsites: {}\n")

    w = write_recording(d / "rec.mcap", "technaid-5", seconds=4, seed=3)
    data = w.path.read_bytes()
    (d / "truncated.mcap").write_bytes(data[: len(data) // 2])
    (d / "empty.mcap").write_bytes(b"")
    (d / "random.mcap").write_bytes(rng.bytes(3000))
    (d / "taken.mcap").write_bytes(b"not yours")
    (d / "taken.csv").write_text("not yours\n")
    return d


IMPORT = ("recordings", "import")
BAD_INPUT = {
    # name: (args, substrings the one error line must contain)
    "import-out-exists": ([*IMPORT, "good.csv", "-l", "wrist.yaml", "-s", "S1", "--out", "taken.mcap"], ["taken.mcap exists"]),
    "export-out-exists": (["recordings", "export", "rec.mcap", "--out", "taken.csv"], ["taken.csv exists"]),
    "export-annotations-out-exists": (["recordings", "export", "rec.mcap", "--out", "new.csv", "--annotations", "taken.csv"], ["taken.csv exists"]),
    "subject-dotdot": ([*IMPORT, "good.csv", "-l", "wrist.yaml", "-s", "../x", "--out", "x.mcap"], ["subject id '../x'"]),
    "subject-slash": ([*IMPORT, "good.csv", "-l", "wrist.yaml", "-s", "a/b", "--out", "x.mcap"], ["subject id 'a/b'"]),
    "subject-space": ([*IMPORT, "good.csv", "-l", "wrist.yaml", "-s", "a b", "--out", "x.mcap"], ["subject id 'a b'"]),
    "layout-missing": ([*IMPORT, "good.csv", "-l", "missing.yaml", "-s", "S1", "--out", "x.mcap"], ["layout file not found", "missing.yaml"]),
    "layout-unknown-name": ([*IMPORT, "good.csv", "-l", "technaid-6", "-s", "S1", "--out", "x.mcap"], ["unknown layout 'technaid-6'", "technaid-5"]),
    "table-missing": ([*IMPORT, "nope.csv", "-l", "wrist.yaml", "-s", "S1", "--out", "x.mcap"], ["table not found", "nope.csv"]),
    "table-lacks-site": ([*IMPORT, "good.csv", "-l", "two-sites.yaml", "-s", "S1", "--out", "x.mcap"], ["good.csv", "'ankle.acc.x'", "lacks"]),
    "table-lacks-axis": ([*IMPORT, "lacks-axis.csv", "-l", "wrist.yaml", "-s", "S1", "--out", "x.mcap"], ["lacks-axis.csv", "'wrist.gyr.z'", "lacks"]),
    "table-extra-column": ([*IMPORT, "extra.csv", "-l", "wrist.yaml", "-s", "S1", "--out", "x.mcap"], ["extra.csv", "'wrist.mag.x'", "not a channel"]),
    "layout-bad-axes": ([*IMPORT, "good.csv", "-l", "bad-axes.yaml", "-s", "S1", "--out", "x.mcap"], ["bad-axes.yaml", "sites.wrist.gyr.axes", "'xq'"]),
    "layout-bad-rate": ([*IMPORT, "good.csv", "-l", "bad-rate.yaml", "-s", "S1", "--out", "x.mcap"], ["bad-rate.yaml", "'rate_hz'", "'fast'"]),
    "layout-not-yaml": ([*IMPORT, "good.csv", "-l", "not-yaml.yaml", "-s", "S1", "--out", "x.mcap"], ["not-yaml.yaml", "not valid YAML", "line"]),
    "time-backwards": ([*IMPORT, "backwards.csv", "-l", "wrist.yaml", "-s", "S1", "--out", "x.mcap"], ["backwards.csv", "backwards", "line 12"]),
    "time-duplicate": ([*IMPORT, "duplicate.csv", "-l", "wrist.yaml", "-s", "S1", "--out", "x.mcap"], ["duplicate.csv", "duplicate times", "line 12"]),
    "nan-csv": ([*IMPORT, "nan.csv", "-l", "wrist.yaml", "-s", "S1", "--out", "x.mcap"], ["nan.csv", "'wrist.acc.y'", "NaN", "line 14"]),
    "inf-csv": ([*IMPORT, "inf.csv", "-l", "wrist.yaml", "-s", "S1", "--out", "x.mcap"], ["inf.csv", "'wrist.acc.y'", "Inf", "line 14"]),
    "nan-parquet": ([*IMPORT, "nan.parquet", "-l", "wrist.yaml", "-s", "S1", "--out", "x.mcap"], ["nan.parquet", "'wrist.acc.y'", "row 12"]),
    "text-csv": ([*IMPORT, "text.csv", "-l", "wrist.yaml", "-s", "S1", "--out", "x.mcap"], ["text.csv", "'wrist.acc.x'", "not a number", "line 9"]),
    "text-parquet": ([*IMPORT, "text.parquet", "-l", "wrist.yaml", "-s", "S1", "--out", "x.mcap"], ["text.parquet", "'wrist.gyr.z'", "not a number", "row 3"]),
    "annotation-outside": ([*IMPORT, "good.csv", "-l", "wrist.yaml", "-s", "S1", "-a", "outside.csv", "--out", "x.mcap"],
                           ["outside.csv", "annotation outside the recording", "line 3"]),
    **{f"{cmd}-{kind}": (["recordings", cmd, f"{kind}.mcap", *(["--out", "x.csv"] if cmd == "export" else [])], words)
       for cmd in ("info", "export")
       for kind, words in (("truncated", ["truncated.mcap", "byte", "recordings recover"]),
                           ("empty", ["empty.mcap", "empty"]),
                           ("random", ["random.mcap", "not an MCAP file"]))},
    "recover-random": (["recordings", "recover", "random.mcap", "--out", "x.mcap"], ["random.mcap", "not an MCAP file"]),
    "recover-onto-itself": (["recordings", "recover", "truncated.mcap", "--out", "truncated.mcap"], ["truncated.mcap", "new file"]),
}


@pytest.mark.parametrize("case", list(BAD_INPUT))
def test_bad_input_is_one_line(bad: Path, case: str) -> None:
    args, words = BAD_INPUT[case]
    before = {p.name: p.read_bytes() for p in bad.iterdir()}
    code, out, err = invoke_hri(*args, cwd=bad)
    assert code == 1, (out, err)
    assert "Traceback" not in err and "Traceback" not in out
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("hri: error: "), err
    for word in words:
        assert word in lines[0], (word, lines[0])
    after = {p.name: p.read_bytes() for p in bad.iterdir()}
    assert after == before  # nothing written, nothing changed
