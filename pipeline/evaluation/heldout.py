"""A calibration and a bundle made without one subject, for leave-subject-out stream evaluation.

The workspace's pipeline again, with the held-out subject's recordings out of every step:
the segmentation calibration (only when its recordings include the subject: the GA with the
same parameters and fitness on the others' calibration recordings, the window kept), the
datasets (rebuilt from the others' recordings when the calibration changed), the heads (the
export method, trained on every other subject's samples) and the bundle (exported as ``hri
export`` does, parity-checked). What is scored on the held-out subject never saw it.

With ``shots`` k (the stream with k shots of the new person): the heads are instead refit by
:class:`~pipeline.adaptation.WeightedRefit` on the others' samples plus the first k of each gesture
from the subject's earliest recordings in the datasets, as few as give k of each, cut as the
others' were; those recordings are named, and not replayed.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from pipeline import datasets
from pipeline.adaptation import WeightedRefit
from pipeline.artifacts import dataset_calibration_path, dataset_subjects, workspace_datasets
from pipeline.bundle import export
from pipeline.errors import UserError
from pipeline.features.spec import FeatureSpec
from pipeline.fileio import sha256_file
from pipeline.recording.reader import Recording, read_recording
from pipeline.recording.select import gesture_recordings
from pipeline.segmentation.session import Calibration, calibrate, calibrate_by_count
from pipeline.segmentation.store import load_calibration
from pipeline.training import TrainParams, fit_head, labels, select
from pipeline.workspace import Workspace


@dataclass(frozen=True)
class Recipe:
    """How the workspace's bundle is made: the export method, training knobs and the calibration
    name datasets fall back to (params.yaml ``export.model``, ``train``, ``dataset.calibration``)."""

    method: str
    train: TrainParams
    calibration: str
    shots: int = 0  # k shots of each gesture of the held-out subject (0: none)


@dataclass(frozen=True)
class HeldOut:
    """A bundle made without a subject, and the subject's recordings its shots came from (not to be replayed)."""

    path: Path
    shots: tuple[Path, ...] = ()


def calibration_recordings(ws: Workspace, cal: Calibration) -> list[Recording]:
    """The recordings the calibration was fitted on (paths relative to the workspace, as ``hri calibrate`` stores them)."""
    return [read_recording(path if (path := Path(r["path"])).is_absolute() else ws.root / path) for r in cal.recordings]


def recalibrate_without(ws: Workspace, cal: Calibration, subject: str) -> Calibration:
    """The same GA (parameters, fitness, window) on the calibration recordings of everyone but ``subject``."""
    recs = [rec for rec in calibration_recordings(ws, cal) if rec.subject != subject]
    if not recs:
        raise UserError(f"calibration {cal.subject} was made from {subject}'s recordings only: "
                        f"leave-subject-out needs another subject's to calibrate without {subject}")
    name = f"{cal.subject}-without-{subject}"
    if cal.fitness.startswith("block-count:"):
        return calibrate_by_count(recs, name, int(cal.fitness.split(":")[1]), cal.params)
    return calibrate(recs, name, cal.params)


def _cut(found: dict[str, datasets.Dataset], cal: Calibration | None, recs: list[Recording]) -> dict[str, datasets.Dataset]:
    """The datasets of ``found``'s kinds again from ``recs``, segmented with ``cal`` as ``found`` was built."""
    first = next(iter(found.values()))
    spec = FeatureSpec.from_dict({**first.meta["spec"], "eta": first.meta["eta"]}, "dataset metadata")
    sg, dg = datasets.build(recs, spec, first.meta["mode"], lambda s: cal, order=first.meta.get("order", ()))
    return {kind: ds for kind, ds in (("sg", sg), ("dg", dg)) if kind in found}


def _rebuild(ws: Workspace, found: dict[str, datasets.Dataset], cal: Calibration, subjects: list[str]) -> dict[str, datasets.Dataset]:
    """The datasets again from ``subjects``' recordings, segmented with ``cal``."""
    return _cut(found, cal, gesture_recordings(ws, subjects, steps=next(iter(found.values())).meta["mode"] != "order"))


@dataclass(frozen=True)
class Shots:
    """The held-out subject's shots per kind (vectors, labels) and the recordings they came from."""

    samples: dict[str, tuple[np.ndarray, np.ndarray]]
    recordings: tuple[Path, ...]


def earliest_shots(ws: Workspace, found: dict[str, datasets.Dataset], cal: Calibration | None, recut: bool,
                   subject: str, k: int) -> Shots:
    """The first ``k`` samples of each gesture of ``subject`` (as :func:`~pipeline.bundle.adapt.pick_shots`
    picks, in recording order) from their earliest recordings that hold samples in ``found`` (the
    workspace's datasets), as few as give ``k`` of each of every kind's gestures; cut with ``cal``
    when ``recut`` (the others' datasets were rebuilt with it), else ``found``'s own samples."""
    from pipeline.bundle.adapt import pick_shots

    held = {ds.columns["sha256"][i] for ds in found.values() for i in np.flatnonzero(select(ds, [subject]))}
    recs = [(path, sha) for path in ws.subject_recordings(subject) if (sha := sha256_file(path)) in held]
    own = _cut(found, cal, [read_recording(path) for path, _ in recs]) if recut and recs else found
    known = {kind: sorted(set(labels(ds)[~select(ds, [subject])])) for kind, ds in found.items()}
    for n in range(1, len(recs) + 1):
        rank = {sha: i for i, (_, sha) in enumerate(recs[:n])}
        taken = {kind: _in_order(ds, rank) for kind, ds in own.items()}
        picked = {kind: pick_shots(ds, k, known[kind]) for kind, ds in taken.items()}
        if all(min(counts.values(), default=k) >= k for _, counts in picked.values()):
            return Shots({kind: (ds.x[picked[kind][0]], labels(ds)[picked[kind][0]]) for kind, ds in taken.items()},
                         tuple(path for path, _ in recs[:n]))
    raise UserError(f"subject {subject}'s {len(recs)} recordings in the datasets do not give {k} shots of each gesture: "
                    f"use fewer --shots")


def planned_shots(ws: Workspace, subjects: list[str], k: int) -> dict[str, tuple[Path, ...]]:
    """Each subject's shot recordings as the workspace's datasets give them, checked before any
    bundle is made (a recalibrated subject's bundle cuts its shots again and may take others)."""
    found = workspace_datasets(ws)
    return {s: earliest_shots(ws, found, None, False, s, k).recordings for s in subjects}


def _in_order(ds: datasets.Dataset, rank: dict[str, int]) -> datasets.Dataset:
    """The rows of the recordings in ``rank`` (sha256 to position), in recording order then time, with
    ``start_ns`` their position in that order (pick_shots orders by it; each recording's clock starts anew)."""
    rows = [i for i, sha in enumerate(ds.columns["sha256"]) if sha in rank]
    rows.sort(key=lambda i: (rank[ds.columns["sha256"][i]], ds.columns["start_ns"][i]))
    columns = {c: [v[i] for i in rows] for c, v in ds.columns.items()} | {"start_ns": list(range(len(rows)))}
    return datasets.Dataset(ds.kind, ds.names, ds.x[rows], columns, ds.meta)


def bundle_without(ws: Workspace, subject: str, recipe: Recipe, folder: Path) -> HeldOut:
    """Write ``folder/hri-1.0.0.onnx`` (and the datasets it was trained on): the workspace's
    bundle as if ``subject`` had never been recorded, but for ``recipe.shots`` of their gestures."""
    found = workspace_datasets(ws)
    first = next(iter(found.values()))
    others = [s for s in dataset_subjects(found) if s != subject]
    if not others:
        raise UserError(f"the datasets hold no subject but {subject}: nothing to train a held-out bundle on")
    path = dataset_calibration_path(ws, first, recipe.calibration) if first.meta["mode"] != "oracle" else None
    cal = load_calibration(path) if path else None
    sha = sha256_file(path) if path else None
    workspace_found, recut = found, cal is not None and subject in {rec.subject for rec in calibration_recordings(ws, cal)}
    if recut:
        cal, sha = recalibrate_without(ws, cal, subject), None
        found = _rebuild(ws, found, cal, others)
    shots = earliest_shots(ws, workspace_found, cal, recut, subject, recipe.shots) if recipe.shots else None
    heads, held = {}, {}
    for kind, ds in found.items():
        rows = select(ds, others)
        x, y = ds.x[rows], labels(ds)[rows]
        heads[kind] = (WeightedRefit(params=recipe.train, eta=ds.meta["eta"]).refit(kind, recipe.method, x, y, *shots.samples[kind])
                       if shots else fit_head(kind, recipe.method, x, y, recipe.train, ds.meta["eta"]))
        held[kind] = (x, y)  # parity on the training samples: the subject's replayed recordings stay unseen
    hashes = {kind: sha256_file(datasets.write(ds, folder / f"{kind}.parquet")) for kind, ds in found.items()}
    record = {"subjects": others, "params": vars(recipe.train), "datasets": hashes}
    notes = [f"leave-subject-out: made without {subject}"]
    if shots:
        notes.append(f"but for {recipe.shots} shots of each of their gestures (weighted refit) from "
                     f"{', '.join(path.name for path in shots.recordings)}")
    info = export.manifest_info(found, record, cal, sha, notes)
    out, _ = export.write(folder, heads, held, info, "1.0.0", evaluate=export.evaluation_samples(found, others))
    return HeldOut(out, shots.recordings if shots else ())
