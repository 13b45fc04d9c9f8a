"""Live recognition on the simulator: the paper's method against hri's, step by step, in one run.

Usage: .venv/bin/python bench/stream.py [--from WORKSPACE] [--shifts 2] [--seeds 0,1,2] [--jobs 2] [--work DIR]

Bundles: ``hri dataset build --subjects A,B`` (params.yaml's subjects.train) from the ``full`` and
``shift`` (seed 0) sessions, as ``dvc.yaml`` does, once ``--no-none`` and once ``--none``; per
training seed ``hri train --model mlp --seed N`` and ``hri export``. ``--from`` copies those
recordings and ``artifacts/calibration/experts.json`` from a workspace (e.g. after ``make demo``);
without it they are recorded and calibrated here.

Evaluated on recordings no bundle saw: per subject A-G, ``shift`` sessions of seeds 1..``--shifts``
(about 5.3 min of work each: false activations per hour, recall of the shift's commands) and one
gesture session (bench/stream-gestures.yaml, seed 1: event P/R/F1, latency). Every recording is
replayed once through the live recognizer (:func:`pipeline.runtime.replay.replay_runs`, deploy's
40 ms batches), with one recognizer per row fed the same batches:

1. paper: the bundle without ``none``, the paper's gates (SG 0.6 s, DG 2-6 s), eq. 1's end, no merge;
2. + bundle gates: the same bundle, its fitted gates, eq. 1's end, no merge;
3. + none: the bundle with ``none``, its gates, eq. 1's end, no merge;
4. hri (default): the bundle with ``none``, ``RecognizerConfig()`` (gates, early end, merge).

Scored by ``hri eval stream``'s scorer (:mod:`pipeline.evaluation.stream`, the events of
:func:`pipeline.evaluation.streamrun.events`); DG latency is the scorer's latencies of hits on DG
truth events. Figures per subject group, mean ± sd over training seeds; the FA/h interval is the
exact Poisson 95 % one of the counts of all seeds together. The per-push cost (wall clock of each
batch's ``push``) is a ratio to the paper row's in the same pass. Writes
``artifacts/reports/stream-bench.{md,json}`` under the repository; never passes or fails.
"""

from __future__ import annotations

import argparse
import shutil
import sys
import tempfile
import time
from concurrent.futures import ProcessPoolExecutor, ThreadPoolExecutor
from dataclasses import dataclass, replace
from functools import cache
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from bench.real_data import hri  # noqa: E402
from pipeline.bundle.load import Bundle, load  # noqa: E402
from pipeline.evaluation import stream  # noqa: E402
from pipeline.evaluation.streamrun import events  # noqa: E402
from pipeline.fileio import write_atomic, write_json  # noqa: E402
from pipeline.params import Params  # noqa: E402
from pipeline.runtime.recognizer import RecognizerConfig, segmentation_for  # noqa: E402
from pipeline.runtime.replay import replay_runs  # noqa: E402
from pipeline.runtime.tasks import load_mapping  # noqa: E402

SUBJECTS = "ABCDEFG"
GROUPS = {"C, D (development)": "CD", "E-G (held out)": "EFG", "A-G (A, B trained on)": SUBJECTS}
GESTURES = ROOT / "bench" / "stream-gestures.yaml"
EQ1 = RecognizerConfig(early_end_s=None, merge_s=None)  # the paper's DG end: eq. 1, no fragments merged
PAPER_GATES = replace(EQ1, sg_min_s=0.6, dg_min_s=2.0, dg_max_s=6.0)
# name, bundle variant (dataset build flag), recognizer config
ROWS = (("paper", "no-none", PAPER_GATES),
        ("+ bundle gates", "no-none", EQ1),
        ("+ none", "none", EQ1),
        ("hri (default)", "none", RecognizerConfig()))


@dataclass(frozen=True)
class Run:
    """One recording replayed on one seed's bundles: per row, its score, the latencies of its hits
    on DG truth events (s) and the wall time of each push (s)."""

    seed: int
    subject: str
    session: str  # shift or gestures
    scores: tuple[stream.RecordingScore, ...]
    dg_latency_s: tuple[tuple[float, ...], ...]
    push_s: tuple[np.ndarray, ...]


def prepare_training(ws: Path, source: Path | None, train: list[str]) -> None:
    """``ws`` with the training subjects' full and shift sessions and the experts' calibration."""
    calibration = ws / "artifacts" / "calibration" / "experts.json"
    for s in train:
        for protocol in ("full", "shift") if source else ("full", "shift", "segmentation"):
            out = ws / "recordings" / s / f"{protocol}.mcap"
            there = source / "recordings" / s / f"{protocol}.mcap" if source else None
            out.parent.mkdir(parents=True, exist_ok=True)
            if there and there.is_file():
                shutil.copy(there, out)
            else:
                hri(ws, "record", "--subject", s, "--protocol", protocol, "--no-speech", "--out", out)
    known = source / "artifacts" / "calibration" / "experts.json" if source else None
    if known and known.is_file():
        calibration.parent.mkdir(parents=True, exist_ok=True)
        shutil.copy(known, calibration)
    else:
        hri(ws, "calibrate", "--subject", "experts")
        for s in train:  # the calibration sessions are not part of dvc.yaml's dataset
            (ws / "recordings" / s / "segmentation.mcap").unlink()


def record_evaluation(ws: Path, shifts: int, jobs: int) -> list[Path]:
    """Every subject's shift sessions of seeds 1..``shifts`` and its gesture session (seed 1)."""
    todo = [(s, "shift", n) for s in SUBJECTS for n in range(1, shifts + 1)] + [(s, str(GESTURES), 1) for s in SUBJECTS]

    def one(item: tuple[str, str, int]) -> Path:
        s, protocol, seed = item
        out = ws / "recordings" / s / f"{'shift' if protocol == 'shift' else 'gestures'}-{seed}.mcap"
        if not out.is_file():
            hri(ws, "record", "--subject", s, "--protocol", protocol, "--seed", str(seed), "--no-speech", "--out", out)
        return out

    with ThreadPoolExecutor(jobs) as pool:
        return list(pool.map(one, todo))


def make_bundles(ws: Path, out: Path, train: list[str], seeds: list[int]) -> dict[tuple[str, int], Path]:
    """Per (variant, seed) an exported bundle in ``out``."""
    made = {}
    for variant in dict.fromkeys(v for _, v, _ in ROWS):
        hri(ws, "dataset", "build", "--subjects", ",".join(train), f"--{variant}")
        for seed in seeds:
            hri(ws, "train", "--model", "mlp", "--seed", str(seed))
            path = Path(hri(ws, "export", "--model", "mlp", "--version", "1.0.0").split()[-1])
            made[(variant, seed)] = path.rename(out / f"{variant}-{seed}.onnx")
    return made


@cache
def _bundle(path: Path) -> Bundle:
    return load(path)


def replay_one(recording: Path, seed: int, bundles: dict[tuple[str, int], Path]) -> Run:
    """``recording`` replayed on ``seed``'s bundles, every row in one pass, and scored."""
    runs = tuple((_bundle(bundles[(variant, seed)]), config) for _, variant, config in ROWS)
    paper = runs[0][0]
    thresholds, w, k_s = segmentation_for(paper)  # both variants are segmented with the experts' calibration
    out = replay_runs(recording, runs, thresholds, w, k_s, load_mapping())
    rec = out[0].recording
    truth, work = stream.truth_events(rec.annotations), stream.work_spans(rec.annotations)
    scores = tuple(stream.score_blocks(truth, events(r.gestures), work) for r in out)
    dg = tuple(tuple(lat for (_, ti), lat in zip(s.matches, s.latencies_s) if truth[ti].label.startswith("DG")
                     and "+" not in truth[ti].label) for s in scores)
    return Run(seed, rec.subject, recording.stem.split("-")[0], scores, dg,
               tuple(np.asarray(r.push_s, dtype=np.float32) for r in out))


def _runs(runs: list[Run], seed: int | None, group: str, session: str) -> list[Run]:
    return [r for r in runs if (seed is None or r.seed == seed) and r.subject in group and r.session == session]


def _summary(runs: list[Run], row: int) -> dict:
    by: dict[str, list[stream.RecordingScore]] = {}
    for r in runs:
        by.setdefault(r.subject, []).append(r.scores[row])
    return stream.summarise(by)["pooled"]


def _pct(x: np.ndarray, q: float) -> float | None:
    return float(np.percentile(x, q)) if len(x) else None


def figures(runs: list[Run], seed: int, group: str, row: int) -> dict:
    """One seed's figures of one row on one group."""
    shift, gest = _runs(runs, seed, group, "shift"), _runs(runs, seed, group, "gestures")
    s, g = _summary(shift, row), _summary(gest, row)
    dg = np.array([x for r in gest for x in r.dg_latency_s[row]])
    cost = [np.concatenate([r.push_s[i] for r in shift + gest]) for i in (0, row)]
    return {"shift": s, "gestures": g, "fa_per_h": s["false_activations"]["per_h"], "shift_recall": s["recall"]["value"],
            "precision": g["precision"]["value"], "recall": g["recall"]["value"], "f1": g["f1"]["value"],
            "dg_latency_s": {"n": len(dg), "p50": _pct(dg, 50), "p99": _pct(dg, 99)},
            "push_ms": {q: 1e3 * _pct(cost[1], q) for q in (50, 99)},
            "push_ratio": {q: _pct(cost[1], q) / _pct(cost[0], q) for q in (50, 99)}}


def _ms(v: list) -> str:
    v = [x for x in v if x is not None]
    return f"{1e3 * np.mean(v):.0f} ± {1e3 * np.std(v, ddof=1) if len(v) > 1 else 0:.0f}" if v else "–"


def _mean_sd(v: list, scale: float = 1.0, digits: int = 1) -> str:
    return f"{scale * np.mean(v):.{digits}f} ± {scale * np.std(v, ddof=1) if len(v) > 1 else 0:.{digits}f}"


def report(runs: list[Run], seeds: list[int]) -> tuple[str, dict]:
    """The markdown table and the JSON of every figure."""
    lines = ["# Live recognition on the simulator: the paper's method, step by step to hri's", "",
             f"Mean ± sd over training seeds {','.join(map(str, seeds))}. FA/h: false activations per hour of work in the "
             "shift sessions, [exact Poisson 95 % interval of the counts of all seeds together, count in hours]; "
             "shift recall: of the shift's commands; P/R/F1: events of the gesture sessions; latency: detection minus "
             "the truth end of the motion (DG: hits on DG events; all: every hit); push: per-batch cost as a ratio "
             "to the paper row in the same pass (paper row: ms).", "",
             "| subjects | row | FA/h | shift recall % | P % | R % | F1 % | DG latency p50 / p99 ms | "
             "all latency p50 / p99 ms | push p50 / p99 |", "|---|---|---|---|---|---|---|---|---|---|"]
    out: dict = {"rows": {name: {"variant": v, "config": {k: str(x) for k, x in vars(c).items()}} for name, v, c in ROWS},
                 "seeds": seeds, "groups": {}}
    for gname, group in GROUPS.items():
        out["groups"][gname] = {}
        for row, (name, _, _) in enumerate(ROWS):
            per = [figures(runs, seed, group, row) for seed in seeds]
            fa = _summary(_runs(runs, None, group, "shift"), row)["false_activations"]
            out["groups"][gname][name] = {"per_seed": dict(zip(map(str, seeds), per)), "false_activations_all_seeds": fa}
            lat = lambda key, part: [(f[key] if key == "dg_latency_s" else f["gestures"]["latency_s"])[part] for f in per]  # noqa: E731
            push = ([_mean_sd([f["push_ms"][q] for f in per], digits=2) + " ms" for q in (50, 99)] if row == 0 else
                    [_mean_sd([f["push_ratio"][q] for f in per], digits=2) for q in (50, 99)])
            interval = f"[{fa['interval'][0]:.2f}–{fa['interval'][1]:.2f}, {fa['k']} in {fa['work_h']:.1f} h]" if fa["work_h"] else ""
            lines.append(" | ".join([
                f"| {gname}", name, f"{_mean_sd([f['fa_per_h'] for f in per], digits=2)} {interval}",
                _mean_sd([f["shift_recall"] for f in per], 100), _mean_sd([f["precision"] for f in per], 100),
                _mean_sd([f["recall"] for f in per], 100), _mean_sd([f["f1"] for f in per], 100),
                f"{_ms(lat('dg_latency_s', 'p50'))} / {_ms(lat('dg_latency_s', 'p99'))}",
                f"{_ms(lat('latency_s', 'p50'))} / {_ms(lat('latency_s', 'p99'))}", f"{push[0]} / {push[1]} |"]))
    return "\n".join(lines + [""]), out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--from", dest="source", type=Path, help="a workspace whose training recordings and calibration to copy")
    ap.add_argument("--shifts", type=int, default=2, help="shift sessions per subject (seeds 1..N)")
    ap.add_argument("--seeds", default="0,1,2", help="training seeds")
    ap.add_argument("--jobs", type=int, default=2, help="recordings replayed at once")
    ap.add_argument("--work", type=Path, help="keep the workspaces here (default: a temporary folder)")
    args = ap.parse_args()
    seeds = [int(s) for s in args.seeds.split(",")]
    train = Params.load(ROOT).get("subjects.train")
    start = time.perf_counter()
    with tempfile.TemporaryDirectory(prefix="hri-streambench-") as tmp:
        work = args.work or Path(tmp)
        (work / "bundles").mkdir(parents=True, exist_ok=True)
        prepare_training(work / "train", args.source, train)
        recordings = record_evaluation(work / "eval", args.shifts, args.jobs)
        bundles = make_bundles(work / "train", work / "bundles", train, seeds)
        runs = []
        with ProcessPoolExecutor(args.jobs) as pool:
            futures = [pool.submit(replay_one, rec, seed, bundles) for seed in seeds for rec in recordings]
            for i, f in enumerate(futures, 1):
                runs.append(f.result())
                print(f"  replayed {i}/{len(futures)} ({time.perf_counter() - start:.0f} s)", flush=True)
    text, data = report(runs, seeds)
    data["wall_s"] = round(time.perf_counter() - start)
    data["shifts_per_subject"] = args.shifts
    reports = ROOT / "artifacts" / "reports"
    write_atomic(reports / "stream-bench.md", lambda p: p.write_text(text))
    write_json(reports / "stream-bench.json", data)
    print(text)
    print(f"wall {data['wall_s']} s; {reports / 'stream-bench.md'}")


if __name__ == "__main__":
    main()
