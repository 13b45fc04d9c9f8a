"""A calibration and a bundle made without one subject, for leave-subject-out stream evaluation.

The workspace's pipeline again, with the held-out subject's recordings out of every step:
the segmentation calibration (only when its recordings include the subject: the GA with the
same parameters and fitness on the others' calibration recordings, the window kept), the
datasets (rebuilt from the others' recordings when the calibration changed), the heads (the
export method, trained on every other subject's samples) and the bundle (exported as ``hri
export`` does, parity-checked). What is scored on the held-out subject never saw it.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from pipeline import datasets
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


def _rebuild(ws: Workspace, found: dict[str, datasets.Dataset], cal: Calibration, subjects: list[str]) -> dict[str, datasets.Dataset]:
    """The datasets again from ``subjects``' recordings, segmented with ``cal``."""
    first = next(iter(found.values()))
    mode, order = first.meta["mode"], first.meta.get("order", ())
    spec = FeatureSpec.from_dict({**first.meta["spec"], "eta": first.meta["eta"]}, "dataset metadata")
    recs = gesture_recordings(ws, subjects, steps=mode != "order")
    sg, dg = datasets.build(recs, spec, mode, lambda s: cal, order=order)
    return {kind: ds for kind, ds in (("sg", sg), ("dg", dg)) if kind in found}


def bundle_without(ws: Workspace, subject: str, recipe: Recipe, folder: Path) -> Path:
    """Write ``folder/hri-1.0.0.onnx`` (and the datasets it was trained on): the workspace's
    bundle as if ``subject`` had never been recorded."""
    found = workspace_datasets(ws)
    first = next(iter(found.values()))
    others = [s for s in dataset_subjects(found) if s != subject]
    if not others:
        raise UserError(f"the datasets hold no subject but {subject}: nothing to train a held-out bundle on")
    path = dataset_calibration_path(ws, first, recipe.calibration) if first.meta["mode"] != "oracle" else None
    cal = load_calibration(path) if path else None
    sha = sha256_file(path) if path else None
    if cal is not None and subject in {rec.subject for rec in calibration_recordings(ws, cal)}:
        cal, sha = recalibrate_without(ws, cal, subject), None
        found = _rebuild(ws, found, cal, others)
    heads, held = {}, {}
    for kind, ds in found.items():
        rows = select(ds, others)
        heads[kind] = fit_head(kind, recipe.method, ds.x[rows], labels(ds)[rows], recipe.train, ds.meta["eta"])
        held[kind] = (ds.x[rows], labels(ds)[rows])  # parity on the training samples: the subject stays unseen
    hashes = {kind: sha256_file(datasets.write(ds, folder / f"{kind}.parquet")) for kind, ds in found.items()}
    record = {"subjects": others, "params": vars(recipe.train), "datasets": hashes}
    info = export.manifest_info(found, record, cal, sha, [f"leave-subject-out: made without {subject}"])
    out, _ = export.write(folder, heads, held, info, "1.0.0", evaluate=export.evaluation_samples(found, others))
    return out
