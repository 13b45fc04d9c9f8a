"""hri on two public datasets, through its own commands: EAAI inertial gestures and UC2017 static gestures.

Usage: .venv/bin/python bench/real_data.py [--shared ../shared/datasets] [--out artifacts/real-data]

EAAI (20 subjects x 10 continuous recordings, gestures 1..9 in order, no labels):
``hri recordings import`` with layouts/eaai.yaml, ``hri calibrate --blocks 9`` on subjects 1-5
(the GA's block-count fitness, with the window as a gene), ``hri segment`` on everything, the
count distribution on subjects 6-20, ``hri dataset build --segmentation order``, then
``hri eval --leave-subject-out`` with the paper's MLP and SVM, 1-NN DTW, MiniRocket and
hri's CNN in the same run; the CNN is trained on everyone, exported and verified as a bundle.
UC2017 (24 static gestures, 8 users): ``hri dataset import`` and leave-one-user-out with MLP,
SVM and a random forest. Every figure in ``artifacts/reports/real-data.{md,json}`` is measured
in the run that writes it. Never pass/fail.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path[:0] = [str(ROOT), str(ROOT / "tests")]

from conftest import run_hri

from pipeline.evaluation.metrics import wilson
from pipeline.evaluation.report import timing
from pipeline.fileio import write_atomic, write_json

ORDER = [f"G{i}" for i in range(1, 10)]
CALIBRATION_SUBJECTS = [f"S{i:02d}" for i in range(1, 6)]
UC2017_FILE = "SG24_dataset_euler.h5"
UC2017_VARIANT = "glove+sincos"
NAMES = {"mlp": "MLP (paper)", "svm": "SVM (paper)", "dtw": "1-NN DTW", "minirocket": "MiniRocket", "cnn": "hri CNN",
         "rf": "random forest"}


def hri(workspace: Path, *args: str | Path) -> str:
    """Run one hri command as a user would (the tests' ``run_hri``); its stdout. A failure ends
    the benchmark with its message."""
    shown = " ".join(map(str, args))
    print(f"$ hri {shown[:160]}{' ...' if len(shown) > 160 else ''}", flush=True)
    t = time.perf_counter()
    code, out, err = run_hri("--workspace", workspace, *args, cwd=ROOT, timeout=None)
    if code:
        sys.exit(f"hri {args[0]} failed: {err.strip().splitlines()[-1] if err.strip() else code}")
    print(f"  {time.perf_counter() - t:.0f} s", flush=True)
    return out


def summary(cells: dict[str, dict]) -> dict:
    """Pooled accuracy with its Wilson interval, the per-subject spread and the per-sample cost."""
    n = sum(c["n"] for c in cells.values())
    k = sum(round(c["accuracy"] * c["n"]) for c in cells.values())
    per = np.array([c["accuracy"] for c in cells.values()])
    fit_s, ms = timing(cells)
    return {"pooled": k / n, "wilson": wilson(k, n), "n": n, "subject_mean": float(per.mean()), "subject_min": float(per.min()),
            "subject_max": float(per.max()), "subject_std": float(per.std()), "per_sample_ms": ms, "fit_s": fit_s}


def eaai(shared: Path, ws: Path) -> dict:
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
    held_out = {k: v for k, v in counts.items() if k.split("/")[0] not in CALIBRATION_SUBJECTS}
    fitted = {k: v for k, v in counts.items() if k.split("/")[0] in CALIBRATION_SUBJECTS}
    exact = sum(v == 9 for v in held_out.values())
    subjects = sorted({k.split("/")[0] for k in counts})
    hri(ws, "dataset", "build", "--subjects", ",".join(subjects), "--segmentation", "order", "--order", ",".join(ORDER),
        "--dg", "channels", "--eta", "42", "--calibration", cal)
    hri(ws, "eval", "--leave-subject-out", "--baselines", "--methods", "mlp,svm,cnn")
    result = json.loads((ws / "artifacts" / "reports" / "eval-loso.json").read_text())
    models = {m: summary(cells) for m, cells in result["cells"]["dg"].items()}
    hri(ws, "train", "--subjects", ",".join(subjects), "--model", "cnn")
    bundle = hri(ws, "export", "--model", "cnn").strip().splitlines()[-1]
    verified = hri(ws, "bundle", "verify", bundle).strip()
    return {
        "recordings": len(counts), "calibration": {"subjects": CALIBRATION_SUBJECTS, "w": calibration["params"]["w"],
                                                   "thresholds": calibration["thresholds"], "fitness": calibration["fitness"],
                                                   "missed_on_calibration": calibration["error"]},
        "segmentation": {"held_out": len(held_out), "exactly_9": exact, "fraction": exact / len(held_out),
                         "distribution": {str(c): sum(v == c for v in held_out.values()) for c in sorted(set(held_out.values()))},
                         "calibration_exactly_9": sum(v == 9 for v in fitted.values()), "calibration_recordings": len(fitted)},
        "dataset": {"samples": models["mlp"]["n"], "recordings_used": sum(v == 9 for v in counts.values())},
        "models": models, "bundle": {"path": bundle, "verify": verified},
    }


def uc2017(shared: Path, ws: Path) -> dict:
    path = shared / "uc2017-static" / "dataset" / UC2017_FILE
    hri(ws, "dataset", "import", path, "--variant", UC2017_VARIANT)
    hri(ws, "eval", "--leave-subject-out", "--baselines")
    result = json.loads((ws / "artifacts" / "reports" / "eval-loso.json").read_text())
    return {"file": UC2017_FILE, "variant": UC2017_VARIANT,
            "models": {m: summary(cells) for m, cells in result["cells"]["sg"].items()},
            "per_user": {m: {s: c["accuracy"] for s, c in cells.items()} for m, cells in result["cells"]["sg"].items()}}


def _row(name: str, s: dict, baseline_ms: float | None = None) -> str:
    low, high = s["wilson"]
    cost = f"{1e3 * s['per_sample_ms']:.1f}" + (f" ({baseline_ms / s['per_sample_ms']:.0f}x cheaper)" if baseline_ms and
                                                   s["per_sample_ms"] < baseline_ms else "")
    return (f"| {name} | {100 * s['pooled']:.1f} ({100 * low:.1f}–{100 * high:.1f}) | {100 * s['subject_mean']:.1f} | "
            f"{100 * s['subject_min']:.1f}–{100 * s['subject_max']:.1f} | {cost} | {s['fit_s']:.1f} |")


def markdown(e: dict, u: dict, seconds: float) -> str:
    seg = e["segmentation"]
    head = ("| model | LOSO accuracy % (95 % Wilson) | mean per subject | subject range | µs / sample | fit s / fold |\n"
            "|---|---|---|---|---|---|")
    rocket = e["models"]["minirocket"]["per_sample_ms"]
    lines = [
        "# hri on real data", "",
        f"Measured by `.venv/bin/python bench/real_data.py` in {seconds / 60:.1f} min; every figure below comes from that run.", "",
        "## EAAI inertial gestures (wrist + finger IMU, 20 subjects x 10 recordings, gestures 1..9 in order)", "",
        ("Data: *Gesture Recognition System for Real-time Mobile Robot Control Based on Inertial Sensors and Motion "
         "Strings*, Engineering Applications of Artificial Intelligence; CC BY-NC-SA 4.0."), "",
        f"- Imported {e['recordings']} recordings with `layouts/eaai.yaml` (`hri recordings import`).",
        (f"- Segmentation: `hri calibrate --blocks 9 --w-range 20:100` on {', '.join(e['calibration']['subjects'])} only "
         f"(GA, block-count fitness): w = {e['calibration']['w']} frames, thresholds "
         + ", ".join(f"{k} {v:.3g}" for k, v in e["calibration"]["thresholds"].items())
         + f"; {seg['calibration_exactly_9']}/{seg['calibration_recordings']} calibration recordings cut into 9."),
        (f"- **Held-out subjects 6–20: {seg['exactly_9']}/{seg['held_out']} recordings "
         f"({100 * seg['fraction']:.1f} %) segmented into exactly 9 dynamic blocks.** Count distribution: "
         + ", ".join(f"{c} blocks: {n}" for c, n in seg["distribution"].items()) + "."),
        (f"- Dataset: the {e['dataset']['recordings_used']} recordings (all subjects) cut into exactly 9, blocks labelled "
         f"G1..G9 by order (`hri dataset build --segmentation order`), {e['dataset']['samples']} DG samples of 42 frames x 10 channels."),
        "", "### Leave-subject-out, all models in one `hri eval` run", "", head,
    ]
    for m, s in e["models"].items():
        lines.append(_row(NAMES.get(m, m), s, rocket if m != "minirocket" else None))
    lines += ["", f"CNN bundle: `{e['bundle']['path']}`; `hri bundle verify`: {e['bundle']['verify']}", "",
              "## UC2017 static gestures (data glove + tracker, 24 classes, 8 users)", "",
              "Data: Simão et al., UC2017 SG24, MIT licence.", "",
              (f"`hri dataset import {u['file']} --variant {u['variant']}` (22 glove values, sin and cos of the 3 Euler angles: "
               "the absolute position and the raw angles differ between the users' setups), leave-one-user-out:"), "", head]
    for m, s in u["models"].items():
        lines.append(_row(NAMES.get(m, m), s))
    users = sorted(next(iter(u["per_user"].values())))
    lines += ["", "| per user | " + " | ".join(users) + " |", ("|---" * (len(users) + 1)) + "|"]
    for m, per in u["per_user"].items():
        lines.append(f"| {NAMES.get(m, m)} | " + " | ".join(f"{100 * per[s]:.1f}" for s in users) + " |")
    return "\n".join(lines + [""])


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--shared", type=Path, default=ROOT.parent / "shared" / "datasets", help="the shared datasets folder")
    parser.add_argument("--out", type=Path, default=ROOT / "artifacts" / "real-data", help="workspaces of the two datasets")
    args = parser.parse_args()
    for folder in ("eaai-inertial-gestures", "uc2017-static"):
        if not (args.shared / folder).is_dir():
            sys.exit(f"dataset folder not found: {args.shared / folder} (pass --shared)")
    start = time.perf_counter()
    e = eaai(args.shared, args.out / "eaai")
    u = uc2017(args.shared, args.out / "uc2017")
    seconds = time.perf_counter() - start
    text = markdown(e, u, seconds)
    reports = ROOT / "artifacts" / "reports"
    write_atomic(reports / "real-data.md", lambda tmp: tmp.write_text(text))
    write_json(reports / "real-data.json", {"eaai": e, "uc2017": u, "seconds": seconds})
    print(text)
    print(reports / "real-data.md")


if __name__ == "__main__":
    main()
