"""UC2017 static gestures, leave-one-user-out at 0 shots: heads, hyperparameters and features tried
against hri's SVM head, measured in the same run.

Usage: .venv/bin/python bench/uc2017_zero.py [--shared ../shared/datasets] [--seeds 0,1,2] [--split development|test]

Development users are U1..U4: every variant is scored on the LOUO folds that test them (each fold
trains on all seven other users, U5..U8 included), pooled over their 1,800 samples, once per seed.
The choice is frozen in :data:`FROZEN` from that table; ``--split test`` then runs only the frozen
choices and the SVM baseline on the U5..U8 folds and on all eight. Transductive variants (a per-user
normalisation computed from the tested user's own unlabelled samples) are reported apart from the
zero-shot ones. Writes artifacts/reports/uc2017-zero.{md,json} (one section per split run). Never
pass/fail.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
import warnings
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

os.environ.setdefault("OMP_NUM_THREADS", "1")  # one core: OpenMP (gradient boosting) spins badly on a shared machine
import numpy as np  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from bench.real_data import _spread
from pipeline.datasets import Dataset
from pipeline.features.pergroup import rank_by_group
from pipeline.features.scaling import RangeScaler
from pipeline.fileio import write_atomic, write_json
from pipeline.training import TrainParams, make_model
from pipeline.uc2017 import EULER_NAMES, GLOVE_NAMES, features, read_uc2017

FILE = "SG24_dataset_euler.h5"
USERS = {"development": [f"U{i}" for i in range(1, 5)], "test": [f"U{i}" for i in range(5, 9)],
         "all": [f"U{i}" for i in range(1, 9)]}
BASELINE = "svm"


@dataclass(frozen=True)
class Data:
    """The samples of one UC2017 file: the raw dataset (for the derived features), labels, users."""

    raw: Dataset
    y: np.ndarray
    users: np.ndarray

    def column(self, *names: str) -> np.ndarray:
        idx = [self.raw.names.index(n) for n in names]
        return self.raw.x[:, idx]


def variant_x(data: Data, name: str) -> np.ndarray:
    """The feature matrix of one of hri's UC2017 variants (pipeline.uc2017.features)."""
    return features(data.raw, name).x


def glove_gravity(data: Data) -> np.ndarray:
    """Glove values and gravity in the hand's frame from the Euler angles (z, y, x intrinsic):
    (-sin y, cos y sin x, cos y cos x), the tilt without the heading, which depends on where the
    user stood."""
    _, y, x = np.radians(data.column(*EULER_NAMES)).T
    gravity = np.stack([-np.sin(y), np.cos(y) * np.sin(x), np.cos(y) * np.cos(x)], axis=1)
    return np.concatenate([data.column(*GLOVE_NAMES), gravity], axis=1)


def glove_centred(data: Data) -> np.ndarray:
    """hri's glove+sincos plus each sample's glove values minus their own mean (per sample, no
    other sample needed): the hand's shape apart from an overall flex offset."""
    glove = data.column(*GLOVE_NAMES)
    return np.concatenate([variant_x(data, "glove+sincos"), glove - glove.mean(axis=1, keepdims=True)], axis=1)


def ranked(columns: str) -> Callable[[Data], np.ndarray]:
    """glove+sincos with the glove columns (``glove``) or every column (``all``) ranked within each user."""
    def make(data: Data) -> np.ndarray:
        x = variant_x(data, "glove+sincos")
        return rank_by_group(x, data.users, list(range(len(GLOVE_NAMES))) if columns == "glove" else None)
    return make


class Argmax:
    """A scikit-learn classifier decided by the argmax of its probabilities (hri's one decision rule)."""

    def __init__(self, model: Any):
        self.model = model

    def fit(self, x: np.ndarray, y: np.ndarray) -> Argmax:
        with warnings.catch_warnings():
            warnings.filterwarnings("ignore", "The `probability` parameter was deprecated", FutureWarning)
            self.model.fit(x, y)
        return self

    def predict(self, x: np.ndarray) -> np.ndarray:
        return self.model.classes_[self.model.predict_proba(x).argmax(axis=1)]


class Mean(Argmax):
    """The argmax of several classifiers' mean probabilities."""

    def __init__(self, *models: Any):
        self.models = models

    def fit(self, x: np.ndarray, y: np.ndarray) -> Mean:
        self.models = tuple(Argmax(m).fit(x, y).model for m in self.models)
        return self

    def predict(self, x: np.ndarray) -> np.ndarray:
        return self.models[0].classes_[np.mean([m.predict_proba(x) for m in self.models], axis=0).argmax(axis=1)]


def svc(seed: int, d: int, c: float = 1.0, gamma: float = 1.0) -> Any:
    """SVC as hri's SVM head makes it (rbf, Platt probabilities) with box constraint ``c`` and gamma ``gamma``/d."""
    from sklearn.svm import SVC

    return SVC(C=c, gamma=gamma / d, probability=True, random_state=seed)


def trees(kind: str, n: int = 300, max_features: Any = "sqrt") -> Callable[[int, int], Any]:
    def make(seed: int, d: int) -> Any:
        from sklearn.ensemble import ExtraTreesClassifier, RandomForestClassifier

        cls = ExtraTreesClassifier if kind == "et" else RandomForestClassifier
        return Argmax(cls(n_estimators=n, max_features=max_features, random_state=seed, n_jobs=1))
    return make


def hri_head(method: str) -> Callable[[int, int], Any]:
    return lambda seed, d: make_model("sg", method, TrainParams(seed=seed))


def hgb(seed: int, d: int) -> Any:
    from sklearn.ensemble import HistGradientBoostingClassifier

    return Argmax(HistGradientBoostingClassifier(random_state=seed))


@dataclass(frozen=True)
class Variant:
    features: str
    x: Callable[[Data], np.ndarray]
    model: str
    make: Callable[[int, int], Any]
    transductive: bool = False


def _sincos(data: Data) -> np.ndarray:
    return variant_x(data, "glove+sincos")


VARIANTS: dict[str, Variant] = {
    "svm": Variant("glove+sincos", _sincos, "hri SVM head (C 1, gamma 1/P)", hri_head("svm")),
    "svm C3 g0.5": Variant("glove+sincos", _sincos, "SVM C 3, gamma 0.5/P", lambda s, d: Argmax(svc(s, d, 3, 0.5))),
    "svm C10 g0.25": Variant("glove+sincos", _sincos, "SVM C 10, gamma 0.25/P", lambda s, d: Argmax(svc(s, d, 10, 0.25))),
    "rf": Variant("glove+sincos", _sincos, "hri forest head (200 trees)", hri_head("rf")),
    "rf 500 mf1": Variant("glove+sincos", _sincos, "random forest 500, 1 feature a split", trees("rf", 500, 1)),
    "et 300": Variant("glove+sincos", _sincos, "ExtraTrees 300, sqrt features", trees("et")),
    "et 500": Variant("glove+sincos", _sincos, "ExtraTrees 500, sqrt features", trees("et", 500)),
    "et 300 mf0.3": Variant("glove+sincos", _sincos, "ExtraTrees 300, 30 % features", trees("et", 300, 0.3)),
    "hgb": Variant("glove+sincos", _sincos, "HistGradientBoosting (defaults)", hgb),
    "svm+et": Variant("glove+sincos", _sincos, "mean of SVM and ExtraTrees 300 probabilities",
                      lambda s, d: Mean(svc(s, d), trees("et")(s, d).model)),
    "svm all": Variant("all (pos, euler, glove)", lambda d: variant_x(d, "all"), "hri SVM head", hri_head("svm")),
    "svm no-position": Variant("no-position", lambda d: variant_x(d, "no-position"), "hri SVM head", hri_head("svm")),
    "svm glove": Variant("glove", lambda d: variant_x(d, "glove"), "hri SVM head", hri_head("svm")),
    "svm gravity": Variant("glove + gravity in hand frame", glove_gravity, "hri SVM head", hri_head("svm")),
    "svm centred": Variant("glove+sincos + sample-centred glove", glove_centred, "hri SVM head", hri_head("svm")),
    "et centred": Variant("glove+sincos + sample-centred glove", glove_centred, "ExtraTrees 300", trees("et")),
    "svm rank-glove": Variant("glove ranked per user + sincos", ranked("glove"), "hri SVM head", hri_head("svm"), True),
    "et rank-glove": Variant("glove ranked per user + sincos", ranked("glove"), "ExtraTrees 300", trees("et"), True),
    "et rank-all": Variant("all ranked per user", ranked("all"), "ExtraTrees 300", trees("et"), True),
}

#: Frozen from the development table (U1..U4 folds, seeds 0-2): the highest pooled mean among the zero-shot
#: variants (+0.37 +- 0.20 points over the SVM, within noise: not made a stored head) and among the transductive ones.
FROZEN = {"zero-shot": "et centred", "transductive": "et rank-all"}


def louo(data: Data, variant: Variant, users: list[str], seed: int) -> dict[str, dict[str, int]]:
    """Each tested user's correct and total samples, the head trained on every other user."""
    x = variant.x(data)
    cells = {}
    for user in users:
        test = data.users == user
        scaler = RangeScaler().fit(x[~test])
        model = variant.make(seed, x.shape[1]).fit(scaler.transform(x[~test]), data.y[~test])
        right = model.predict(scaler.transform(x[test])) == data.y[test]
        cells[user] = {"right": int(right.sum()), "n": int(right.size)}
    return cells



def pooled(cells: dict[str, dict[str, int]], users: list[str]) -> float:
    return sum(cells[u]["right"] for u in users) / sum(cells[u]["n"] for u in users)


def measure(data: Data, names: list[str], groups: dict[str, list[str]], seeds: list[int]) -> dict[str, Any]:
    """Every variant in ``names`` on the folds of all ``groups``' users, once per seed: each group's
    pooled accuracy, its difference to the baseline and ratio (per seed, then mean +- sd), per user."""
    users = sorted({u for g in groups.values() for u in g}, key=lambda u: int(u[1:]))
    runs = {}
    for name in names:
        start = time.perf_counter()
        runs[name] = [louo(data, VARIANTS[name], users, seed) for seed in seeds]
        print(f"  {name}: {time.perf_counter() - start:.0f} s", flush=True)
    out = {}
    for name in names:
        v = VARIANTS[name]
        row: dict[str, Any] = {"features": v.features, "model": v.model, "transductive": v.transductive, "groups": {}}
        for group, members in groups.items():
            acc = [pooled(c, members) for c in runs[name]]
            base = [pooled(c, members) for c in runs[BASELINE]]
            row["groups"][group] = {"pooled": _spread(acc), "minus_svm": _spread([a - b for a, b in zip(acc, base)]),
                                    "ratio_svm": _spread([a / b for a, b in zip(acc, base)])}
        row["per_user"] = {u: float(np.mean([c[u]["right"] / c[u]["n"] for c in runs[name]])) for u in users}
        out[name] = row
    return out


def _pct(s: dict[str, Any], sign: bool = False) -> str:
    return f"{100 * s['mean']:{'+' if sign else ''}.2f} ± {100 * s['sd']:.2f}"


def table(rows: dict[str, Any], groups: list[str]) -> list[str]:
    """One line a variant: each group's pooled % and its difference to the SVM (points) and ratio."""
    head = ["variant", "features", "model"] + [f"{g}: {h}" for g in groups for h in ("pooled %", "− SVM, points", "/ SVM")]
    head += ["per user, mean over seeds %"]
    lines = ["| " + " | ".join(head) + " |", "|---" * len(head) + "|"]
    for name, r in rows.items():
        cols = [name + (" (transductive)" if r["transductive"] else ""), r["features"], r["model"]]
        for g in groups:
            c = r["groups"][g]
            cols += [_pct(c["pooled"]), _pct(c["minus_svm"], True), f"{c['ratio_svm']['mean']:.4f}"]
        cols.append(", ".join(f"{u} {100 * a:.1f}" for u, a in r["per_user"].items()))
        lines.append("| " + " | ".join(cols) + " |")
    return lines


SECTIONS = {"development": ("Development: LOUO folds testing U1..U4 (pooled over their samples)", ["development"]),
            "test": ("Held out, run once after the choice was frozen: LOUO folds testing U5..U8, and all eight",
                     ["test", "all"])}


def markdown(report: dict[str, Any]) -> str:
    lines = ["# UC2017 leave-one-user-out at 0 shots", "",
             (f"`bench/uc2017_zero.py` on `{FILE}` (Simão et al., MIT licence). Each fold trains on the seven other "
              "users (U5..U8 included) with the head's [-1, 1] scaling fitted on them; accuracy pooled over the tested "
              "users' samples; mean ± sd over seeds; the SVM baseline (hri's head) is measured in the same run, and "
              "its difference and ratio are taken per seed. Transductive rows rank each glove value (or every feature) among the tested "
              "user's own unlabelled samples: a deployed cell would need that user's unlabelled recording first."), "",
             f"Frozen choice: zero-shot `{FROZEN['zero-shot']}`, transductive `{FROZEN['transductive']}`.", ""]
    for split, (title, groups) in SECTIONS.items():
        if split in report:
            r = report[split]
            lines += [f"## {title}", "", f"Seeds {r['seeds']}; {r['seconds'] / 60:.1f} min on a shared 2-core machine.", "",
                      *table(r["rows"], groups), ""]
    return "\n".join(lines)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--shared", type=Path, default=ROOT.parent / "shared" / "datasets", help="the shared datasets folder")
    parser.add_argument("--seeds", default="0,1,2", help="seeds, comma-separated")
    parser.add_argument("--split", choices=tuple(SECTIONS), default="development",
                        help="development: every variant on U1..U4; test: the frozen choices on U5..U8 and all users")
    args = parser.parse_args()
    path = args.shared / "uc2017-static" / "dataset" / FILE
    if not path.is_file():
        sys.exit(f"UC2017 file not found: {path} (pass --shared)")
    seeds = [int(s) for s in args.seeds.split(",") if s]
    ds = read_uc2017(path)
    data = Data(ds, np.asarray(ds.columns["label"]), np.asarray(ds.columns["subject"]))
    groups = {g: USERS[g] for g in SECTIONS[args.split][1]}
    names = list(VARIANTS) if args.split == "development" else [BASELINE, *FROZEN.values()]
    start = time.perf_counter()
    rows = measure(data, names, groups, seeds)
    reports = ROOT / "artifacts" / "reports"
    json_path = reports / "uc2017-zero.json"
    report = json.loads(json_path.read_text()) if json_path.is_file() else {}
    report[args.split] = {"seeds": seeds, "seconds": time.perf_counter() - start, "rows": rows}
    if args.split == "test":
        report["test"]["frozen"] = FROZEN
    text = markdown(report)
    write_json(json_path, report)
    write_atomic(reports / "uc2017-zero.md", lambda tmp: tmp.write_text(text))
    print(text)


if __name__ == "__main__":
    main()
