"""Choosing a kind's head by a nested leave-subject-out on the training subjects only.

``hri train --model auto``: for each storable method the kind takes, each training subject in
turn is tested on heads trained on the other training subjects; the method with the best
pooled accuracy is the one trained on all of them and exported. The subjects the bundle is
later scored on (``hri eval --bundle``, the manifest's evaluation) take no part in the choice,
so its figures stay a test of the chosen head.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Mapping, Sequence
from typing import Any

import numpy as np

from pipeline.datasets import Dataset
from pipeline.errors import UserError
from pipeline.evaluation.classification import paper_sessions
from pipeline.training import STORABLE, TrainParams, fit_head, labels, select, takes

Progress = Callable[[str, int], None]


def candidates(kind: str) -> tuple[str, ...]:
    """The methods of :data:`~pipeline.training.STORABLE` that ``kind`` takes
    (:func:`~pipeline.training.takes`: cnn and rocket are for DG series), in that order."""
    return tuple(m for m in STORABLE if takes(kind, m))


def _paper(ds: Dataset) -> Dataset:
    """``ds`` without the samples of shift sessions, as hri eval's leave-subject-out scores."""
    return paper_sessions({ds.kind: ds})[0][ds.kind]


class HeadChoice:
    """The head method of one kind chosen by nested leave-subject-out (scikit-learn style: the
    settings here, the data in :meth:`fit`, the results in attributes ending with ``_``).

    ``candidates`` defaults to :func:`candidates` of the dataset's kind; ``eta`` is the frames of
    a DG vector. After :meth:`fit`: ``winner_``, ``scores_`` (method -> pooled accuracy),
    ``per_subject_`` (method -> subject -> accuracy), ``folds_`` ((tested subjects, training
    subjects) of each fold, read from the rows used), ``subjects_`` and ``seconds_``.

    The score is the accuracy pooled over the folds' samples (correct / tested), not a mean of
    the subjects' accuracies: every sample counts the same, as it does for a new person's
    gestures, and a subject with few samples cannot swing the choice. A tie goes to the earlier
    candidate (STORABLE's order: the paper's MLP first).
    """

    def __init__(self, candidates: Sequence[str] | None = None, params: TrainParams = TrainParams(), eta: int = 42):
        self.candidates = candidates
        self.params = params
        self.eta = eta

    def folds(self, ds: Dataset, subjects: Sequence[str]) -> list[str]:
        """The training subjects that have samples of the paper's sessions: one fold each; refuses fewer than two."""
        held = set(_paper(ds).columns.get("subject", []))
        out = [s for s in dict.fromkeys(subjects) if s in held]
        if len(out) < 2:
            raise UserError(f"--model auto chooses by leave-subject-out on the training subjects, which needs at least two "
                            f"with {ds.kind.upper()} samples, got {', '.join(out) or 'none'}: give at least two subjects (--subjects A,B)")
        return out

    def methods(self, kind: str) -> tuple[str, ...]:
        return tuple(self.candidates) if self.candidates is not None else candidates(kind)

    def fit(self, ds: Dataset, subjects: Sequence[str], on_progress: Progress | None = None) -> HeadChoice:
        """Score every candidate on ``ds`` (one kind) by leave-one-out over ``subjects``;
        ``on_progress(what, total)`` after each fold (total: candidates x folds)."""
        t = time.perf_counter()
        ds = _paper(ds)
        folds = self.folds(ds, subjects)
        methods = self.methods(ds.kind)
        y, subject = labels(ds), np.asarray(ds.columns["subject"], dtype=object)
        total = len(methods) * len(folds)
        self.folds_ = []
        self.per_subject_, self.scores_ = {}, {}
        for method in methods:
            correct = tested = 0
            for held in folds:
                train = select(ds, [s for s in folds if s != held])
                test = select(ds, [held])
                if method == methods[0]:
                    self.folds_.append((sorted(set(subject[test])), sorted(set(subject[train]))))
                head = fit_head(ds.kind, method, ds.x[train], y[train], self.params, self.eta)
                right = int((head.predict(ds.x[test]) == y[test]).sum())
                self.per_subject_.setdefault(method, {})[held] = right / int(test.sum())
                correct, tested = correct + right, tested + int(test.sum())
                if on_progress:
                    on_progress(f"{ds.kind.upper()} {method}: tested {held}", total)
            self.scores_[method] = correct / tested
        self.winner_ = max(methods, key=lambda m: self.scores_[m])  # max keeps the first of equals
        self.subjects_ = folds
        self.seconds_ = time.perf_counter() - t
        return self

    @property
    def margin_(self) -> tuple[str, float] | None:
        """The runner-up and how far the winner is ahead of it (accuracy); None with one candidate."""
        others = [m for m in self.scores_ if m != self.winner_]
        if not others:
            return None
        second = max(others, key=lambda m: self.scores_[m])
        return second, self.scores_[self.winner_] - self.scores_[second]

    def record(self) -> dict[str, Any]:
        """The choice as the training record and the bundle manifest keep it."""
        return {"winner": self.winner_, "scores": dict(self.scores_), "per_subject": dict(self.per_subject_),
                "subjects": list(self.subjects_), "seconds": self.seconds_}


def choose(datasets: Mapping[str, Dataset], subjects: Sequence[str], params: TrainParams = TrainParams(),
           on_progress: Progress | None = None) -> dict[str, HeadChoice]:
    """A fitted :class:`HeadChoice` per kind of ``datasets``; ``on_progress(what, total)`` after
    each fold of all kinds together."""
    choices = {kind: HeadChoice(params=params, eta=ds.meta.get("eta", 42)) for kind, ds in datasets.items()}
    total = sum(len(c.methods(kind)) * len(c.folds(datasets[kind], subjects)) for kind, c in choices.items())
    tick = (lambda what, _: on_progress(what, total)) if on_progress else None
    return {kind: c.fit(datasets[kind], subjects, tick) for kind, c in choices.items()}


def describe(choice: Mapping[str, Any]) -> str:
    """One line of a record's or manifest's choice: each kind's winner, its score and the runner-up's."""
    parts = []
    rank = {m: i for i, m in enumerate(STORABLE)}  # a manifest's keys come sorted by name: ties go by STORABLE's order again
    for kind in sorted(choice, key=lambda k: (k != "sg", k)):  # SG first, as everywhere
        c = choice[kind]
        scores = c["scores"]
        others = sorted((m for m in scores if m != c["winner"]), key=lambda m: (-scores[m], rank.get(m, len(rank))))
        parts.append(f"{kind.upper()} {c['winner']} {100 * scores[c['winner']]:.1f} %"
                     + (f" (then {others[0]} {100 * scores[others[0]]:.1f} %)" if others else ""))
    subjects = sorted({s for c in choice.values() for s in c.get("subjects", [])})
    return "; ".join(parts) + f", nested leave-subject-out on {','.join(subjects)}"
