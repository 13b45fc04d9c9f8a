"""Classifier datasets: recordings and their blocks -> SG and DG feature vectors, with provenance.

One row per sample: the feature vector ``x`` (30-d SG or 12 x eta' DG by default), label,
subject, repetition, the source recording and its sha256, and the block's start/stop.
The Parquet metadata ``hri.dataset`` holds the schema version, kind, feature spec,
feature names and eta'. The same inputs give byte-identical files.

Where each gesture's block comes from (``mode``):

- ``oracle`` (how training sets are made): the block the recording's annotations give.
  With the simulator's ground truth (kinds static/dynamic), the truth block of the
  step's gesture that overlaps the prompted step most. Without it (real data), an SG
  step's last 60 % (the pose is held by then); DG steps then need ``motion``.
- ``motion`` (how the live system sees data): the calibrated segmentation's block of
  the right kind (static for SG, dynamic for DG) that overlaps the step most.
- ``order`` (recordings without annotations that perform known gestures in a known
  order, such as public datasets): the calibrated segmentation's dynamic blocks labelled
  in order. Only recordings cut into exactly as many blocks as there are labels give
  samples (DG only).

With a segmentation, dynamic blocks shorter than the calibration's ``min_dynamic_s`` are
not gestures (0 for the paper's calibrations: every block counts).

Composed gestures with ground truth add their DG and SG as samples too (``origin`` composed).

Not a gesture (``none``, optional): every dynamic block of the calibrated segmentation that
overlaps no DG or composed step (the moves into and out of the SGs' poses, which in a stream
look like short DGs) and, in recordings with ``work`` steps (ordinary assembly work, the
``shift`` protocol), every block of the calibrated segmentation that lies inside a work stretch
and that the live recognizer may classify (static held ``NONE_STATIC_MIN_S``, dynamic lasting
``NONE_DYNAMIC_S``: wider than the gates a bundle fits to its gesture blocks, 0.57 s and
1.69-6.15 s for the simulated experts, see :mod:`pipeline.bundle.gates`) is a sample labelled
``none`` (``origin`` work), so the heads learn to tell work from commands. One 6.4-minute shift gives about 68 static and 25 dynamic
such blocks, about as many as one gesture class of a full session (61 SGs, 62 DGs a class):
the classes stay balanced without a cap or weights. The prompted gestures of such a recording
are samples too, of ``origin`` command (a command given between work).
"""

from __future__ import annotations

import json
from collections import Counter
from collections.abc import Callable, Sequence
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np

from pipeline import jsonfiles
from pipeline.errors import UserError
from pipeline.features.arm import arm_vectors, dg_vector
from pipeline.features.resample import auto_eta, flat_names, flatten, resample
from pipeline.features.spec import FeatureSpec
from pipeline.features.static import sg_vector
from pipeline.fileio import sha256_file, write_atomic
from pipeline.frames import Annotation
from pipeline.protocol import GESTURE_KINDS
from pipeline.recording.reader import Recording

SCHEMA_VERSION = 1
METADATA_KEY = b"hri.dataset"
MODES = ("oracle", "motion", "order")
NONE = "none"  # the label of "not a gesture" samples
#: The live recognizer's default gates (pipeline.runtime.recognizer.RecognizerConfig): only
#: blocks it would classify are ``none`` samples.
NONE_STATIC_MIN_S = 0.4
NONE_DYNAMIC_S = (1.0, 8.0)


@dataclass(frozen=True)
class GestureBlock:
    kind: str  # "sg" or "dg"
    label: str
    repetition: int
    start_ns: int
    stop_ns: int
    origin: str = "step"  # a prompted SG/DG step, part of a composed gesture, a command between work, or work (none)


def _overlap(a0: int, a1: int, b0: int, b1: int) -> int:
    return max(0, min(a1, b1) - max(a0, b0))


def _span(a: Annotation) -> tuple[int, int]:
    return a.start_ns, a.stop_ns


def _best(span: tuple[int, int], candidates: list[tuple[int, int]]) -> tuple[int, int] | None:
    """The candidate span overlapping ``span`` most (None if none overlaps)."""
    start, stop = span
    scored = [(_overlap(start, stop, s, e), s, e) for s, e in candidates]
    best = max(scored, default=(0, 0, 0))
    return (best[1], best[2]) if best[0] > 0 else None


def _motion_spans(rec: Recording, calibration) -> list[tuple[int, int, bool]]:
    """(start_ns, stop_ns, dynamic) of every block the calibrated segmentation finds, less the
    dynamic ones shorter than the calibration's ``min_dynamic_s`` (not gestures)."""
    from pipeline.segmentation.session import min_dynamic_frames, segment

    table, blocks = segment(rec, calibration)
    keep = ~blocks.dynamic | (blocks.stop - blocks.start >= min_dynamic_frames(calibration.params, rec.layout.rate_hz))
    last = len(table.stamp_ns) - 1
    return [(int(table.stamp_ns[min(a, last)]), int(table.stamp_ns[min(b, last)]), bool(d))
            for a, b, d in zip(blocks.start[keep], blocks.stop[keep], blocks.dynamic[keep])]


def ordered_blocks(rec: Recording, calibration, order: Sequence[str], repetition: int = 0) -> list[GestureBlock]:
    """The dynamic blocks labelled by ``order`` if the segmentation cuts exactly ``len(order)``
    of them, else none."""
    spans = [(a, b) for a, b, dynamic in _motion_spans(rec, calibration) if dynamic]
    if len(spans) != len(order):
        return []
    return [GestureBlock("dg", label, repetition, a, b) for label, (a, b) in zip(order, spans)]


def _stretches(rec: Recording, kind: str) -> list[tuple[int, int]]:
    """The spans of ``kind`` steps, adjoining ones merged (a work section's activities are one stretch)."""
    out: list[tuple[int, int]] = []
    for a, b in sorted(_span(x) for x in rec.annotations if x.kind == kind):
        if out and a <= out[-1][1]:
            out[-1] = (out[-1][0], max(out[-1][1], b))
        else:
            out.append((a, b))
    return out


def none_blocks(rec: Recording, calibration) -> list[GestureBlock]:
    """The segmentation's blocks the live recognizer would classify that are no gesture, labelled
    ``none``: every block inside a work stretch (``origin`` work, repetition: the stretch's number,
    from 1), and every dynamic block that overlaps no DG or composed step, such as the moves into
    and out of an SG's pose (``origin`` transition, repetition 0), evenly spaced at most as many as
    the recording's most prompted DG has steps, so that ``none`` stays about one class's size."""
    stretches = _stretches(rec, "work")
    dg_steps = [_span(a) for a in rec.annotations if a.kind in ("dg", "composed")]
    prompted = any(a.kind in GESTURE_KINDS for a in rec.annotations)
    if not stretches and not prompted:
        return []
    out, moves = [], []
    for a, b, dynamic in _motion_spans(rec, calibration):
        seconds = (b - a) / 1e9
        if not (NONE_DYNAMIC_S[0] <= seconds <= NONE_DYNAMIC_S[1] if dynamic else seconds >= NONE_STATIC_MIN_S):
            continue
        inside = [i for i, (s, e) in enumerate(stretches, 1) if s <= a and b <= e]
        if inside:
            out.append(GestureBlock("dg" if dynamic else "sg", NONE, inside[0], a, b, "work"))
        elif dynamic and prompted and not any(_overlap(a, b, s, e) > 0 for s, e in dg_steps):
            moves.append(GestureBlock("dg", NONE, 0, a, b, "transition"))
    per_label = Counter(a.label for a in rec.annotations if a.kind == "dg")
    cap = max(per_label.values(), default=1)
    keep = np.unique(np.linspace(0, len(moves) - 1, min(cap, len(moves))).round().astype(int)) if moves else []
    return out + [moves[i] for i in keep]


def _truth(rec: Recording) -> dict[tuple[str, str], list[tuple[int, int]]]:
    """The simulator's ground-truth spans by (kind, label)."""
    truth: dict[tuple[str, str], list[tuple[int, int]]] = {}
    for a in rec.annotations:
        if a.kind in ("static", "dynamic"):
            truth.setdefault((a.kind, a.label), []).append((a.start_ns, a.stop_ns))
    return truth


def _composed_blocks(rec: Recording, spans: list[tuple[int, int, bool]] | None):
    """(DG label, SG label, repetition, DG block, SG block) of each composed step with ground truth.

    The blocks are the truth blocks, or with ``spans`` (a segmentation's blocks) the ones that
    overlap them most: cut as the live recognizer would cut them.
    """
    truth = _truth(rec)
    for step in (a for a in rec.annotations if a.kind == "composed"):
        dg, sg = step.label.split("+")
        d = _best(_span(step), truth.get(("dynamic", dg), []))
        g = _best(_span(step), truth.get(("static", sg), []))
        if spans is not None and d and g:
            d = _best(d, [(a, b) for a, b, dynamic in spans if dynamic])
            g = _best(g, [(a, b) for a, b, dynamic in spans if not dynamic])
        if d and g:
            yield dg, sg, step.repetition, d, g


def composed_vectors(rec: Recording, spec: FeatureSpec, eta: int,
                     calibration=None) -> tuple[np.ndarray, np.ndarray, list[tuple[str, str]], np.ndarray]:
    """DG and SG vectors of each composed gesture (Fig. 9), with its (DG, SG) labels and its
    repetition (so a subject trained on its odd repetitions is scored on the even ones only);
    blocks as :func:`_composed_blocks` finds them (segmented with ``calibration`` when given)."""
    spans = _motion_spans(rec, calibration) if calibration is not None else None
    dg_x, sg_x, pairs, reps = [], [], [], []
    for dg, sg, repetition, d, g in _composed_blocks(rec, spans):
        dg_x.append(dg_vector(rec, *d, spec, eta))
        sg_x.append(sg_vector(rec, *g, spec))
        pairs.append((dg, sg))
        reps.append(repetition)
    n = len(pairs)
    return np.asarray(dg_x).reshape(n, -1), np.asarray(sg_x).reshape(n, -1), pairs, np.asarray(reps, dtype=int)


def gesture_blocks(rec: Recording, mode: str = "oracle", calibration=None) -> list[GestureBlock]:
    """One block per prompted SG/DG step that has one (see the module docstring)."""
    steps = [a for a in rec.annotations if a.kind in ("sg", "dg")]
    if not steps:
        raise UserError(f"{rec.path} has no SG or DG steps (record them with --protocol gestures or full)")
    out = []
    if mode == "oracle":
        truth = _truth(rec)
        for step in steps:
            if truth:
                found = _best(_span(step), truth.get(("static" if step.kind == "sg" else "dynamic", step.label), []))
            elif step.kind == "sg":
                found = (step.start_ns + int(0.4 * (step.stop_ns - step.start_ns)), step.stop_ns)
            else:
                raise UserError(f"{rec.path} has no ground-truth blocks for its DG steps; build with --segmentation motion")
            if found:
                out.append(GestureBlock(step.kind, step.label, step.repetition, *found))
    elif mode == "motion":
        if calibration is None:
            raise UserError(f"--segmentation motion needs a calibration for subject {rec.subject} (hri calibrate)")
        spans = _motion_spans(rec, calibration)
        for step in steps:
            found = _best(_span(step), [(s, e) for s, e, d in spans if d == (step.kind == "dg")])
            if found:
                out.append(GestureBlock(step.kind, step.label, step.repetition, *found))
    else:
        raise UserError(f"unknown segmentation {mode!r}: use {' or '.join(MODES)}")
    # The DG and SG of composed gestures too: a DG started from a held pose (its B-DG) is
    # segmented without the transition before it, unlike a DG step's, and the live runtime sees both.
    for dg, sg, repetition, d, g in _composed_blocks(rec, spans if mode == "motion" else None):
        out += [GestureBlock("dg", dg, repetition, *d, "composed"), GestureBlock("sg", sg, repetition, *g, "composed")]
    return out


@dataclass
class Dataset:
    """Samples of one kind (sg or dg) as columns, ready for Parquet."""

    kind: str
    names: tuple[str, ...]
    x: np.ndarray
    columns: dict[str, list]
    meta: dict[str, Any]

    def rows(self, keep: np.ndarray) -> Dataset:
        """The samples where ``keep`` (a boolean mask) is true, same metadata."""
        return Dataset(self.kind, self.names, self.x[keep],
                       {k: [v for v, kept in zip(col, keep) if kept] for k, col in self.columns.items()}, self.meta)

    def counts(self) -> dict[str, dict[str, int]]:
        out: dict[str, dict[str, int]] = {}
        for s, lb in zip(self.columns["subject"], self.columns["label"]):
            out.setdefault(s, {}).setdefault(lb, 0)
            out[s][lb] += 1
        return {s: dict(sorted(v.items())) for s, v in sorted(out.items())}


def build(recordings: list[Recording], spec: FeatureSpec = FeatureSpec(), mode: str = "oracle",
          calibrations: Callable[[str], Any] | None = None,
          on_progress: Callable[[], None] | None = None, order: Sequence[str] = (),
          none: bool = False) -> tuple[Dataset, Dataset]:
    """SG and DG datasets from recordings (each checked against ``spec``); with mode ``order``
    the SG dataset is empty and ``order`` gives the DG labels; with ``none`` (mode ``motion``)
    the blocks of work stretches are ``none`` samples too (:func:`none_blocks`)."""
    if none and mode != "motion":
        raise UserError("not-a-gesture samples (none) come from the motion segmentation: build with --segmentation motion or --no-none")
    if mode == "order" and not order:
        raise UserError("segmentation order needs the gesture labels in their order (--order)")
    if mode == "order" and calibrations is None:
        raise UserError("segmentation order needs a calibration (hri calibrate --blocks N)")
    kinds = ("dg",) if mode == "order" else ("sg", "dg")
    sg_rows: list[tuple[np.ndarray, dict]] = []
    dg_rows: list[tuple[np.ndarray, dict]] = []
    layout = recordings[0].layout if recordings else None
    takes: dict[str, int] = {}
    for rec in recordings:
        spec.check(rec.layout, kinds)
        if rec.layout.to_dict() != layout.to_dict():
            raise UserError(f"{rec.path} has layout {rec.layout.name!r}, unlike {recordings[0].path} ({layout.name!r})")
        sha = sha256_file(rec.path)
        cal = calibrations(rec.subject) if (calibrations and mode != "oracle") else None
        takes[rec.subject] = takes.get(rec.subject, 0) + 1
        found = ordered_blocks(rec, cal, order, takes[rec.subject]) if mode == "order" else gesture_blocks(rec, mode, cal)
        if any(a.kind == "work" for a in rec.annotations):
            found = [replace(b, origin="command") if b.origin == "step" else b for b in found]
        if none:
            found += none_blocks(rec, cal)
        for b in found:
            info = {"label": b.label, "subject": rec.subject, "repetition": b.repetition, "recording": str(rec.path),
                    "sha256": sha, "start_ns": b.start_ns, "stop_ns": b.stop_ns, "origin": b.origin}
            if cal is not None:
                info["calibration"] = cal.subject
            if b.kind == "sg":
                sg_rows.append((sg_vector(rec, b.start_ns, b.stop_ns, spec), info))
            else:
                frames = arm_vectors(rec, b.start_ns, b.stop_ns, spec)
                if len(frames) >= 2:
                    dg_rows.append((frames, info | {"frames": len(frames)}))
        if on_progress:
            on_progress()
    if layout is None:
        raise UserError("no recordings to build datasets from")
    if mode == "order" and not dg_rows:
        raise UserError(f"no recording was cut into exactly {len(order)} dynamic blocks; calibrate with hri calibrate --blocks {len(order)}")
    eta = auto_eta([len(f) for f, _ in dg_rows]) if spec.eta == "auto" else int(spec.eta)
    sg_names = tuple(spec.sg_names(layout)) if "sg" in kinds else ()
    dg_names = tuple(flat_names(spec.dg_names(layout), eta))

    def dataset(kind, rows, names, vectors):
        cols: dict[str, list] = {}
        for _, info in rows:
            for k, v in info.items():
                cols.setdefault(k, []).append(v)
        x = np.asarray(vectors, dtype=np.float64).reshape(len(rows), len(names))
        meta = {"schema_version": SCHEMA_VERSION, "kind": kind, "spec": spec.to_dict(), "mode": mode, "eta": eta,
                "layout": layout.to_dict(), "feature_names": list(names)}
        if mode == "order":
            meta["order"] = list(order)
        return Dataset(kind, names, x, cols, meta)

    return (dataset("sg", sg_rows, sg_names, [v for v, _ in sg_rows]),
            dataset("dg", dg_rows, dg_names, [flatten(resample(f, eta)) for f, _ in dg_rows]))


def write(ds: Dataset, path: str | Path) -> Path:
    """Parquet, written to a temporary name and renamed; deterministic bytes."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    d = ds.x.shape[1]
    flat = pa.array(ds.x.reshape(-1), pa.float64())
    arrays = {"x": pa.FixedSizeListArray.from_arrays(flat, d)}
    types = {"repetition": pa.int32(), "start_ns": pa.int64(), "stop_ns": pa.int64(), "frames": pa.int32()}
    for k, v in ds.columns.items():
        arrays[k] = pa.array(v, types.get(k, pa.string()))
    if not ds.columns:
        for k in ("label", "subject", "recording", "sha256"):
            arrays[k] = pa.array([], pa.string())
    table = pa.table(arrays).replace_schema_metadata({METADATA_KEY: json.dumps(ds.meta, sort_keys=True).encode()})
    return write_atomic(path, lambda tmp: pq.write_table(table, tmp, compression="zstd"))


#: What ``load`` checks of a dataset's metadata (its users read these keys); spec and layout are
#: checked where they are parsed, and UC2017's imported features have neither.
_META_FIELDS: dict[str, Callable[[Any], bool]] = {
    "kind": lambda v: v in ("sg", "dg"),
    "feature_names": lambda v: isinstance(v, list) and bool(v) and all(isinstance(n, str) for n in v),
    "mode": lambda v: isinstance(v, str),
    "eta": lambda v: isinstance(v, int) and not isinstance(v, bool) and 0 <= v <= 100_000,
    "spec": lambda v: v is None or isinstance(v, dict),
    "layout": lambda v: v is None or isinstance(v, dict),
}


def load(path: str | Path) -> Dataset:
    """A dataset written by ``write``; anything else is refused with one line."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    path = Path(path)
    if not path.is_file():
        raise UserError(f"dataset not found: {path} (run hri dataset build)")
    try:
        table = pq.read_table(path)
    except (pa.ArrowException, OSError) as exc:
        raise UserError(f"{path}: not a readable Parquet dataset ({str(exc).splitlines()[0]})") from None
    raw = (table.schema.metadata or {}).get(METADATA_KEY)
    if raw is None or "x" not in table.column_names:
        raise UserError(f"{path}: not an hri dataset (no '{METADATA_KEY.decode()}' metadata)")
    meta = jsonfiles.parse(raw, f"{path}: its '{METADATA_KEY.decode()}' metadata")
    if not isinstance(meta, dict):
        raise UserError(f"{path}: its '{METADATA_KEY.decode()}' metadata is not a mapping")
    if meta.get("schema_version") != SCHEMA_VERSION:
        raise UserError(f"{path}: dataset schema {meta.get('schema_version')!r}, this hri reads {SCHEMA_VERSION}; rebuild it")
    bad = [key for key, ok in _META_FIELDS.items() if not ok(meta.get(key))]
    if bad:
        raise UserError(f"{path}: its '{METADATA_KEY.decode()}' metadata has no valid {', '.join(bad)}; rebuild it")
    names, kind = meta["feature_names"], meta["kind"]
    missing = {"subject", "label"} - set(table.column_names)
    if missing:
        raise UserError(f"{path}: no {' or '.join(sorted(missing))} column; rebuild it")
    try:
        x = np.asarray(table.column("x").combine_chunks().flatten(), dtype=np.float64).reshape(table.num_rows, len(names))
    except (ValueError, TypeError, pa.ArrowException):
        raise UserError(f"{path}: its 'x' column does not hold {len(names)} numbers a row; rebuild it") from None
    cols = {k: table.column(k).to_pylist() for k in table.column_names if k != "x"}
    return Dataset(kind, tuple(names), x, cols, meta)
