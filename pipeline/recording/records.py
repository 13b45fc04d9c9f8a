"""MCAP records parsed by hand, without numpy: what the scanner and the listing share.

``decompress`` bounds what a chunk may expand to before anything is decompressed, so
neither the full read (``scan``) nor ``hri recordings ls`` can be made to inflate gigabytes.
"""

from __future__ import annotations

import struct
import threading
import zlib

import zstandard

MAGIC = b"\x89MCAP0\r\n"
OP_FOOTER, OP_SCHEMA, OP_CHANNEL, OP_MESSAGE, OP_CHUNK, OP_MESSAGE_INDEX = 2, 3, 4, 5, 6, 7
OP_METADATA, OP_DATA_END = 0x0C, 0x0F
#: The summary section's records (after DataEnd).
OP_CHUNK_INDEX, OP_ATTACHMENT_INDEX, OP_STATISTICS, OP_METADATA_INDEX, OP_SUMMARY_OFFSET = 0x08, 0x0A, 0x0B, 0x0D, 0x0E
REC = struct.Struct("<BQ")
#: What a chunk may declare as its uncompressed size, checked before anything is decompressed,
#: so a small file cannot make the reader allocate or inflate gigabytes (a 132 KB zstd chunk
#: can hold 4 GiB of zeros). Absolute: hri's chunks hold a second of data (about 110 KB for
#: five sites) and other writers' defaults are 1-4 MiB, so 64 MiB is far above any real chunk.
#: Ratio: hri's data compresses about 4:1, and a sensor stuck at zero about 50:1 (zstd's own
#: limit is about 32000:1), so 1000:1 passes every real chunk while bounding what a file can
#: expand to at 1000 times its size.
MAX_CHUNK_BYTES = 64 << 20
MAX_CHUNK_RATIO = 1000


def string(buf: bytes | memoryview, pos: int) -> tuple[str, int]:
    """The length-prefixed UTF-8 string at ``pos`` and the position after it."""
    (n,) = struct.unpack_from("<I", buf, pos)
    end = pos + 4 + n
    if end > len(buf):
        raise ValueError("string runs past its record")
    return bytes(buf[pos + 4:end]).decode(), end


def map_(buf: bytes | memoryview, pos: int) -> tuple[dict[str, str], int]:
    """The length-prefixed string-to-string map at ``pos`` and the position after it."""
    (n,) = struct.unpack_from("<I", buf, pos)
    end, pos, out = pos + 4 + n, pos + 4, {}
    while pos < end:
        k, pos = string(buf, pos)
        v, pos = string(buf, pos)
        out[k] = v
    return out, end


_local = threading.local()


def _zstd() -> zstandard.ZstdDecompressor:
    """One decompressor per thread: making one costs more than decompressing a chunk."""
    dctx = getattr(_local, "zstd", None)
    if dctx is None:
        dctx = _local.zstd = zstandard.ZstdDecompressor()
    return dctx


def decompress(body: bytes | memoryview) -> bytes:
    """The records of a Chunk record's ``body``, checked against its sizes and CRC (ValueError)."""
    _start, _end, usize, crc = struct.unpack_from("<QQQI", body, 0)
    compression, pos = string(body, 28)
    (n,) = struct.unpack_from("<Q", body, pos)
    data = body[pos + 8:pos + 8 + n]
    if len(data) != n:
        raise ValueError("chunk data runs past its record")
    if pos + 8 + n != len(body):  # a zeroed header (CRC 0 = unchecked) would read as an empty chunk
        raise ValueError("chunk data does not fill its record")
    if usize > MAX_CHUNK_BYTES or usize > MAX_CHUNK_RATIO * max(n, 1):
        raise ValueError(f"declares {usize} bytes uncompressed from {n}, more than a chunk may hold "
                         f"({MAX_CHUNK_BYTES >> 20} MiB, {MAX_CHUNK_RATIO}:1)")
    if compression == "zstd":
        declared = zstandard.frame_content_size(data)
        if declared not in (-1, usize):  # else zstandard would allocate what the frame declares
            raise ValueError(f"zstd frame declares {declared} bytes, the chunk {usize}")
        raw = _zstd().decompress(data, max_output_size=usize)
    elif compression == "lz4":
        import lz4.frame  # only files from other tools use it

        raw = lz4.frame.LZ4FrameDecompressor().decompress(data, max_length=usize + 1)
    elif compression == "":
        raw = bytes(data)
    else:
        raise ValueError(f"unknown chunk compression {compression[:40]!r}")
    if len(raw) != usize:
        raise ValueError("chunk size does not match its header")
    if crc and zlib.crc32(raw) != crc:
        raise ValueError("chunk CRC mismatch")
    return raw
