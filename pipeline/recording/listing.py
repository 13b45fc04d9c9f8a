"""What ``hri recordings ls`` says of a recording, from its summary section: no frame is decoded.

``recordings info`` decodes every frame, seconds for an hour-long session. The summary holds
what a listing needs: each channel's message count (a site's frames) and the index of the
metadata records, the session (subject, protocol, ``resumed_from``) and the extent the writer
adds at close (the first and last device stamp, from which ``info`` measures the duration).
The summary's own start and end times are log times, the host's receipt, so they are not used.
A file closed before the extent existed reads the device stamps (MCAP publish_time) of its first
and last chunks that hold frames: the same unless a frame arrived out of order across chunks.
A file without its closing records (a killed recorder, a cut copy) is told apart by its last
bytes and listed with the session record at its start.

The summary is walked record by record and only the few records used are parsed: ``mcap``'s
``get_summary`` parses every ChunkIndex record too, 0.1 s for an hour (3600 chunks).
"""

from __future__ import annotations

import io
import struct
from dataclasses import dataclass
from pathlib import Path
from typing import BinaryIO

import zstandard
from mcap.data_stream import ReadDataStream
from mcap.exceptions import McapError
from mcap.records import Channel, ChunkIndex, MetadataIndex, Statistics

from pipeline.recording import EXTENT_METADATA, SESSION_METADATA
from pipeline.recording.records import (MAGIC, OP_CHANNEL, OP_CHUNK, OP_CHUNK_INDEX, OP_FOOTER, OP_MESSAGE, OP_METADATA,
                                        OP_METADATA_INDEX, OP_STATISTICS, REC, decompress, map_, string)

FOOTER = struct.Struct("<BQQQI")  # opcode 2, length 20, summary start, summary offset start, crc
MESSAGE = struct.Struct("<HIQQ")  # channel, sequence, log time, publish time
_KINDS = {OP_CHANNEL: Channel, OP_STATISTICS: Statistics, OP_METADATA_INDEX: MetadataIndex}
HEAD_RECORDS = 16  # the session record follows the header: a damaged start is not searched further
UNREADABLE = (OSError, ValueError, KeyError, struct.error, McapError, zstandard.ZstdError)


@dataclass(frozen=True)
class Listed:
    """One row of the listing. ``state`` is ok, unclosed (no closing records) or damaged."""

    path: Path
    state: str
    subject: str = ""
    protocol: str = ""
    duration_s: float | None = None
    frames: int | None = None
    resumed_from: str = ""
    problem: str = ""


@dataclass
class _Summary:
    topics: dict[int, str]
    counts: dict[int, int]
    metadata: dict[str, tuple[int, int]]  # name -> offset, length of the record
    chunk_indexes: list[bytes]  # bodies, in file order: parsed only when the extent is missing


def describe(path: Path) -> Listed:
    """The listing's row for ``path``; a file it cannot read is a row too, never an error."""
    try:
        with open(path, "rb") as f:
            if f.read(len(MAGIC)) != MAGIC:
                return Listed(path, "damaged", problem="not an MCAP file (it does not start with the MCAP magic)")
            footer = _footer(f)
            if footer is None:
                session = _head_session(f)
                return Listed(path, "unclosed", session.get("subject", ""), session.get("protocol", ""),
                              resumed_from=session.get("resumed_from", ""))
            return _closed(path, f, *footer)
    except UNREADABLE as exc:
        return Listed(path, "damaged", problem=str(exc) or type(exc).__name__)


def _footer(f: BinaryIO) -> tuple[int, int] | None:
    """Where the summary starts and ends, if the file ends with a footer and the closing magic."""
    size = f.seek(0, io.SEEK_END)
    at = size - FOOTER.size - len(MAGIC)
    if at < len(MAGIC):
        return None
    f.seek(at)
    tail = f.read()
    opcode, length, start, offsets, _crc = FOOTER.unpack(tail[:FOOTER.size])
    if tail[FOOTER.size:] != MAGIC or opcode != OP_FOOTER or length != FOOTER.size - 9:
        return None
    return start, offsets or at


def _record(f: BinaryIO, offset: int, length: int, opcode: int) -> bytes:
    f.seek(offset)
    data = f.read(length)
    if len(data) < 9 or REC.unpack_from(data)[0] != opcode:
        raise ValueError(f"no record of opcode {opcode} at byte {offset}")
    return data[9:]


def _head_session(f: BinaryIO) -> dict[str, str]:
    """The session record at the start of a file that was never closed; {} if it is not there."""
    f.seek(len(MAGIC))
    try:
        for _ in range(HEAD_RECORDS):
            head = f.read(REC.size)
            if len(head) < REC.size:
                break
            opcode, length = REC.unpack(head)
            if opcode == OP_METADATA:
                body = f.read(min(length, 1 << 24))
                name, pos = string(body, 0)
                if name == SESSION_METADATA:
                    return map_(body, pos)[0]
            else:
                f.seek(length, io.SEEK_CUR)
    except UNREADABLE:
        pass
    return {}


def _parse(kind, body: bytes):
    return kind.read(ReadDataStream(io.BytesIO(body)))


def _summary(f: BinaryIO, start: int, end: int) -> _Summary:
    """The channels, message counts, metadata index and first and last chunk index of the summary section."""
    f.seek(start)
    data = f.read(max(end - start, 0))
    out = _Summary({}, {}, {}, [])
    pos, unpack, chunk_indexes = 0, REC.unpack_from, []
    while pos + REC.size <= len(data):
        opcode, length = unpack(data, pos)
        if opcode == OP_CHUNK_INDEX:  # one a second of recording: only their places are kept
            chunk_indexes.append(pos)
        elif opcode in (OP_CHANNEL, OP_STATISTICS, OP_METADATA_INDEX):
            record = _parse(_KINDS[opcode], data[pos + REC.size:pos + REC.size + length])
            if opcode == OP_CHANNEL:
                out.topics[record.id] = record.topic
            elif opcode == OP_STATISTICS:
                out.counts = record.channel_message_counts
            else:
                out.metadata[record.name] = (record.offset, record.length)
        pos += REC.size + length
    out.chunk_indexes = [data[p + REC.size:p + REC.size + unpack(data, p)[1]] for p in chunk_indexes]
    return out


def _closed(path: Path, f: BinaryIO, start: int, end: int) -> Listed:
    if start == 0:
        return Listed(path, "damaged", problem="closed without a summary section")
    summary = _summary(f, start, end)
    metadata = {}
    for name in (SESSION_METADATA, EXTENT_METADATA):
        if name in summary.metadata:
            body = _record(f, *summary.metadata[name], OP_METADATA)
            metadata[name] = map_(body, string(body, 0)[1])[0]
    session = metadata.get(SESSION_METADATA)
    if session is None:
        return Listed(path, "damaged", problem=f"not an hri recording (no '{SESSION_METADATA}' metadata record)")
    stamped = _site_channels(summary)
    extent = metadata.get(EXTENT_METADATA)
    start_ns, stop_ns = (int(extent["start_ns"]), int(extent["stop_ns"])) if extent else _chunk_extent(f, summary, stamped)
    return Listed(path, "ok", session.get("subject", ""), session.get("protocol", ""), round((stop_ns - start_ns) / 1e9, 3),
                  max((summary.counts[c] for c in stamped), default=0), session.get("resumed_from", ""))


def _site_channels(summary: _Summary) -> set[int]:
    """The channel that stamps each site's frames, as the reader takes them: its Imu channel, or
    its MagneticField channel if the Imu one has no message."""
    by_topic = {topic: cid for cid, topic in summary.topics.items() if summary.counts.get(cid)}
    sites = {topic[5:] for topic in by_topic if topic.startswith(("/imu/", "/mag/"))}
    return {by_topic.get(f"/imu/{site}", by_topic.get(f"/mag/{site}")) for site in sites}


def _chunk_stamps(f: BinaryIO, index_body: bytes, stamped: set[int]) -> list[int]:
    """The device stamps of the sites' frames in one chunk."""
    index = _parse(ChunkIndex, index_body)
    raw = decompress(_record(f, index.chunk_start_offset, index.chunk_length, OP_CHUNK))
    stamps, pos = [], 0
    while pos + REC.size <= len(raw):
        opcode, length = REC.unpack_from(raw, pos)
        if opcode == OP_MESSAGE:
            channel, _seq, _log, publish = MESSAGE.unpack_from(raw, pos + REC.size)
            if channel in stamped:
                stamps.append(publish)
        pos += REC.size + length
    return stamps


def _chunk_extent(f: BinaryIO, summary: _Summary, stamped: set[int]) -> tuple[int, int]:
    """The first and last device stamp of the sites' frames in the first and last chunks that hold any."""
    def first(indexes) -> list[int]:
        return next((s for s in (_chunk_stamps(f, body, stamped) for body in indexes) if s), [0])

    return min(first(summary.chunk_indexes)), max(first(reversed(summary.chunk_indexes)))


def parts(rows: list[Listed]) -> dict[Path, int]:
    """Which part of its session each resumed recording is (2 for the first resumption...).

    ``resumed_from`` names the previous part as the recorder saw it (relative to its working
    directory then); parts are matched by subject and file name, since ``--resume`` continues
    the subject's newest recording. A part whose previous one is not listed counts as part 2.
    """
    by_name = {(r.subject, r.path.name): r for r in rows}
    out: dict[Path, int] = {}
    for row in rows:
        n, seen, here = 1, {row.path}, row
        while here is not None and here.resumed_from:
            n += 1
            here = by_name.get((here.subject, Path(here.resumed_from).name))
            if here is None or here.path in seen:
                break
            seen.add(here.path)
        if n > 1:
            out[row.path] = n
    return out
