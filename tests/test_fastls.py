"""Issue 20, points 6 and 7: ``hri recordings ls`` reads summaries, not frames, and says what
``recordings info`` says; its paths can be copied; unclosed files and resumed parts show as such."""

from __future__ import annotations

import json
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from cli.recordings import _clock
from pipeline.errors import UserError
from pipeline.frames import Batch, ImuBatch
from pipeline.layout import Layout
from pipeline.recording import EXTENT_METADATA
from pipeline.recording.listing import describe
from pipeline.recording.reader import read_recording
from pipeline.recording.recover import recover
from pipeline.recording.scan import scan
from pipeline.recording.stats import summarize
from pipeline.recording.synthetic import write_recording
from pipeline.recording.writer import RecordingWriter
from conftest import PARTIAL_LAYOUT, ROOT, invoke_hri
from test_startup import HEAVY

HEADER = ["recording", "subject", "protocol", "duration", "frames", "state"]


def _rows(stdout: str) -> dict[str, list[str]]:
    """The listing's rows by path: columns are separated by two spaces or more, the state is the rest."""
    lines = stdout.splitlines()
    assert re.split(r"\s{2,}", lines[0].strip()) == HEADER, lines[0]
    return {cells[0]: cells for cells in (re.split(r"\s{2,}", line.strip(), maxsplit=5) for line in lines[1:])}


def _info(path: Path) -> tuple[float, int]:
    code, out, err = invoke_hri("recordings", "info", path, "--json")
    assert code == 0, err
    info = json.loads(out)
    return info["duration_s"], max(q["frames"] for q in info["sites"].values())


def _workspace(tmp_path: Path, *sources: Path) -> Path:
    ws = tmp_path / "ws"
    for src in sources:
        (ws / "recordings" / "T1").mkdir(parents=True, exist_ok=True)
        (ws / "recordings" / "T1" / src.name).write_bytes(src.read_bytes())
    return ws


@pytest.mark.parametrize("which", ["technaid_file", "partial_file"])
def test_ls_says_the_duration_and_frames_that_info_measures(which, request, tmp_path):
    """With the extent the writer stores at close, and without it (recover drops it: the older
    files' way, from the first and last chunks), for five sites with UWB and for a
    magnetometer-only site."""
    written = request.getfixturevalue(which).path
    old_style = tmp_path / f"old-{written.name}"
    recover(written, old_style)
    assert [name for name, _ in scan(written).metadata].count(EXTENT_METADATA) == 1
    assert EXTENT_METADATA not in [name for name, _ in scan(old_style).metadata]
    ws = _workspace(tmp_path, written, old_style)
    code, out, err = invoke_hri("recordings", "ls", cwd=ws)
    assert code == 0 and err == "", err
    rows = _rows(out)
    for path in (written, old_style):
        duration, frames = _info(path)
        shown = f"recordings/T1/{path.name}"
        assert rows[shown] == [shown, "T1", "synthetic", _clock(duration), str(frames), "ok"]
        listed = describe(ws / shown)
        assert (listed.duration_s, listed.frames) == (duration, frames)


@settings(max_examples=30, deadline=None)
@given(st.data())
def test_the_stored_extent_is_what_the_reader_measures(tmp_path_factory, data):
    """Batches out of order; the wrist sending its Imu and magnetometer together or either alone
    (its frames are the Imu channel's if it has any); the chest's frames on its magnetometer
    channel alone: the extent and counts agree with the full read."""
    layout = Layout.from_dict(PARTIAL_LAYOUT)
    path = tmp_path_factory.mktemp("extent") / "x.mcap"
    with RecordingWriter(path, layout, {"subject": "T1", "protocol": "p"}, wall_clock=False) as w:
        for _ in range(data.draw(st.integers(1, 4), label="batches")):
            parts = []
            for site in data.draw(st.lists(st.sampled_from(["wrist", "head", "chest"]), unique=True, min_size=1), label="sites"):
                n = data.draw(st.integers(1, 5), label="n")
                stamp = np.array(data.draw(st.lists(st.integers(0, 10**10), min_size=n, max_size=n), label="stamps"), np.int64)
                sends = {"head": "imu", "chest": "mag"}.get(site) or data.draw(st.sampled_from(["both", "imu", "mag"]), label="wrist")
                imu, mag = (None if sends == "mag" else np.zeros((n, 3))), (None if sends == "imu" else np.ones((n, 3)))
                parts.append(ImuBatch(site, stamp, stamp + 1000, None if imu is None else np.tile([1.0, 0, 0, 0], (n, 1)),
                                      imu, imu, mag))
            w.write(Batch(imu=tuple(parts)))
    info = summarize(read_recording(path))
    listed = describe(path)
    assert listed.duration_s == info["duration_s"]
    assert listed.frames == max(q["frames"] for q in info["sites"].values())


def test_unclosed_and_foreign_files_are_listed_without_reading_their_frames(technaid_file, tmp_path):
    ws = _workspace(tmp_path, technaid_file.path)
    data = technaid_file.path.read_bytes()
    (ws / "recordings/T1/cut.mcap").write_bytes(data[:len(data) // 2])
    (ws / "recordings/T1/text.mcap").write_text("not a recording\n" * 10)
    code, out, err = invoke_hri("recordings", "ls", cwd=ws)
    assert code == 0
    rows = _rows(out)
    assert rows["recordings/T1/cut.mcap"] == ["recordings/T1/cut.mcap", "T1", "synthetic", "-", "-",
                                              "damaged: never closed (hri recordings recover)"]
    assert rows["recordings/T1/text.mcap"][1:5] == ["-"] * 4
    assert rows["recordings/T1/text.mcap"][5].startswith("damaged: not an MCAP file")
    assert err.splitlines() == ["recordings/T1/cut.mcap was never closed (recorder killed, file cut short); to copy what is "
                                "intact into a closed file: hri recordings recover recordings/T1/cut.mcap --out NEW.mcap"]


def test_resumed_parts_are_numbered_along_their_chain(tmp_path):
    folder = tmp_path / "recordings" / "S1"
    session = {"subject": "S1", "protocol": "full"}
    write_recording(folder / "a.mcap", seconds=1.0, session=session)
    # resumed_from as the recorder wrote it: relative to its working directory, or absolute
    write_recording(folder / "b.mcap", seconds=1.0, session={**session, "resumed_from": "recordings/S1/a.mcap"})
    write_recording(folder / "c.mcap", seconds=1.0, session={**session, "resumed_from": str(folder / "b.mcap")})
    write_recording(folder / "d.mcap", seconds=1.0, session={**session, "resumed_from": "recordings/S1/gone.mcap"})
    code, out, err = invoke_hri("recordings", "ls", cwd=tmp_path)
    assert code == 0, err
    states = {path: cells[5] for path, cells in _rows(out).items()}
    assert states == {"recordings/S1/a.mcap": "ok", "recordings/S1/b.mcap": "ok, part 2 (resumed)",
                      "recordings/S1/c.mcap": "ok, part 3 (resumed)", "recordings/S1/d.mcap": "ok, part 2 (resumed)"}


def test_paths_are_whole_and_lead_to_the_file_from_where_ls_ran(technaid_file, tmp_path):
    """Relative to the current directory inside it, absolute outside it; never cut, however narrow
    the terminal."""
    long_subject = "S" + "x" * 70
    path = tmp_path / "ws" / "recordings" / long_subject / "20261216T090000Z.mcap"
    path.parent.mkdir(parents=True)
    path.write_bytes(technaid_file.path.read_bytes())
    (tmp_path / "elsewhere").mkdir()
    for cwd, expected in ((tmp_path, f"ws/recordings/{long_subject}/20261216T090000Z.mcap"), (tmp_path / "elsewhere", str(path))):
        code, out, err = invoke_hri("-w", tmp_path / "ws", "recordings", "ls", cwd=cwd, env={"COLUMNS": "40"})
        assert code == 0, err
        assert list(_rows(out)) == [expected] and (cwd / expected).resolve() == path.resolve()


@given(st.floats(0, 50 * 3600, allow_nan=False))
def test_durations_read_as_a_clock(seconds):
    shown = _clock(seconds)
    parts = [int(p) for p in shown.split(":")]
    assert re.fullmatch(r"\d{2}:\d{2}" if seconds < 3599.5 else r"\d+:\d{2}:\d{2}", shown), shown
    assert sum(p * 60**i for i, p in enumerate(reversed(parts))) == round(seconds)
    assert all(p < 60 for p in parts[1:])


def test_ls_imports_neither_numpy_nor_the_frame_reader(technaid_file, tmp_path):
    """What makes ls fast: mcap's record types and zstandard, nothing that decodes frames."""
    ws = _workspace(tmp_path, technaid_file.path)
    recover(technaid_file.path, ws / "recordings/T1/old.mcap")  # no extent: its chunks are read
    data = technaid_file.path.read_bytes()
    (ws / "recordings/T1/cut.mcap").write_bytes(data[:len(data) // 2])
    code = ("import json, sys; from cli.app import main; sys.argv = ['hri', 'recordings', 'ls']\n"
            "try:\n    main()\nexcept SystemExit:\n    pass\n"
            "print(json.dumps(sorted(m for m in sys.modules if m.split('.')[0] in "
            f"{HEAVY!r} + ('pipeline',) and m != 'mcap' and not m.startswith('mcap.'))))")
    proc = subprocess.run([sys.executable, "-c", code], cwd=ws, capture_output=True, text=True, check=True,
                          env={"PYTHONPATH": str(ROOT), "PATH": "/usr/bin:/bin"})
    *listing, loaded = proc.stdout.splitlines()
    assert len(listing) == 4 and "recordings/T1/old.mcap" in proc.stdout
    assert [m for m in json.loads(loaded) if not m.startswith("pipeline")] == []
    assert {"pipeline.recording.scan", "pipeline.recording.reader", "pipeline.recording.writer"}.isdisjoint(json.loads(loaded))


@pytest.mark.parametrize("opcode", [0x02, 0x0E])
def test_a_chunk_whose_opcode_became_a_summary_record_is_damage(technaid_file, tmp_path, opcode):
    """One bit turns a chunk (0x06) into a footer or a summary offset: the reader skipped it silently."""
    data = bytearray(technaid_file.path.read_bytes())
    at = scan(technaid_file.path).chunk_offsets[3]
    assert data[at] == 0x06
    data[at] = opcode
    broken = tmp_path / "flipped.mcap"
    broken.write_bytes(bytes(data))
    with pytest.raises(UserError, match=rf"damaged at byte {at} \(a summary record \(opcode {opcode:#x}\) in the data section\)"):
        read_recording(broken)
