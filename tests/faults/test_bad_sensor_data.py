"""Bad sensor data: reported with its positions at import, never a held pose live, and a robot
that stops when the frames stop.

- Import (``pipeline/recording/quality.py``, ``hri recordings import``): NaN/Inf, saturated,
  frozen, out-of-order, duplicate, gap and a missing site, each one line naming its kind,
  channel, rows and times; what a recording can hold is imported, what it cannot stays the
  import's one-line error (tests/test_tables.py covers those errors' wording).
- The recognizer: a simulated worker holds SG7 and waves DG1; site dropouts and non-finite
  values never end up inside a static block or an SG, a frozen site does not hide the others'
  motion.
- The runtime: frames stop (wall clock, or a gap in the device stamps) -> PRTM ``safe``, a robot
  stop, "sensor frames stopped"; frames back -> ``idle``, and nothing moves again by itself.
"""

from __future__ import annotations

import io
import json
import math
import time
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

pytestmark = pytest.mark.faults

from conftest import invoke_hri  # noqa: E402
from pipeline.recording.synthetic import make_frames

from pipeline.frames import Batch, ImuBatch  # noqa: E402
from pipeline.layout import load_layout  # noqa: E402
from pipeline.protocol import Step  # noqa: E402
from pipeline.recording import quality, tables  # noqa: E402
from pipeline.runtime import load_bundle  # noqa: E402
from pipeline.runtime.deploy import Runtime  # noqa: E402
from pipeline.runtime.recognizer import Recognizer, RecognizerConfig  # noqa: E402
from pipeline.runtime.robots import open_robot  # noqa: E402
from pipeline.runtime.tasks import load_mapping, load_tasks  # noqa: E402
from pipeline.sim.source import SimSource  # noqa: E402

LAYOUT = load_layout("technaid-5")
N = 500  # rows: 20 s at 25 Hz
G = 9.80665


# -- import: the data report ----------------------------------------------------------------

def clean_table() -> pd.DataFrame:
    """20 s of all five sites: unit quaternions, gravity in acc, gyro noise (SI, as the layout wants)."""
    imu, _ = make_frames(LAYOUT, N, seed=7)
    columns = {"time": imu["torso"].stamp_ns / 1e9}
    for site in LAYOUT.sites:
        for c in site.channels:
            columns[c.name] = getattr(imu[site.name], c.quantity)[:, c.index]
    return pd.DataFrame(columns)


def freeze(df: pd.DataFrame, site: str, rows: slice) -> None:
    for c in LAYOUT.site(site).channels:
        df.loc[rows, c.name] = df.loc[rows.start, c.name]


def recordable_faults(df: pd.DataFrame) -> set[tuple[str, str, int, int]]:
    """Saturation, a frozen site and a gap, which a recording can hold; (kind, where, first, last row index)."""
    df.loc[100, "right_forearm.acc.x"] = 20 * G  # beyond 16 g
    df.loc[150:155, "left_forearm.gyr.x"] = 8.0  # 458 °/s for 6 rows: clipped at its rail
    df.loc[350:351, "right_upper_arm.acc.y"] = 30.0  # its maximum, but for 2 rows only: not saturation
    freeze(df, "right_forearm", slice(200, 230))  # 1.2 s: frozen
    freeze(df, "left_upper_arm", slice(300, 320))  # 0.8 s: a still sensor, not frozen
    df.loc[400:, "time"] += 0.2  # 0.24 s between rows 399 and 400: 5 missing frames
    df.loc[450:, "time"] += 0.06  # 0.1 s = 2.5 periods: not a gap
    return {("saturated", "right_forearm.acc.x", 100, 100), ("saturated", "left_forearm.gyr.x", 150, 155),
            ("frozen", "right_forearm", 200, 230), ("gap", "time", 400, 400)}


def refused_faults(df: pd.DataFrame) -> set[tuple[str, str, int, int]]:
    """NaN, Inf and bad times, which the import refuses (with their rows)."""
    df.loc[40, "torso.acc.x"] = np.nan
    df.loc[41:42, "right_upper_arm.gyr.z"] = np.inf
    df.loc[43, "left_forearm.quat.w"] = -np.inf
    df.loc[260, "time"] = (df.loc[258, "time"] + df.loc[259, "time"]) / 2  # earlier than row 259
    df.loc[270, "time"] = df.loc[269, "time"]
    return {("nan", "torso.acc.x", 40, 40), ("inf", "right_upper_arm.gyr.z", 41, 42), ("inf", "left_forearm.quat.w", 43, 43),
            ("out-of-order", "time", 260, 260), ("duplicate", "time", 270, 270)}


def write(df: pd.DataFrame, path: Path) -> Path:
    df.to_csv(path, index=False) if path.suffix == ".csv" else df.to_parquet(path, index=False)
    return path


def found(findings: list[quality.Finding], first: int) -> set[tuple[str, str, int, int]]:
    return {(f.kind, f.where, f.row - first, f.last_row - first) for f in findings if f.row is not None}


def test_a_clean_table_has_no_findings(tmp_path):
    assert quality.check_table(*tables.read_table(write(clean_table(), tmp_path / "clean.csv")), LAYOUT) == []


@pytest.mark.parametrize("suffix, first, unit", [(".csv", 2, "line"), (".parquet", 0, "row")])
def test_every_fault_is_found_at_its_rows_and_times(tmp_path, suffix, first, unit):
    df = clean_table()
    want = recordable_faults(df) | refused_faults(df)
    df = df.drop(columns=[c.name for c in LAYOUT.site("left_upper_arm").channels]
                 + [c.name for c in LAYOUT.site("torso").channels if c.quantity == "gyr"])

    findings = quality.check_table(*tables.read_table(write(df, tmp_path / f"t{suffix}")), LAYOUT)

    assert found(findings, first) == want
    assert {(f.kind, f.where) for f in findings if f.row is None} == {("missing-site", "left_upper_arm")} | {
        ("missing-channel", f"torso.gyr.{a}") for a in "xyz"}
    assert [f.kind for f in findings] == sorted((f.kind for f in findings), key=quality.KINDS.index)
    time_of = lambda row: df["time"].iloc[row]  # noqa: E731
    for f in findings:
        if f.row is not None:
            assert f.time_s == time_of(f.row - first) and f.last_time_s == time_of(f.last_row - first)
            assert f" at {unit}" in str(f) and f"(t={f.time_s:.3f}" in str(f)
    by = {(f.kind, f.where): str(f) for f in findings}
    assert by["nan", "torso.acc.x"] == f"nan torso.acc.x at {unit} {40 + first} (t={time_of(40):.3f} s)"
    assert by["inf", "right_upper_arm.gyr.z"] == (f"inf right_upper_arm.gyr.z at {unit}s {41 + first}-{42 + first} "
                                                  f"(t={time_of(41):.3f} to {time_of(42):.3f} s, 2 rows)")
    assert by["saturated", "right_forearm.acc.x"].endswith(": 196.1 m/s², at or beyond the 156.9 m/s² full-scale limit")
    assert by["saturated", "left_forearm.gyr.x"].endswith(": pinned at 8 rad/s, the channel's maximum")
    assert by["frozen", "right_forearm"].endswith(": all 10 channels constant for 1.200 s")
    assert by["out-of-order", "time"].endswith(f": 0.020 s before {unit} {259 + first}")
    assert by["duplicate", "time"].endswith(f": the time of {unit} {269 + first}")
    assert by["gap", "time"].endswith(f": 0.240 s after {unit} {399 + first} (t={time_of(399):.3f} s), about 5 frames missing")
    assert by["missing-site", "left_upper_arm"].startswith("missing-site left_upper_arm: the table has none of its 10 columns")


def test_degenerate_tables_give_findings_not_exceptions(tmp_path):
    df = clean_table()
    for name, table in {"no-rows": df.iloc[:0], "one-row": df.iloc[:1], "no-time": df.drop(columns=["time"]),
                        "text-time": df.assign(time="soon"), "all-nan": df.iloc[:30].map(lambda v: np.nan)}.items():
        findings = quality.check_table(*tables.read_table(write(table, tmp_path / f"{name}.csv")), LAYOUT)
        assert all(isinstance(line, str) for line in quality.report(findings)), name
    assert {f.kind for f in findings} == {"nan"} and len(findings) == 1 + len(LAYOUT.channels)
    many = quality.report([quality.Finding("nan", "torso.acc.x", r, 0.0) for r in range(2, 40, 2)])
    assert len(many) == 6 and many[-1] == "nan: and 14 more"


def import_cli(tmp_path: Path, df: pd.DataFrame, name: str) -> tuple[int, list[str], str]:
    write(df, tmp_path / name)
    code, out, err = invoke_hri("recordings", "import", name, "--layout", "technaid-5", "--subject", "S1", "--out", "S1.mcap", cwd=tmp_path)
    assert "Traceback" not in out + err
    return code, out.splitlines(), err


def test_import_reports_what_it_imports_anyway(tmp_path):
    df = clean_table()
    want = recordable_faults(df)
    code, out, err = import_cli(tmp_path, df, "worn.csv")
    assert code == 0 and err == "", err
    warnings = [line for line in out if line.startswith("warning: worn.csv: ")]
    assert len(warnings) == len(want) and out[-2:] == ["imported 500 frames x 5 sites, 0 annotations", "S1.mcap"]
    for kind, where, a, b in want:
        line = next(line for line in warnings if f" {kind} {where} at " in line)
        rows = f"line {a + 2} " if a == b else f"lines {a + 2}-{b + 2} "
        assert rows in line and f"t={df['time'][a]:.3f}" in line, line
    code, info, err = invoke_hri("recordings", "info", "S1.mcap", "--json", cwd=tmp_path)
    # info counts the gap's 5 frames, and 1 for the 2.5-period step (its rule is 1.5 periods)
    assert code == 0 and {s["dropped"] for s in json.loads(info)["sites"].values()} == {5 + 1}


def test_import_reports_everything_before_refusing_what_a_recording_cannot_hold(tmp_path):
    df = clean_table()
    want = recordable_faults(df) | refused_faults(df)
    code, out, err = import_cli(tmp_path, df, "broken.parquet")
    assert code == 1 and not (tmp_path / "S1.mcap").exists()
    assert err.count("\n") == 1 and err.startswith("hri: error: broken.parquet: duplicate times at row 270"), err
    assert len(out) == len(want)
    for kind, where, a, b in want:
        rows = f"row {a} " if a == b else f"rows {a}-{b} "
        assert any(f" {kind} {where} at {rows}(t={df['time'][a]:.3f} " in line for line in out), (kind, where)


def test_a_missing_site_stays_a_one_line_error(tmp_path):
    df = clean_table().drop(columns=[c.name for c in LAYOUT.site("left_upper_arm").channels])
    code, out, err = import_cli(tmp_path, df, "four.csv")
    assert code == 1 and not (tmp_path / "S1.mcap").exists()
    assert err.count("\n") == 1 and "'left_upper_arm.acc.x', which the table lacks (and 9 more)" in err, err
    assert out == [("warning: four.csv: missing-site left_upper_arm: the table has none of its 10 columns "
                    "(left_upper_arm.acc.x, left_upper_arm.acc.y, left_upper_arm.acc.z, ...)")]


# -- the live recognizer ----------------------------------------------------------------------

PLAN = [("rest", "rest", 2.0), ("sg", "SG7", 3.0), ("rest", "rest", 2.5), ("dg", "DG1", 5.5), ("rest", "rest", 2.5)]
HOLD = (2.0, 5.0)  # s: the worker reacts and holds SG7 within this
WAVE = (7.8, 11.2)  # s: the DG1 motion block of the clean run


@pytest.fixture(scope="module")
def bundle(deploy_workspace):
    return load_bundle(deploy_workspace / "artifacts/bundles/hri-1.0.0.onnx")


@pytest.fixture(scope="module")
def session() -> tuple[np.ndarray, dict[str, ImuBatch]]:
    """15 s of simulated worker A (rest, SG7, rest, DG1, rest): every site's frames, and the stamps."""
    src = SimSource("A", seed=0)
    src.connect()
    parts: dict[str, list[ImuBatch]] = {}
    for i, (kind, label, hold) in enumerate(PLAN):
        src.cue(Step(i, kind, label, 1, hold, label))
        for b in src.read(src.now_ns() + int(hold * 1e9)).imu:
            parts.setdefault(b.site, []).append(b)
    imu = {site: ImuBatch(site, *(None if getattr(bs[0], f) is None else np.concatenate([getattr(b, f) for b in bs])
                                  for f in ("stamp_ns", "log_ns", "quat", "gyr", "acc", "mag"))) for site, bs in parts.items()}
    stamps = imu["torso"].stamp_ns
    assert all(np.array_equal(b.stamp_ns, stamps) for b in imu.values())  # no link drops in these 15 s
    return stamps, imu


def _rows(b: ImuBatch, rows: np.ndarray) -> ImuBatch:
    cut = lambda a: None if a is None else a[rows].copy()  # noqa: E731
    return ImuBatch(b.site, b.stamp_ns[rows], b.log_ns[rows], cut(b.quat), cut(b.gyr), cut(b.acc), cut(b.mag))


def recognise(bundle, session, edit=None, frames_per_batch: int = 3):
    """Push the session through a Recognizer, ``edit(batch) -> batch`` applied to each batch.

    Returns the gestures and, per frame, (stamp, block is dynamic, block start) right after it.
    """
    stamps, imu = session
    seg = bundle.manifest["segmentation"]
    rec = Recognizer(bundle, LAYOUT, seg["thresholds"], seg["w"], seg["k_s"], RecognizerConfig(zone_m=math.inf))
    states: list[tuple[int, bool, int]] = []
    frame = rec._frame

    def probe(stamp, values):
        out = frame(stamp, values)
        states.append((stamp, rec._block.dynamic, rec._block.start_ns))
        return out

    rec._frame = probe
    gestures = []
    for i in range(0, len(stamps), frames_per_batch):
        rows = np.arange(i, min(i + frames_per_batch, len(stamps)))
        batch = Batch(imu=tuple(_rows(b, rows) for b in imu.values()))
        gestures += rec.push(edit(batch) if edit else batch)
    return gestures, states


def static_blocks(states) -> list[tuple[int, int]]:
    """[start, end) of every static block: from its (dated) start to the frame that ended it."""
    out = []
    for (stamp, dynamic, start), nxt in zip(states, states[1:] + [(states[-1][0] + 1, True, -1)]):
        if not dynamic and (nxt[1], nxt[2]) != (dynamic, start):
            out.append((start, nxt[0]))
    return out


def at(stamps, seconds) -> np.ndarray:
    return stamps[0] + np.round(np.asarray(seconds) * 1e9).astype(np.int64)


def assert_never_held(gestures, states, bad: set[int]) -> None:
    """No static block and no SG or composed gesture spans a bad frame; every bad frame is motion."""
    assert bad and bad <= {s for s, _, _ in states}
    assert all(dynamic for stamp, dynamic, _ in states if stamp in bad)
    for start, end in static_blocks(states):
        assert not any(start <= s < end for s in bad), (start, end)
    for g in gestures:
        if g.kind in ("sg", "composed"):
            assert not any(g.start_ns <= s < g.stop_ns for s in bad), g


def test_the_clean_session_holds_sg7_and_waves_dg1(bundle, session):
    gestures, states = recognise(bundle, session)
    t0 = session[0][0]
    assert [(g.label, g.kind) for g in gestures] == [("SG7", "sg"), ("DG1", "dg")]
    assert HOLD[0] <= (gestures[0].start_ns - t0) / 1e9 and (gestures[0].stop_ns - t0) / 1e9 <= HOLD[1] + 1
    assert any(HOLD[0] <= (a - t0) / 1e9 < HOLD[1] for a, _ in static_blocks(states))


def _drop(spans: dict[str, list[tuple[int, int]]]):
    """Leave each site's frames in its [lo, hi) spans out: the site missing from the batch, or
    (torso) present with no frames."""

    def edit(batch: Batch) -> Batch:
        kept = []
        for b in batch.imu:
            keep = np.ones(len(b), bool)
            for lo, hi in spans.get(b.site, []):
                keep &= ~((b.stamp_ns >= lo) & (b.stamp_ns < hi))
            if keep.all():
                kept.append(b)
            elif keep.any() or b.site == "torso":
                kept.append(_rows(b, np.flatnonzero(keep)))
        return Batch(imu=tuple(kept))

    return edit


def test_a_site_dropout_is_never_a_held_pose(bundle, session):
    stamps, _ = session
    spans = {"right_forearm": [(at(stamps, 3.4), at(stamps, 4.4))],  # 1 s in the middle of the SG7 hold
             "left_upper_arm": [(at(stamps, 4.8), at(stamps, 4.84)), (at(stamps, 12.5), at(stamps, 12.8))],
             "torso": [(at(stamps, 13.3), at(stamps, 13.35))]}
    gestures, states = recognise(bundle, session, _drop(spans))
    bad = {s for s in stamps.tolist() for site in spans.values() for lo, hi in site if lo <= s < hi}
    assert_never_held(gestures, states, bad)


def test_a_dropout_for_the_whole_hold_is_no_gesture(bundle, session):
    stamps, _ = session
    lo, hi = at(stamps, HOLD[0]), at(stamps, HOLD[1] + 1)  # right_forearm gone for all of the SG7 hold
    gestures, states = recognise(bundle, session, _drop({"right_forearm": [(lo, hi)]}))
    assert_never_held(gestures, states, {s for s in stamps.tolist() if lo <= s < hi})
    assert not [g for g in gestures if lo <= g.start_ns < hi]


@pytest.mark.parametrize("frames_per_batch", [1, 3])
def test_non_finite_values_are_never_a_held_pose(bundle, session, frames_per_batch):
    stamps, _ = session
    hold = np.flatnonzero((stamps >= at(stamps, HOLD[0])) & (stamps < at(stamps, HOLD[1] + 1)))
    poison = {int(stamps[i]): k for k, i in enumerate(hold[::10])}  # every 0.4 s, less than the w = 20 frames of eq. 1
    poison[int(stamps[340])] = len(poison)  # once more, in the last rest
    sites, spots = [s.name for s in LAYOUT.sites], [("gyr", 0, np.nan), ("acc", 2, np.inf), ("quat", 0, np.nan),
                                                     ("gyr", 1, -np.inf), ("quat", 3, np.inf), ("acc", 0, np.nan)]

    def spoil(batch: Batch) -> Batch:
        out = []
        for b in batch.imu:
            for row, s in enumerate(b.stamp_ns.tolist()):
                if s in poison and sites[poison[s] % len(sites)] == b.site:
                    quantity, axis, value = spots[poison[s] % len(spots)]
                    getattr(b, quantity)[row, axis] = value
            out.append(b)
        return Batch(imu=tuple(out))

    gestures, states = recognise(bundle, session, spoil, frames_per_batch)
    assert_never_held(gestures, states, set(poison))
    first, last = min(poison), max(s for s in poison if s < stamps[340])
    assert all(dynamic for s, dynamic, _ in states if first <= s <= last)  # no static frame in the poisoned hold
    assert not [g for g in gestures if g.kind == "sg"]


def _frozen(site_names, lo, hi):
    held: dict[str, ImuBatch] = {}

    def edit(batch: Batch) -> Batch:
        out = []
        for b in batch.imu:
            rows = (b.stamp_ns >= lo) & (b.stamp_ns < hi)
            if b.site in site_names and rows.any():
                held.setdefault(b.site, _rows(b, np.flatnonzero(rows)[:1]))
                for f in ("quat", "gyr", "acc"):
                    getattr(b, f)[rows] = getattr(held[b.site], f)[0]
            out.append(b)
        return Batch(imu=tuple(out))

    return edit


def test_a_frozen_site_does_not_hide_the_others_motion(bundle, session):
    stamps, _ = session
    lo, hi = at(stamps, WAVE[0]), at(stamps, WAVE[1])
    _, clean = recognise(bundle, session)
    _, frozen = recognise(bundle, session, _frozen({"right_forearm"}, lo, hi))  # the waving forearm
    moving = [s for s, dynamic, _ in clean if dynamic and lo <= s < hi]
    assert len(moving) > 50
    assert all(dynamic for s, dynamic, _ in frozen if s in set(moving))


def test_a_frozen_hub_is_never_a_held_pose(bundle, session):
    stamps, _ = session
    lo, hi = at(stamps, 9.0), at(stamps, 11.0)  # every site repeats its frame of 9.0 s, fresh stamps
    _, states = recognise(bundle, session, _frozen(set(LAYOUT.site_names), lo, hi))
    assert not any(start < hi and end > lo + 1e9 for start, end in static_blocks(states))


# -- the runtime: frames stop ----------------------------------------------------------------

class StallingSource:
    """A SimSource whose sensor hub can fall silent: while ``silent``, a read returns nothing
    (waiting a frame period first, as a live read waits, when ``realtime``) and the frames
    of that time are lost."""

    def __init__(self, realtime: bool):
        self.inner, self.realtime, self.silent = SimSource("A", seed=0), realtime, False
        self.layout, self.name, self.has_uwb = self.inner.layout, self.inner.name, True

    def connect(self) -> None:
        self.inner.connect()

    def now_ns(self) -> int:
        return self.inner.now_ns()

    def monotonic_ns(self) -> int:
        """The host's clock: the real one when ``realtime``, else the simulator's."""
        return time.monotonic_ns() if self.realtime else self.inner.monotonic_ns()

    def read(self, until_ns: int) -> Batch:
        batch = self.inner.read(until_ns)
        if not self.silent:
            return batch
        if self.realtime:
            time.sleep(0.04)
        return Batch()

    def close(self) -> None:
        self.inner.close()


@pytest.mark.parametrize("realtime", [True, False], ids=["wall-clock", "device-stamps"])
def test_the_robot_stops_when_frames_stop_and_nothing_moves_after(bundle, realtime):
    seg = bundle.manifest["segmentation"]
    source, robot, transcript = StallingSource(realtime), open_robot("dry"), io.StringIO()
    runtime = Runtime(bundle, source, robot, load_tasks(), load_mapping(), seg["thresholds"], seg["w"], seg["k_s"],
                      transcript=transcript)
    runtime.start()
    until = source.now_ns()

    def step() -> None:
        nonlocal until
        until = runtime.advance(until)

    try:
        for _ in range(25):
            step()
        runtime.prtm.command("initialize", runtime.now)  # as the gestures would: initialize, validate
        runtime.prtm.command("validation", runtime.now)
        last_frames = time.perf_counter()  # the last frames arrive in this pass, after this
        step()
        assert runtime.prtm.state == "moving" and robot.state().motion == "moving"
        source.silent = True
        step()
        if time.perf_counter() - last_frames < 0.15:
            assert runtime.prtm.state == "moving"  # the watchdog waits its 200 ms
        passes = 1
        while passes < 12 and runtime.prtm.state != "safe":
            step()
            passes += 1
        silent_s = time.perf_counter() - last_frames
        source.silent = False
        if realtime:
            assert runtime.prtm.state == "safe" and 0.2 < silent_s < 2.0
        for _ in range(50):  # 2 s of frames again (the robot would have arrived by then)
            step()
        assert runtime.prtm.state == "idle" and robot.state().motion == "idle"
    finally:
        runtime.close()

    entries = [json.loads(line) for line in transcript.getvalue().splitlines()]
    moved = next(i for i, e in enumerate(entries) if e["type"] == "robot" and e["command"] == "move")
    after = entries[moved + 1:]
    assert [(e["source"], e["target"], e["cause"]) for e in after if e["type"] == "transition"] == [
        ("validating", "moving", "validation"), ("moving", "safe", "sensor frames stopped"),
        ("safe", "idle", "sensor frames stopped: cleared")]
    assert [e["command"] for e in after if e["type"] == "robot"] == ["stop"]  # and no move after it
    assert any(e["type"] == "say" and e["text"] == "Safety stop: sensor frames stopped." for e in after)
    assert not any(s.startswith("move") for s in robot.sent[robot.sent.index("stop"):])
