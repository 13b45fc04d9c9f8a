"""The deployed file scored: a bundle's own heads, run in ONNX Runtime as ``hri deploy`` runs them.

``hri eval`` (Table 2) trains models of its own; this scores the heads inside a bundle, so its
figures are those of what the cell PC runs. :func:`score` is the one scoring function of
``hri eval --bundle`` and of ``hri export`` (the manifest's ``evaluation`` field: the exported
graph on the datasets' subjects its heads were not trained on). The samples come from the
workspace's datasets when they were built as the bundle's heads expect (feature spec, eta',
layout), else from the subjects' recordings, segmented with the bundle's thresholds and turned
into feature vectors with the bundle's spec (:func:`pipeline.datasets.build`). The result has
the layout of :mod:`pipeline.evaluation.report` (mode ``bundle``), with the pooled cells besides
the per-subject ones.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from pipeline.bundle import manifest as mf
from pipeline.bundle.load import Bundle
from pipeline.errors import UserError
from pipeline.evaluation.metrics import cell

#: Samples to score: kind -> subject -> (raw feature vectors, true labels).
Samples = dict[str, dict[str, tuple[np.ndarray, np.ndarray]]]


def by_subject(datasets: Mapping[str, Any], subjects: Sequence[str]) -> Samples:
    """Each dataset's samples of each of ``subjects`` that has some, by kind and subject."""
    from pipeline.training import labels, select

    out: Samples = {}
    for kind, ds in datasets.items():
        y = labels(ds)
        out[kind] = {s: (ds.x[rows], y[rows]) for s in subjects if (rows := select(ds, [s])).any()}
    return out


def score(bundle: Bundle, samples: Samples) -> dict[str, Any]:
    """The bundle's heads on ``samples``: :func:`~pipeline.evaluation.metrics.cell` per kind, the
    head's method and subject (``cells``), and of all the subjects' samples together (``pooled``).
    Labels are the head's; a sample of another label counts as wrong."""
    cells: dict[str, dict[str, dict[str, Any]]] = {}
    pooled: dict[str, dict[str, Any]] = {}
    for kind, per_subject in samples.items():
        if not per_subject:
            continue
        method, names = bundle.manifest["heads"][kind]["method"], [str(c) for c in bundle.labels[kind]]
        truth, decided, seconds = [], [], 0.0
        for subject, (x, y) in per_subject.items():
            start = time.perf_counter()
            predicted, _ = bundle.predict(kind, x)
            took = time.perf_counter() - start
            cells.setdefault(kind, {}).setdefault(method, {})[subject] = cell(list(y), list(predicted), names, 0.0, took)
            truth += list(y)
            decided += list(predicted)
            seconds += took
        pooled[kind] = {method: cell(truth, decided, names, 0.0, seconds)}
    return {"cells": cells, "pooled": pooled}


def manifest_figures(scored: dict[str, Any], samples: Samples, trained: Sequence[str]) -> dict[str, Any]:
    """The manifest's ``evaluation`` field: per kind the pooled accuracy, its Wilson interval, n and
    the subjects, with the method said; when no subject is left besides ``trained``, that, and no figure."""
    subjects = sorted({s for per_subject in samples.values() for s in per_subject})
    if not subjects:
        return {"method": f"not evaluated: every subject in the datasets ({','.join(trained)}) trained the heads", "heads": {}}
    heads = {}
    for kind, by_method in scored["pooled"].items():
        (c,) = by_method.values()
        heads[kind] = {"accuracy": c["accuracy"], "wilson": c["wilson"], "n": c["n"], "correct": c["correct"],
                       "subjects": sorted(samples[kind])}
    return {"method": f"bundle heads on held-out subjects {','.join(subjects)}", "heads": heads}


def describe(evaluation: Mapping[str, Any] | None) -> str:
    """A manifest's ``evaluation`` field in one line: the heads' own figures, or an older
    bundle's ``hri eval`` means (of models trained by ``hri eval``, not these heads)."""
    if evaluation and "method" in evaluation:
        figures = [f"{kind.upper()} {100 * h['accuracy']:.1f} % ({100 * h['wilson'][0]:.1f}–{100 * h['wilson'][1]:.1f}, n {h['n']})"
                   for kind, h in ((k, evaluation["heads"][k]) for k in mf.kinds(evaluation["heads"]))]
        return evaluation["method"] + (": " + ", ".join(figures) if figures else "")
    means = [f"{k} {100 * v:.1f} %" for k, v in (evaluation or {}).items() if k.endswith("mean_accuracy")]
    return ", ".join(means) + " (of hri eval's own models, not these heads: an older export)" if means else "none"


def matching_datasets(datasets: Mapping[str, Any], manifest: Mapping[str, Any]) -> bool:
    """Whether ``datasets`` hold every head's kind, built with the bundle's feature spec, eta' and layout."""
    return all(kind in datasets and {**(datasets[kind].meta.get("spec") or {}), "eta": datasets[kind].meta["eta"]} == manifest["feature_spec"]
               and datasets[kind].meta.get("layout") == manifest["layout"] for kind in manifest["heads"])


def bundle_calibration(bundle: Bundle, layout: Any) -> Any:
    """The bundle's segmentation as a calibration :func:`pipeline.datasets.build` segments with: the
    thresholds, w and k_s the live recognizer takes (:func:`~pipeline.runtime.recognizer.segmentation_for`),
    in the order of ``layout``'s motion features (the recordings' own; the manifest's keys are sorted)."""
    from pipeline.runtime.recognizer import segmentation_for
    from pipeline.segmentation.features import feature_names
    from pipeline.segmentation.session import Calibration, MotionParams

    thresholds, w, k_s = segmentation_for(bundle)
    names = feature_names(layout)
    missing = [n for n in names if n not in thresholds]
    if missing:
        raise UserError(f"{bundle.source}'s segmentation has no threshold for {', '.join(missing)}")
    seg = bundle.manifest["segmentation"]
    return Calibration(seg.get("calibration") or bundle.source, names, tuple(float(thresholds[n]) for n in names),
                       MotionParams(w=w, k_s=k_s), float(seg.get("calibration_error") or 0.0), (), ())


def from_recordings(ws: Any, bundle: Bundle, subjects: Sequence[str], on_progress: Callable[[int], None] | None = None) -> Samples:
    """The subjects' samples cut from their recordings as the bundle's datasets were (the training
    record's segmentation mode; motion: with the bundle's thresholds) and vectors of the bundle's
    spec; ``on_progress(total)`` after each of the ``total`` recordings."""
    from pipeline import datasets
    from pipeline.features.spec import FeatureSpec
    from pipeline.recording.select import gesture_recordings

    mode = bundle.manifest.get("training", {}).get("dataset_mode", "motion")
    if mode not in ("motion", "oracle"):
        raise UserError(f"{bundle.source}'s datasets were labelled by {mode}: build the workspace's datasets as its heads "
                        "expect (hri dataset build) to evaluate it")
    spec = FeatureSpec.from_dict(bundle.manifest["feature_spec"], f"{bundle.source}: manifest feature_spec")
    recs = gesture_recordings(ws, list(subjects))
    for rec in recs:
        bundle.check_layout(rec.layout.to_dict(), str(rec.path))
    calibration = bundle_calibration(bundle, recs[0].layout) if mode == "motion" else None
    none = mode == "motion" and any(datasets.NONE in labels for labels in bundle.labels.values())
    tick = (lambda: on_progress(len(recs))) if on_progress else None
    sg, dg = datasets.build(recs, spec, mode, (lambda _: calibration) if calibration else None, tick, none=none)
    return by_subject({kind: ds for kind, ds in (("sg", sg), ("dg", dg)) if kind in bundle.kinds}, subjects)


@dataclass(frozen=True)
class Testable:
    """Where a bundle's test samples come from in a workspace: its datasets, when built as the
    bundle's heads expect (``datasets``), else its recordings (``datasets`` None); and whose there are."""

    datasets: dict[str, Any] | None
    subjects: list[str]
    holding: str  # where the subjects are, for an unknown subject's error


def testable(ws: Any, bundle: Bundle) -> Testable:
    """The workspace's datasets if they match the bundle (:func:`matching_datasets`), else its recordings."""
    from pipeline.artifacts import dataset_subjects, find_datasets

    found = find_datasets(ws)
    if matching_datasets(found, bundle.manifest):
        return Testable(found, dataset_subjects(found), "in the datasets")
    return Testable(None, ws.subjects(), "under recordings/")


def samples_of(ws: Any, bundle: Bundle, where: Testable, subjects: Sequence[str],
               on_progress: Callable[[int], None] | None = None) -> tuple[Samples, str]:
    """The subjects' samples from ``where`` and a note saying where they come from."""
    if where.datasets is not None:
        return by_subject(where.datasets, subjects), "the workspace's datasets (built with the bundle's feature spec, eta' and layout)"
    return (from_recordings(ws, bundle, subjects, on_progress),
            "the subjects' recordings, segmented as the bundle's datasets were (its thresholds), feature vectors of its spec")


def training_subjects(bundle: Bundle, among: Sequence[str] | None = None) -> list[str]:
    """The subjects whose samples trained the bundle's heads (its manifest's), those of ``among`` if given."""
    trained = list(bundle.manifest.get("training", {}).get("subjects", []))
    return trained if among is None else [s for s in among if s in trained]


def evaluate(bundle: Bundle, samples: Samples, source: str) -> dict[str, Any]:
    """The report's result (mode ``bundle``, see :mod:`pipeline.evaluation.report`) of the bundle's
    heads on ``samples`` (taken from ``source``, said in the notes)."""
    trained = training_subjects(bundle)
    subjects = sorted({s for per_subject in samples.values() for s in per_subject})
    seen = training_subjects(bundle, subjects)
    sha = bundle.manifest["content_sha256"]
    notes = [f"bundle {bundle.version} ({bundle.source}, sha256 {sha[:16]}…): "
             + ", ".join(f"{k.upper()} {h['method']}" for k, h in bundle.manifest["heads"].items())
             + " heads run in ONNX Runtime as hri deploy runs them; no model is trained", f"samples: {source}"]
    if seen:
        notes.append(f"{','.join(seen)} trained the bundle's heads: their figures are training figures")
    return {"mode": "bundle", "train_subjects": trained, "subjects": subjects,
            "bundle": {"path": bundle.source, "version": bundle.version, "content_sha256": sha},
            **score(bundle, samples), "notes": notes}


def report_name(version: str) -> str:
    return f"eval-bundle-{version}"


def report_outputs(folder: Path, version: str) -> list[Path]:
    """What a run of :func:`write_reports` for bundle ``version`` replaces."""
    return [folder / f"{report_name(version)}{suffix}" for suffix in (".md", ".json")]


def write_reports(result: dict[str, Any], folder: Path) -> tuple[str, Path]:
    """``eval-bundle-<version>.md`` and ``.json`` under ``folder``; the Markdown text and its path."""
    from pipeline.evaluation import report
    from pipeline.fileio import write_atomic, write_json

    text = report.markdown(result)
    name = report_name(result["bundle"]["version"])
    md = write_atomic(folder / f"{name}.md", lambda tmp: tmp.write_text(text))
    write_json(folder / f"{name}.json", result)
    return text, md
