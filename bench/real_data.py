"""hri on two public datasets, through its own commands: EAAI inertial gestures and UC2017 static gestures.

Usage: .venv/bin/python bench/real_data.py [--shared ../shared/datasets] [--out artifacts/real-data] [--seeds 0,1,2]
       [--stream-only [--stream-shots K] | --shots development|test]

EAAI (20 subjects x 10 continuous recordings, gestures 1..9 in order, no labels): subjects 1-10
are the development subjects, on which every design choice is made from now on; 11-20 are the
test. ``hri recordings import`` with layouts/eaai.yaml, ``hri calibrate --blocks 9`` on subjects
1-5 (the GA's block-count fitness, with the window as a gene), ``hri segment`` on everything, the
count distribution on development subjects 6-10 and test subjects 11-20, ``hri dataset build
--segmentation order``, then ``hri eval --leave-subject-out`` once per seed with the paper's MLP
and SVM, 1-NN DTW, MiniRocket and hri's CNN in the same run; the CNN is trained on everyone,
exported and verified as a bundle. UC2017 (24 static gestures, 8 users): ``hri dataset import``
and leave-one-user-out with MLP, SVM and a random forest, once per seed. Accuracies are given as
mean +- sd over the seeds with the worst subject; timings as the median and range over the runs.
Every figure in ``artifacts/reports/real-data.{md,json}`` is measured in the run that writes it.
``--stream-only --stream-shots K`` gives the stream figures with each held-out bundle refit on K
shots of its subject (``hri eval stream --shots K``: from their earliest recordings, not replayed).
``--shots`` runs bench/shots.py instead (a new person from k = 0, 1, 3, 5 samples a class, on
these two datasets and the workspace's simulated ones), on a full run's EAAI workspace.
Never pass/fail.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from pipeline.evaluation.report import timing
from pipeline.fileio import write_atomic, write_json

ORDER = [f"G{i}" for i in range(1, 10)]
DEVELOPMENT = [f"S{i:02d}" for i in range(1, 11)]  # design choices are made on these only
TEST = [f"S{i:02d}" for i in range(11, 21)]
CALIBRATION_SUBJECTS = DEVELOPMENT[:5]
UC2017_FILE = "SG24_dataset_euler.h5"
UC2017_VARIANT = "glove+sincos"
NAMES = {"mlp": "MLP (paper)", "svm": "SVM (paper)", "dtw": "1-NN DTW", "minirocket": "MiniRocket", "cnn": "hri CNN",
         "rf": "random forest"}


def hri(workspace: Path, *args: str | Path) -> str:
    """Run one hri command in a subprocess, as a user would; its stdout. A failure ends the
    benchmark with its last line."""
    shown = " ".join(map(str, args))
    print(f"$ hri {shown[:160]}{' ...' if len(shown) > 160 else ''}", flush=True)
    t = time.perf_counter()
    env = {**os.environ, "PYTHONPATH": str(ROOT), "NO_COLOR": "1", "COLUMNS": "200"}
    proc = subprocess.run([sys.executable, "-m", "cli.app", "--workspace", str(workspace), *map(str, args)],
                          cwd=ROOT, env=env, capture_output=True, text=True, check=False)
    if proc.returncode:
        err = proc.stderr.strip()
        sys.exit(f"hri {args[0]} failed: {err.splitlines()[-1] if err else proc.returncode}")
    print(f"  {time.perf_counter() - t:.0f} s", flush=True)
    return proc.stdout


def copy_demo(source: Path, to: Path) -> None:
    """A private copy of a ``make demo`` workspace: its recordings (hard links: nothing rewrites
    them), artifacts (without kept runs, reports and the real-data workspaces) and params.yaml."""
    import shutil

    shutil.copytree(source / "recordings", to / "recordings", copy_function=lambda s, d: Path(d).hardlink_to(s))
    shutil.copytree(source / "artifacts", to / "artifacts", ignore=shutil.ignore_patterns("previous", "real-data", "reports"))
    if (source / "params.yaml").is_file():
        shutil.copy2(source / "params.yaml", to / "params.yaml")


def _spread(values) -> dict:
    v = np.asarray(values, float)
    return {"mean": float(v.mean()), "sd": float(v.std(ddof=1)) if len(v) > 1 else 0.0, "min": float(v.min()),
            "max": float(v.max()), "median": float(np.median(v)), "runs": v.tolist()}


def over_seeds(runs: list[dict[str, dict]], groups: dict[str, list[str]]) -> dict:
    """One model's leave-subject-out cells from each seed's run: pooled accuracy and each group's
    mean per subject as mean +- sd over seeds, the worst subject (by its mean over seeds), and the
    per-sample cost as median and range over the runs."""
    pooled, by_group, fits, costs = [], {g: [] for g in groups}, [], []
    for cells in runs:
        n = sum(c["n"] for c in cells.values())
        pooled.append(sum(round(c["accuracy"] * c["n"]) for c in cells.values()) / n)
        for g, members in groups.items():
            by_group[g].append(np.mean([cells[s]["accuracy"] for s in members if s in cells]))
        fit_s, ms = timing(cells)
        fits.append(fit_s)
        costs.append(ms)
    per_subject = {s: _spread([cells[s]["accuracy"] for cells in runs]) for s in runs[0]}
    worst = min(per_subject, key=lambda s: per_subject[s]["mean"])
    return {"pooled": _spread(pooled), "groups": {g: _spread(v) for g, v in by_group.items()},
            "worst": {"subject": worst, **per_subject[worst]}, "per_subject": per_subject,
            "per_sample_ms": _spread(costs), "n": sum(c["n"] for c in runs[0].values()),
            "fit_s": _spread(fits)}


def loso(ws: Path, kind: str, seeds: list[int], *args: str) -> list[dict]:
    """``hri eval --leave-subject-out`` once per seed; each run's cells of ``kind`` by model."""
    runs = []
    for seed in seeds:
        hri(ws, "eval", "--leave-subject-out", "--baselines", "--seed", str(seed), *args)
        runs.append(json.loads((ws / "artifacts" / "reports" / "eval-loso.json").read_text())["cells"][kind])
    return runs


def models_over_seeds(runs: list[dict], groups: dict[str, list[str]]) -> dict:
    return {m: over_seeds([r[m] for r in runs], groups) for m in runs[0]}


def eaai(shared: Path, ws: Path, seeds: list[int]) -> dict:
    import pandas as pd

    files = sorted((shared / "eaai-inertial-gestures").glob("subject*_measurement*.csv"))
    hri(ws, "recordings", "import", *files, "--layout", ROOT / "layouts" / "eaai.yaml",
        "--match", r"subject(?P<s>\d+)_", "--subject", "S{s:0>2}")
    cal = ws / "artifacts" / "calibration" / "eaai.json"
    hri(ws, "calibrate", "--subject", "eaai", "--from", ",".join(CALIBRATION_SUBJECTS), "--blocks", "9", "--w-range", "20:100")
    calibration = json.loads(cal.read_text())
    hri(ws, "segment", "--calibration", cal)
    counts: dict[str, int] = {}
    for table in sorted((ws / "artifacts" / "segments").glob("*/*.parquet")):
        blocks = pd.read_parquet(table)
        counts[f"{table.parent.name}/{table.stem}"] = int((blocks["kind"] == "dynamic").sum())
    groups = {"calibration": CALIBRATION_SUBJECTS, "development": DEVELOPMENT[5:], "test": TEST}
    segmentation = {}
    for name, members in groups.items():
        got = [v for k, v in counts.items() if k.split("/")[0] in members]
        segmentation[name] = {"recordings": len(got), "exactly_9": sum(v == 9 for v in got),
                              "fraction": sum(v == 9 for v in got) / len(got),
                              "distribution": {str(c): got.count(c) for c in sorted(set(got))}}
    subjects = sorted({k.split("/")[0] for k in counts})
    hri(ws, "dataset", "build", "--subjects", ",".join(subjects), "--segmentation", "order", "--order", ",".join(ORDER),
        "--dg", "channels", "--eta", "42", "--calibration", cal)
    runs = loso(ws, "dg", seeds, "--methods", "mlp,svm,cnn")
    models = models_over_seeds(runs, {"development": DEVELOPMENT, "test": TEST})
    ratios = [timing(r["minirocket"])[1] / timing(r["cnn"])[1] for r in runs]  # baseline and CNN timed in the same run
    stream = stream_loso(ws, seeds)
    hri(ws, "train", "--subjects", ",".join(subjects), "--model", "cnn")
    bundle = hri(ws, "export", "--model", "cnn").strip().splitlines()[-1]
    verified = hri(ws, "bundle", "verify", bundle).strip()
    parity = json.loads(hri(ws, "bundle", "inspect", bundle, "--json"))["parity"]["dg"]
    return {
        "recordings": len(counts), "seeds": seeds,
        "calibration": {"subjects": CALIBRATION_SUBJECTS, "w": calibration["params"]["w"],
                        "thresholds": calibration["thresholds"], "fitness": calibration["fitness"],
                        "missed_on_calibration": calibration["error"]},
        "segmentation": segmentation,
        "dataset": {"samples": models["mlp"]["n"], "recordings_used": sum(v == 9 for v in counts.values())},
        "models": models, "stream": stream, "cnn_cost_ratio_vs_minirocket": _spread(ratios), "bundle": {"path": bundle, "verify": verified, "parity": parity},
    }


STREAM_FIGURES = {"f1": "event F1", "precision": "precision", "recall": "recall", "exact": "recordings exactly G1..G9"}


#: The live recognizer's DG end, as ``hri eval stream`` takes it: the paper's (eq. 1, no merge of fragments), and hri's default.
STREAM_VARIANTS = {"eq. 1 (paper)": ("--early-end", "0", "--merge", "0"), "hri (default)": ()}


def stream_loso(ws: Path, seeds: list[int], shots: int = 0) -> dict:
    """End to end, every recording counted: ``hri eval stream --leave-subject-out`` on the
    development subjects 6-10 and, apart, the test subjects 11-20 (so that each report's pooled
    figures are the scorer's own over that group), each replayed through the live recognizer on a
    bundle (CNN) made without that subject, once per seed of its training and per variant of the
    DG end (the paper's eq. 1 and hri's default, in the same run). With ``shots`` K each bundle is
    refit with K shots of its subject, whose recordings are then not replayed."""
    groups = {group: [p for s in members for p in sorted((ws / "recordings" / s).glob("*.mcap"))]
              for group, members in (("development", DEVELOPMENT[5:]), ("test", TEST))}
    out: dict = {"recordings": sum(map(len, groups.values())), "seeds": seeds, "shots": shots, "variants": {}}
    adapt = ("--shots", str(shots)) if shots else ()
    for variant, options in STREAM_VARIANTS.items():
        out["variants"][variant] = {}
        for group, recordings in groups.items():
            figures = []
            for seed in seeds:
                hri(ws, "eval", "stream", "--leave-subject-out", "--model", "cnn", "--seed", str(seed), "--gestures", "eaai",
                    *options, *adapt, "--no-timelines", *recordings)
                figures.append(stream_figures(json.loads((ws / "artifacts" / "reports" / "stream-loso.json").read_text())["summary"]))
            out["variants"][variant][group] = {key: _spread([f[key] for f in figures]) for key in figures[0]}
    return out


def stream_figures(summary: dict) -> dict:
    """One ``hri eval stream`` report's pooled figures (the scorer's), and its worst subject's p99."""
    pooled = summary["pooled"]
    return {**{key: pooled[key]["value"] for key in STREAM_FIGURES},
            "latency_p50_s": pooled["latency_s"]["p50"], "latency_p99_s": pooled["latency_s"]["p99"],
            "latency_p99_worst_s": max(f["latency_s"]["p99"] for f in summary["subjects"].values() if f["latency_s"]["p99"] is not None)}


def stream_markdown(stream: dict) -> list[str]:
    """The stream figures per variant: development and test subjects, mean ± sd over the seeds."""
    lines = [("`hri eval stream --leave-subject-out --model cnn --gestures eaai [--early-end 0 --merge 0]`: every recording of "
              "subjects 6–20 replayed through the live recognizer (deploy's 40 ms batches) on a calibration and CNN "
              "bundle made without its subject; the emitted labels aligned with G1..G9 by edit distance; none dropped "
              f"for being cut wrong. Mean ± sd over training seeds {stream['seeds']}; latency from the end of the "
              "motion the offline segmentation finds, over the group's events and at the worst subject.")
             + (f" With `--shots {stream['shots']}`: each bundle's heads refit (weighted refit) with the first "
                f"{stream['shots']} of each gesture from its subject's earliest recordings, which are not replayed."
                if stream.get("shots") else ""), "",
             "| figure | " + " | ".join(f"{v}: subjects 6–10 | **{v}: 11–20**" for v in stream["variants"]) + " |",
             "|---" * (1 + 2 * len(stream["variants"])) + "|"]
    cells = lambda key, fmt: [c for g in stream["variants"].values() for c in (fmt(g["development"][key]), f"**{fmt(g['test'][key])}**")]  # noqa: E731
    for key, name in STREAM_FIGURES.items():
        lines.append(f"| {name} % | " + " | ".join(cells(key, _pct)) + " |")
    ms = lambda s: f"{1e3 * s['mean']:.0f} ± {1e3 * s['sd']:.0f}"  # noqa: E731
    for key, name in (("latency_p50_s", "latency p50"), ("latency_p99_s", "latency p99"), ("latency_p99_worst_s", "latency p99, worst subject")):
        lines.append(f"| {name}, ms | " + " | ".join(cells(key, ms)) + " |")
    return lines


def uc2017(shared: Path, ws: Path, seeds: list[int]) -> dict:
    path = shared / "uc2017-static" / "dataset" / UC2017_FILE
    hri(ws, "dataset", "import", path, "--variant", UC2017_VARIANT)
    runs = loso(ws, "sg", seeds)
    users = sorted(runs[0]["mlp"])
    return {"file": UC2017_FILE, "variant": UC2017_VARIANT, "seeds": seeds,
            "models": models_over_seeds(runs, {"all": users})}


def _pct(s: dict) -> str:
    return f"{100 * s['mean']:.1f} ± {100 * s['sd']:.1f}"


def _us(s: dict) -> str:
    return f"{1e3 * s['median']:,.1f} ({1e3 * s['min']:,.1f}–{1e3 * s['max']:,.1f})"


def _table(models: dict, groups: dict[str, str], who: str) -> list[str]:
    """Accuracy as mean ± sd over seeds per group, the worst subject, and the per-sample cost."""
    head = ["model", "pooled %"] + list(groups.values()) + [f"worst {who} % (seeds' range)", "µs / sample, median (range)"]
    lines = ["| " + " | ".join(head) + " |", "|---" * len(head) + "|"]
    for m, s in models.items():
        w = s["worst"]
        cols = [NAMES.get(m, m), _pct(s["pooled"])] + [_pct(s["groups"][g]) for g in groups]
        cols += [f"{w['subject']} {100 * w['mean']:.1f} ({100 * w['min']:.1f}–{100 * w['max']:.1f})", _us(s["per_sample_ms"])]
        lines.append("| " + " | ".join(cols) + " |")
    return lines


def markdown(e: dict, u: dict, seconds: float) -> str:
    seg = e["segmentation"]
    ratio = e["cnn_cost_ratio_vs_minirocket"]
    seeds = ", ".join(map(str, e["seeds"]))

    def cut(name: str, label: str) -> str:
        g = seg[name]
        return (f"{label}: {g['exactly_9']}/{g['recordings']} ({100 * g['fraction']:.1f} %); "
                + ", ".join(f"{c} blocks: {n}" for c, n in g["distribution"].items()))

    lines = [
        "# hri on real data", "",
        f"Measured by `.venv/bin/python bench/real_data.py` in {seconds / 60:.1f} min; every figure below comes from that run.",
        f"Accuracies are mean ± sd over seeds {seeds} of `hri eval --seed`; per-sample costs are the median and range over "
        "those runs.", "",
        "## EAAI inertial gestures (wrist + finger IMU, 20 subjects x 10 recordings, gestures 1..9 in order)", "",
        ("Data: *Gesture Recognition System for Real-time Mobile Robot Control Based on Inertial Sensors and Motion "
         "Strings*, Engineering Applications of Artificial Intelligence; CC BY-NC-SA 4.0."), "",
        ("Subjects 1–10 are the development subjects (design choices are made on them only), 11–20 the test. "
         "The design in use (the block-count GA's tie-break, w as a gene, the gyro offset removal, the CNN) was chosen "
         "before that split, while looking at subjects 6–20, so the test figures below were seen during its design."), "",
        f"- Imported {e['recordings']} recordings with `layouts/eaai.yaml` (`hri recordings import`).",
        (f"- Segmentation: `hri calibrate --blocks 9 --w-range 20:100` on {', '.join(e['calibration']['subjects'])} only "
         f"(GA, block-count fitness): w = {e['calibration']['w']} frames, thresholds "
         + ", ".join(f"{k} {v:.3g}" for k, v in e["calibration"]["thresholds"].items()) + "."),
        "- Recordings segmented into exactly 9 dynamic blocks, "
        + "; ".join([cut("calibration", "calibration subjects 1–5"), cut("development", "development subjects 6–10"),
                     f"**{cut('test', 'test subjects 11–20')}**"]) + ".",
        (f"- Dataset: the {e['dataset']['recordings_used']} recordings (all subjects) cut into exactly 9, blocks labelled "
         f"G1..G9 by order (`hri dataset build --segmentation order`), {e['dataset']['samples']} DG samples of 42 frames x 10 channels."),
        "", "### Gestures from the stream, end to end", "", *stream_markdown(e["stream"]),
        "", "### Leave-subject-out, all models in each `hri eval` run", "",
        *_table(e["models"], {"development": "subjects 1–10, mean %", "test": "subjects 11–20, mean %"}, "subject"), "",
        (f"The CNN's per-sample cost against MiniRocket's, measured in the same run: {ratio['median']:.0f}x cheaper "
         f"(median; {ratio['min']:.0f}–{ratio['max']:.0f}x over the runs)."), "",
        (f"CNN bundle (seed 0, trained on everyone): `{e['bundle']['path']}`; ONNX Runtime against torch at export: "
         f"max |Δp| {e['bundle']['parity']['max_abs_diff']:.1g} on {e['bundle']['parity']['samples']} samples; "
         f"`hri bundle verify`: {e['bundle']['verify']}"), "",
        "## UC2017 static gestures (data glove + tracker, 24 classes, 8 users)", "",
        "Data: Simão et al., UC2017 SG24, MIT licence.", "",
        (f"`hri dataset import {u['file']} --variant {u['variant']}` (22 glove values, sin and cos of the 3 Euler angles: "
         "the absolute position and the raw angles differ between the users' setups), leave-one-user-out:"), "",
        *_table(u["models"], {"all": "mean per user %"}, "user")]
    users = sorted(next(iter(u["models"].values()))["per_subject"])
    lines += ["", "| per user, mean over seeds | " + " | ".join(users) + " |", ("|---" * (len(users) + 1)) + "|"]
    for m, s in u["models"].items():
        lines.append(f"| {NAMES.get(m, m)} | " + " | ".join(f"{100 * s['per_subject'][x]['mean']:.1f}" for x in users) + " |")
    return "\n".join(lines + [""])


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--shared", type=Path, default=ROOT.parent / "shared" / "datasets", help="the shared datasets folder")
    parser.add_argument("--out", type=Path, default=ROOT / "artifacts" / "real-data", help="workspaces of the two datasets")
    parser.add_argument("--seeds", default="0,1,2", help="seeds of every trained model, comma-separated (at least 3 for a spread)")
    parser.add_argument("--stream-only", action="store_true", help="Only the stream figures, on the EAAI workspace a "
                        "full run left in --out (written to artifacts/reports/real-data-stream.{md,json})")
    parser.add_argument("--stream-shots", type=int, default=0, metavar="K", help="With --stream-only: each held-out bundle "
                        "refit with K shots of its subject (written to artifacts/reports/real-data-stream-shotsK.{md,json})")
    parser.add_argument("--shots", choices=("development", "test"), help="Only the k-shot leave-subject-out tables of "
                        "bench/shots.py on that split's subjects (written to artifacts/reports/shots-SPLIT.{md,json})")
    args = parser.parse_args()
    seeds = [int(x) for x in args.seeds.split(",") if x]
    reports = ROOT / "artifacts" / "reports"
    if args.shots:
        from bench.shots import run

        print(run(ROOT, args.out, args.shared, args.shots, seeds, hri))
        return
    if args.stream_only:
        if not (args.out / "eaai" / "artifacts" / "datasets" / "dg.parquet").is_file():
            sys.exit(f"no EAAI workspace in {args.out / 'eaai'}: run the whole benchmark once first")
        start = time.perf_counter()
        stream = stream_loso(args.out / "eaai", seeds, args.stream_shots)
        k = args.stream_shots
        name, flag = (f"real-data-stream-shots{k}", f" --stream-shots {k}") if k else ("real-data-stream", "")
        text = "\n".join([f"# EAAI: gestures from the stream{f', {k} shots' if k else ''}", "",
                          f"Measured by `.venv/bin/python bench/real_data.py --stream-only{flag}` in {(time.perf_counter() - start) / 60:.1f} min.",
                          "", *stream_markdown(stream), ""])
        write_atomic(reports / f"{name}.md", lambda tmp: tmp.write_text(text))
        write_json(reports / f"{name}.json", stream)
        print(text)
        return
    for folder in ("eaai-inertial-gestures", "uc2017-static"):
        if not (args.shared / folder).is_dir():
            sys.exit(f"dataset folder not found: {args.shared / folder} (pass --shared)")
    start = time.perf_counter()
    e = eaai(args.shared, args.out / "eaai", seeds)
    u = uc2017(args.shared, args.out / "uc2017", seeds)
    seconds = time.perf_counter() - start
    text = markdown(e, u, seconds)
    write_atomic(reports / "real-data.md", lambda tmp: tmp.write_text(text))
    write_json(reports / "real-data.json", {"eaai": e, "uc2017": u, "seconds": seconds})
    print(text)
    print(reports / "real-data.md")


if __name__ == "__main__":
    main()
