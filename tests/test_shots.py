"""k-shot leave-subject-out (pipeline.evaluation.shots) and the adaptations (pipeline.adaptation)."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from pipeline.adaptation import WeightedRefit
from pipeline.datasets import Dataset
from pipeline.evaluation.classification import leave_subject_out
from pipeline.evaluation.shots import draw, k_shot_loso
from pipeline.training import TrainParams, fit_head

PARAMS = TrainParams(sg_hidden=(8,), max_iter=200)
CLASSES = ["a", "b", "c"]


def _subject(rng: np.random.Generator, n: int, shift: float) -> tuple[np.ndarray, np.ndarray]:
    """``n`` samples per class: class c around 2c on feature 0, ``shift`` added to feature 0."""
    y = np.repeat(CLASSES, n)
    x = rng.normal(0.0, 0.3, (len(y), 4))
    x[:, 0] += 2.0 * np.repeat(np.arange(len(CLASSES)), n) + shift
    return x, y.astype(object)


def _dataset(shifts: dict[str, float], n: int = 12, seed: int = 0) -> Dataset:
    rng = np.random.default_rng(seed)
    xs, ys, subjects = [], [], []
    for s, shift in shifts.items():
        x, y = _subject(rng, n, shift)
        xs.append(x)
        ys += list(y)
        subjects += [s] * len(y)
    return Dataset("sg", tuple(f"f{i}" for i in range(4)), np.concatenate(xs),
                   {"label": ys, "subject": subjects, "repetition": [0] * len(ys)}, {"eta": 0})


@settings(max_examples=50, deadline=None)
@given(counts=st.lists(st.integers(6, 12), min_size=2, max_size=5), seed=st.integers(0, 2**16))
def test_the_shots_are_never_tested_and_the_test_is_the_same_for_every_k(counts, seed):
    y = np.concatenate([[f"c{i}"] * n for i, n in enumerate(counts)]).astype(object)
    shots, test = draw(y, (0, 1, 3, 5), np.random.default_rng(seed))
    pool = shots[5]
    assert not set(pool) & set(test)
    assert sorted([*pool, *test]) == list(range(len(y)))  # the pool and the test are everything
    for k, few in shots.items():
        assert set(few) <= set(pool)  # nested: k's shots are within the 5-shot pool
        assert all((y[few] == c).sum() == k for c in set(y))
    assert set(shots[1]) <= set(shots[3]) <= set(shots[5])


class _Spy:
    """The base head, remembering the shots it was given and the samples it was asked about."""

    seen: list[tuple[np.ndarray, np.ndarray]] = []

    def fit(self, base, x_train, y_train, shots_x, shots_y):
        self.base, self.shots = base, shots_x
        return self

    def predict(self, x):
        _Spy.seen.append((self.shots, x))
        return self.base.predict(x)


def test_in_k_shot_loso_no_shot_is_ever_tested():
    _Spy.seen.clear()
    k_shot_loso(_dataset({"A": 0.0, "B": 0.1, "C": 0.2}, n=8), "svm", {"spy": lambda p: _Spy()}, seeds=(0, 1))
    assert len(_Spy.seen) == 3 * 2 * 4  # subjects x seeds x k
    for shots, tested in _Spy.seen:
        assert not {tuple(r) for r in shots} & {tuple(r) for r in tested}
        assert len(tested) == 3 * (8 - 5)


def test_k_shot_loso_tests_outside_the_pool_and_skips_subjects_with_too_few():
    ds = _dataset({"A": 0.0, "B": 0.1, "C": 0.0})
    few = ds.rows(~((np.asarray(ds.columns["subject"]) == "C") & (np.arange(len(ds.x)) % 12 >= 5)))  # C: 5 a class
    out = k_shot_loso(few, "mlp", {"refit": lambda p: WeightedRefit(3, p)}, ks=(0, 5), seeds=(0,), params=PARAMS)
    assert out["subjects"] == ["A", "B"] and set(out["skipped"]) == {"C"}
    assert out["n_test"] == {"A": 36 - 15, "B": 36 - 15}


def test_no_shots_is_plain_leave_subject_out():
    ds = _dataset({"A": 0.0, "B": 0.3, "C": -0.3})
    plain = leave_subject_out({"sg": ds}, params=PARAMS, baselines=False, methods=("mlp",))["cells"]["sg"]["mlp"]
    out = k_shot_loso(ds, "mlp", {"refit": lambda p: WeightedRefit(10, p, 0)}, ks=(0,), seeds=(PARAMS.seed,), params=PARAMS)
    assert {s: v[0] for s, v in out["results"]["refit"][0]["per_subject"].items()} == \
        {s: c["accuracy"] for s, c in plain.items()}


@pytest.mark.parametrize("method", ["mlp", "svm"])
def test_the_weighted_refit_helps_a_shifted_subject_and_repeats_exactly(method):
    rng = np.random.default_rng(1)
    train = [_subject(rng, 20, shift) for shift in (0.0, 0.1, -0.1)]
    x_train, y_train = np.concatenate([t[0] for t in train]), np.concatenate([t[1] for t in train])
    x_new, y_new = _subject(rng, 25, 1.3)  # the new person's poses sit between the others' classes
    base = fit_head("sg", method, x_train, y_train, PARAMS, 0)
    shots = np.concatenate([np.flatnonzero(y_new == c)[:5] for c in CLASSES])
    test = np.setdiff1d(np.arange(len(y_new)), shots)
    first = WeightedRefit(10, PARAMS, 0).fit(base, x_train, y_train, x_new[shots], y_new[shots])
    again = WeightedRefit(10, PARAMS, 0).fit(base, x_train, y_train, x_new[shots], y_new[shots])
    before = (base.predict(x_new[test]) == y_new[test]).mean()
    after = (first.predict(x_new[test]) == y_new[test]).mean()
    assert after > before + 0.2, (before, after)
    assert first.head_.method == method
    np.testing.assert_array_equal(first.predict_proba(x_new), again.predict_proba(x_new))
    assert WeightedRefit(10, PARAMS, 0).fit(base, x_train, y_train, x_new[:0], y_new[:0]).head_ is base  # no shots: the base
