"""Salvage what is intact in a truncated or damaged recording into a new file."""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from mcap.writer import CompressionType, Writer

from pipeline import __version__
from pipeline.errors import UserError
from pipeline.fileio import write_new
from pipeline.recording.reader import restore_channels
from pipeline.recording.scan import scan
from pipeline.recording import EXTENT_METADATA, SESSION_METADATA
from pipeline.recording.writer import INDEXES


@dataclass(frozen=True)
class Recovered:
    chunks: int
    messages: int
    problems: tuple[tuple[int, str], ...]
    was_complete: bool


def recover(broken: str | Path, out: str | Path) -> Recovered:
    """Copy every intact chunk of ``broken`` into ``out`` (a new file); ``broken`` is only read.

    Chunks keep their boundaries, so the new file has the same loss bound as the old.
    """
    broken, out = Path(broken), Path(out)
    if out.resolve() == broken.resolve():
        raise UserError(f"--out must be a new file, not {broken} itself (the original is never modified)")
    result = scan(broken, strict=False)
    restore_channels(result)
    if not any(name == SESSION_METADATA for name, _ in result.metadata):
        raise UserError(f"{broken}: no '{SESSION_METADATA}' metadata survived; nothing hri can read is left")
    def write(tmp: Path) -> None:
        with open(tmp, "wb") as f:
            w = Writer(f, chunk_size=1 << 30, compression=CompressionType.ZSTD, index_types=INDEXES)
            w.start(profile="ros2", library=f"hri {__version__} (recovered)")
            schema_ids = {sid: w.register_schema(name, enc, data) for sid, (name, enc, data) in sorted(result.schemas.items())}
            channel_ids = {cid: w.register_channel(topic, enc, schema_ids.get(sid, 0), meta)
                           for cid, (sid, topic, enc, meta) in sorted(result.channels.items())}
            for name, meta in result.metadata:
                if name != EXTENT_METADATA:  # the original's may span chunks that are not kept
                    w.add_metadata(name, meta)
            w.flush()
            channel, seq, log, pub = result.channel, result.sequence, result.log_time, result.publish_time
            ends = set((np.flatnonzero(np.diff(result.chunk_of)) + 1).tolist())
            for i in range(len(result.offsets)):
                if i in ends:
                    w.flush()
                cid = int(channel[i])
                if cid not in channel_ids:
                    continue  # its Channel record was in a lost chunk and not in the summary
                w.add_message(channel_ids[cid], log_time=int(log[i]), publish_time=int(pub[i]),
                              data=result.payload(i), sequence=int(seq[i]))
            w.finish()
            f.flush()
            os.fsync(f.fileno())

    write_new(out, write)
    return Recovered(len(result.chunk_offsets), len(result.offsets), tuple(result.problems), result.complete)
