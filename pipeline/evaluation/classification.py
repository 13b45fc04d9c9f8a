"""Table 2 and leave-subject-out: train heads on some subjects, test on each subject.

``table2`` follows the paper's protocol: train on the experts (A, B), test on every
subject. The experts' training uses their odd repetitions and their test the even ones,
so no sample is both, composed gestures included; the other subjects are tested on every
repetition. Early stopping
holds out part of the *training* samples (the paper's validation set included the test
subjects; hri's does not). ``leave_subject_out`` trains on all other subjects for each one.
The baselines (random forest on the SG vector and on the DG window statistics, 1-NN DTW and MiniRocket for DGs) run in the same
call on the same split, and MLP and SVM are compared sample by sample (exact McNemar).
Both score the paper's sessions: the samples of shift sessions (``none``: blocks of work, not a
gesture; ``command``: a gesture given between work) are left out, and a note says how many;
what they do live is measured on streams (hri eval stream, bench/stream.py).
"""

from __future__ import annotations

import time
from collections.abc import Callable, Mapping, Sequence
from typing import Any

import numpy as np

from pipeline.datasets import Dataset
from pipeline.evaluation.metrics import cell, composed_accuracy, mcnemar
from pipeline.training import BASELINES, METHODS, Head, TrainParams, fit_head, labels, of_parity, select, takes

Composed = dict[str, tuple[np.ndarray, np.ndarray, list[tuple[str, str]], np.ndarray]]  # subject -> (dg_x, sg_x, pairs, repetitions)


def _methods(kind: str, methods: Sequence[str], baselines: bool) -> tuple[str, ...]:
    """The heads the kind takes (the DG-only ones for DGs alone: ``--methods mlp,cnn`` on SG and DG
    datasets), then the baselines not among them (rf is both)."""
    heads = tuple(m for m in methods if takes(kind, m))
    return tuple(dict.fromkeys(heads + (BASELINES[kind] if baselines else ())))


def _test(head: Head, x: np.ndarray, y: np.ndarray, all_labels: list[str]) -> tuple[dict[str, Any], np.ndarray]:
    """The cell's scores and which samples the head got right."""
    t = time.perf_counter()
    pred = head.predict(x)
    return cell(list(y), list(pred), all_labels, head.fit_seconds, time.perf_counter() - t), pred == y


def _key(kind: str, method: str, train_subjects: Sequence[str] | None, train_parity: str | None) -> tuple:
    """A fitted head's identity: heads trained on the same samples are fitted once."""
    return kind, method, tuple(train_subjects or ()), train_parity


def _paired(right: dict[str, dict[str, np.ndarray]], unseen: set[str]) -> dict[str, Any]:
    """MLP against SVM (exact McNemar) per subject and pooled over the subjects not trained on."""
    mlp, svm = right.get("mlp", {}), right.get("svm", {})
    subjects = [s for s in mlp if s in svm]
    out = {s: mcnemar(mlp[s], svm[s]) for s in subjects}
    pooled = [s for s in subjects if s in unseen]
    if pooled:
        out["unseen"] = mcnemar(np.concatenate([mlp[s] for s in pooled]), np.concatenate([svm[s] for s in pooled]))
    return out


def _composed(heads: dict[tuple[str, str], Head], data: tuple, method: str, parity: str | None) -> dict[str, Any] | None:
    """Composed-gesture accuracy of ``method``'s two heads on the repetitions of ``parity``."""
    dg_x, sg_x, pairs, repetitions = data
    keep = of_parity(repetitions, parity)
    pairs = [p for p, k in zip(pairs, keep) if k]
    if not pairs or ("dg", method) not in heads or ("sg", method) not in heads:
        return None
    predicted = list(zip(heads[("dg", method)].predict(dg_x[keep]), heads[("sg", method)].predict(sg_x[keep])))
    return composed_accuracy(pairs, predicted)


def run(datasets: Mapping[str, Dataset], splits: Sequence[tuple[str, list[str] | None, str | None, str | None]],
        params: TrainParams = TrainParams(), baselines: bool = True, composed: Composed | None = None,
        on_progress: Callable[[str, int], None] | None = None, methods: Sequence[str] = METHODS) -> dict[str, Any]:
    """``datasets`` by kind (sg, dg: either or both); each split is (test subject, training
    subjects, training parity, test parity); ``methods`` are the heads besides the baselines.
    ``on_progress(what, total)`` is called before each head is fitted and after each subject
    is tested: ``total`` times in all."""
    total = len({_key(kind, method, train_subjects, train_parity) for _, train_subjects, train_parity, _ in splits
                 for kind in datasets for method in _methods(kind, methods, baselines)}) + len(splits)
    cells: dict[str, dict[str, dict[str, Any]]] = {kind: {} for kind in datasets}
    right: dict[str, dict[str, dict[str, np.ndarray]]] = {kind: {} for kind in datasets}
    unseen: set[str] = set()
    comp: dict[str, dict[str, Any]] = {}
    cache: dict[tuple, Head] = {}
    for subject, train_subjects, train_parity, test_parity in splits:
        if subject not in (train_subjects or ()):
            unseen.add(subject)
        heads: dict[tuple[str, str], Head] = {}
        for kind, ds in datasets.items():
            y_all = labels(ds)
            names = sorted(set(y_all))
            train = select(ds, train_subjects, train_parity)
            test = select(ds, [subject], test_parity)
            for method in _methods(kind, methods, baselines):
                key = _key(kind, method, train_subjects, train_parity)
                if key not in cache:
                    if on_progress:
                        on_progress(f"train {kind.upper()} {method} on {','.join(train_subjects or [])}", total)
                    cache[key] = fit_head(kind, method, ds.x[train], y_all[train], params, ds.meta.get("eta", 42))
                heads[(kind, method)] = cache[key]
                if test.any():
                    cells[kind].setdefault(method, {})[subject], right[kind].setdefault(method, {})[subject] = _test(
                        cache[key], ds.x[test], y_all[test], names)
        if composed and subject in composed:
            for method in METHODS:
                acc = _composed(heads, composed[subject], method, test_parity)
                if acc:
                    comp.setdefault(method, {})[subject] = acc
        if on_progress:
            on_progress(f"tested {subject}", total)
    return {"cells": cells, "composed": comp, "paired": {k: _paired(r, unseen) for k, r in right.items()},
            "params": vars(params)}


SHIFT_ORIGINS = ("work", "command", "transition")  # none samples and shift commands (pipeline.datasets)


def paper_sessions(datasets: Mapping[str, Dataset]) -> tuple[dict[str, Dataset], list[str]]:
    """The datasets without the samples of shift sessions, and a note per kind that had some."""
    out, notes = {}, []
    for kind, ds in datasets.items():
        origin = np.asarray(ds.columns.get("origin", [""] * len(ds.x)), dtype=object)
        left = {o: int((origin == o).sum()) for o in SHIFT_ORIGINS}
        keep = ~np.isin(origin, SHIFT_ORIGINS)
        out[kind] = ds if keep.all() else ds.rows(keep)
        if not keep.all():
            notes.append(f"{kind.upper()}: the {left['work'] + left['transition']} none samples (blocks of work and transitions, "
                         f"not a gesture) and {left['command']} commands of shift sessions are left out: the table scores the "
                         "paper's sessions and classes")
    return out, notes


def _everyone(datasets: Mapping[str, Dataset]) -> list[str]:
    return sorted({s for ds in datasets.values() for s in ds.columns.get("subject", [])})


def table2(datasets: Mapping[str, Dataset], train: Sequence[str] = ("A", "B"), subjects: Sequence[str] | None = None,
           **kw: Any) -> dict[str, Any]:
    datasets, notes = paper_sessions(datasets)
    subjects = list(subjects or _everyone(datasets))
    splits = [(s, list(train), "odd", "even" if s in train else None) for s in subjects]
    return {"mode": "table2", "train_subjects": list(train), "subjects": subjects, **run(datasets, splits, **kw), "notes": notes}


def leave_subject_out(datasets: Mapping[str, Dataset], subjects: Sequence[str] | None = None, **kw: Any) -> dict[str, Any]:
    datasets, notes = paper_sessions(datasets)
    everyone = _everyone(datasets)
    subjects = list(subjects or everyone)
    splits = [(s, [o for o in everyone if o != s], None, None) for s in subjects]
    return {"mode": "leave-subject-out", "train_subjects": "all others", "subjects": subjects, **run(datasets, splits, **kw),
            "notes": notes}
