"""Calibrations and datasets made from a workspace's recordings.

What ``hri calibrate`` and ``hri dataset build`` do, and what ``hri train`` makes with the same
functions when a workspace holds recordings but no datasets yet (:func:`training_steps`), so
``hri record`` then ``hri train`` works and a second ``hri train`` builds nothing.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from functools import partial
from pathlib import Path

from pipeline import datasets
from pipeline.artifacts import KINDS, build_calibrations, dataset_path, find_datasets
from pipeline.errors import UserError
from pipeline.features.spec import FeatureSpec, layout_spec
from pipeline.params import Params
from pipeline.recording.reader import Recording, read_recording
from pipeline.recording.select import gesture_recordings, newest_with
from pipeline.segmentation.session import CALIBRATION_KINDS, Calibration, MotionParams, calibrate, calibrate_by_count
from pipeline.history import keeping
from pipeline.segmentation.store import calibration_outputs, calibration_path, save_calibration
from pipeline.workspace import Workspace



def motion_params(p: Params, w: int | None = None, k_s: float | None = None, population: int | None = None,
                  mutation: float | None = None, generations: int | None = None, seed: int | None = None,
                  min_dynamic_s: float = 0.0) -> MotionParams:
    """The window and GA knobs: these options (None: not given) over params.yaml's segmentation section."""
    return MotionParams(p.pick(w, "segmentation.w"), p.pick(k_s, "segmentation.k_s"), p.pick(population, "segmentation.ga.population"),
                        p.pick(mutation, "segmentation.ga.mutation"), p.pick(generations, "segmentation.ga.generations"),
                        p.pick(seed, "segmentation.ga.seed"), min_dynamic_s=min_dynamic_s)


def calibration_owners(p: Params, subject: str) -> list[str]:
    """Whose calibration blocks make ``subject``'s calibration by default: params.yaml's
    subjects.experts for its dataset.calibration name (experts), else the subject's own."""
    return p.get("subjects.experts") if subject == p.get("dataset.calibration") else [subject]


def make_calibration(ws: Workspace, subject: str, motion: MotionParams, owners: Sequence[str],
                     recordings: Sequence[Path] = (), blocks: int | None = None,
                     w_range: tuple[int, int] | None = None, plot: bool = False) -> tuple[Calibration, Path, str | None]:
    """Fit and save the calibration named ``subject`` (with ``plot`` its convergence PNG too): from
    ``recordings`` when given, else from the newest calibration blocks of each of ``owners``
    (pooled), or with ``blocks`` (block-count fitness) from every recording of theirs. Returns the
    calibration, its path, and what it replaced (:meth:`~pipeline.history.Kept.line`; the
    previous files are kept)."""
    if recordings:
        recs = [read_recording(path) for path in recordings]
    elif blocks is not None:
        recs = [read_recording(path) for s in owners for path in ws.subject_recordings(s)]
        if not recs:
            raise UserError(f"no recordings of {', '.join(owners)} under {ws.recordings}")
    else:
        recs = [newest_with(ws, s, set(CALIBRATION_KINDS)) for s in owners]
    cal = calibrate(recs, subject, motion) if blocks is None else calibrate_by_count(recs, subject, blocks, motion, w_range)
    return cal, *keep_calibration(ws, cal, plot)


def keep_calibration(ws: Workspace, cal: Calibration, plot: bool = False) -> tuple[Path, str | None]:
    """Save ``cal`` as its subject's calibration, keeping the files it replaces: its path and what
    it replaced (:meth:`~pipeline.history.Kept.line`)."""
    with keeping(ws.root, "calibrate", calibration_outputs(ws, cal.subject)) as kept:
        out = save_calibration(ws, cal, plot)
    return out, kept.line()


@dataclass(frozen=True)
class DatasetOptions:
    """``hri dataset build``'s choices; None: params.yaml's dataset section (and for the subjects:
    every subject under recordings/)."""

    subjects: Sequence[str] | None = None
    segmentation: str | None = None
    order: Sequence[str] | None = None  # the DG labels of segmentation order
    calibration: Path | None = None  # one calibration file for every subject
    shared: str | None = None  # else the calibration named so (dataset.calibration; own: each subject's)
    sg: Sequence[str] | None = None
    dg: str | None = None
    eta: int | str | None = None
    none: bool | None = None


@dataclass(frozen=True)
class DatasetPlan:
    """What a dataset build reads and how, checked before the features are computed."""

    recordings: list[Recording]
    spec: FeatureSpec
    segmentation: str
    calibrations: Callable[[str], Calibration]
    order: tuple[str, ...]
    none: bool


def plan_datasets(ws: Workspace, p: Params, options: DatasetOptions = DatasetOptions()) -> DatasetPlan:
    """The recordings (of ``options.subjects``, else every subject recorded), the feature spec fitted
    to their layout (:func:`~pipeline.features.spec.layout_spec`; ``--sg``/``--dg`` kept as given),
    the segmentation and the calibrations of a dataset build."""
    segmentation = p.pick(options.segmentation, "dataset.segmentation")
    if (options.order is not None) != (segmentation == "order"):
        raise UserError("--order goes with --segmentation order, and --segmentation order needs --order")
    configured = FeatureSpec.from_dict({"sg": list(p.pick(options.sg, "dataset.sg")), "dg": p.pick(options.dg, "dataset.dg"),
                                        "eta": p.pick(options.eta, "dataset.eta")}, "options")
    subjects = ws.subjects() if options.subjects is None else list(options.subjects)
    if not subjects:
        raise UserError(f"no recordings under {ws.recordings} (make one with: hri record --subject ID, or hri recordings import)")
    calibrations = build_calibrations(ws, segmentation, options.calibration, options.shared or p.get("dataset.calibration"),
                                      p.get("subjects.experts"))  # before the recordings are read: a missing file is cheap to find
    recs = gesture_recordings(ws, subjects, steps=segmentation != "order")
    explicit = [kind for kind, given in (("sg", options.sg), ("dg", options.dg)) if given is not None]
    none = p.get("dataset.none") and segmentation == "motion" if options.none is None else options.none
    return DatasetPlan(recs, layout_spec(recs[0].layout, configured, explicit), segmentation, calibrations,
                       tuple(options.order or ()), none)


@dataclass(frozen=True)
class Built:
    """What a dataset build wrote (each dataset with its path), the kinds it did not write for want
    of samples (with why), and what it replaced (:meth:`~pipeline.history.Kept.line`)."""

    written: list[tuple[datasets.Dataset, Path]]
    empty: list[tuple[str, str]]
    kept: str | None


def build_datasets(ws: Workspace, plan: DatasetPlan, on_progress: Callable[[], None] | None = None) -> Built:
    """Compute the plan's datasets and write those with samples to artifacts/datasets/. A kind with
    none is not written, and the previous files of both kinds are kept (:func:`~pipeline.history.keeping`):
    an older file of a kind not written is moved aside, never read with the new one."""
    built = datasets.build(plan.recordings, plan.spec, plan.segmentation, plan.calibrations, on_progress, plan.order, plan.none)
    if not any(len(ds.x) for ds in built):
        raise UserError("the recordings gave no samples of either kind; nothing written")
    written, empty = [], []
    with keeping(ws.root, "dataset-build", [dataset_path(ws, k) for k in KINDS]) as kept:
        for ds in built:
            if len(ds.x):
                written.append((ds, datasets.write(ds, dataset_path(ws, ds.kind))))
            else:
                empty.append((ds.kind, _why_empty(plan, ds.kind)))
    return Built(written, empty, kept.line())


def _why_empty(plan: DatasetPlan, kind: str) -> str:
    if plan.segmentation == "order":
        return "--segmentation order labels dynamic blocks only"
    steps = any(a.kind == kind for r in plan.recordings for a in r.annotations)
    return f"no {kind.upper()} step gave a block" if steps else f"the recordings have no {kind.upper()} steps"


@dataclass(frozen=True)
class Step:
    """One thing ``hri train`` makes before it trains: the line it says, and the work."""

    says: str
    run: Callable[[], object]


def training_steps(ws: Workspace, p: Params) -> list[Step]:
    """What a workspace holding recordings but no datasets needs before training, as ``hri calibrate``
    and a plain ``hri dataset build`` make it: the calibration the datasets are segmented with unless
    it exists (params.yaml's dataset.calibration from subjects.experts; when those are not all
    recorded, each recorded subject's own), then the datasets. Nothing when there are datasets
    (or no recordings)."""
    recorded = ws.subjects()
    if not recorded or find_datasets(ws):
        return []
    name, experts = p.get("dataset.calibration"), p.get("subjects.experts")
    shared, note, steps = None, "", []
    if p.get("dataset.segmentation") != "oracle":
        if name != "own" and not set(experts) <= set(recorded):
            shared, note = "own", (f" with params.yaml dataset.calibration: own, each subject's own calibration, "
                                   f"as subjects.experts {', '.join(experts)} are not all recorded")
        motion = motion_params(p)
        for subject in [name] if name != "own" and shared is None else recorded:
            path = calibration_path(ws, subject)
            if not path.is_file():
                owners = calibration_owners(p, subject)
                steps.append(Step(f"no calibration {subject} yet: making {path} from the calibration blocks of "
                                  f"{', '.join(owners)} (hri calibrate --subject {subject}) ...",
                                  partial(make_calibration, ws, subject, motion, owners)))
    options = DatasetOptions(shared=shared)
    steps.append(Step(f"no datasets yet: building them from {', '.join(recorded)} (hri dataset build{note}) ...",
                      lambda: build_datasets(ws, plan_datasets(ws, p, options))))
    return steps
