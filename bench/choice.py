"""Which head `hri train --model auto` chose per dataset, and how it fares on subjects the choice never saw.

Usage: .venv/bin/python bench/choice.py [--datasets sim,eaai,uc2017] [--seeds 0,1,2] [--source /work/main]
       [--out artifacts/reports]

Per dataset, with a development/test split of subjects: ``hri train --subjects DEV --model auto``
(the nested leave-subject-out on DEV only) gives each kind's winner and its nested scores
(artifacts/models/training.json's "choice"); then, in the same run, once per seed, ``hri eval
--train DEV --subjects TEST --baselines --methods <every storable method the kind takes>``
(Table 2 layout) scores every head and baseline on TEST. Per kind it reports the winner's TEST
accuracy (pooled over the TEST subjects, mean +- sd over seeds), the best row on TEST, the best
baseline row (rf, dtw, minirocket) and the per-seed differences winner - row. On the simulated
dataset it also runs ``hri export`` and ``hri eval --bundle`` on TEST once: the shipped file.

Datasets (copied from ``--source`` into a temporary folder; the DEV subjects are those every earlier
design choice was made on, TEST is held out): sim (the demo workspace; DEV A,B, TEST C-G), eaai
(artifacts/real-data/eaai, DG only; DEV S01-S10, TEST S11-S20), uc2017 (artifacts/real-data/uc2017,
SG only; DEV U1-U4, TEST U5-U8). One ``hri eval`` per seed scores every kind (the DG-only heads,
cnn and rocket, on the DG dataset alone). Writes ``choice.{md,json}`` under ``--out``. Never pass/fail.
"""

from __future__ import annotations

import argparse
import json
import shutil
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from bench.real_data import _spread, copy_demo, hri  # noqa: E402
from pipeline.fileio import write_atomic, write_json  # noqa: E402
from pipeline.selection import candidates  # noqa: E402
from pipeline.training import BASELINES  # noqa: E402


@dataclass(frozen=True)
class Spec:
    """One dataset: where its workspace comes from (under --source) and its subject split."""
    name: str
    part: str | None  # the workspace's folder under --source (None: --source is the demo workspace)
    dev: tuple[str, ...]
    test: tuple[str, ...]
    bundle: bool = False  # also export and score the shipped bundle


SPECS = {
    "sim": Spec("sim", None, ("A", "B"), tuple("CDEFG"), bundle=True),
    "eaai": Spec("eaai", "artifacts/real-data/eaai", tuple(f"S{i:02d}" for i in range(1, 11)),
                 tuple(f"S{i:02d}" for i in range(11, 21))),
    "uc2017": Spec("uc2017", "artifacts/real-data/uc2017", tuple(f"U{i}" for i in range(1, 5)),
                   tuple(f"U{i}" for i in range(5, 9))),
}


def copy_workspace(spec: Spec, source: Path, dest: Path) -> Path:
    """A private copy of the dataset's workspace (recordings hard-linked, never rewritten here)."""
    dest.mkdir(parents=True)
    if spec.part is None:
        copy_demo(source, dest)
    else:
        shutil.copytree(source / spec.part, dest, dirs_exist_ok=True)
    return dest


def newest(folder: Path, pattern: str) -> Path:
    """The file of ``folder`` matching ``pattern`` written last."""
    return max(folder.glob(pattern), key=lambda p: p.stat().st_mtime)


def pooled(cells: dict[str, dict]) -> float:
    """Accuracy pooled over subjects' cells: correct / tested."""
    return sum(c["correct"] for c in cells.values()) / sum(c["n"] for c in cells.values())


def without_none(cells: dict[str, dict]) -> float:
    """Pooled accuracy over the samples whose true label is a gesture (a bundle's report also scores 'none')."""
    correct = tested = 0
    for c in cells.values():
        m = np.asarray(c["confusion"])
        keep = [i for i, label in enumerate(c["labels"]) if label != "none"]
        correct += int(m[keep, keep].sum())
        tested += int(m[keep].sum())
    return correct / tested


def compare(runs: list[dict[str, float]], winner: str, rows: tuple[str, ...]) -> dict:
    """The best of ``rows`` by mean over seeds, its accuracy and the per-seed differences winner - it (points)."""
    best = max(rows, key=lambda m: (np.mean([r[m] for r in runs]), m == winner))
    diff = _spread([100 * (r[winner] - r[best]) for r in runs])
    return {"row": best, "accuracy": _spread([r[best] for r in runs]), "difference": diff}


def verdict(winner: str, best: dict) -> str:
    """The winner against the best baseline: the same row, 'within noise' (the mean difference inside
    one sd of the per-seed differences), 'below' or 'above'."""
    diff = best["difference"]
    if winner == best["row"]:
        return f"is that baseline ({winner})"
    if abs(diff["mean"]) <= diff["sd"]:
        return "within noise"
    return "below" if diff["mean"] < 0 else "above"


def run_dataset(spec: Spec, source: Path, work: Path, seeds: list[int]) -> dict:
    """The choice on DEV, every row on TEST per seed and the comparisons, with wall times."""
    t0 = time.perf_counter()
    ws = copy_workspace(spec, source, work / spec.name)
    dev, test = ",".join(spec.dev), ",".join(spec.test)
    t = time.perf_counter()
    hri(ws, "train", "--subjects", dev, "--model", "auto")
    choice = json.loads((ws / "artifacts" / "models" / "training.json").read_text())["choice"]
    walls = {"train_auto_s": time.perf_counter() - t}
    kinds = sorted(choice, key=lambda k: (k != "sg", k))
    out = {"dev": list(spec.dev), "test": list(spec.test), "seeds": seeds, "kinds": {}}
    methods = {kind: candidates(kind) for kind in kinds}
    every = dict.fromkeys(m for kind in kinds for m in methods[kind])
    by_kind: dict[str, list[dict[str, float]]] = {kind: [] for kind in kinds}
    t = time.perf_counter()
    for seed in seeds:
        hri(ws, "eval", "--train", dev, "--subjects", test, "--baselines", "--methods", ",".join(every), "--seed", str(seed))
        cells = json.loads((ws / "artifacts" / "reports" / "eval.json").read_text())["cells"]
        for kind in kinds:
            by_kind[kind].append({m: pooled(c) for m, c in cells[kind].items()})
    walls["eval_s"] = time.perf_counter() - t
    for kind in kinds:
        runs, winner = by_kind[kind], choice[kind]["winner"]
        baselines = tuple(m for m in BASELINES[kind] if m in runs[0])
        out["kinds"][kind] = {
            "winner": winner, "nested": choice[kind]["scores"], "methods": list(methods[kind]),
            "test": {m: _spread([r[m] for r in runs]) for m in runs[0]},
            "winner_test": _spread([r[winner] for r in runs]),
            "best": compare(runs, winner, tuple(runs[0])),
            "best_baseline": compare(runs, winner, baselines)}
        out["kinds"][kind]["verdict"] = verdict(winner, out["kinds"][kind]["best_baseline"])
    if spec.bundle:
        t = time.perf_counter()
        hri(ws, "export")
        path = newest(ws / "artifacts" / "bundles", "hri-*.onnx")
        hri(ws, "eval", "--bundle", path, "--subjects", test)
        cells = json.loads(newest(ws / "artifacts" / "reports", "eval-bundle-*.json").read_text())["cells"]
        for kind in kinds:
            (method, by_subject), = cells[kind].items()
            out["kinds"][kind]["bundle"] = {"file": Path(path).name, "head": method, "accuracy": pooled(by_subject),
                                            "gestures_only": without_none(by_subject),
                                            "n": sum(c["n"] for c in by_subject.values())}
        walls["export_and_eval_bundle_s"] = time.perf_counter() - t
    walls["total_s"] = time.perf_counter() - t0
    out["wall"] = walls
    return out


def _pm(s: dict, scale: float = 100) -> str:
    return f"{scale * s['mean']:.1f} ± {scale * s['sd']:.1f}"


def table(results: dict[str, dict]) -> str:
    """The README-ready table: one row per dataset and kind."""
    lines = ["| dataset | kind | DEV → TEST | nested choice (DEV) | winner on TEST | best on TEST | winner − best [points] "
             "| best baseline on TEST | winner − best baseline [points] | exported head vs baselines |",
             "|---|---|---|---|---|---|---:|---|---:|---|"]
    for name, r in results.items():
        for kind, k in r["kinds"].items():
            nested = sorted(k["nested"].items(), key=lambda kv: -kv[1])
            runner = next((f", then {m} {100 * s:.1f}" for m, s in nested if m != k["winner"]), "")
            b, bb = k["best"], k["best_baseline"]
            bundle = k.get("bundle")
            shipped = (f" (bundle {bundle['file']}: {100 * bundle['gestures_only']:.1f} on gestures, "
                       f"{100 * bundle['accuracy']:.1f} with none, n {bundle['n']})") if bundle else ""
            lines.append(f"| {name} | {kind.upper()} | {r['dev'][0]}–{r['dev'][-1]} → {r['test'][0]}–{r['test'][-1]} "
                         f"| {k['winner']} {100 * k['nested'][k['winner']]:.1f}{runner} "
                         f"| {_pm(k['winner_test'])}{shipped} | {b['row']} {_pm(b['accuracy'])} | {_pm(b['difference'], 1)} "
                         f"| {bb['row']} {_pm(bb['accuracy'])} | {_pm(bb['difference'], 1)} | {k['verdict']} |")
    return "\n".join(lines)


def rows(results: dict[str, dict]) -> str:
    """Every row's TEST accuracy per dataset and kind (mean ± sd over seeds)."""
    out = []
    for name, r in results.items():
        for kind, k in r["kinds"].items():
            cells = ", ".join(f"{m} {_pm(s)}" for m, s in sorted(k["test"].items(), key=lambda kv: -kv[1]["mean"]))
            out.append(f"- {name} {kind.upper()} (seeds {','.join(map(str, r['seeds']))}): {cells}")
    return "\n".join(out)


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--datasets", default="sim,eaai,uc2017", help="comma-separated: " + ", ".join(SPECS))
    ap.add_argument("--seeds", default="0,1,2", help="eval seeds, comma-separated (default: 0,1,2)")
    ap.add_argument("--source", type=Path, default=ROOT, help="a built repository: the demo workspace and "
                    "artifacts/real-data/{eaai,uc2017} (default: this one)")
    ap.add_argument("--out", type=Path, default=ROOT / "artifacts" / "reports", help="where choice.{md,json} go")
    args = ap.parse_args(argv)
    names = [n for n in args.datasets.split(",") if n]
    if unknown := [n for n in names if n not in SPECS]:
        sys.exit(f"unknown dataset {', '.join(unknown)}: use {', '.join(SPECS)}")
    seeds = [int(s) for s in args.seeds.split(",") if s]
    results = {}
    with tempfile.TemporaryDirectory(prefix="hri-choice-") as work:
        for name in names:
            results[name] = run_dataset(SPECS[name], args.source.resolve(), Path(work), seeds)
            print(f"{name}: {results[name]['wall']['total_s']:.0f} s", flush=True)
    text = table(results)
    walls = "\n".join(f"- {n}: " + ", ".join(f"{k.removesuffix('_s')} {v:.0f} s" for k, v in r["wall"].items())
                      for n, r in results.items())
    md = (f"# Which head won, and by how much\n\n`bench/choice.py --datasets {','.join(names)} --seeds "
          f"{','.join(map(str, seeds))}`. The choice is `hri train --model auto` on DEV (nested leave-subject-out, "
          f"train seed from params.yaml); TEST accuracies are pooled over the TEST subjects, mean ± sd over the eval "
          f"seeds; differences are per seed, in points. 'within noise': the difference is inside one sd. A bundle "
          f"figure is `hri eval --bundle` on TEST: its heads are hri train's, fitted on every DEV session with the "
          f"'none' samples, where hri eval's heads are fitted on the paper's sessions without them; 'on gestures' "
          f"counts the samples whose true label is a gesture.\n\n{text}\n\n"
          f"Every row on TEST:\n\n{rows(results)}\n\nWall times (2 shared cores):\n\n{walls}\n")
    out = args.out
    write_atomic(out / "choice.md", lambda tmp: tmp.write_text(md))
    write_json(out / "choice.json", results)
    print(md)


if __name__ == "__main__":
    main()
