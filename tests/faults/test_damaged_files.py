"""Fault injection on recordings: truncated, bit-flipped, zeroed and foreign files.

Every damaged file is compared with the truth ``write_recording`` returned, through an
oracle that does not use hri's parser: the top-level records are walked here and each
chunk is decoded by the ``mcap`` library. A reader may lose data (with a warning naming
the file and a byte offset) but never returns a wrong value, raises anything but a
one-line ``UserError``, or hangs.
"""

from __future__ import annotations

import gc
import io
import json
import re
import signal
import struct
import time
import warnings
from contextlib import contextmanager
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path

import numpy as np
import pytest
from conftest import invoke_hri
from pipeline.recording.synthetic import Written
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from mcap.data_stream import ReadDataStream
from mcap.reader import make_reader
from mcap.records import Chunk, Message
from mcap.stream_reader import breakup_chunk
from mcap.writer import Writer

from pipeline.errors import UserError
from pipeline.recording.reader import Recording, read_recording
from pipeline.recording.recover import recover

pytestmark = pytest.mark.faults

MAGIC = b"\x89MCAP0\r\n"
OP_CHUNK, OP_METADATA, OP_FOOTER = 0x06, 0x0C, 0x02
QUANTITIES = ("stamp_ns", "log_ns", "quat", "gyr", "acc", "mag")
READ_BUDGET_S = 0.5  # of CPU: one read of a ~10 s recording takes a few ms (wall time is the load's)
DEADLINE_S = 5.0  # past this a read counts as hung and is interrupted
FUZZ = settings(derandomize=True, database=None, deadline=None, print_blob=False,
                suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])


# -- the oracle ------------------------------------------------------------------------------
@dataclass(frozen=True)
class FileMap:
    """Where every top-level record of an intact file is, and what each chunk holds."""

    size: int
    starts: tuple[int, ...]  # every top-level record's offset, then the closing magic's
    session_end: int  # end of the hri.session metadata record: before it nothing is readable
    data_end: int  # the DataEnd record: the summary follows it
    chunks: tuple[tuple[int, int, dict[str, int]], ...]  # (start, end, messages per topic)

    def record_at(self, offset: int) -> int:
        """Start of the record (or closing magic) that holds byte ``offset``."""
        return max(s for s in self.starts if s <= offset)

    def kept(self, cut: int) -> tuple[int, dict[str, int]]:
        """(complete chunks, messages per topic) in the first ``cut`` bytes."""
        whole = [c for c in self.chunks if c[1] <= cut]
        counts: dict[str, int] = {}
        for _start, _end, per_topic in whole:
            for topic, n in per_topic.items():
                counts[topic] = counts.get(topic, 0) + n
        return len(whole), counts

    def touching(self, lo: int, hi: int) -> list[int]:
        """Indexes of the chunk records that overlap bytes ``[lo, hi)``."""
        return [i for i, (start, end, _) in enumerate(self.chunks) if start < hi and lo < end]


def file_map(w: Written) -> FileMap:
    data = w.path.read_bytes()
    with open(w.path, "rb") as f:
        topics = {cid: ch.topic for cid, ch in make_reader(f).get_summary().channels.items()}
    starts, chunks, session_end, data_end, pos = [], [], None, None, 8
    stamps: dict[str, list[int]] = {}
    while True:
        op, length = struct.unpack_from("<BQ", data, pos)
        starts.append(pos)
        body, end = data[pos + 9:pos + 9 + length], pos + 9 + length
        if op == OP_METADATA and body[4:4 + struct.unpack_from("<I", body)[0]] == b"hri.session":
            session_end = end
        elif op == OP_CHUNK:
            records = breakup_chunk(Chunk.read(ReadDataStream(io.BytesIO(body))), validate_crc=True)
            per_topic: dict[str, int] = {}
            for m in (r for r in records if isinstance(r, Message)):
                per_topic[topics[m.channel_id]] = per_topic.get(topics[m.channel_id], 0) + 1
                stamps.setdefault(topics[m.channel_id], []).append(m.publish_time)
            chunks.append((pos, end, per_topic))
        elif op == 0x0F:
            data_end = pos
        pos = end
        if op == OP_FOOTER:
            break
    assert data[pos:] == MAGIC and session_end is not None and data_end is not None and len(chunks) >= 6
    # The oracle's premise: chunk after chunk is time order, so a lost tail is a prefix.
    for site, truth in w.imu.items():
        for topic in (f"/imu/{site}", f"/mag/{site}"):
            if topic in stamps:
                assert stamps[topic] == truth.stamp_ns.tolist(), topic
    assert stamps.get("/uwb/tag", []) == w.uwb.stamp_ns.tolist()
    assert sorted(stamps.get("/hri/annotation", [])) == [a.stop_ns for a in w.annotations]
    return FileMap(len(data), (*starts, pos), session_end, data_end, tuple(chunks))


class Target:
    """A recording's truth, map and bytes; not a dataclass, so Hypothesis reports print its short repr."""

    def __init__(self, w: Written, fmap: FileMap, blob: bytes):
        self.w, self.fmap, self.blob = w, fmap, blob

    def __repr__(self) -> str:
        return f"Target({self.w.path.name})"


@pytest.fixture(scope="module")
def technaid(technaid_file: Written) -> Target:
    return Target(technaid_file, file_map(technaid_file), technaid_file.path.read_bytes())


@pytest.fixture(scope="module")
def scratch(tmp_path_factory) -> Path:
    return tmp_path_factory.mktemp("faults")


# -- reading under a deadline ----------------------------------------------------------------
class Hung(BaseException):
    """Not an Exception: product code that swallows ``Exception`` cannot hide a hang."""


@contextmanager
def deadline(seconds: float):
    """Interrupt the block after ``seconds``; restores pytest-timeout's alarm afterwards."""
    def expired(_signum, _frame):
        raise Hung(f"still running after {seconds} s")

    previous = signal.signal(signal.SIGALRM, expired)
    outer, interval = signal.setitimer(signal.ITIMER_REAL, seconds)
    began = time.monotonic()
    try:
        yield
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0)
        signal.signal(signal.SIGALRM, previous)
        if outer:
            signal.setitimer(signal.ITIMER_REAL, max(outer - (time.monotonic() - began), 0.001), interval)


def timed_read(path: Path, strict: bool) -> tuple[Recording | UserError, list[str]]:
    """``read_recording`` within the budget: (the recording or its UserError, warnings).

    The budget is the reader's: the collector is held off while it runs (a full collection of
    the worker's heap is not the read's cost), and a read over budget is timed once more, so
    that only a read that is slow twice fails (a pathological reader is; a hiccup is not)."""
    elapsed = []
    for _ in range(2):
        with warnings.catch_warnings(record=True) as caught, deadline(DEADLINE_S):
            warnings.simplefilter("always")
            gc.disable()
            began = time.thread_time()
            try:
                out: Recording | UserError = read_recording(path, strict=strict)
            except UserError as exc:
                out = exc
            finally:
                elapsed.append(time.thread_time() - began)
                gc.enable()
        if elapsed[-1] < READ_BUDGET_S:
            break
    assert min(elapsed) < READ_BUDGET_S, f"read took {' s, then '.join(f'{e:.3f}' for e in elapsed)} s of CPU"
    return out, [str(w.message) for w in caught]


def one_line(exc: object, path: Path) -> str:
    assert isinstance(exc, UserError), f"expected a UserError, got {exc!r}"
    message = str(exc)
    assert "\n" not in message and str(path) in message, message
    return message


# -- comparing with the truth ----------------------------------------------------------------
def same(a: np.ndarray | None, b: np.ndarray | None) -> bool:
    if a is None or b is None:
        return a is None and b is None
    return a.shape == b.shape and np.array_equal(a, b, equal_nan=True)


def site_frames(w: Written, counts: dict[str, int]) -> dict[str, int]:
    """Frames per site in ``counts``; a site's Imu and MagneticField messages never part."""
    out = {}
    for site in w.imu:
        n = {counts[t] for t in (f"/imu/{site}", f"/mag/{site}") if t in counts} or {0}
        assert len(n) == 1, f"{site}: a chunk holds part of a frame {counts}"
        out[site] = n.pop()
    return out


def assert_prefix(rec: Recording, w: Written, counts: dict[str, int]) -> None:
    """``rec`` is exactly the first ``counts`` messages of each stream, bit for bit."""
    for site, n in site_frames(w, counts).items():
        got, truth = rec.imu[site], w.imu[site]
        assert len(got) == n, (site, len(got), n)
        for name in QUANTITIES if n else ():
            value = getattr(truth, name)
            assert same(getattr(got, name), None if value is None else value[:n]), f"{site}.{name}"
    n = counts.get("/uwb/tag", 0)
    assert np.array_equal(rec.uwb.stamp_ns, w.uwb.stamp_ns[:n]) and np.array_equal(rec.uwb.pos, w.uwb.pos[:n])
    assert rec.annotations == w.annotations[:counts.get("/hri/annotation", 0)]
    assert rec.layout == w.layout and all(rec.session[k] == v for k, v in w.session.items())


def assert_within_truth(rec: Recording, w: Written) -> int:
    """Every returned frame equals the truth at its stamp; returns how many messages are missing."""
    missing = 0
    for site, truth in w.imu.items():
        got = rec.imu[site]
        at = np.searchsorted(truth.stamp_ns, got.stamp_ns).clip(0, len(truth) - 1)
        assert np.array_equal(truth.stamp_ns[at], got.stamp_ns), f"{site}: stamps the truth lacks"
        for name in QUANTITIES[1:] if len(got) else ():
            value = getattr(truth, name)
            assert same(getattr(got, name), None if value is None else value[at]), f"{site}.{name}"
        missing += len(truth) - len(got)
    at = np.searchsorted(w.uwb.stamp_ns, rec.uwb.stamp_ns).clip(0, len(w.uwb) - 1)
    assert np.array_equal(w.uwb.stamp_ns[at], rec.uwb.stamp_ns) and np.array_equal(w.uwb.pos[at], rec.uwb.pos)
    assert set(rec.annotations) <= set(w.annotations)
    return missing + len(w.uwb) - len(rec.uwb) + len(w.annotations) - len(rec.annotations)


def lost_chunks(rec: Recording, w: Written, fmap: FileMap) -> set[int]:
    """Indexes of the chunks whose frames ``rec`` lacks (the torso stream tells)."""
    site = next(iter(w.imu))
    have = set(rec.imu[site].stamp_ns.tolist())
    stamps, out, first = w.imu[site].stamp_ns.tolist(), set(), 0
    for i, (_s, _e, per_topic) in enumerate(fmap.chunks):
        n = per_topic.get(f"/imu/{site}", 0)
        if any(s not in have for s in stamps[first:first + n]):
            out.add(i)
        first += n
    return out


# -- 1. truncation ---------------------------------------------------------------------------
def check_cut(w: Written, fmap: FileMap, data: bytes, cut: int, scratch: Path) -> None:
    """A file cut after ``cut`` bytes: the prefix of whole chunks, the offset named, recover agrees."""
    broken, fixed = scratch / "cut.mcap", scratch / "cut-fixed.mcap"
    broken.write_bytes(data[:cut])
    fixed.unlink(missing_ok=True)
    at = fmap.record_at(cut)  # == cut when the cut falls between records
    said = re.compile(rf"{re.escape(str(broken))}: (ends|damaged) at byte {at}\b")
    chunks, counts = fmap.kept(cut)

    rec, warned = timed_read(broken, strict=False)
    assert len(warned) == 1 and said.search(warned[0]), warned
    if cut < fmap.session_end:
        one_line(rec, broken)
    else:
        assert isinstance(rec, Recording), rec
        assert_prefix(rec, w, counts)

    err, warned = timed_read(broken, strict=True)
    message = one_line(err, broken)
    assert said.search(message) and "hri recordings recover" in message and not warned, message

    if cut < fmap.session_end:
        with pytest.raises(UserError) as exc:
            recover(broken, fixed)
        assert "hri.session" in one_line(exc.value, broken) and not fixed.exists()
        return
    result = recover(broken, fixed)
    assert result.chunks == chunks and not result.was_complete
    assert [p[0] for p in result.problems] == ([] if at == cut else [at]), result.problems
    got, warned = timed_read(fixed, strict=True)
    assert isinstance(got, Recording) and not warned, got
    assert_prefix(got, w, counts)


@pytest.mark.parametrize("which", ["technaid_file", "partial_file"])
def test_truncated_at_every_record_boundary(which: str, request, scratch: Path) -> None:
    """A cut between any two records (each chunk's start and end, each index, DataEnd, the
    summary, the footer) keeps exactly the whole chunks before it; the file and the cut's
    offset are named by the warning, by strict's one-line error and recover's problem list."""
    w: Written = request.getfixturevalue(which)
    fmap, data = file_map(w), w.path.read_bytes()
    cuts = [s for s in fmap.starts if s >= 8]
    assert {c[0] for c in fmap.chunks} | {c[1] for c in fmap.chunks} <= set(cuts)
    for cut in cuts:
        check_cut(w, fmap, data, cut, scratch)


@settings(FUZZ, max_examples=150)
@given(st.data())
def test_truncated_anywhere(technaid: Target, scratch: Path, data) -> None:
    """A cut at any byte: non-strict returns the whole chunks before it (never a wrong value) and
    warns with the offset of the cut record; strict refuses in one line; recover gives that prefix."""
    cut = data.draw(st.one_of(st.integers(8, len(technaid.blob) - 1),
                              st.sampled_from([c[1] + d for c in technaid.fmap.chunks for d in (-1, 1)])), label="cut")
    check_cut(technaid.w, technaid.fmap, technaid.blob, cut, scratch)


# -- 2. flipped bits and zeroed blocks -------------------------------------------------------
def check_damage(w: Written, fmap: FileMap, blob: bytes, lo: int, hi: int, scratch: Path) -> None:
    """Bytes ``[lo, hi)`` of the file are damaged; check both readers."""
    broken = scratch / "damaged.mcap"
    broken.write_bytes(blob)
    may_lose = set(fmap.touching(lo, hi))

    rec, warned = timed_read(broken, strict=True)
    if isinstance(rec, UserError):
        one_line(rec, broken)
    else:  # nothing noticed: then nothing may be missing or different
        assert not warned and assert_within_truth(rec, w) == 0
        assert lo < fmap.session_end or rec.session == intact_session(w.path)

    rec, warned = timed_read(broken, strict=False)
    if isinstance(rec, UserError):
        one_line(rec, broken)
        assert lo < fmap.session_end, "only damage to the header or session metadata may leave nothing readable"
        return
    missing = assert_within_truth(rec, w)
    if missing:
        assert len(warned) == 1 and re.search(rf"{re.escape(str(broken))}: damaged at byte \d+", warned[0]), warned
    assert lost_chunks(rec, w, fmap) <= may_lose, "an intact chunk was lost"
    if lo >= fmap.session_end:
        assert rec.session == intact_session(w.path)


@lru_cache
def intact_session(path: Path) -> dict[str, str]:
    return read_recording(path).session


def hot_bytes(fmap: FileMap) -> list[int]:
    """Where one bit does the most harm: record opcodes and lengths, chunk headers."""
    out = [s + k for s in fmap.starts[:-1] for k in range(9)]
    out += [c[0] + 9 + k for c in fmap.chunks for k in range(32)]  # times, sizes, CRC, compression
    return out


@settings(FUZZ, max_examples=300)
@given(st.data())
def test_flipped_bit(technaid: Target, scratch: Path, data) -> None:
    """One flipped bit anywhere (biased to record headers): strict returns the whole truth or one
    UserError line; non-strict returns only true frames, warns when any is missing, and loses
    at most the chunk the bit is in; no other exception, each read within its time budget."""
    blob = bytearray(technaid.blob)
    offset = data.draw(st.one_of(st.integers(0, len(blob) - 1), st.sampled_from(hot_bytes(technaid.fmap))), label="offset")
    blob[offset] ^= 1 << data.draw(st.integers(0, 7), label="bit")
    check_damage(technaid.w, technaid.fmap, bytes(blob), offset, offset + 1, scratch)


@pytest.mark.parametrize("which", ["technaid_file", "partial_file"])
def test_zeroed_blocks(which: str, request, scratch: Path) -> None:
    """Each 512-byte block zeroed in turn (a lost disk sector): only the chunks it overlaps are lost,
    never silently in strict mode; for every fourth block, recover keeps exactly what the
    non-strict reader returns."""
    w: Written = request.getfixturevalue(which)
    fmap, intact = file_map(w), w.path.read_bytes()
    fixed = scratch / "zeroed-fixed.mcap"
    for k, lo in enumerate(range(0, len(intact), 512)):
        hi = min(lo + 512, len(intact))
        blob = intact[:lo] + bytes(hi - lo) + intact[hi:]
        check_damage(w, fmap, blob, lo, hi, scratch)
        if k % 4 == 1 and lo >= fmap.session_end:
            fixed.unlink(missing_ok=True)
            recover(scratch / "damaged.mcap", fixed)
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                tolerant = read_recording(scratch / "damaged.mcap", strict=False)
            got = read_recording(fixed)
            for site in w.imu:
                for name in QUANTITIES:
                    assert same(getattr(got.imu[site], name), getattr(tolerant.imu[site], name)), (lo, site, name)
            assert np.array_equal(got.uwb.pos, tolerant.uwb.pos) and got.annotations == tolerant.annotations


# -- 3. files that are not recordings --------------------------------------------------------
def foreign_files() -> dict[str, tuple[bytes, str]]:
    """name -> (content, what the error must say)."""
    rng = np.random.default_rng(3)
    png = b"\x89PNG\r\n\x1a\n" + struct.pack(">I", 13) + b"IHDR" + struct.pack(">IIBBBBB", 64, 64, 8, 6, 0, 0, 0) + rng.bytes(600)
    onnx = b"\x08\x09\x12\x07pytorch\x1a\x052.1.0:" + rng.bytes(2000)  # ir_version, producer, version, graph
    parquet = b"PAR1" + rng.bytes(1500) + struct.pack("<I", 300) + b"PAR1"
    buf = io.BytesIO()  # a valid MCAP that another tool wrote: no hri.session
    w = Writer(buf)
    w.start(profile="ros2", library="other")
    w.add_message(w.register_channel("/x", "json", 0), log_time=1, publish_time=1, data=b"{}")
    w.finish()
    return {
        "empty.mcap": (b"", "is empty (0 bytes)"),
        "few-bytes.mcap": (b"\x89MC", "not an MCAP file"),
        "magic-only.mcap": (MAGIC, "ends at byte 8 without its closing records"),
        "notes.mcap": (b"subject: T1\nprotocol: segmentation\n\xc3\xa9t\xc3\xa9\n", "not an MCAP file"),
        "model.onnx": (onnx, "not an MCAP file"),
        "table.parquet": (parquet, "not an MCAP file"),
        "plot.png": (png, "not an MCAP file"),  # starts with 0x89, as MCAP does
        "other-tool.mcap": (buf.getvalue(), "not an hri recording"),
    }


def test_info_refuses_files_that_are_not_recordings(tmp_path: Path) -> None:
    """``hri recordings info`` on an empty, tiny, magic-only, text, ONNX, Parquet, PNG or foreign
    MCAP file: exit 1, one stderr line naming the file and why, no traceback; the
    reader says the same in both modes."""
    cases = foreign_files()
    for name, (content, _why) in cases.items():
        (tmp_path / name).write_bytes(content)
    runs = {name: invoke_hri("recordings", "info", tmp_path / name) for name in cases}
    for name, (content, why) in cases.items():
        path = tmp_path / name
        code, out, err = runs[name]
        assert code == 1 and out == "" and "Traceback" not in err, (name, code, out, err)
        assert err.endswith("\n") and err.count("\n") == 1 and err.startswith("hri: error: "), (name, err)
        assert str(path) in err and why in err, (name, err)
        exc, _warned = timed_read(path, strict=True)
        assert why in one_line(exc, path), name
        exc, _warned = timed_read(path, strict=False)
        one_line(exc, path)
        assert path.read_bytes() == content


# -- 4. the CLI on a damaged file ------------------------------------------------------------
def test_cli_on_truncated_files(technaid: Target, tmp_path: Path) -> None:
    """Cut mid-chunk, at a chunk boundary (a killed recorder) and just after DataEnd: ``info`` exits 1
    with one line naming the file, the byte and the recover command; ``recover`` exits 0, says
    the file is damaged and how much it kept; its output holds exactly that prefix (counted by
    ``info --json`` for the mid-chunk cut, by the strict reader for the others)."""
    technaid_file, technaid_map, data = technaid.w, technaid.fmap, technaid.blob
    mid = technaid_map.chunks[4]
    cuts = {"mid-chunk": (mid[0] + mid[1]) // 2, "killed": technaid_map.chunks[6][0],
            "summary-lost": technaid_map.data_end + 13}  # DataEnd is 9 + 4 bytes: all data, no summary

    def run(name: str, cut: int) -> list[tuple[int, str, str]]:
        broken, fixed = tmp_path / f"{name}.mcap", tmp_path / f"{name}-fixed.mcap"
        broken.write_bytes(data[:cut])
        runs = [invoke_hri("recordings", "info", broken), invoke_hri("recordings", "recover", broken, "--out", fixed)]
        return runs + [invoke_hri("recordings", "info", fixed, "--json")] if name == "mid-chunk" else runs

    results = {name: run(name, cut) for name, cut in cuts.items()}
    for name, cut in cuts.items():
        broken, fixed = tmp_path / f"{name}.mcap", tmp_path / f"{name}-fixed.mcap"
        (code, out, err), (rcode, rout, rerr), *info_json = results[name]
        at = technaid_map.record_at(cut)
        assert code == 1 and out == "" and err.count("\n") == 1 and "Traceback" not in err, (name, err)
        assert re.search(rf"^hri: error: {re.escape(str(broken))}: (ends|damaged) at byte {at}\b", err), (name, err)
        assert f"hri recordings recover {broken}" in err

        chunks, counts = technaid_map.kept(cut)
        assert rcode == 0 and "Traceback" not in rerr, (name, rerr)
        assert f"{broken}: damaged; kept {chunks} chunks, {sum(counts.values())} messages" in rout, (name, rout)
        assert (f"skipped damage at byte {at}" in rout) == (at != cut), (name, rout)
        assert rout.strip().splitlines()[-1] == str(fixed)

        assert_prefix(read_recording(fixed), technaid_file, counts)
        for icode, iout, ierr in info_json:
            assert icode == 0, (name, ierr)
            info = json.loads(iout)
            assert {s: q["frames"] for s, q in info["sites"].items()} == site_frames(technaid_file, counts)
            assert all(q["dropped"] == 0 for q in info["sites"].values())
            assert info["uwb_fixes"] == counts["/uwb/tag"] and info["annotations"]["total"] == counts.get("/hri/annotation", 0)
            assert info["subject"] == technaid_file.session["subject"]
