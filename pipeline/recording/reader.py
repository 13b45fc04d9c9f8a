"""Read an hri recording into per-site numpy arrays, fast.

Imu, MagneticField and PointStamped messages of one channel all have the same size, so
a channel's messages are joined into one buffer and viewed through a numpy record type:
no per-message decoding. Messages of another shape (other writers) go through a slower
per-message path with the same result.
"""

from __future__ import annotations

import struct
import warnings
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from pipeline import jsonfiles
from pipeline.errors import UserError, clip
from pipeline.frames import Annotation, ImuBatch, UwbBatch
from pipeline.layout import Layout
from pipeline.recording import schemas as S
from pipeline.recording.scan import MESSAGE_HEADER, Scan, scan, strided
from pipeline.recording import SESSION_METADATA


@dataclass(frozen=True)
class Recording:
    """A whole session. ``imu[site]`` holds full-width arrays; ``values`` gives layout channels."""

    path: Path
    session: dict[str, str]
    layout: Layout
    imu: dict[str, ImuBatch]
    uwb: UwbBatch
    annotations: tuple[Annotation, ...]

    @property
    def subject(self) -> str:
        return self.session.get("subject", "")

    def values(self, site: str) -> tuple[list[str], np.ndarray]:
        """The site's layout channels (names, (frames x channels) SI values)."""
        spec = self.layout.site(site)
        b = self.imu[site]
        full_width = {q: getattr(b, q, None) for q in spec.quantities if q != "euler"}
        if spec.has("euler"):  # stored as quaternions; converted once per site
            from pipeline.rotations import quat_to_euler  # scipy: only a reader of euler pays for it

            full_width["euler"] = None if b.quat is None else quat_to_euler(b.quat)
        names, columns = [], []
        for c in spec.channels:
            full = full_width[c.quantity]
            if full is None:
                raise UserError(f"{self.path}: layout channel {c.name} has no data in the recording")
            names.append(c.name)
            columns.append(full[:, c.index])
        return names, np.column_stack(columns) if columns else np.empty((len(b), 0))

    @property
    def start_ns(self) -> int:
        stamps = [b.stamp_ns.min() for b in self.imu.values() if len(b)]
        return int(min(stamps)) if stamps else 0

    @property
    def stop_ns(self) -> int:
        stamps = [b.stamp_ns.max() for b in self.imu.values() if len(b)]
        return int(max(stamps)) if stamps else 0


def _stamps(fields: dict[str, np.ndarray]) -> np.ndarray:
    return fields["sec"].astype(np.int64) * 1_000_000_000 + fields["nanosec"].astype(np.int64)


def _message(result: Scan, i: int, topic: str) -> str:
    """How an error names message ``i``: its place in the file, its topic and log time."""
    return f"message {i} on {clip(topic, 100)} (log time {int(result.log_time[i])} ns)"


def _gather(result: Scan, topic: str, mine: np.ndarray, make_dtype) -> dict[str, np.ndarray]:
    """Read every field of ``make_dtype(frame_id)`` from the messages selected by the mask ``mine``.

    The records are gathered in one fancy index into a strided view of the buffer, so
    the cost is a few numpy operations per channel, not per message. Messages of one
    channel may differ in size only by their frame id; each size is its own group.
    """
    data = result.data
    starts = result.offsets[mine] + MESSAGE_HEADER
    lengths = result.lengths[mine]
    short = lengths < 16  # CDR header, stamp, frame id length: what every message of these types has
    if short.any():
        k = int(np.argmax(short))
        raise UserError(f"{result.path}: {_message(result, int(np.flatnonzero(mine)[k]), topic)} is {int(lengths[k])} bytes, "
                        "too short for its type")
    if (strided(data, "<u4")[starts] != int.from_bytes(S.CDR_LE, "little")).any():
        raise UserError(f"{result.path}: messages on {topic} are not little-endian CDR")
    out: dict[str, np.ndarray] = {}
    for size in np.unique(lengths).tolist():
        mask = lengths == size
        group = starts[mask]
        first = int(group[0])
        (n,) = struct.unpack_from("<I", data, first + 12)
        dtype = make_dtype(data[first + 16:first + 15 + n].decode(errors="replace"))
        if dtype.itemsize != size:
            raise UserError(f"{result.path}: messages on {topic} do not have the layout of their type")
        # One gather of whole records (a memcpy each), then numpy reads the fields.
        records = strided(data, f"V{size}")[group].view(dtype)
        for name in dtype.names:
            values = records[name]
            if name.endswith("cov"):  # only element 0 matters: -1 marks an absent quantity
                values = values[:, :1]
            if mask.all():
                out[name] = np.ascontiguousarray(values)
            else:
                out.setdefault(name, np.zeros((len(starts),) + values.shape[1:], values.dtype))[mask] = values
    return out


def _present(cov: np.ndarray) -> bool:
    return bool(len(cov)) and not bool((cov[:, 0] == -1).all())


def restore_channels(result: Scan) -> None:
    """Declare channels whose Channel record was lost, from the session's channel table.

    The ``mcap`` writer puts Schema and Channel records in the first chunk only; in a
    killed file (no summary) whose first chunk is damaged they would be gone.
    """
    session = next((m for name, m in result.metadata if name == SESSION_METADATA), None)
    if not session or "channels" not in session:
        return
    try:
        table = {int(cid): (topic, schema) for cid, (topic, schema) in jsonfiles.parse(session["channels"], "").items()}
    except (UserError, ValueError, TypeError, AttributeError):
        return  # a damaged table restores nothing; the channels the file declares still read
    if not all(isinstance(v, str) for pair in table.values() for v in pair):
        return
    schema_ids = {name: sid for sid, (name, _e, _d) in result.schemas.items()}
    for cid, (topic, schema) in table.items():
        if cid in result.channels or schema not in S.DEFINITIONS:
            continue
        if schema not in schema_ids:
            schema_ids[schema] = max(result.schemas, default=0) + 1
            result.schemas[schema_ids[schema]] = (schema, "ros2msg", S.DEFINITIONS[schema])
        result.channels[cid] = (schema_ids[schema], topic, "cdr", {})


def decode(result: Scan) -> Recording:
    """Turn a scan into a Recording; the layout comes from the session metadata."""
    path = result.path
    restore_channels(result)
    session = next((m for name, m in result.metadata if name == SESSION_METADATA), None)
    if session is None:
        raise UserError(f"{path}: not an hri recording (no '{SESSION_METADATA}' metadata record)")
    if "layout" not in session:
        raise UserError(f"{path}: the '{SESSION_METADATA}' metadata has no layout")
    layout = Layout.from_dict(jsonfiles.parse(session["layout"], f"{path}: the '{SESSION_METADATA}' layout"), f"{path} layout")
    channel_of = result.channel
    logs_all = result.log_time
    empty = np.empty(0, np.int64)
    parts: dict[str, dict] = {s: {} for s in layout.site_names}
    uwb = UwbBatch(empty, empty, np.empty((0, 3)))
    annotations = []
    for cid in np.unique(channel_of).tolist():
        if cid not in result.channels:
            raise UserError(f"{path}: messages on channel {cid}, which the file never declares")
        sid, topic, _enc, _meta = result.channels[cid]
        schema = result.schemas.get(sid, ("?",))[0]
        mine = channel_of == cid
        logs = logs_all[mine]
        if schema == S.IMU and topic.startswith("/imu/"):
            site = topic[5:]
            if site not in parts:
                raise UserError(f"{path}: topic {topic} is not a site of layout {layout.name!r}")
            f = _gather(result, topic, mine, S.imu_dtype)
            parts[site].update(stamp=_stamps(f), log=logs,
                               quat=f["orientation"][:, [3, 0, 1, 2]] if _present(f["orientation_cov"]) else None,
                               gyr=f["gyr"] if _present(f["gyr_cov"]) else None,
                               acc=f["acc"] if _present(f["acc_cov"]) else None)
        elif schema == S.MAG and topic.startswith("/mag/"):
            f = _gather(result, topic, mine, lambda frame: S.vector_dtype(frame, 3, True))
            parts.setdefault(topic[5:], {}).update(mag_stamp=_stamps(f), mag=f["v"], mag_log=logs)
        elif schema == S.POINT and topic == "/uwb/tag":
            f = _gather(result, topic, mine, lambda frame: S.vector_dtype(frame, 3, False))
            uwb = UwbBatch(_stamps(f), logs, f["v"])
        elif schema == S.ANNOTATION:
            for i in np.flatnonzero(mine).tolist():
                try:
                    annotations.append(Annotation(*S.decode_annotation(result.payload(i))))
                except ValueError as exc:
                    raise UserError(f"{path}: {_message(result, i, topic)} is not a readable annotation ({exc})") from None
    sites = {}
    for name, p in parts.items():
        stamp = p.get("stamp", p.get("mag_stamp", empty))
        mag = p.get("mag")
        if mag is not None and "stamp" in p and not np.array_equal(p["mag_stamp"], stamp):
            aligned = np.full((len(stamp), 3), np.nan)
            pos = np.searchsorted(p["mag_stamp"], stamp).clip(0, len(mag) - 1)
            hit = p["mag_stamp"][pos] == stamp
            aligned[hit] = mag[pos[hit]]
            mag = aligned
        sites[name] = ImuBatch(name, stamp, p.get("log", p.get("mag_log", stamp)), p.get("quat"), p.get("gyr"), p.get("acc"), mag)
    annotations.sort(key=lambda a: (a.start_ns, a.stop_ns))
    return Recording(path, dict(session), layout, sites, uwb, tuple(annotations))


def read_recording(path: str | Path, strict: bool = True) -> Recording:
    """Read a recording. ``strict=False`` returns what is intact, with a warning."""
    result = scan(path, strict=strict)
    if result.problems:
        warnings.warn(f"{result.where()}; read {len(result.chunk_offsets)} intact chunks", stacklevel=2)
    elif not result.complete:
        warnings.warn(f"{result.path}: ends at byte {result.size} without its closing records; "
                      f"read {len(result.chunk_offsets)} intact chunks", stacklevel=2)
    return decode(result)
