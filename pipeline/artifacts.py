"""The workspace's classifier datasets as the steps after ``hri dataset`` find them.

``artifacts/datasets/{sg,dg}.parquet`` (both, or the one kind imported or order-labelled
data gives), the calibrations their rows were segmented with (the ``calibration`` column),
and the composed gestures of the tested subjects that an evaluation scores them on.
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

from pipeline import datasets
from pipeline.errors import UserError
from pipeline.features.spec import FeatureSpec
from pipeline.recording.reader import read_recording
from pipeline.segmentation.session import Calibration
from pipeline.segmentation.store import calibration_path, load_calibration
from pipeline.workspace import Workspace

KINDS = ("sg", "dg")


def dataset_path(ws: Workspace, kind: str) -> Path:
    return ws.artifacts / "datasets" / f"{kind}.parquet"


def find_datasets(ws: Workspace) -> dict[str, datasets.Dataset]:
    """The workspace's datasets by kind: sg and dg, the one there is (imported or order-labelled data),
    or none. A dataset without samples (an older build wrote those) counts as none."""
    loaded = {kind: datasets.load(dataset_path(ws, kind)) for kind in KINDS if dataset_path(ws, kind).is_file()}
    return {kind: ds for kind, ds in loaded.items() if len(ds.x)}


def workspace_datasets(ws: Workspace) -> dict[str, datasets.Dataset]:
    """:func:`find_datasets`, refusing a workspace that has none."""
    found = find_datasets(ws)
    if not found:
        raise UserError(f"no datasets in {ws.artifacts / 'datasets'} (run hri dataset build or hri dataset import)")
    return found


def dataset_subjects(found: dict[str, datasets.Dataset]) -> list[str]:
    """The subjects with samples in any of the datasets, sorted."""
    return sorted({s for ds in found.values() for s in ds.columns["subject"]})


def calibration_names(ds: datasets.Dataset) -> dict[str, str]:
    """Whose calibration segmented each subject's rows (the dataset's ``calibration`` column)."""
    return dict(zip(ds.columns.get("subject", []), ds.columns.get("calibration", [])))


def dataset_calibrations(ws: Workspace, ds: datasets.Dataset) -> dict[str, Calibration]:
    """Each subject's calibration the dataset was segmented with."""
    return {s: load_calibration(calibration_path(ws, name)) for s, name in calibration_names(ds).items()}


def dataset_calibration_path(ws: Workspace, ds: datasets.Dataset, default: str) -> Path | None:
    """The calibration the dataset was segmented with (the first name, if several), else the
    calibration named ``default`` (params.yaml's dataset.calibration); None if that file does not exist."""
    names = sorted(set(calibration_names(ds).values())) or [default]
    path = calibration_path(ws, names[0])
    return path if path.is_file() else None


def build_calibrations(ws: Workspace, segmentation: str, calibration: Path | None, default: str,
                       experts: list[str]) -> Callable[[str], Calibration]:
    """Which calibration segments each subject's recordings in a dataset build: ``calibration`` for
    all when given, else (unless ``oracle``) the one named ``default`` (params.yaml's
    dataset.calibration), or with ``default`` ``own`` each subject's own."""
    if calibration is None and segmentation != "oracle" and default != "own":
        calibration = calibration_path(ws, default)
        if not calibration.is_file():
            recorded = ws.subjects()
            if set(experts) <= set(recorded):
                raise UserError(f"calibration not found: {calibration} (make it with: hri calibrate --subject "
                                f"{default} --from {','.join(experts)}; or build with --segmentation oracle)")
            raise UserError(f"calibration not found: {calibration}, and subjects.experts {', '.join(experts)} are not all "
                            f"recorded (make it from others with: hri calibrate --subject {default} --from {','.join(recorded)}; "
                            "or segment each subject with their own: dataset.calibration: own in params.yaml; "
                            "or build with --segmentation oracle)")
    shared = load_calibration(calibration) if calibration else None
    return lambda s: shared or load_calibration(calibration_path(ws, s))


def composed_samples(ws: Workspace, found: dict[str, datasets.Dataset], tested: list[str]) -> dict[str, tuple]:
    """Each tested subject's composed gestures from their newest recording with composed steps,
    as :func:`~pipeline.datasets.composed_vectors` gives them (segmented as the datasets were).
    Empty without both an SG and a DG dataset; subjects with no such recording are left out."""
    composed = {}
    if "sg" not in found or "dg" not in found:
        return composed
    sg, dg = found["sg"], found["dg"]
    spec = FeatureSpec.from_dict(dg.meta["spec"], "dataset metadata")
    calibrations = dataset_calibrations(ws, sg) if sg.meta.get("mode") == "motion" else {}
    for s in tested:
        for path in reversed(ws.subject_recordings(s)):
            rec = read_recording(path)
            if any(a.kind == "composed" for a in rec.annotations):
                composed[s] = datasets.composed_vectors(rec, spec, dg.meta["eta"], calibrations.get(s))
                break
    return composed
