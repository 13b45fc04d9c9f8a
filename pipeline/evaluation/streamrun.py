"""``hri eval stream``: recordings replayed through the live recognizer, its events scored.

Each recording goes through :func:`pipeline.runtime.replay.replay`, the frames in deploy's
40 ms batches into the ``Recognizer`` that ``hri deploy`` builds, with the same gates and
mapping: what is scored is what a deploy would have done. The truth:

- a recording with prompted steps (the simulator's, with its ground-truth blocks): each
  step's gesture block, and the ``work`` stretches for false activations
  (:func:`pipeline.evaluation.stream.score_blocks`);
- a recording of gestures in a known order (EAAI: G1..G9) without steps: the emitted
  sequence aligned with the order by edit distance, latency measured from the end of the
  motion that the offline segmentation (eq. 1-3, the same thresholds) finds under each
  event (:func:`~pipeline.evaluation.stream.score_order`).

With leave-subject-out, each subject's recordings are replayed on a bundle made without
that subject (:mod:`pipeline.evaluation.heldout`); every recording counts, but for those whose
samples were the shots of a bundle adapted to its subject (``--shots``), which are not replayed.
"""

from __future__ import annotations

import math
import tempfile
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass, replace
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from pipeline.bundle.load import Bundle, load as load_bundle
from pipeline.errors import UserError
from pipeline.evaluation import stream
from pipeline.recording.reader import Recording
from pipeline.protocol import GESTURE_KINDS
from pipeline.runtime.recognizer import Gesture, RecognizerConfig, segmentation_for
from pipeline.runtime.replay import Replayed, replay
from pipeline.runtime.tasks import Mapping
from pipeline.segmentation.blocks import blocks_from_motion
from pipeline.segmentation.features import motion_features
from pipeline.segmentation.motion import OfflineMotion
from pipeline.workspace import Workspace

if TYPE_CHECKING:
    from pipeline.evaluation.heldout import HeldOut


@dataclass(frozen=True)
class StreamSetup:
    """What every replay shares: the PRTM mapping (its Stop is immediate), the recognizer's
    gates, the gesture order of recordings without steps, the hit tolerance, and a calibration
    to use instead of the bundle's thresholds."""

    mapping: Mapping
    config: RecognizerConfig = RecognizerConfig()
    order: tuple[str, ...] = ()
    tolerance_s: float = 0.5
    calibration: Path | None = None


@dataclass(frozen=True)
class Scored:
    """One recording: what the recognizer emitted, the gestures scored (``events``), the truth and the score."""

    replayed: Replayed
    events: tuple[Gesture, ...]
    truth: tuple[stream.TruthEvent, ...]
    work: tuple[tuple[int, int], ...]
    score: stream.RecordingScore
    bundle: str


def motion_ends(rec: Recording, thresholds: dict[str, float], w: int, k_s: float, gestures) -> list[int]:
    """Per gesture, where the motion under its block ended by the offline segmentation (eq. 1-3
    over the whole recording, the same thresholds): the end of the dynamic block that overlaps
    the gesture's block most, else the gesture's own block end."""
    table = motion_features(rec)
    missing = [n for n in table.names if n not in thresholds]
    if missing:
        raise UserError(f"the thresholds have none for {', '.join(missing)}")
    m = OfflineMotion(np.array([thresholds[n] for n in table.names]), w, k_s).transform(table.values)
    blocks = blocks_from_motion(m, w)
    last = len(table.stamp_ns) - 1
    start = table.stamp_ns[np.minimum(blocks.start[blocks.dynamic], last)]
    stop = table.stamp_ns[np.minimum(blocks.stop[blocks.dynamic], last)]
    out = []
    for g in gestures:
        overlap = np.minimum(stop, g.stop_ns) - np.maximum(start, g.start_ns)
        out.append(int(stop[overlap.argmax()]) if len(overlap) and overlap.max() > 0 else int(g.stop_ns))
    return out


def events(gestures: tuple[Gesture, ...]) -> tuple[Gesture, ...]:
    """The gestures a worker showed: a DG that a composed ``DG+SG`` of the same block completes
    is part of it, not a gesture of its own (the recognizer emits both, as the PRTM may want either)."""
    completed = {(g.label.split("+")[0], g.start_ns) for g in gestures if g.kind == "composed"}
    return tuple(g for g in gestures if not (g.kind == "dg" and (g.label, g.start_ns) in completed))


def has_steps(rec: Recording, setup: StreamSetup) -> bool:
    """Is ``rec`` scored on its prompted steps (else on ``setup.order``)? One line if it can be neither."""
    if any(a.kind in GESTURE_KINDS for a in rec.annotations):
        return True
    if not setup.order:
        raise UserError(f"{rec.path} has no gesture steps to score against; for recordings of gestures in a known "
                        "order give --order, e.g. --order G1,G2,G3")
    return False


def score(rec: Recording, bundle: Bundle, setup: StreamSetup) -> Scored:
    """Replay one recording on ``bundle`` and score what it emitted."""
    thresholds, w, k_s = segmentation_for(bundle, setup.calibration)
    replayed = replay(rec, bundle, thresholds, w, k_s, setup.mapping, setup.config)
    shown = events(replayed.gestures)
    if has_steps(rec, setup):
        truth = tuple(stream.truth_events(rec.annotations))
        work = tuple(stream.work_spans(rec.annotations))
        result = stream.score_blocks(truth, shown, work, setup.tolerance_s)
    else:
        truth, work = (), ()
        result = stream.score_order(setup.order, shown, motion_ends(rec, thresholds, w, k_s, shown))
    return Scored(replayed, shown, truth, work, result, bundle.source)


def check_left(recordings: list[Recording], subject: str, shots: tuple[Path, ...]) -> None:
    """One line if every recording of ``subject`` given is among its ``shots`` (resolved paths)."""
    if shots and all(r.path.resolve() in shots for r in recordings if r.subject == subject):
        raise UserError(f"subject {subject}'s recordings given are all taken for the shots: none is left to replay "
                        "(give more, or fewer --shots)")


@dataclass(frozen=True)
class Held:
    """A subject's bundle and the recordings whose samples adapted it (its shots: not replayed)."""

    bundle: Bundle
    shots: tuple[Path, ...] = ()


@contextmanager
def held_out_bundles(make: Callable[[str, Path], HeldOut]) -> Iterator[Callable[[str], Held]]:
    """Bundles by held-out subject, each made once by ``make(subject, folder)`` in a temporary folder."""
    made: dict[str, Held] = {}
    with tempfile.TemporaryDirectory(prefix="hri-loso-") as tmp:
        def bundle_for(subject: str) -> Held:
            if subject not in made:
                folder = Path(tmp) / subject
                folder.mkdir()
                held = make(subject, folder)
                made[subject] = Held(load_bundle(held.path), tuple(p.resolve() for p in held.shots))
            return made[subject]

        yield bundle_for


def evaluate(recordings: list[Recording], bundle_for: Callable[[str], Held], setup: StreamSetup,
             on_progress: Callable[[str], None] | None = None) -> list[Scored]:
    """Every recording replayed on its subject's bundle and scored, in the given order, but for
    the bundle's shots; a subject left with none to replay is an error."""
    out = []
    for rec in recordings:
        if on_progress:
            on_progress(f"{rec.subject} {rec.path.name}")
        held = bundle_for(rec.subject)
        check_left(recordings, rec.subject, held.shots)
        if rec.path.resolve() not in held.shots:
            out.append(score(rec, held.bundle, setup))
    return out


def _score_json(score: stream.RecordingScore) -> dict[str, Any]:
    return {"truth": score.n_truth, "emitted": score.n_emitted, "hits": score.hits, "fps": score.fps,
            "misses": score.misses, "substitutions": score.substitutions, "exact": score.exact,
            "false_activations": score.false_activations, "work_s": score.work_s,
            "latencies_s": [round(x, 4) for x in score.latencies_s]}


def result(scored: list[Scored], setup: StreamSetup, mode: str, shots: dict[str, list[str]] | None = None) -> dict[str, Any]:
    """The JSON-ready result: the summary by subject and pooled, each recording's figures and
    every gesture the recognizer emitted (``scored``: counted as an event), and with ``shots``
    (subject: recordings) the recordings that adapted each subject's bundle instead of being replayed."""
    by_subject: dict[str, list[stream.RecordingScore]] = {}
    for s in scored:
        by_subject.setdefault(s.replayed.recording.subject, []).append(s.score)
    recordings = []
    for s in scored:
        rec, counted = s.replayed.recording, {id(g) for g in s.events}
        recordings.append({
            "recording": str(rec.path), "subject": rec.subject, "bundle": s.bundle,
            "seconds": (rec.stop_ns - rec.start_ns) / 1e9, "truth": "steps" if s.truth or s.work else "order",
            "score": _score_json(s.score), "counters": vars(s.replayed.counters),
            "gestures": [{"label": g.label, "kind": g.kind, "confidence": round(g.confidence, 4),
                          "start_s": round((g.start_ns - rec.start_ns) / 1e9, 3),
                          "stop_s": round((g.stop_ns - rec.start_ns) / 1e9, 3),
                          "detected_s": round((g.detected_ns - rec.start_ns) / 1e9, 3), "scored": id(g) in counted}
                         for g in s.replayed.gestures],
        })
    config = scored[0].replayed.config if scored else setup.config
    gates = {k: (v if not isinstance(v, float) or math.isfinite(v) else str(v)) for k, v in vars(config).items()}
    return {"mode": mode, "tolerance_s": setup.tolerance_s, "order": list(setup.order),
            "gates": gates | {"immediate": list(config.immediate)}, "summary": stream.summarise(by_subject),
            "recordings": recordings, **({"shots": shots} if shots is not None else {})}


@dataclass(frozen=True)
class StreamRun:
    """What ``hri eval stream`` was asked: the recordings (none: every one in the workspace), the
    bundle (none: the newest), leave-subject-out with the recipe of the held-out bundles, timelines."""

    recordings: tuple[Path, ...]
    bundle: Path | None
    setup: StreamSetup
    recipe: Any = None  # pipeline.evaluation.heldout.Recipe: leave-subject-out
    timelines: bool = True


def default_order(ws: Workspace) -> tuple[str, ...]:
    """The gesture order of an order-labelled DG dataset in the workspace (``hri dataset build --order``), else none."""
    from pipeline.artifacts import dataset_path
    from pipeline.datasets import load

    path = dataset_path(ws, "dg")
    return tuple(load(path).meta.get("order", ())) if path.is_file() else ()


@dataclass(frozen=True)
class StreamPlan:
    """A checked ``hri eval stream``: the recordings read, each scorable, the bundle loaded and verified."""

    ws: Workspace
    recordings: tuple[Recording, ...]
    setup: StreamSetup
    bundle: Bundle | None
    run: StreamRun


def plan(ws: Workspace, o: StreamRun) -> StreamPlan:
    """Read and check everything a run needs before any replay: a mistake ends here, in one line."""
    from pipeline.bundle.load import newest
    from pipeline.recording.reader import read_recording

    paths = list(o.recordings) or ws.all_recordings()
    if not paths:
        raise UserError(f"no recordings under {ws.recordings} (give some, or record with hri record)")
    setup = o.setup if o.setup.order else replace(o.setup, order=default_order(ws))
    recs = tuple(read_recording(p) for p in paths)
    for rec in recs:
        has_steps(rec, setup)
    bundle = None
    if o.recipe is not None and o.recipe.shots:
        from pipeline.evaluation.heldout import planned_shots

        for subject, shots in planned_shots(ws, list(dict.fromkeys(rec.subject for rec in recs)), o.recipe.shots).items():
            check_left(list(recs), subject, tuple(p.resolve() for p in shots))
    if o.recipe is None:
        bundle = load_bundle(o.bundle or newest(ws.artifacts / "bundles"))
        bundle.verify()
    return StreamPlan(ws, recs, setup, bundle, o)


def run(p: StreamPlan, on_progress: Callable[[str], None] | None = None) -> tuple[str, Path]:
    """Replay, score and write ``artifacts/reports/stream[-loso].{md,json}``, the DVC metrics and
    a timeline per recording; the report's text and path."""
    from pipeline.evaluation.outputs import write_stream_reports

    recs, loso = list(p.recordings), p.run.recipe is not None
    shots = None
    if not loso:
        scored = evaluate(recs, lambda subject: Held(p.bundle), p.setup, on_progress)
    else:
        from pipeline.evaluation.heldout import bundle_without

        with held_out_bundles(lambda subject, folder: bundle_without(p.ws, subject, p.run.recipe, folder)) as bundle_for:
            scored = evaluate(recs, bundle_for, p.setup, on_progress)
            if p.run.recipe.shots:
                shots = {s: [str(path) for path in bundle_for(s).shots] for s in dict.fromkeys(rec.subject for rec in recs)}
    out = result(scored, p.setup, "leave-subject-out" if loso else "bundle", shots)
    return write_stream_reports(out, scored, p.ws.artifacts / "reports", loso, p.run.timelines,
                                p.run.recipe.shots if loso else 0)
