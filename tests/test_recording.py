"""The recording layer: round trips, flushing, ROS 2 / MCAP compatibility, damaged files, stats."""

from __future__ import annotations

import hashlib
import json
import re
import shutil
import struct
import subprocess
import sys
import warnings
from collections import Counter
from types import SimpleNamespace
from pathlib import Path

import numpy as np
import pytest
from conftest import invoke_hri
from pipeline.recording.synthetic import (
    T0_NS,
    Written,
    make_annotations,
    make_frames,
    make_uwb,
    recording_batches,
    write_recording,
)

from pipeline.errors import UserError
from pipeline.frames import Annotation, Batch, ImuBatch, UwbBatch
from pipeline.layout import Layout, load_layout
from pipeline.recording.reader import read_recording
from pipeline.recording.recover import recover
from pipeline.recording.scan import scan
from pipeline.recording.stats import stamp_quality, summarize
import pipeline.recording.writer as writer_module
from pipeline.recording.writer import RecordingWriter

BIN = Path(sys.executable).parent
QUANTITIES = ("quat", "gyr", "acc", "mag")


def sha256(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def same(a: np.ndarray | None, b: np.ndarray | None) -> bool:
    if a is None or b is None:
        return a is None and b is None
    return a.shape == b.shape and np.array_equal(a, b, equal_nan=True)


def assert_equal_recording(rec, w: Written) -> None:
    """Every array the reader returns is bit-equal to what was written."""
    assert list(rec.imu) == list(w.layout.site_names)
    for site, truth in w.imu.items():
        got = rec.imu[site]
        assert got.site == site
        for name in ("stamp_ns", "log_ns", *QUANTITIES):
            assert same(getattr(got, name), getattr(truth, name)), f"{site}.{name} differs"
        assert got.stamp_ns.dtype == np.int64 and got.log_ns.dtype == np.int64
    assert np.array_equal(rec.uwb.stamp_ns, w.uwb.stamp_ns)
    assert np.array_equal(rec.uwb.log_ns, w.uwb.log_ns)
    assert np.array_equal(rec.uwb.pos, w.uwb.pos)
    assert rec.annotations == w.annotations
    for key, value in w.session.items():
        assert rec.session[key] == value
    assert rec.layout == w.layout
    assert rec.session["hri_version"]


# -- round trips -----------------------------------------------------------------------------
def test_round_trip_technaid(technaid_file: Written) -> None:
    rec = read_recording(technaid_file.path)
    assert_equal_recording(rec, technaid_file)
    assert technaid_file.frames == 250 and len(rec.uwb) == 100 and len(rec.annotations) == 5
    quat = rec.imu["torso"].quat
    assert np.allclose(np.linalg.norm(quat, axis=1), 1.0)
    assert np.allclose(np.linalg.norm(rec.imu["torso"].acc, axis=1).mean(), 9.81, atol=0.05)
    names, values = rec.values("right_forearm")
    assert names == [f"right_forearm.{q}.{a}" for q, axes in (("acc", "xyz"), ("gyr", "xyz"), ("quat", "wxyz")) for a in axes]
    truth = technaid_file.imu["right_forearm"]
    assert np.array_equal(values, np.hstack([truth.acc, truth.gyr, truth.quat]))
    assert rec.start_ns == T0_NS and rec.stop_ns == T0_NS + 249 * 40_000_000
    assert rec.subject == "T1"


def test_round_trip_partial_axes_mag_euler(partial_file: Written) -> None:
    rec = read_recording(partial_file.path)
    assert_equal_recording(rec, partial_file)
    wrist = rec.imu["wrist"]
    assert np.isnan(wrist.gyr[:, 1]).all() and np.isfinite(wrist.gyr[:, [0, 2]]).all()
    assert np.isfinite(wrist.mag).all() and 2e-5 < np.linalg.norm(wrist.mag, axis=1).mean() < 7e-5
    assert rec.imu["head"].gyr is None and rec.imu["head"].mag is None
    chest = rec.imu["chest"]
    assert chest.quat is None and chest.acc is None and chest.gyr is None and chest.mag is not None

    names, values = rec.values("wrist")
    assert "wrist.gyr.y" not in names and "wrist.gyr.x" in names and "wrist.mag.z" in names
    assert np.array_equal(values[:, names.index("wrist.gyr.z")], partial_file.imu["wrist"].gyr[:, 2])

    names, values = rec.values("head")
    assert names[-3:] == ["head.euler.x", "head.euler.y", "head.euler.z"]
    np.testing.assert_allclose(values[:, -3:], partial_file.euler["head"], rtol=0, atol=1e-9)


def test_writer_refuses_an_existing_path(tmp_path: Path, technaid_file: Written) -> None:
    target = tmp_path / "taken.mcap"
    target.write_bytes(b"someone's data")
    with pytest.raises(UserError, match=r"taken\.mcap exists"):
        RecordingWriter(target, load_layout("technaid-5"), {"subject": "X"})
    assert target.read_bytes() == b"someone's data"

    before = sha256(technaid_file.path)
    with pytest.raises(UserError, match="never overwritten"):
        write_recording(technaid_file.path, "technaid-5", seconds=1, seed=9)
    assert sha256(technaid_file.path) == before


def test_writer_refuses_a_site_the_layout_lacks(tmp_path: Path) -> None:
    stamp = np.array([T0_NS], np.int64)
    with RecordingWriter(tmp_path / "a.mcap", load_layout("technaid-5"), {"subject": "X"}) as w, \
            pytest.raises(UserError, match="'ankle'"):
        w.write(Batch(imu=(ImuBatch("ankle", stamp, stamp, acc=np.zeros((1, 3))),)))


def test_a_killed_live_writer_keeps_every_frame_older_than_a_second(tmp_path: Path, monkeypatch) -> None:
    """Two frames a read, each read 0.1 s after its last frame (the longest a live read waits),
    and ``tick`` after it, as the recorder does: what is on disk just before each read's write
    (where a kill would cut) holds every frame stamped a second or more before. The wall clock
    is the test's, so this holds however fast the machine is."""
    layout = load_layout("technaid-5")
    imu, _ = make_frames(layout, 100, seed=4)  # 4 s at 25 Hz
    stamp = imu["torso"].stamp_ns
    batches = recording_batches(imu, make_uwb(int(stamp[0]), int(stamp[-1]), seed=4), (), batch_frames=2)
    wall = {"ns": 0}
    monkeypatch.setattr(writer_module, "time", SimpleNamespace(monotonic_ns=lambda: wall["ns"]))
    with RecordingWriter(tmp_path / "live.mcap", layout, {"subject": "K"}) as w:
        for k, batch in enumerate(batches):
            now = int(batch.imu[0].stamp_ns[-1]) + 100_000_000
            wall["ns"] = now - int(stamp[0])
            shutil.copyfile(w.path, tmp_path / f"cut{k}.mcap")
            recover(tmp_path / f"cut{k}.mcap", tmp_path / f"kept{k}.mcap")
            kept = read_recording(tmp_path / f"kept{k}.mcap").imu
            got = len(kept["torso"]) if kept else 0
            due = int((stamp <= now - 1_000_000_000).sum())
            assert got >= due, f"read {k}: a kill keeps {got} frames, {due} are a second old"
            w.write(batch)
            w.tick()


def test_writer_flushes_while_open(tmp_path: Path) -> None:
    """A copy taken while the writer is open loses at most the last second of frames."""
    layout = load_layout("technaid-5")
    imu, _ = make_frames(layout, 200, seed=3)  # 8 s at 25 Hz
    stamp = imu["torso"].stamp_ns
    uwb = make_uwb(int(stamp[0]), int(stamp[-1]), seed=3)
    anns = make_annotations(int(stamp[0]), int(stamp[-1]))
    batches = recording_batches(imu, uwb, anns, batch_frames=4)
    copy_after = {0, 1, 6, 13, 20, 31, 37, 49}  # batch counts at which to copy
    checked = 0
    with RecordingWriter(tmp_path / "live.mcap", layout, {"subject": "K"}) as w:
        for k in range(len(batches) + 1):
            if k in copy_after:
                copy = tmp_path / f"copy{k}.mcap"
                shutil.copyfile(w.path, copy)
                written = stamp[:4 * k]
                with pytest.raises(UserError, match="without its closing records|damaged at byte"):
                    read_recording(copy)
                out = tmp_path / f"fixed{k}.mcap"
                recover(copy, out)
                rec = read_recording(out)
                must_have = int((written <= written[-1] - 1_000_000_000).sum()) if len(written) else 0
                for site in layout.site_names:
                    got = rec.imu[site].stamp_ns
                    assert must_have <= len(got) <= len(written), (k, site, len(got), must_have)
                    assert np.array_equal(got, written[:len(got)])
                    if len(got):
                        assert np.array_equal(rec.imu[site].acc, imu[site].acc[:len(got)])
                done = [a for b in batches[:k] for a in b.annotations]
                settled = [a for a in done if len(written) and a.stop_ns <= written[-1] - 1_000_000_000]
                assert len(settled) <= len(rec.annotations) <= len(done)  # a source's annotations: within a second
                checked += 1
            if k < len(batches):
                w.write(batches[k])
    assert checked == len(copy_after)
    assert len(read_recording(w.path).imu["torso"]) == 200


def test_a_prompted_steps_annotation_is_on_disk_at_once(tmp_path: Path) -> None:
    layout = load_layout("technaid-5")
    imu, _ = make_frames(layout, 10, seed=4)
    stamp = imu["torso"].stamp_ns
    with RecordingWriter(tmp_path / "live.mcap", layout, {"subject": "K"}, wall_clock=False) as w:
        w.write(Batch(imu=tuple(imu.values())))
        w.annotate(Annotation("SG1", "sg", 1, int(stamp[0]), int(stamp[-1])))
        shutil.copyfile(w.path, tmp_path / "copy.mcap")
    recover(tmp_path / "copy.mcap", tmp_path / "fixed.mcap")
    rec = read_recording(tmp_path / "fixed.mcap")
    assert [a.label for a in rec.annotations] == ["SG1"] and len(rec.imu["torso"]) == 10


def test_channels_survive_a_damaged_first_chunk_of_a_killed_file(tmp_path: Path) -> None:
    """Schema and Channel records live in chunk 0 only; the session metadata repeats them."""
    layout = load_layout("technaid-5")
    imu, _ = make_frames(layout, 100, seed=5)
    with RecordingWriter(tmp_path / "live.mcap", layout, {"subject": "K"}, wall_clock=False) as w:
        for b in recording_batches(imu, make_uwb(int(imu["torso"].stamp_ns[0]), int(imu["torso"].stamp_ns[-1]), 5), (), 25):
            w.write(b)
        data = bytearray(w.path.read_bytes())  # killed: no summary
    first_chunk = data.index(b"\x06", 8 + 9)  # after the header record: metadata, then chunk 0
    while data[first_chunk] != 6 or data.find(b"zstd", first_chunk, first_chunk + 60) < 0:
        first_chunk = data.index(b"\x06", first_chunk + 1)
    data[first_chunk + 80] ^= 0xFF
    (tmp_path / "killed.mcap").write_bytes(bytes(data))
    recover(tmp_path / "killed.mcap", tmp_path / "fixed.mcap")
    rec = read_recording(tmp_path / "fixed.mcap")
    assert 50 <= len(rec.imu["torso"]) < 100 and len(rec.imu["left_forearm"]) == len(rec.imu["torso"])


def test_non_strict_read_warns_and_keeps_intact_chunks(tmp_path: Path, technaid_file: Written) -> None:
    cut = tmp_path / "cut.mcap"
    data = technaid_file.path.read_bytes()
    cut.write_bytes(data[: len(data) // 2])
    with pytest.warns(UserWarning, match=r"damaged at byte \d+.*intact chunks"):
        rec = read_recording(cut, strict=False)
    assert 0 < len(rec.imu["torso"]) < technaid_file.frames


# -- compatibility ---------------------------------------------------------------------------
def _decoded(path: Path):
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory

    with open(path, "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        assert reader.get_header().profile == "ros2"
        out: dict[str, list] = {}
        for schema, channel, message, ros in reader.iter_decoded_messages(log_time_order=False):
            assert schema.encoding == "ros2msg" and channel.message_encoding == "cdr"
            out.setdefault(channel.topic, []).append((schema.name, message, ros))
        metadata = {m.name: m.metadata for m in reader.iter_metadata()}
    return out, metadata


def _stamp(header) -> int:
    return header.stamp.sec * 1_000_000_000 + header.stamp.nanosec


def _vec(v) -> list[float]:
    return [v.x, v.y, v.z]


@pytest.mark.parametrize("which", ["technaid_file", "partial_file"])
def test_generic_ros2_decoder_agrees_with_hri_reader(which: str, request) -> None:
    written: Written = request.getfixturevalue(which)
    rec = read_recording(written.path)
    topics, metadata = _decoded(written.path)
    assert json.loads(metadata["hri.session"]["layout"]) == rec.layout.to_dict()
    expected_topics = {"/uwb/tag", "/hri/annotation"}
    for site in rec.layout.sites:
        b = rec.imu[site.name]
        if any(site.has(q) for q in ("acc", "gyr", "quat", "euler")):
            expected_topics.add(f"/imu/{site.name}")
            msgs = topics[f"/imu/{site.name}"]
            assert len(msgs) == len(b)
            for i, (schema, message, imu) in enumerate(msgs):
                assert schema == "sensor_msgs/msg/Imu"
                assert imu.header.frame_id == site.name
                assert _stamp(imu.header) == b.stamp_ns[i] and message.log_time == b.log_ns[i]
                o = imu.orientation
                for name, got, cov in (("quat", [o.w, o.x, o.y, o.z], imu.orientation_covariance),
                                       ("gyr", _vec(imu.angular_velocity), imu.angular_velocity_covariance),
                                       ("acc", _vec(imu.linear_acceleration), imu.linear_acceleration_covariance)):
                    truth = getattr(b, name)
                    if truth is None:  # ROS: covariance[0] = -1 marks what the device lacks
                        assert cov[0] == -1 and np.isnan(got).all()
                    else:
                        assert cov[0] != -1 and np.array_equal(got, truth[i], equal_nan=True)
        if site.has("mag"):
            expected_topics.add(f"/mag/{site.name}")
            msgs = topics[f"/mag/{site.name}"]
            assert len(msgs) == len(b)
            for i, (schema, message, mag) in enumerate(msgs):
                assert schema == "sensor_msgs/msg/MagneticField" and mag.header.frame_id == site.name
                assert _stamp(mag.header) == b.stamp_ns[i] and message.log_time == b.log_ns[i]
                assert _vec(mag.magnetic_field) == b.mag[i].tolist()
    assert set(topics) == expected_topics

    uwb = topics["/uwb/tag"]
    assert len(uwb) == len(rec.uwb) > 0
    for i, (schema, message, point) in enumerate(uwb):
        assert schema == "geometry_msgs/msg/PointStamped" and point.header.frame_id == "cell"
        assert _stamp(point.header) == rec.uwb.stamp_ns[i] and message.log_time == rec.uwb.log_ns[i]
        assert _vec(point.point) == rec.uwb.pos[i].tolist()

    decoded = [Annotation(a.label, a.kind, a.repetition, a.start.sec * 10**9 + a.start.nanosec, a.stop.sec * 10**9 + a.stop.nanosec)
               for schema, _m, a in topics["/hri/annotation"] if schema == "hri_msgs/msg/Annotation"]
    assert len(decoded) == len(topics["/hri/annotation"])
    assert sorted(decoded, key=lambda a: (a.start_ns, a.stop_ns)) == list(rec.annotations) == list(written.annotations)


def _doctor_findings(tool: list[str], path: Path) -> list[dict]:
    proc = subprocess.run([*tool, "doctor", str(path), "--format", "jsonl"], capture_output=True, text=True, timeout=60, check=False)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert "Traceback" not in proc.stderr
    return [json.loads(line) for line in proc.stdout.splitlines() if line.startswith("{")]


def test_pymcap_cli_info_and_doctor(technaid_file: Written, partial_file: Written, tmp_path: Path) -> None:
    tool = [str(BIN / "pymcap-cli")]  # the dev extra's; its absence fails the test
    data = technaid_file.path.read_bytes()
    (tmp_path / "cut.mcap").write_bytes(data[: len(data) * 2 // 3])
    recover(tmp_path / "cut.mcap", tmp_path / "recovered.mcap")
    for path in (technaid_file.path, partial_file.path, tmp_path / "recovered.mcap"):
        proc = subprocess.run([*tool, "info", str(path)], capture_output=True, text=True, timeout=60, check=False)
        assert proc.returncode == 0 and "error" not in proc.stderr.lower(), proc.stderr
        assert "ros2" in proc.stdout and "/imu/" in proc.stdout
        findings = _doctor_findings(tool, path)
        serious = [f for f in findings if f.get("type") == "finding" and f.get("severity") in ("error", "warning")]
        assert not serious, serious


def _go_mcap() -> str:
    exe = shutil.which("mcap")
    if exe is None or Path(exe).parent == BIN:
        pytest.skip("no official Go `mcap` binary on PATH")
    try:
        version = subprocess.run([exe, "version"], capture_output=True, text=True, timeout=10, check=False)
    except OSError:
        pytest.skip("`mcap` on PATH does not run")
    if version.returncode != 0:
        pytest.skip("`mcap` on PATH is not the Go CLI")
    return exe


def test_go_mcap_info_and_doctor(technaid_file: Written, partial_file: Written) -> None:
    exe = _go_mcap()
    for path in (technaid_file.path, partial_file.path):
        for command in ("info", "doctor"):
            proc = subprocess.run([exe, command, str(path)], capture_output=True, text=True, timeout=60, check=False)
            assert proc.returncode == 0, proc.stdout + proc.stderr
            assert "error" not in (proc.stdout + proc.stderr).lower()


# -- damaged files ---------------------------------------------------------------------------
def one_line(exc: pytest.ExceptionInfo, path: Path) -> str:
    message = str(exc.value)
    assert "\n" not in message
    assert str(path) in message
    return message


@pytest.mark.parametrize("content,expected", [
    (b"", "is empty"),
    (np.random.default_rng(5).bytes(4096), "not an MCAP file"),
    (b"time,torso.acc.x\n0.0,1.0\n0.04,1.1\n", "not an MCAP file"),
    (b"\x89MCAP0", "not an MCAP file"),  # a cut inside the magic
])
def test_not_a_recording(tmp_path: Path, content: bytes, expected: str) -> None:
    path = tmp_path / "bad.mcap"
    path.write_bytes(content)
    for call in (lambda: read_recording(path), lambda: recover(path, tmp_path / "out.mcap")):
        with pytest.raises(UserError) as exc:
            call()
        assert expected in one_line(exc, path)
    assert path.read_bytes() == content
    assert not (tmp_path / "out.mcap").exists()


def test_missing_recording(tmp_path: Path) -> None:
    with pytest.raises(UserError, match="recording not found"):
        read_recording(tmp_path / "nope.mcap")


@pytest.fixture(scope="module")
def layout_of_chunks(technaid_file: Written):
    """(chunk start, chunk end, torso frames in it) for every chunk of the technaid file."""
    data = technaid_file.path.read_bytes()
    s = scan(technaid_file.path)
    torso = next(cid for cid, (_sid, topic, _e, _m) in s.channels.items() if topic == "/imu/torso")
    per_chunk = Counter(s.chunk_of[s.channel == torso].tolist())
    chunks = []
    for start in s.chunk_offsets:
        op, length = struct.unpack_from("<BQ", data, start)
        assert op == 6
        chunks.append((start, start + 9 + length, per_chunk[start]))
    assert len(chunks) >= 8 and sum(n for *_, n in chunks) == technaid_file.frames
    return chunks


def _check_recovered(broken: Path, out: Path, w: Written, at_least: int) -> None:
    before = sha256(broken)
    result = recover(broken, out)
    assert sha256(broken) == before  # the original is only read
    assert not out.with_name(f".{out.name}.partial").exists()
    rec = read_recording(out)  # strict: the recovered file is complete
    for site, truth in w.imu.items():
        got = rec.imu[site]
        assert len(got) >= at_least, (site, len(got), at_least)
        assert np.array_equal(got.stamp_ns, truth.stamp_ns[: len(got)])
        for name in QUANTITIES if len(got) else ():
            value = getattr(truth, name)
            assert same(getattr(got, name), None if value is None else value[: len(got)])
    assert result.messages == sum(len(b) for b in rec.imu.values()) + len(rec.uwb) + len(rec.annotations)


def test_truncated_files(tmp_path: Path, technaid_file: Written, layout_of_chunks) -> None:
    data = technaid_file.path.read_bytes()
    first_chunk = layout_of_chunks[0][0]
    boundaries = sorted({b for start, end, _ in layout_of_chunks for b in (start, end)})
    rng = np.random.default_rng(20)
    random_cuts = sorted(int(c) for c in rng.integers(first_chunk, len(data) - 1, 20))
    for i, cut in enumerate(boundaries + random_cuts):
        broken = tmp_path / f"cut{i}.mcap"
        broken.write_bytes(data[:cut])
        with pytest.raises(UserError) as exc:
            read_recording(broken)
        message = one_line(exc, broken)
        assert re.search(r"byte \d+", message) and "recover" in message, message
        whole = sum(n for _start, end, n in layout_of_chunks if end <= cut)
        _check_recovered(broken, tmp_path / f"fixed{i}.mcap", technaid_file, at_least=whole)


def test_truncated_before_any_chunk(tmp_path: Path, technaid_file: Written, layout_of_chunks) -> None:
    data = technaid_file.path.read_bytes()
    for cut in (9, 30, layout_of_chunks[0][0] - 5):
        broken = tmp_path / f"head{cut}.mcap"
        broken.write_bytes(data[:cut])
        with pytest.raises(UserError) as exc:
            read_recording(broken)
        assert re.search(r"byte \d+", one_line(exc, broken))
        with pytest.raises(UserError) as exc:
            recover(broken, tmp_path / f"out{cut}.mcap")
        assert "hri.session" in one_line(exc, broken)
    # Right after the session metadata: nothing recorded yet, but a readable empty session.
    broken = tmp_path / "meta-only.mcap"
    broken.write_bytes(data[:layout_of_chunks[0][0]])
    recover(broken, tmp_path / "meta-only-fixed.mcap")
    rec = read_recording(tmp_path / "meta-only-fixed.mcap")
    assert all(len(b) == 0 for b in rec.imu.values()) and rec.session["subject"] == "T1"


def test_flipped_byte_in_a_chunk(tmp_path: Path, technaid_file: Written, layout_of_chunks) -> None:
    """A chunk's CRC catches any flip in its data: strict names the chunk's offset; recover skips it."""
    data = technaid_file.path.read_bytes()
    rng = np.random.default_rng(7)
    picks = [0, len(layout_of_chunks) // 2, len(layout_of_chunks) - 1]
    for k in picks:
        start, end, frames = layout_of_chunks[k]
        body = start + 9  # Chunk: start time, end time, uncompressed size, CRC, compression, data
        flips = [(int(rng.integers(end - 600, end)), int(rng.integers(8))) for _ in range(3)]  # compressed records
        flips += [(body + 16 + 7, 7), (body + 16, 0), (body + 24, 3)]  # size (top bit: >= 2**63), size, CRC
        for trial, (pos, bit) in enumerate(flips):
            broken = tmp_path / f"flip{k}-{trial}.mcap"
            blob = bytearray(data)
            blob[pos] ^= 1 << bit
            broken.write_bytes(blob)
            with pytest.raises(UserError) as exc:
                read_recording(broken)
            assert f"damaged at byte {start} " in one_line(exc, broken)
            before = sha256(broken)
            out = tmp_path / f"flip{k}-{trial}-fixed.mcap"
            result = recover(broken, out)
            assert sha256(broken) == before
            assert result.problems and result.problems[0][0] == start
            rec = read_recording(out)
            lost = np.setdiff1d(technaid_file.imu["torso"].stamp_ns, rec.imu["torso"].stamp_ns)
            assert len(rec.imu["torso"]) == technaid_file.frames - frames and len(lost) == frames


def test_flipped_bytes_anywhere_never_crash(tmp_path: Path, technaid_file: Written) -> None:
    """Any single flipped bit gives one-line UserErrors or, where MCAP has no checksum, intact data."""
    data = technaid_file.path.read_bytes()
    truth = read_recording(technaid_file.path)
    rng = np.random.default_rng(11)
    outcomes = Counter()
    for trial in range(150):
        pos = int(rng.integers(0, len(data)))
        blob = bytearray(data)
        blob[pos] ^= 1 << int(rng.integers(8))
        broken = tmp_path / f"any{trial}.mcap"
        broken.write_bytes(blob)
        try:
            rec = read_recording(broken)
        except UserError as exc:
            assert "\n" not in str(exc) and str(broken) in str(exc)
            outcomes["refused"] += 1
        else:
            # Undetected flips must not change data: they hit indexes and summary, which the reader cross-checks.
            for site in truth.imu:
                assert same(rec.imu[site].acc, truth.imu[site].acc) and same(rec.imu[site].quat, truth.imu[site].quat)
            assert np.array_equal(rec.uwb.pos, truth.uwb.pos) and rec.annotations == truth.annotations
            outcomes["intact"] += 1
        out = tmp_path / f"any{trial}-fixed.mcap"
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                recover(broken, out)
                read_recording(out)
        except UserError as exc:
            assert "\n" not in str(exc)
        broken.unlink()
    assert outcomes["refused"] > 50


def test_recover_refuses_to_overwrite(tmp_path: Path, technaid_file: Written) -> None:
    broken = tmp_path / "broken.mcap"
    data = technaid_file.path.read_bytes()
    broken.write_bytes(data[: len(data) // 2])
    before = sha256(broken)
    for same_file in (broken, tmp_path / "sub" / ".." / "broken.mcap"):
        with pytest.raises(UserError, match="new file"):
            recover(broken, same_file)
    taken = tmp_path / "taken.mcap"
    taken.write_bytes(b"keep me")
    with pytest.raises(UserError, match="taken.mcap exists"):
        recover(broken, taken)
    assert taken.read_bytes() == b"keep me"
    assert sha256(broken) == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["broken.mcap", "taken.mcap"]


def test_cli_recover_then_info(tmp_path: Path, technaid_file: Written) -> None:
    broken = tmp_path / "broken.mcap"
    data = technaid_file.path.read_bytes()
    broken.write_bytes(data[: len(data) * 3 // 4])
    code, out, err = invoke_hri("recordings", "recover", broken, "--out", tmp_path / "fixed.mcap")
    assert code == 0, err
    assert out.strip().splitlines()[-1] == str(tmp_path / "fixed.mcap") and "damaged" in out
    code, out, err = invoke_hri("recordings", "info", tmp_path / "fixed.mcap", "--json")
    assert code == 0, err
    info = json.loads(out)
    assert info["subject"] == "T1" and 0 < info["sites"]["torso"]["frames"] < technaid_file.frames


# -- stats -----------------------------------------------------------------------------------
def test_summarize_counts_faults(tmp_path: Path) -> None:
    layout = Layout.from_dict({"name": "three", "rate_hz": 25, "sites": {
        "a": {"acc": "xyz"}, "b": {"acc": "xyz"}, "c": {"acc": "xyz"}}})
    period = 40_000_000

    def frames(site: str, idx: list[int]) -> ImuBatch:
        s = T0_NS + np.asarray(idx, np.int64) * period
        return ImuBatch(site, s, s + 3_000_000, acc=np.tile([0.0, 0.0, 9.81], (len(idx), 1)))

    # a: 10, 11, 12 dropped; 19 twice; 20 arrives after 23 (a later batch), which is no gap.
    # b: clean. c: 1 and then 5 frames dropped.
    a = [list(range(10)) + list(range(13, 20)) + [19], [21, 22, 23], [20] + list(range(24, 30))]
    b = [list(range(10)), list(range(10, 20)), list(range(20, 30))]
    c = [list(range(5)) + list(range(6, 10)), list(range(10, 14)) + list(range(19, 25)), list(range(25, 30))]
    anns = [Annotation("SG1", "sg", 1, T0_NS, T0_NS + 10 * period), Annotation("SG1", "sg", 2, T0_NS + 11 * period, T0_NS + 15 * period),
            Annotation("DG2", "dg", 1, T0_NS + 16 * period, T0_NS + 20 * period)]
    fixes = T0_NS + np.arange(0, 30 * period, 100_000_000, dtype=np.int64)
    path = tmp_path / "faults.mcap"
    with RecordingWriter(path, layout, {"subject": "F", "protocol": "hand-built", "source": "test"}) as w:
        for i in range(3):
            w.write(Batch(imu=(frames("a", a[i]), frames("b", b[i]), frames("c", c[i]))))
        w.write(Batch(uwb=UwbBatch(fixes, fixes, np.zeros((len(fixes), 3))), annotations=tuple(anns)))
    s = summarize(read_recording(path))
    assert s["sites"]["a"] == {"frames": 28, "rate_hz": 25.0, "dropped": 3, "out_of_order": 1, "duplicates": 1}
    assert s["sites"]["b"] == {"frames": 30, "rate_hz": 25.0, "dropped": 0, "out_of_order": 0, "duplicates": 0}
    assert s["sites"]["c"] == {"frames": 24, "rate_hz": 25.0, "dropped": 6, "out_of_order": 0, "duplicates": 0}
    assert (s["subject"], s["protocol"], s["source"], s["layout"]) == ("F", "hand-built", "test", "three")
    assert s["duration_s"] == pytest.approx(29 * 0.04)
    assert s["uwb_fixes"] == 12
    assert s["annotations"] == {"total": 3, "by_kind": {"dg": 1, "sg": 2}, "by_label": {"dg": {"DG2": 1}, "sg": {"SG1": 2}}}


def test_stamp_quality_edge_cases() -> None:
    p = 40_000_000
    assert stamp_quality(np.array([], np.int64), 25)["frames"] == 0
    assert stamp_quality(np.array([5], np.int64), 25) == {"frames": 1, "rate_hz": None, "dropped": 0, "out_of_order": 0, "duplicates": 0}
    # A re-sent late frame is a duplicate and out of order, and leaves no gap.
    q = stamp_quality(np.array([0, 1, 2, 3, 1, 4]) * p, 25)
    assert (q["dropped"], q["out_of_order"], q["duplicates"]) == (0, 1, 1)
    # Jitter below 1.5 periods is not a drop; 2 periods is one.
    q = stamp_quality(np.array([0, 1, 2, 3, 4.4, 5.4, 6.4, 8.4, 9.4]) * p, 25)
    assert q["dropped"] == 1 and q["rate_hz"] == 25.0
