"""A bundle adapted to one new person: what ``hri adapt`` makes (issue 21).

From the person's short guided recording (``hri record --protocol adapt``: calibration blocks,
then k repetitions of each gesture) and a base bundle trained in this workspace:

1. the segmentation thresholds: the base bundle's (``thresholds`` base, the default), or the
   person's own (``own``: the GA of eq. 1-3 on their calibration blocks). On new simulated people
   the base's gave the adapted bundles the better live F1 (bench/adapt.py, development people):
   the heads were trained on blocks cut with them;
2. the person's gestures cut with those thresholds (or, for a bundle trained on oracle blocks, by
   the prompts) into feature vectors of the bundle's spec; the shots are the first ``shots`` of
   each class in recording order;
3. each head refit as :class:`~pipeline.adaptation.WeightedRefit` does: on the samples the base
   was trained on (the workspace's datasets, checked by hash against the manifest), with the same
   method and knobs, plus the shots weighted;
4. a new bundle version shipping those thresholds, parity-checked as any export
   (:func:`pipeline.bundle.export.write`) and verified, whose manifest's ``adaptation`` names the
   subject, the base bundle, the recording and the shots.

Everything is checked and computed before the first write: the calibration, then the bundle.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from pipeline import datasets
from pipeline.adaptation import WeightedRefit
from pipeline.artifacts import dataset_path, workspace_datasets
from pipeline.bundle import export
from pipeline.bundle.load import Bundle, load, newest, read_manifest
from pipeline.bundle.manifest import bundle_files
from pipeline.errors import UserError
from pipeline.evaluation.bundled import bundle_calibration
from pipeline.features.spec import FeatureSpec
from pipeline.fileio import sha256_file
from pipeline.prepare import keep_calibration
from pipeline.recording.reader import Recording, read_recording
from pipeline.recording.select import newest_with
from pipeline.segmentation.session import CALIBRATION_KINDS, Calibration, MotionParams, calibrate
from pipeline.training import Head, TrainParams, labels, select
from pipeline.workspace import Workspace, check_subject

#: How the manifest's ``adaptation.method`` names :class:`~pipeline.adaptation.WeightedRefit`.
METHOD = "weighted refit"
#: Whose thresholds an adapted bundle ships: the base bundle's (the default) or the person's own (fitted here).
THRESHOLDS = ("base", "own")
#: The adapt protocol's repetitions of each gesture, ``hri adapt``'s default shots.
SHOTS = 5


@dataclass(frozen=True)
class Adapted:
    """What ``hri adapt`` made: the bundle (path, manifest) and how."""

    path: Path
    manifest: dict[str, Any]
    base: Path
    recording: Path
    calibration: Path | None  # the person's thresholds (None: the base's kept)
    calibration_kept: str | None  # what the new calibration replaced (the previous files are kept)
    shots: dict[str, dict[str, int]]  # kind -> label -> shots taken
    short: dict[str, list[str]]  # kind -> gestures with fewer shots than asked
    verified: dict[str, float]  # kind -> the reference outputs' largest difference
    seconds: dict[str, float]  # calibrate (own thresholds), samples, refit, export: wall clock


def base_bundle(ws: Workspace, path: Path | None) -> Path:
    """The bundle to adapt: ``path``, else the highest version in artifacts/bundles that is not
    itself adapted to someone (adapting an adapted one would drop that person's shots)."""
    if path is not None:
        return path
    folder = ws.artifacts / "bundles"
    newest(folder)  # the error when there is no bundle at all
    for _, found in reversed(bundle_files(folder)):
        if "adaptation" not in read_manifest(found):
            return found
    raise UserError(f"every bundle in {folder} is adapted to someone; name the base with --bundle (hri export makes one)")


def adapt_recording(ws: Workspace, subject: str, bundle: Bundle, path: Path | None) -> Recording:
    """The person's recording: ``path``, else their newest with calibration blocks and steps of
    each of the bundle's gesture kinds; its layout must be the bundle's."""
    if path is None:
        rec = newest_with(ws, subject, {*CALIBRATION_KINDS, *bundle.kinds}, "adapt")
    else:
        rec = read_recording(path)
        if rec.subject != subject:
            raise UserError(f"{path} is a recording of {rec.subject or 'no subject'}, not of {subject}")
        missing = sorted({*CALIBRATION_KINDS, *bundle.kinds} - {a.kind for a in rec.annotations})
        if missing:
            raise UserError(f"{path} has no {', '.join(missing)} steps; record one with: hri record --subject {subject} --protocol adapt")
    bundle.check_layout(rec.layout.to_dict(), str(rec.path))
    return rec


def training_datasets(ws: Workspace, bundle: Bundle) -> dict[str, datasets.Dataset]:
    """The workspace's datasets of the bundle's heads, those its heads were trained on (by sha256)."""
    trained = bundle.manifest.get("training", {}).get("datasets", {})
    for kind in bundle.kinds:
        path = dataset_path(ws, kind)
        if not path.is_file() or sha256_file(path) != trained.get(kind):
            raise UserError(f"{path} is not the {kind.upper()} dataset {bundle.source} was trained on (hri adapt refits "
                            "on those samples): adapt a bundle exported from this workspace's datasets")
    found = workspace_datasets(ws)
    return {kind: found[kind] for kind in bundle.kinds}


def pick_shots(ds: datasets.Dataset, shots: int, known: list[str]) -> tuple[np.ndarray, dict[str, int]]:
    """The first ``shots`` samples of each gesture in recording order (row indices) and their count
    per gesture; a label the bundle does not know is refused."""
    y = labels(ds)
    unknown = sorted(set(y) - set(known))
    if unknown:
        raise UserError(f"the recording's {ds.kind.upper()} gestures {', '.join(unknown)} are not among the bundle's "
                        f"labels ({', '.join(known)})")
    order = np.argsort(np.asarray(ds.columns.get("start_ns", []), dtype=np.int64), kind="stable")
    taken = {c: [i for i in order if y[i] == c][:shots] for c in known if c != datasets.NONE}  # not-a-gesture is not prompted
    rows = np.sort(np.concatenate([np.asarray(v, dtype=int) for v in taken.values()]))
    return rows, {c: len(v) for c, v in taken.items()}


def cut(rec: Recording, bundle: Bundle, cal: Calibration) -> dict[str, datasets.Dataset]:
    """The recording's gesture samples of the bundle's kinds, cut as its datasets were."""
    mode = bundle.manifest.get("training", {}).get("dataset_mode", "motion")
    if mode not in ("motion", "oracle"):
        raise UserError(f"{bundle.source}'s datasets were labelled by {mode}, not by the prompts of a recording: "
                        "hri adapt needs a bundle trained on prompted recordings")
    spec = FeatureSpec.from_dict(bundle.manifest["feature_spec"], f"{bundle.source}: manifest feature_spec")
    sg, dg = datasets.build([rec], spec, mode, lambda _: cal)
    return {kind: ds for kind, ds in (("sg", sg), ("dg", dg)) if kind in bundle.kinds}


def adapt(ws: Workspace, subject: str, motion: MotionParams, bundle_path: Path | None = None, shots: int = SHOTS,
          recording: Path | None = None, version: str | None = None, key: Any = None, weight: int = 30,
          thresholds: str = "base", on_step: Callable[[str], None] | None = None) -> Adapted:
    """Adapt the base bundle to ``subject`` from their recording (module docstring); ``motion``
    holds the GA's knobs for their own thresholds (``thresholds`` own; with base, the default,
    the base bundle's are kept and nothing but the bundle is written), ``key`` signs the new bundle."""
    say = on_step or (lambda _: None)
    subject = check_subject(subject)
    if shots < 1:
        raise UserError(f"--shots must be at least 1, got {shots}")
    if thresholds not in THRESHOLDS:
        raise UserError(f"--thresholds is {' or '.join(THRESHOLDS)}, got {thresholds!r}")
    if version is not None:
        export.free_version(ws.artifacts / "bundles", version)
    base = base_bundle(ws, bundle_path)
    bundle = load(base)
    if "adaptation" in bundle.manifest:
        raise UserError(f"{base} is adapted to {bundle.manifest['adaptation']['subject']} already: adapt its base bundle "
                        f"(version {bundle.manifest['adaptation']['base']['version']})")
    trained = list(bundle.manifest.get("training", {}).get("subjects", []))
    if subject in trained:
        raise UserError(f"{subject} trained {base} already: adapting needs a person the bundle has not seen")
    rec = adapt_recording(ws, subject, bundle, recording)
    found = training_datasets(ws, bundle)
    seconds = {}

    if thresholds == "own":
        say(f"calibrating {subject} from {rec.path}")
        t = time.perf_counter()
        cal = calibrate([rec], subject, motion)
        seconds["calibrate"] = time.perf_counter() - t
    else:
        cal = bundle_calibration(bundle, rec.layout)

    say("cutting the gestures")
    t = time.perf_counter()
    own = cut(rec, bundle, cal)
    picked, counts, short = {}, {}, {}
    for kind, ds in own.items():
        if not len(ds.x):
            raise UserError(f"{rec.path} gave no {kind.upper()} sample with the thresholds of {cal.subject}")
        rows, counts[kind] = pick_shots(ds, shots, bundle.labels[kind])
        picked[kind] = (ds.x[rows], labels(ds)[rows])
        short[kind] = [c for c, n in counts[kind].items() if n < shots]
    seconds["samples"] = time.perf_counter() - t

    params = TrainParams.from_record(bundle.manifest["training"].get("params", {}), f"{base}: manifest training")
    eta = int(bundle.manifest["feature_spec"]["eta"])
    heads: dict[str, Head] = {}
    t = time.perf_counter()
    for kind, ds in found.items():
        say(f"refitting the {kind.upper()} {bundle.manifest['heads'][kind]['method']} head")
        rows = select(ds, trained)
        heads[kind] = WeightedRefit(weight, params, eta).refit(kind, bundle.manifest["heads"][kind]["method"], ds.x[rows],
                                                               labels(ds)[rows], *picked[kind])
    seconds["refit"] = time.perf_counter() - t

    say("exporting and verifying")
    t = time.perf_counter()
    if thresholds == "own":
        cal_path, kept = keep_calibration(ws, cal)
        cal_sha = sha256_file(cal_path)
    else:
        cal_path, kept, cal_sha = None, None, bundle.manifest["segmentation"].get("calibration_sha256")
    subjects = [*trained, subject]
    training = bundle.manifest["training"]
    record = {"subjects": subjects, "params": training.get("params", {}), "datasets": training["datasets"],
              **({"choice": training["choice"]} if "choice" in training else {})}  # how the base's heads were chosen
    held, notes = export.held_out(found, subjects)
    info = export.manifest_info(found, record, cal, cal_sha, notes)
    info["adaptation"] = {"subject": subject, "method": METHOD, "weight": weight, "shots": shots, "thresholds": thresholds,
                          "base": {"version": bundle.version, "content_sha256": bundle.manifest["content_sha256"]},
                          "recording": {"path": _shown(rec.path, ws.root), "sha256": sha256_file(rec.path)},
                          "samples": counts}
    path, manifest = export.write(ws.artifacts / "bundles", heads, held, info, version, key,
                                  export.evaluation_samples(found, subjects))
    verified = load(path).verify()
    seconds["export"] = time.perf_counter() - t
    return Adapted(path, manifest, base, rec.path, cal_path, kept, counts, short, verified, seconds)


def _shown(path: Path, root: Path) -> str:
    """``path`` relative to the workspace when it is inside it (the manifest travels to the cell PC)."""
    try:
        return str(Path(path).resolve().relative_to(Path(root).resolve()))
    except ValueError:
        return str(path)
