"""k-shot leave-subject-out: how much a few samples of the new person help each adaptation.

For each held-out subject and seed, a base head (``method``, that seed) is trained on every
other subject, as :func:`pipeline.evaluation.classification.leave_subject_out` does (the same
paper sessions: shift sessions' samples left out). A pool of ``max(ks)`` samples per class is
drawn from the held-out subject (seeded by the seed and the subject); k = 1, 3, 5 take the
first k of each class's pool (nested), each adaptation is fitted on them, and every k, k = 0
(the base head) included, is tested on the subject's samples outside the pool: the shots are
never tested on and the test set is the same for every k. A subject with a class of no more
than ``max(ks)`` samples is skipped (no test sample would be left for that class).
"""

from __future__ import annotations

import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import replace
from typing import Any, Protocol

import numpy as np

from pipeline.datasets import Dataset
from pipeline.evaluation.classification import paper_sessions
from pipeline.training import Head, TrainParams, fit_head, labels, select

KS = (0, 1, 3, 5)


class Adaptation(Protocol):
    """What is measured: adapted from the base head, its training samples and the shots (pipeline.adaptation)."""

    def fit(self, base: Head, x_train: np.ndarray, y_train: np.ndarray, shots_x: np.ndarray,
            shots_y: np.ndarray) -> Adaptation: ...

    def predict(self, x: np.ndarray) -> np.ndarray: ...


def draw(y: np.ndarray, ks: Sequence[int], rng: np.random.Generator) -> tuple[dict[int, np.ndarray], np.ndarray]:
    """The shots of each k (indices into ``y``, k per class, nested across k) and the test indices
    (every sample outside the ``max(ks)`` pool), both sorted."""
    y = np.asarray(y, dtype=object)
    pool = [rng.permutation(np.flatnonzero(y == c))[:max(ks)] for c in sorted(set(y))]
    shots = {k: np.sort(np.concatenate([p[:k] for p in pool]).astype(int)) for k in ks}
    return shots, np.setdiff1d(np.arange(len(y)), np.concatenate(pool))


def _too_few(y: np.ndarray, kmax: int) -> str | None:
    fewest = min(int((y == c).sum()) for c in set(y))
    return f"{fewest} samples in its smallest class" if fewest <= kmax else None


def k_shot_loso(ds: Dataset, method: str, adaptations: Mapping[str, Callable[[TrainParams], Adaptation]],
                subjects: Sequence[str] | None = None, ks: Sequence[int] = KS, seeds: Sequence[int] = (0, 1, 2),
                params: TrainParams = TrainParams(),
                on_progress: Callable[[str], None] | None = None) -> dict[str, Any]:
    """Accuracy of each adaptation (``name -> make(params)``) for each k, per subject and pooled,
    one value per seed; the seconds of each base fit and each adaptation."""
    ds = paper_sessions({ds.kind: ds})[0][ds.kind]
    y_all, subj = labels(ds), np.asarray(ds.columns.get("subject", []), dtype=object)
    everyone = sorted(set(subj))
    subjects = list(subjects or everyone)
    skipped = {s: why for s in subjects if (why := _too_few(y_all[subj == s], max(ks)))}
    tested = [s for s in subjects if s not in skipped]
    acc = {a: {k: {s: [] for s in tested} for k in ks} for a in adaptations}
    pooled: dict[str, dict[int, list[float]]] = {a: {k: [] for k in ks} for a in adaptations}
    seconds: dict[str, list[float]] = {"base": [], **{a: [] for a in adaptations}}
    n_test: dict[str, int] = {}
    for seed in seeds:
        p = replace(params, seed=seed)
        right = {a: {k: 0 for k in ks} for a in adaptations}
        for s in tested:
            if on_progress:
                on_progress(f"seed {seed}: {s}")
            train = select(ds, [o for o in everyone if o != s])
            x_train, y_train = ds.x[train], y_all[train]
            base = fit_head(ds.kind, method, x_train, y_train, p, ds.meta.get("eta", 42))
            seconds["base"].append(base.fit_seconds)
            rows = np.flatnonzero(subj == s)
            shots, test = draw(y_all[rows], ks, np.random.default_rng([seed, *s.encode()]))
            n_test[s] = len(test)
            x_test, y_test = ds.x[rows[test]], y_all[rows[test]]
            for name, make in adaptations.items():
                for k in ks:
                    t = time.perf_counter()
                    adapted = make(p).fit(base, x_train, y_train, ds.x[rows[shots[k]]], y_all[rows[shots[k]]])
                    if k:
                        seconds[name].append(time.perf_counter() - t)
                    ok = int((adapted.predict(x_test) == y_test).sum())
                    acc[name][k][s].append(ok / len(test))
                    right[name][k] += ok
        for name in adaptations:
            for k in ks:
                pooled[name][k].append(right[name][k] / sum(n_test.values()))
    return {"kind": ds.kind, "method": method, "ks": list(ks), "seeds": list(seeds), "subjects": tested,
            "skipped": skipped, "n_test": n_test, "seconds": seconds,
            "results": {a: {k: {"per_subject": acc[a][k], "pooled": pooled[a][k]} for k in ks} for a in adaptations}}
