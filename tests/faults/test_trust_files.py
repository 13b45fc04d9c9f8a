"""Crafted files that are well-formed on the outside (issue 18, points 7, 9 and 11).

The damaged-file suite flips bytes; these files are built on purpose: MCAP chunks that claim
or inflate to gigabytes, valid MCAP with crafted record contents, YAML and JSON made to
expand, nest or overflow, and Parquet tables whose column types are not numbers. Every one
must end in a read or a one-line ``UserError`` naming the file, quickly and in little memory.
"""

from __future__ import annotations

import json
import struct
import time
import tracemalloc
from pathlib import Path

import lz4.frame
import numpy as np
import pandas as pd
import pytest
from conftest import invoke_hri
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from mcap.writer import CompressionType, Writer

from pipeline.errors import UserError
from pipeline.layout import Layout, load_layout
from pipeline.params import Params
from pipeline.protocol import load_protocol
from pipeline.recording import schemas as S
from pipeline.recording.importer import import_recording
from pipeline.recording.reader import read_recording
from pipeline.recording.scan import MAGIC
from pipeline.recording.stats import summarize
from pipeline.recording.writer import SESSION_METADATA
from pipeline.segmentation.store import load_calibration

pytestmark = pytest.mark.faults

LAYOUT = {"name": "wrist", "rate_hz": 50, "sites": {"wrist": {"acc": "xyz", "gyr": "xyz", "quat": "wxyz"}}}
FUZZ = settings(max_examples=40, derandomize=True, database=None, deadline=None, print_blob=False,
                suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture])
RLE_BLOCK = 128 << 10  # a zstd RLE block regenerates this many bytes from 4


def one_line(exc: UserError, path: Path | None = None, limit: int = 300) -> str:
    """The error's text: one line naming ``path``, at most ``limit`` characters besides the path."""
    text = str(exc)
    assert "\n" not in text and len(text.replace(str(path), "")) <= limit, text[:1000]
    assert path is None or str(path) in text, text
    return text


def hri_fails(*args) -> str:
    """``hri ARGS`` ends in exactly one short stderr line and exit 1; that line."""
    code, out, err = invoke_hri(*args)
    assert code == 1 and "Traceback" not in err, (code, out[-500:], err[-2000:])
    lines = err.strip().splitlines()
    assert len(lines) == 1 and len(lines[0]) <= 400, err[:1000]
    return lines[0]


# -- MCAP chunks that claim or inflate to more than they may -----------------------------------
def zstd_rle(size: int, declare: bool) -> bytes:
    """A zstd frame of RLE blocks: 4 bytes per 128 KiB of zeros, the densest zstd there is.

    ``declare`` writes the content size into the frame header (zstandard then allocates it).
    """
    blocks = size // RLE_BLOCK
    head = struct.pack("<I", 0xFD2FB528) + (bytes([0xC0, 0x38]) + struct.pack("<Q", size) if declare else bytes([0x00, 0x38]))
    body = b"".join(((RLE_BLOCK << 3) | (1 << 1) | (i == blocks - 1)).to_bytes(3, "little") + b"\0" for i in range(blocks))
    return head + body


def chunk_file(path: Path, compression: str, data: bytes, declared: int) -> Path:
    """MAGIC, a Header record, then one Chunk record holding ``data`` that says it inflates to ``declared``."""
    header = struct.pack("<I", 4) + b"ros2" + struct.pack("<I", 3) + b"hri"
    body = (struct.pack("<QQQI", 0, 0, declared, 0) + struct.pack("<I", len(compression)) + compression.encode()
            + struct.pack("<Q", len(data)) + data)
    path.write_bytes(MAGIC + struct.pack("<BQ", 1, len(header)) + header + struct.pack("<BQ", 6, len(body)) + body)
    return path


BOMBS = {  # name: (compression, data, declared size, what the error says)
    # the repro: 132 KB whose chunk claims (and would really inflate to) 4 GiB
    "zstd-4-gib": lambda: ("zstd", zstd_rle(4 << 30, declare=False), 4 << 30, "more than a chunk may hold"),
    # under the absolute cap, but 32768:1
    "zstd-ratio": lambda: ("zstd", zstd_rle(32 << 20, declare=False), 32 << 20, "more than a chunk may hold"),
    # the chunk claims 1 MiB, its frame declares 256 MiB: zstandard would allocate the frame's
    "zstd-frame-declares-more": lambda: ("zstd", zstd_rle(256 << 20, declare=True), 1 << 20, "zstd frame declares"),
    # the chunk claims 1 MiB, lz4 inflates 270 KB to 64 MiB: the read stops after the claim
    "lz4-inflates-past-claim": lambda: ("lz4", lz4.frame.compress(bytes(64 << 20)), 1 << 20, "does not match its header"),
}


@pytest.fixture(scope="module")
def warm_cli(tmp_path_factory):
    """``recordings info`` run once on a good file: what it imports on first use is not timed or traced."""
    code, _out, err = invoke_hri("recordings", "info", craft(tmp_path_factory.mktemp("warm") / "good.mcap", []))
    assert code == 0, err


@pytest.mark.parametrize("name", BOMBS)
def test_a_chunk_never_inflates_past_its_caps(tmp_path, name, warm_cli):
    compression, data, declared, says = BOMBS[name]()
    path = chunk_file(tmp_path / f"{name}.mcap", compression, data, declared)
    tracemalloc.start()
    t0 = time.process_time()  # of CPU, so the machine's load does not count (the 4 GiB repro took 258 s)
    try:
        line = hri_fails("recordings", "info", path)
    finally:
        elapsed, peak = time.process_time() - t0, tracemalloc.get_traced_memory()[1]
        tracemalloc.stop()
    assert f"{path}: damaged at byte 32 (chunk: " in line and says in line, line  # the chunk, after the header
    assert elapsed < 1.0 and peak < 16 << 20, (elapsed, peak)  # the 1 MiB claim is the most it may allocate


# -- well-formed MCAP, crafted contents ---------------------------------------------------------
def craft(path: Path, messages: list[tuple[str, str, bytes]], layout: str | None = None,
          session: dict[str, str] | None = None) -> Path:
    """A valid MCAP (``mcap``'s writer) with an hri session and ``(topic, schema, payload)`` messages."""
    meta = {"subject": "T1", "protocol": "crafted", "layout": json.dumps(LAYOUT) if layout is None else layout, **(session or {})}
    with open(path, "wb") as f:
        w = Writer(f, compression=CompressionType.ZSTD)
        w.start(profile="ros2", library="crafted")
        schemas = {name: w.register_schema(name, "ros2msg", data) for name, data in S.DEFINITIONS.items()}
        channels: dict[str, int] = {}
        w.add_metadata(SESSION_METADATA, meta)
        for i, (topic, schema, payload) in enumerate(messages):
            if topic not in channels:
                channels[topic] = w.register_channel(topic, "cdr", schemas[schema])
            stamp = 1_700_000_000_000_000_000 + i * 20_000_000
            w.add_message(channels[topic], log_time=stamp, publish_time=stamp, data=payload, sequence=i)
        w.finish()
    return path


T0 = 1_700_000_000_000_000_000
GOOD_ANNOTATION = S.encode_annotation("SG1", "sg", 1, T0, T0 + 2_000_000_000)


def imu_messages(n: int) -> list[bytes]:
    dtype = S.imu_dtype("wrist")
    rec = np.zeros(n, dtype)
    rec["sec"], rec["nanosec"] = S.split_ns(T0 + np.arange(n) * 20_000_000)
    rec["orientation"][:, 3] = 1.0
    return S.encode_records(dtype, "wrist", rec)


CRAFTED = {  # name: (messages, layout JSON or None, what the error names)
    "short annotation payload": ([("/hri/annotation", S.ANNOTATION, S.CDR_LE + b"\x05\x00")], None,
                                 "message 0 on /hri/annotation"),
    "annotation text not UTF-8": ([("/hri/annotation", S.ANNOTATION, GOOD_ANNOTATION.replace(b"SG1", b"\xff\xfe1"))], None,
                                  "label is not UTF-8"),
    "2-byte IMU message": ([("/imu/wrist", S.IMU, m) for m in imu_messages(3)] + [("/imu/wrist", S.IMU, b"\x00\x01")], None,
                           "message 3 on /imu/wrist"),
    "400-digit rate_hz": ([], json.dumps({**LAYOUT, "rate_hz": 10**400}), "rate_hz"),
    "deeply nested layout JSON": ([], '{"name": "w", "rate_hz": 50, "sites": ' + "[" * 100_000 + "]" * 100_000 + "}",
                                  "nested more than"),
}


@pytest.mark.parametrize("name", CRAFTED)
def test_crafted_record_contents_are_one_line(tmp_path, name):
    messages, layout, says = CRAFTED[name]
    path = craft(tmp_path / "crafted.mcap", messages, layout)
    line = hri_fails("recordings", "info", path)
    assert str(path) in line and says in line, line


def test_the_crafting_writes_readable_recordings(tmp_path):
    """The fuzz below starts from files that read: what it breaks is the contents it draws."""
    rec = read_recording(craft(tmp_path / "good.mcap", [("/imu/wrist", S.IMU, m) for m in imu_messages(5)]
                               + [("/hri/annotation", S.ANNOTATION, GOOD_ANNOTATION)]))
    assert len(rec.imu["wrist"]) == 5 and rec.annotations[0].label == "SG1" and rec.layout.rate_hz == 50


def _cdr_string(data: bytes, length: int | None) -> bytes:
    return struct.pack("<I", (len(data) + 1 if length is None else length) % 2**32) + data + b"\0"


annotation_payloads = st.one_of(
    st.binary(max_size=48),
    st.builds(lambda label, n1, kind, n2, tail: S.CDR_LE + _cdr_string(label, n1) + b"\0" * (-(len(label) + 5) % 4)
              + _cdr_string(kind, n2) + tail,
              st.binary(max_size=8), st.none() | st.integers(0, 2**32 - 1), st.binary(max_size=8),
              st.none() | st.integers(0, 64), st.binary(max_size=24)),
)
imu_payloads = st.one_of(
    st.binary(max_size=400),  # any size, any bytes
    st.binary(min_size=len(imu_messages(1)[0]) - 28, max_size=len(imu_messages(1)[0]) - 28).map(
        lambda body: imu_messages(1)[0][:28] + body),  # the right size and header, random values (NaN, huge stamps)
)
json_values = st.recursive(st.none() | st.booleans() | st.integers() | st.floats() | st.text(max_size=8),
                           lambda inner: st.lists(inner, max_size=3) | st.dictionaries(st.text(max_size=6), inner, max_size=3),
                           max_leaves=8)
layouts = st.one_of(
    st.builds(lambda key, value: json.dumps({**LAYOUT, key: value}), st.sampled_from(["name", "rate_hz", "sites", "table"]), json_values),
    st.builds(lambda quantity, spec: json.dumps({**LAYOUT, "sites": {"wrist": {quantity: spec}}}),
              st.sampled_from(["acc", "quat", "mag", "euler"]), json_values),
    st.text(max_size=40),
)


@FUZZ
@given(annotations=st.lists(annotation_payloads, max_size=3), imu=st.lists(imu_payloads, max_size=3),
       layout=st.none() | layouts, channels=st.none() | json_values.map(json.dumps))
def test_fuzzed_record_contents_read_or_fail_in_one_line(tmp_path, annotations, imu, layout, channels):
    """Valid MCAP with drawn field contents: every outcome is a read (that ``info`` summarises) or one line."""
    messages = [("/imu/wrist", S.IMU, m) for m in imu] + [("/hri/annotation", S.ANNOTATION, a) for a in annotations]
    path = craft(tmp_path / "fuzz.mcap", messages, layout, None if channels is None else {"channels": channels})
    try:
        summarize(read_recording(path))
    except UserError as exc:
        one_line(exc, path)


# -- YAML and JSON documents --------------------------------------------------------------------
BILLION_LAUGHS = "\n".join(
    ['name: &a ["lol", "lol", "lol", "lol", "lol", "lol", "lol", "lol", "lol"]']
    + [f"l{i}: &{chr(98 + i)} [" + ", ".join([f"*{chr(97 + i)}"] * 9) + "]" for i in range(8)]
    + ["rate_hz: *i", "sites: {wrist: {acc: xyz}}"])


@pytest.mark.parametrize("text, says", [
    (BILLION_LAUGHS, "aliases and anchors"),  # 1 KB that expands to 9^9 strings: 12.6 s and 1.1 GB, then a 300 MB line
    ("name: w\nrate_hz: .inf\nsites: {wrist: {acc: xyz}}", "'rate_hz'"),
    ("name: w\nrate_hz: 1" + "0" * 400 + "\nsites: {wrist: {acc: xyz}}", "more than 30 digits"),
    ("name: w\nrate_hz: 1" + "0" * 5000 + "\nsites: {wrist: {acc: xyz}}", "more than 30 digits"),  # int() refuses 4300+
    ("name: w\nrate_hz: 1e400\nsites: {wrist: {acc: xyz}}", "'rate_hz'"),  # YAML reads 1e400 as text
    ("name: w\nrate_hz: 1.0e-300\nsites: {wrist: {acc: xyz}}", "'rate_hz': must be 0.1 to 10000 Hz"),
    ("name: w\nrate_hz: 50\nsites: {wrist: {acc: {axes: xyz, scale: 1" + "0" * 400 + ".0}}}", "is not a finite number"),
    ("name: w\nrate_hz: 50\nrate_hz: 62.5\nsites: {wrist: {acc: xyz}}", "the key 'rate_hz' is given twice"),
    ("name: w\nrate_hz: 50\nsites: {wrist: {acc: xyz}, wrist: {gyr: xyz}}", "the key 'wrist' is given twice"),
    ("name: w\nrate_hz: 50\nsites: " + "[" * 1000 + "]" * 1000, "nested more than"),  # safe_load: RecursionError
    ("name: w\nrate_hz: 50\nsites: {wrist: {acc: " + "q" * 100_000 + "}}", "axes must be drawn from"),
    ("name: w\nrate_hz: '" + "9" * 100_000 + "'\nsites: {wrist: {acc: xyz}}", "'rate_hz'"),
])
def test_layout_yaml_is_refused_in_one_short_line(tmp_path, text, says):
    path = tmp_path / "layout.yaml"
    path.write_text(text)
    t0 = time.perf_counter()
    with pytest.raises(UserError) as caught:
        load_layout(path)
    assert time.perf_counter() - t0 < 3.0  # idle, at most 0.5 s (PyYAML's scan of deep flow nesting); laughs took 12.6 s
    assert says in one_line(caught.value, path)  # at most about 200 characters of the input


def test_a_layout_that_is_not_utf8_is_one_line(tmp_path):
    path = tmp_path / "layout.yaml"
    path.write_bytes(b"name: \xff\xfe\nrate_hz: 50\n")
    with pytest.raises(UserError) as caught:
        load_layout(path)
    assert "not UTF-8" in one_line(caught.value, path)


def test_well_formed_yaml_still_loads_the_same(tmp_path):
    """What the strict loader keeps: merge keys written inline, every built-in layout, and the parse result."""
    path = tmp_path / "layout.yaml"
    path.write_text("name: w\nrate_hz: 50\nsites:\n  wrist:\n    <<: {acc: xyz}\n    gyr: {axes: xz, scale: 0.5}\n")
    layout = load_layout(path)
    assert [c.name for c in layout.channels] == ["wrist.acc.x", "wrist.acc.y", "wrist.acc.z", "wrist.gyr.x", "wrist.gyr.z"]
    assert load_layout("technaid-5") == Layout.from_dict(load_layout("technaid-5").to_dict())


@pytest.mark.parametrize("name, text, says", [
    ("protocol.yaml", "name: p\nsections:\n  - gestures: {labels: [SG1], repetitions: 1" + "0" * 24 + "}", "repetitions"),
    ("protocol.yaml", "name: p\nsections:\n  - walk: {seconds: .inf}", "seconds"),
    ("protocol.yaml", "name: p\nsections:\n  - walk: {seconds: 8}\n  - walk: {seconds: 8, seconds: 9}", "given twice"),
    ("params.yaml", "segmentation: {k_s: .nan}", "'segmentation.k_s'"),
    ("params.yaml", "segmentation: {w: 1" + "0" * 25 + "}", "'segmentation.w'"),
    ("params.yaml", "train: {sg: {hidden: 1" + "0" * 20 + "}}", "'train.sg.hidden'"),
])
def test_other_documents_range_check_their_numbers(tmp_path, name, text, says):
    path = tmp_path / name
    path.write_text(text)
    with pytest.raises(UserError) as caught:
        Params.load(tmp_path) if name == "params.yaml" else load_protocol(path)
    assert says in one_line(caught.value, path)


@pytest.mark.parametrize("text, says", [
    ("[" * 100_000 + "]" * 100_000, "nested more than"),  # json.loads: RecursionError
    ('{"subject": ' + "1" * 5000 + "}", "not valid JSON"),  # json.loads: a bare ValueError
    (b"\xff\xfe{}", "not UTF-8"),
    ('{"subject": "A", "w": 20, "subject": "B"}', "the key 'subject' is given twice"),
])
def test_json_files_are_refused_in_one_line(tmp_path, text, says):
    path = tmp_path / "A.json"
    path.write_bytes(text if isinstance(text, bytes) else text.encode())
    with pytest.raises(UserError) as caught:
        load_calibration(path)
    assert says in one_line(caught.value, path)


# -- tables -----------------------------------------------------------------------------------
TABLE_LAYOUT = Layout.from_dict({"name": "acc", "rate_hz": 50, "sites": {"wrist": {"acc": "xyz"}}})


def parquet(path: Path, time, **override) -> Path:
    n = len(time)
    columns = {"time": time, **{f"wrist.acc.{a}": np.linspace(0.0, 1.0, n) + i for i, a in enumerate("xyz")}, **override}
    pd.DataFrame(columns).to_parquet(path, index=False)
    return path


SECONDS = np.arange(50) * 0.02 + 1_700_000_000.0


@pytest.mark.parametrize("name, time, override, says", [
    ("boolean channel", SECONDS, {"wrist.acc.y": np.arange(50) % 2 == 0}, "column 'wrist.acc.y' holds true/false values"),
    ("datetime time", pd.to_datetime(SECONDS, unit="s"), {}, "column 'time' holds dates"),
    ("time beyond int64 ns", np.arange(50) * 0.02 + 9.3e9, {}, "column 'time' has times outside"),
    ("uint64 time of 2^64 - 1", np.array([0, 2**64 - 1], np.uint64), {}, "column 'time' has times outside"),
])
def test_table_columns_that_are_not_numbers_are_refused(tmp_path, name, time, override, says):
    path = parquet(tmp_path / "t.parquet", time, **override)
    with pytest.raises(UserError) as caught:
        import_recording(path, TABLE_LAYOUT, "S1", tmp_path / "out.mcap")
    assert says in one_line(caught.value, path)
    assert not (tmp_path / "out.mcap").exists()


def test_a_timedelta_time_column_is_read_as_seconds_and_said(tmp_path):
    """80 ms is 0.08 s (it was read as 80 s); the import report says the column was converted."""
    path = parquet(tmp_path / "t.parquet", pd.to_timedelta(np.arange(50) * 20, unit="ms").astype("timedelta64[ms]"))
    said: list[str] = []
    import_recording(path, TABLE_LAYOUT, "S1", tmp_path / "out.mcap", on_findings=lambda found: said.extend(map(str, found)))
    stamps = read_recording(tmp_path / "out.mcap").imu["wrist"].stamp_ns
    assert np.array_equal(np.diff(stamps), np.full(49, 20_000_000)) and stamps[4] == 80_000_000
    assert said == ["converted time: durations (timedelta64[ms]) read as seconds"], said


@pytest.mark.parametrize("meta, x_width", [
    ({"schema_version": 1}, 2),  # valid JSON, no kind or feature names
    ({"schema_version": 1, "kind": "sg", "feature_names": "f0,f1"}, 2),  # names a string
    ({"schema_version": 1, "kind": "xx", "feature_names": ["f0", "f1"]}, 2),  # an unknown kind
    ({"schema_version": 1, "kind": "sg", "feature_names": ["f0", "f1"]}, 2),  # no mode or eta (info reads them)
    ({"schema_version": 1, "kind": "sg", "feature_names": ["f0", "f1"], "mode": "motion", "eta": 10**400}, 2),
    ({"schema_version": 1, "kind": "sg", "feature_names": ["f0", "f1", "f2"], "mode": "motion", "eta": 0}, 2),  # 3 of 2
], ids=["no-fields", "names-a-string", "unknown-kind", "no-mode", "huge-eta", "width"])
def test_a_dataset_with_crafted_metadata_is_one_line(tmp_path, meta, x_width):
    import pyarrow as pa
    import pyarrow.parquet as pq

    from pipeline.datasets import METADATA_KEY

    x = pa.FixedSizeListArray.from_arrays(pa.array(np.zeros(2 * x_width)), x_width)
    table = pa.table({"x": x, "label": ["SG1", "SG2"], "subject": ["A", "A"]})
    path = tmp_path / "artifacts/datasets/sg.parquet"
    path.parent.mkdir(parents=True)
    pq.write_table(table.replace_schema_metadata({METADATA_KEY: json.dumps(meta).encode()}), path)
    code, out, err = invoke_hri("dataset", "info", cwd=tmp_path)
    assert code == 1 and err.startswith(f"hri: error: {path.relative_to(tmp_path)}") and err.count("\n") == 1, err
    assert "rebuild it" in err
