"""A new person from a few samples: k-shot leave-subject-out on simulated C-G, EAAI (DG) and UC2017 (SG).

Usage: .venv/bin/python bench/shots.py [--workspace .] [--real-data artifacts/real-data] [--shared ../shared/datasets]
       [--split development|test] [--seeds 0,1,2]
(also run by ``bench/real_data.py --shots``).

For each held-out subject and seed, the base head is trained on every other subject; k = 0, 1,
3, 5 samples per class of the held-out subject adapt it (pipeline.adaptation), and it is tested
on that subject's samples outside the 5-shot pool (the same test for every k;
pipeline.evaluation.shots). The simulated datasets are the workspace's (hri dataset build),
EAAI's the one ``bench/real_data.py`` builds in its EAAI workspace, UC2017's made here with
``hri dataset import`` if that workspace has none. Design choices were made on the
development subjects (simulated C, D; EAAI 1-10; UC2017 users 1-4); ``--split test`` runs
the others (E-G; 11-20; 5-8). Accuracies: mean +- sd over the seeds (each seed trains the
base and draws the shots), pooled over the split's subjects and per subject. Never pass/fail.
"""

from __future__ import annotations

import argparse
import sys
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from pipeline import datasets
from pipeline.adaptation import WeightedRefit
from pipeline.evaluation.shots import KS, k_shot_loso
from pipeline.fileio import write_atomic, write_json
from pipeline.training import TrainParams

SPLITS = {"development": {"simulated": ["C", "D"], "eaai": [f"S{i:02d}" for i in range(1, 11)],
                          "uc2017": [f"U{i}" for i in range(1, 5)]},
          "test": {"simulated": ["E", "F", "G"], "eaai": [f"S{i:02d}" for i in range(11, 21)],
                   "uc2017": [f"U{i}" for i in range(5, 9)]}}
#: Subjects the issue's goals name.
NAMED = {"eaai": ["S07"], "uc2017": ["U1"]}
#: The adaptations measured: name -> make(training params, eta).
ADAPTATIONS: dict[str, Callable[[TrainParams, int], object]] = {
    "refit, shots x30": lambda p, eta: WeightedRefit(30, p, eta),
}
#: The heads adapted, per dataset.
METHODS = {"simulated/sg": ("mlp", "svm"), "simulated/dg": ("mlp", "svm", "cnn"), "eaai": ("mlp", "svm", "cnn"),
           "uc2017": ("mlp", "svm")}


def sources(workspace: Path, real_data: Path, shared: Path, hri: Callable[..., str]) -> dict[str, tuple[Path, str]]:
    """Each dataset's file and the command that made it (UC2017's imported here if missing)."""
    uc = real_data / "uc2017"
    if not (uc / "artifacts" / "datasets" / "sg.parquet").is_file():
        hri(uc, "dataset", "import", shared / "uc2017-static" / "dataset" / "SG24_dataset_euler.h5", "--variant", "glove+sincos")
    eaai = real_data / "eaai" / "artifacts" / "datasets" / "dg.parquet"
    if not eaai.is_file():
        sys.exit(f"no EAAI dataset in {eaai.parent}: run bench/real_data.py once first")
    sim = workspace / "artifacts" / "datasets"
    if not all((sim / f"{kind}.parquet").is_file() for kind in ("sg", "dg")):
        sys.exit(f"no simulated datasets in {sim}: build them (make, or hri dataset build) or pass --workspace")
    return {"simulated/sg": (sim / "sg.parquet", "hri dataset build (the workspace's)"),
            "simulated/dg": (sim / "dg.parquet", "hri dataset build (the workspace's)"),
            "eaai": (eaai, "bench/real_data.py: hri dataset build --segmentation order --dg channels --eta 42"),
            "uc2017": (uc / "artifacts" / "datasets" / "sg.parquet",
                       "hri dataset import SG24_dataset_euler.h5 --variant glove+sincos")}


def measure(files: dict[str, tuple[Path, str]], split: str, seeds: list[int]) -> dict:
    """Every dataset x head x adaptation: :func:`k_shot_loso` on the split's subjects, timed."""
    out = {}
    for name, (path, command) in files.items():
        group = name.split("/")[0]
        ds = datasets.load(path)
        eta = ds.meta.get("eta", 42)
        for method in METHODS[name]:
            print(f"{name} {method} on {', '.join(SPLITS[split][group])}", flush=True)
            result = k_shot_loso(ds, method, {a: (lambda p, make=make: make(p, eta)) for a, make in ADAPTATIONS.items()},
                                 SPLITS[split][group], KS, seeds)
            out[f"{name} {method}"] = {"dataset": name, "command": command, **result}  # result's seconds: each fit and refit
    return out


def _ms(values: list[float]) -> str:
    v = 100 * np.asarray(values)
    return f"{v.mean():.1f} ± {v.std(ddof=1) if len(v) > 1 else 0.0:.1f}"


def markdown(runs: dict, split: str) -> str:
    """Per dataset x head x adaptation: pooled accuracy per k, the worst subject at k = 5, the named
    subjects, and the median seconds of one adaptation (k > 0) against the base head's fit."""
    lines = [f"## k-shot leave-subject-out, {split} subjects", "",
             "| dataset | head | adaptation | " + " | ".join(f"k = {k} %" for k in KS)
             + " | worst at k = 5 % | named at k = 5 % | one adaptation s (base fit s) |", "|---" * 9 + "|"]
    for run in runs.values():
        group = run["dataset"].split("/")[0]
        for adaptation, by_k in run["results"].items():
            five = by_k[max(KS)]["per_subject"]
            worst = min(five, key=lambda s: np.mean(five[s]))
            named = ", ".join(f"{s} {_ms(five[s])}" for s in NAMED.get(group, []) if s in five) or "–"
            cost = f"{np.median(run['seconds'][adaptation]):.2f} ({np.median(run['seconds']['base']):.2f})"
            lines.append(f"| {run['dataset']} | {run['method']} | {adaptation} | "
                         + " | ".join(_ms(by_k[k]["pooled"]) for k in KS)
                         + f" | {worst} {_ms(five[worst])} | {named} | {cost} |")
    lines += ["", "Datasets: " + "; ".join(sorted({f"{r['dataset']}: `{r['command']}`" for r in runs.values()})) + "."]
    skipped = {f"{r['dataset']} {s}": why for r in runs.values() for s, why in r["skipped"].items()}
    if skipped:
        lines.append("Skipped (no test sample left after a 5-shot pool): "
                     + "; ".join(f"{s} ({why})" for s, why in sorted(skipped.items())) + ".")
    return "\n".join(lines + [""])


def run(workspace: Path, real_data: Path, shared: Path, split: str, seeds: list[int], hri: Callable[..., str]) -> str:
    """Measure, write ``artifacts/reports/shots-<split>.{md,json}`` and return the markdown."""
    start = time.perf_counter()
    runs = measure(sources(workspace, real_data, shared, hri), split, seeds)
    text = (f"Measured by `.venv/bin/python bench/shots.py --split {split} --seeds {','.join(map(str, seeds))}` in "
            f"{(time.perf_counter() - start) / 60:.1f} min; mean ± sd over the seeds.\n\n" + markdown(runs, split))
    reports = ROOT / "artifacts" / "reports"
    write_atomic(reports / f"shots-{split}.md", lambda tmp: tmp.write_text(text))
    write_json(reports / f"shots-{split}.json", runs)
    return text


def main() -> None:
    from bench.real_data import hri

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--workspace", type=Path, default=ROOT, help="the workspace with the simulated datasets")
    parser.add_argument("--real-data", type=Path, default=ROOT / "artifacts" / "real-data",
                        help="bench/real_data.py's workspaces (--out there)")
    parser.add_argument("--shared", type=Path, default=ROOT.parent / "shared" / "datasets", help="the shared datasets folder")
    parser.add_argument("--split", choices=tuple(SPLITS), default="development")
    parser.add_argument("--seeds", default="0,1,2", help="seeds, comma-separated")
    args = parser.parse_args()
    print(run(args.workspace, args.real_data, args.shared, args.split, [int(s) for s in args.seeds.split(",") if s], hri))


if __name__ == "__main__":
    main()
