"""One pass over an MCAP file's records, tolerant or strict, shared by reader and recover.

hri parses the container itself rather than through ``mcap``'s reader because it needs
two things that reader does not give: every message's bytes located in one buffer (so
fixed-size messages decode as numpy views, see ``reader``), and the exact byte offset of
whatever is broken in a damaged file. Chunk CRCs are checked. Messages are located
through each chunk's MessageIndex records when the file has them (vectorised) and by
walking the chunk's records otherwise. In tolerant mode a damaged stretch is skipped by
searching for the next chunk that decodes with a correct CRC.
"""

from __future__ import annotations

import contextlib
import mmap
import struct
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import zstandard

from pipeline.errors import UserError
from pipeline.recording.records import (MAGIC, OP_ATTACHMENT_INDEX, OP_CHANNEL, OP_CHUNK, OP_CHUNK_INDEX, OP_DATA_END,
                                        OP_FOOTER, OP_MESSAGE, OP_MESSAGE_INDEX, OP_METADATA, OP_METADATA_INDEX, OP_SCHEMA,
                                        OP_STATISTICS, OP_SUMMARY_OFFSET, REC, decompress, map_, string)

#: Footer, ChunkIndex, AttachmentIndex, Statistics, MetadataIndex, SummaryOffset: records that
#: MCAP puts only after DataEnd, so one before it is damage, not a record to skip.
SUMMARY_ONLY = frozenset((OP_FOOTER, OP_CHUNK_INDEX, OP_ATTACHMENT_INDEX, OP_STATISTICS, OP_METADATA_INDEX, OP_SUMMARY_OFFSET))
MESSAGE_HEADER = 31  # opcode 1, length 8, channel 2, sequence 4, log_time 8, publish_time 8
_HEADER = np.dtype({"names": ["length", "channel", "sequence", "log_time", "publish_time"],
                    "formats": ["<u8", "<u2", "<u4", "<u8", "<u8"], "offsets": [1, 9, 11, 15, 23], "itemsize": MESSAGE_HEADER})


class Damaged(Exception):
    def __init__(self, offset: int, why: str):
        super().__init__(why)
        self.offset, self.why = offset, why


def strided(buf: bytes, dtype: str) -> np.ndarray:
    """A view in which element k is the ``dtype`` value starting at byte k of ``buf``.

    Indexing it with record offsets reads a field of many unaligned records at once.
    """
    itemsize = np.dtype(dtype).itemsize
    return np.ndarray(shape=(max(len(buf) - itemsize + 1, 0),), dtype=dtype, buffer=buf, strides=(1,))


@dataclass
class _Chunk:
    offset: int
    raw: bytes
    index: dict[int, bytes] = field(default_factory=dict)  # channel -> MessageIndex (time, offset) pairs


@dataclass
class Scan:
    """Everything read from a file. Message ``i`` is record ``offsets[i]`` in ``data``."""

    path: Path
    size: int
    schemas: dict[int, tuple[str, str, bytes]] = field(default_factory=dict)
    channels: dict[int, tuple[int, str, str, dict[str, str]]] = field(default_factory=dict)
    metadata: list[tuple[str, dict[str, str]]] = field(default_factory=list)
    problems: list[tuple[int, str]] = field(default_factory=list)
    complete: bool = False  # saw DataEnd and the closing magic: the writer closed the file
    data: bytes = b""
    offsets: np.ndarray = field(default_factory=lambda: np.empty(0, np.int64))
    lengths: np.ndarray = field(default_factory=lambda: np.empty(0, np.int64))  # payload bytes
    chunk_of: np.ndarray = field(default_factory=lambda: np.empty(0, np.int64))
    chunk_offsets: list[int] = field(default_factory=list)
    _chunks: list[_Chunk] = field(default_factory=list, repr=False)
    _headers: np.ndarray | None = field(default=None, repr=False)  # every message's header, gathered once

    def _field(self, name: str, dtype: str, at: int) -> np.ndarray:
        if self._headers is not None:
            return np.ascontiguousarray(self._headers[name])
        return strided(self.data, dtype)[self.offsets + at]

    def where(self) -> str:
        offset, why = self.problems[0]
        return f"{self.path}: damaged at byte {offset} ({why})"

    # Per-message fields, read straight from the record headers.
    @property
    def channel(self) -> np.ndarray:
        return self._field("channel", "<u2", 9)

    @property
    def sequence(self) -> np.ndarray:
        return self._field("sequence", "<u4", 11)

    @property
    def log_time(self) -> np.ndarray:
        return self._field("log_time", "<u8", 15).astype(np.int64)

    @property
    def publish_time(self) -> np.ndarray:
        return self._field("publish_time", "<u8", 23).astype(np.int64)

    def payload(self, i: int) -> bytes:
        start = int(self.offsets[i]) + MESSAGE_HEADER
        return self.data[start:start + int(self.lengths[i])]


def _schema_or_channel(scan: Scan, op: int, body: bytes | memoryview) -> None:
    if op == OP_SCHEMA:
        (sid,) = struct.unpack_from("<H", body, 0)
        name, pos = string(body, 2)
        enc, pos = string(body, pos)
        (n,) = struct.unpack_from("<I", body, pos)
        scan.schemas[sid] = (name, enc, bytes(body[pos + 4:pos + 4 + n]))
    else:
        cid, sid = struct.unpack_from("<HH", body, 0)
        topic, pos = string(body, 4)
        enc, pos = string(body, pos)
        meta, _ = map_(body, pos)
        scan.channels[cid] = (sid, topic, enc, meta)


def _walk_records(scan: Scan, raw: bytes, start: int, stop: int, messages: list[int]) -> None:
    """Walk records in ``raw[start:stop]``: message offsets into ``messages``, the rest parsed."""
    pos, unpack = start, REC.unpack_from
    while pos < stop:
        op, length = unpack(raw, pos)
        nxt = pos + 9 + length
        if nxt > stop:
            raise ValueError("record runs past the end of its chunk")
        if op == OP_MESSAGE:
            messages.append(pos)
        elif op in (OP_SCHEMA, OP_CHANNEL):
            _schema_or_channel(scan, op, memoryview(raw)[pos + 9:nxt])
        pos = nxt


def _chunk_messages(scan: Scan, chunk: _Chunk) -> np.ndarray:
    """Offsets of the chunk's message records, in file order."""
    raw = chunk.raw
    if chunk.index:
        offsets = np.sort(np.frombuffer(b"".join(chunk.index.values()), "<u8")[1::2].astype(np.int64))
        ok = (offsets >= 0) & (offsets + MESSAGE_HEADER <= len(raw))
        if ok.all() and (np.diff(offsets) > 0).all() and (np.frombuffer(raw, np.uint8)[offsets] == OP_MESSAGE).all():
            ends = offsets + 9 + strided(raw, "<u8")[offsets + 1].astype(np.int64)
            starts = np.concatenate([[0], ends])
            stops = np.concatenate([offsets, [len(raw)]])
            extra: list[int] = []
            for a, b in zip(starts[starts < stops], stops[starts < stops]):  # schemas, channels
                _walk_records(scan, raw, int(a), int(b), extra)
            if not extra and (ends <= len(raw)).all():
                return offsets
    found: list[int] = []
    _walk_records(scan, raw, 0, len(raw), found)
    return np.asarray(found, dtype=np.int64)


def _record(result: Scan, op: int, pos: int, body: memoryview) -> None:
    try:
        if op == OP_CHUNK:
            result._chunks.append(_Chunk(pos, decompress(body)))
        elif op == OP_MESSAGE_INDEX and result._chunks:
            (channel,) = struct.unpack_from("<H", body, 0)
            (n,) = struct.unpack_from("<I", body, 2)
            pairs = bytes(body[6:6 + n])
            if len(pairs) % 16:
                np.frombuffer(pairs, "<u8").reshape(-1, 2)  # raises what a malformed index raises
            result._chunks[-1].index[channel] = pairs
        elif op in (OP_SCHEMA, OP_CHANNEL):
            _schema_or_channel(result, op, body)
        elif op == OP_METADATA:
            name, p = string(body, 0)
            result.metadata.append((name, map_(body, p)[0]))
        elif op == OP_DATA_END:
            result.complete = True
    except (ValueError, OverflowError, struct.error, UnicodeDecodeError, zstandard.ZstdError, RuntimeError) as exc:
        # RuntimeError: what lz4 raises for a damaged frame
        raise Damaged(pos, f"{'chunk' if op == OP_CHUNK else 'record'}: {exc}") from None


def _resync(buf: memoryview, raw: mmap.mmap, start: int) -> int | None:
    """The offset of the next chunk record at or after ``start`` that decodes with a good CRC."""
    pos, size = start, len(buf)
    while True:
        pos = raw.find(bytes([OP_CHUNK]), pos)
        if pos < 0 or pos + 9 > size:
            return None
        (length,) = struct.unpack_from("<Q", buf, pos + 1)
        if 40 <= length <= size - pos - 9:
            try:
                decompress(buf[pos + 9:pos + 9 + length])
                return pos
            except Exception:
                pass
        pos += 1


def _walk(buf: memoryview, raw: mmap.mmap, result: Scan, strict: bool) -> None:
    pos, size = 8, len(buf)
    prev = 7  # start of the last record read whole: a damaged length there lands mid-record here
    while pos < size:
        try:
            if pos + 8 == size and bytes(buf[pos:]) == MAGIC:
                return  # the closing magic
            if pos + 9 > size:
                raise Damaged(pos, "truncated record header")
            op, length = REC.unpack_from(buf, pos)
            nxt = pos + 9 + length
            if op == 0 or op > 0x11 or nxt > size:
                raise Damaged(pos, "truncated record" if nxt > size and 0 < op <= 0x11 else f"unknown record opcode {op:#x}")
            if op in SUMMARY_ONLY and not result.complete:  # a chunk's opcode with one bit flipped, say
                raise Damaged(pos, f"a summary record (opcode {op:#x}) in the data section")
            _record(result, op, pos, buf[pos + 9:nxt])
            prev, pos = pos, nxt
        except Damaged as exc:
            result.problems.append((exc.offset, exc.why))
            if strict:
                raise
            # Search from just after the previous record, not from here: if its length was
            # what is damaged, an intact chunk may start between it and here.
            resumed = _resync(buf, raw, prev + 1)
            if resumed is None:
                break
            pos = resumed
    result.complete = False  # the closing magic was never reached: the file was cut or its tail is damaged


def _fast_chunks(chunks: list[_Chunk], data: bytes, bases: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The common case, for all chunks at once: chunks that their MessageIndex records tile.

    A chunk qualifies when its indexed offsets, sorted, are all Message records that start
    at byte 0 of the chunk, follow each other with no gap and end at the chunk's end; for
    it ``_chunk_messages`` would return exactly these offsets (and parse nothing else).
    Returns the per-chunk flag, the qualifying chunks' message offsets into ``data``
    (sorted, chunk after chunk) and each chunk's message count. Every other chunk goes
    through ``_chunk_messages``.
    """
    n = len(chunks)
    sizes = np.diff(bases)
    counts = np.array([sum(map(len, c.index.values())) // 16 for c in chunks], np.int64)
    cid = np.repeat(np.arange(n), counts)
    local = np.frombuffer(b"".join(v for c in chunks for v in c.index.values()), "<u8")[1::2].astype(np.int64)
    outside = (local < 0) | (local + MESSAGE_HEADER > sizes[cid])
    fast = (counts > 0) & (np.bincount(cid[outside], minlength=n) == 0)
    keep = fast[cid]
    keys = np.sort(local[keep] + bases[cid[keep]])  # the chunks' ranges are disjoint: still chunk after chunk
    kcid = cid[keep]  # the same chunk ids in the same order
    if len(keys):
        start, end = bases[kcid], bases[kcid] + sizes[kcid]
        ends = keys + 9 + strided(data, "<u8")[keys + 1].astype(np.int64)
        change = kcid[1:] != kcid[:-1]
        first, last = np.r_[True, change], np.r_[change, True]
        follows = np.r_[(keys[1:] > keys[:-1]) & (ends[:-1] >= keys[1:]), True]
        ok = ((np.frombuffer(data, np.uint8)[keys] == OP_MESSAGE) & (ends <= end) & (last | follows)
              & (~first | (keys == start)) & (~last | (ends == end)))
        fast &= np.bincount(kcid[~ok], minlength=n) == 0
        keys = keys[fast[kcid]]
    return fast, keys, counts


def _assemble(result: Scan) -> None:
    """Join the chunks into one buffer and locate every message in it."""
    chunks, result._chunks = result._chunks, []
    if not chunks:
        return
    bases = np.cumsum([0] + [len(c.raw) for c in chunks], dtype=np.int64)
    joined = b"".join(c.raw for c in chunks)
    fast, fast_offsets, counts = _fast_chunks(chunks, joined, bases)
    found: dict[int, np.ndarray] = {}  # the other chunks' message offsets, within each chunk
    for i in np.flatnonzero(~fast).tolist():
        try:
            found[i] = _chunk_messages(result, chunks[i])
        except (ValueError, struct.error, UnicodeDecodeError) as exc:
            result.problems.append((chunks[i].offset, f"chunk: {exc}"))
    kept = [i for i in range(len(chunks)) if fast[i] or i in found]
    if not kept:
        return
    result.chunk_offsets = [chunks[i].offset for i in kept]
    if fast.all():
        result.data, result.offsets = joined, fast_offsets
    else:
        result.data = joined if len(kept) == len(chunks) else b"".join(chunks[i].raw for i in kept)
        runs = np.cumsum(np.r_[0, np.where(fast, counts, 0)])
        parts, base = [], 0
        for i in kept:
            parts.append((found[i] if i in found else fast_offsets[runs[i]:runs[i + 1]] - bases[i]) + base)
            base += len(chunks[i].raw)
        result.offsets = np.concatenate(parts)
    result.chunk_of = np.repeat(np.array(result.chunk_offsets, np.int64), [len(found[i]) if i in found else counts[i] for i in kept])
    if (result.offsets + MESSAGE_HEADER <= len(result.data)).all():  # one pass over the message headers
        result._headers = strided(result.data, f"V{MESSAGE_HEADER}")[result.offsets].view(_HEADER)
        lengths = result._headers["length"]
    else:
        lengths = strided(result.data, "<u8")[result.offsets + 1]
    result.lengths = lengths.astype(np.int64) - (MESSAGE_HEADER - 9)


def scan(path: str | Path, strict: bool = True) -> Scan:
    """Read every record of ``path``.

    ``strict``: the first problem raises ``UserError`` naming the file and byte offset,
    and so does a file without its closing records. Otherwise problems are collected in
    ``Scan.problems`` and every intact chunk is kept.
    """
    path = Path(path)
    if not path.is_file():
        raise UserError(f"recording not found: {path}")
    size = path.stat().st_size
    if size == 0:
        raise UserError(f"{path} is empty (0 bytes), not an MCAP recording")
    result = Scan(path, size)
    recover = f"`hri recordings recover {path} --out FIXED.mcap` salvages the intact chunks"
    with open(path, "rb") as f:
        mapped = mmap.mmap(f.fileno(), 0, access=mmap.ACCESS_READ)
        buf = memoryview(mapped)
        damaged = False
        try:
            if bytes(buf[:8]) != MAGIC:
                raise UserError(f"{path} is not an MCAP file (no MCAP magic at byte 0)")
            try:
                _walk(buf, mapped, result, strict)
            except Damaged:
                # Raise after the except block: its traceback holds slices of ``buf``,
                # which must be gone before the map can be released.
                damaged = True
        except BaseException:
            buf.release()
            # Ctrl-C inside _walk: its traceback holds slices of the map, which then cannot be
            # closed yet; the collector closes it, and the interrupt goes on, not a BufferError
            with contextlib.suppress(BufferError):
                mapped.close()
            raise
        buf.release()
        mapped.close()
    if damaged:
        raise UserError(f"{result.where()}; {recover}")
    _assemble(result)
    if strict and result.problems:
        raise UserError(f"{result.where()}; {recover}")
    if strict and not result.complete:
        raise UserError(f"{path}: ends at byte {size} without its closing records (was the recorder killed?); {recover}")
    return result
