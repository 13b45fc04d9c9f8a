"""Detection delay of dynamic gestures live: eq. 1's end against the early end, in the same run.

Usage: .venv/bin/python bench/delay.py [--sim WS] [--eaai WS] [--confirm-s 0.25] [--confidence 0.95]
       [--sim-gates 3:6] [--eaai-gates 0.2:3] [--runs 3]

Every recording is replayed through the live recognizer (``pipeline.runtime.replay``, deploy's
40 ms batches) with two recognizers fed the same batches: eq. 1 (a DG is known w - 1 frames after
the motion stopped) and ``RecognizerConfig.early_end_s`` / ``early_confidence``. Scored on DG
events: a hit is the truth's label with its block ending within the truth motion ± 0.5 s, one
event per truth; latency is from the truth end of the motion to the event, over hits.

- simulator (``--sim``, a workspace after ``make demo``; its bundle is trained on A, B): the truth
  motion is the ``dynamic`` annotation with the DG's label inside each ``dg`` or ``composed`` step.
  C and D are the subjects the method was tuned on, E-G unseen; A-G includes the training subjects.
- EAAI (``--eaai``, a workspace with a bundle trained on S01-S05, its calibration
  ``artifacts/calibration/eaai.json`` and ``hri segment``'s blocks): subjects S06-S10, the truth is
  the offline segmentation's dynamic blocks of a recording cut into exactly 9, labelled G1..G9 by
  order (other recordings have no truth and are skipped). Tuned on these subjects.

Latencies come from the recordings' stamps, so they are the same in every run; the per-batch cost
of ``push`` is the wall clock, given as the median over ``--runs`` of each run's p50 / p99.
Prints ratios (early / eq. 1); never pass/fail.
"""

from __future__ import annotations

import argparse
import json
import sys
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from pipeline.bundle.load import Bundle, newest
from pipeline.recording.reader import Recording
from pipeline.runtime import load_bundle
from pipeline.runtime.recognizer import Gesture, RecognizerConfig
from pipeline.runtime.replay import Replayed, replay_configs
from pipeline.runtime.tasks import Mapping, load_mapping

HIT_S = 0.5
SIM_GROUPS = {"C-G (C, D tuned on)": "CDEFG", "E-G (unseen)": "EFG", "A-G (A, B trained on)": "ABCDEFG"}
EAAI_SUBJECTS = [f"S{i:02d}" for i in range(6, 11)]
Truth = list[tuple[str, int, int]]  # label, start_ns, stop_ns of each truth motion


@dataclass
class Tally:
    """Hits, false and missed events, latencies (ms) and per-batch costs (s) of one method."""

    hits: int = 0
    false: int = 0
    missed: int = 0
    latency_ms: list[float] | None = None
    cost_s: list[float] | None = None

    def add(self, truth: Truth, r: Replayed) -> None:
        events = [g for g in r.gestures if g.kind == "dg"]
        hits, latency = match(truth, events)
        self.hits += hits
        self.false += len(events) - hits
        self.missed += len(truth) - hits
        self.latency_ms = (self.latency_ms or []) + latency
        self.cost_s = (self.cost_s or []) + list(r.push_s)

    @property
    def f1(self) -> float:
        return 2 * self.hits / max(1, 2 * self.hits + self.false + self.missed)


def match(truth: Truth, events: list[Gesture]) -> tuple[int, list[float]]:
    """Hits (one event per truth, in order) and their latencies in ms."""
    used: set[int] = set()
    latency = []
    for label, start, stop in truth:
        for i, g in enumerate(events):
            if i not in used and g.label == label and start - HIT_S * 1e9 <= g.stop_ns <= stop + HIT_S * 1e9:
                used.add(i)
                latency.append((g.detected_ns - stop) / 1e6)
                break
    return len(used), latency


def sim_truth(rec: Recording) -> Truth:
    motions = [a for a in rec.annotations if a.kind == "dynamic"]
    out = []
    for step in (a for a in rec.annotations if a.kind in ("dg", "composed")):
        label = step.label.split("+")[0]
        inside = [a for a in motions if a.label == label and step.start_ns <= a.start_ns <= step.stop_ns]
        if inside:
            out.append((label, inside[0].start_ns, inside[0].stop_ns))
    return out


class _NoSgHead:
    """A DG-only bundle for the recognizer of main, which wants an SG head: SGs never answer.
    Needed until the recognizer runs DG-only bundles itself (issue 19, point 2)."""

    def __init__(self, bundle: Bundle):
        self.bundle, self.kinds, self.source, self.manifest = bundle, ("sg", "dg"), bundle.source, bundle.manifest
        self.labels = {"sg": [], **bundle.labels}

    def check_layout(self, layout: dict, source: str) -> None:
        self.bundle.check_layout(layout, source)

    def predict(self, kind: str, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        return (np.array(["none"]), np.array([0.0])) if kind == "sg" else self.bundle.predict(kind, x)


def run_sim(ws: Path, configs: tuple[RecognizerConfig, ...]) -> dict[str, list[Tally]]:
    bundle = load_bundle(newest(ws / "artifacts" / "bundles"))
    cal = json.loads((ws / "artifacts" / "calibration" / "experts.json").read_text())
    mapping = load_mapping()
    per: dict[str, list[Tally]] = {}
    for s in SIM_GROUPS["A-G (A, B trained on)"]:
        out = replay_configs(ws / "recordings" / s / "full.mcap", bundle, cal["thresholds"], cal["params"]["w"],
                             cal["params"]["k_s"], mapping, configs)
        per[s] = [Tally() for _ in configs]
        truth = sim_truth(out[0].recording)
        for t, r in zip(per[s], out):
            t.add(truth, r)
        print(f"  sim {s}: {len(truth)} DGs", flush=True)
    return {g: [merge([per[s][i] for s in members]) for i in range(len(configs))] for g, members in SIM_GROUPS.items()}


def run_eaai(ws: Path, configs: tuple[RecognizerConfig, ...]) -> dict[str, list[Tally]]:
    import pandas as pd

    bundle = load_bundle(newest(ws / "artifacts" / "bundles"))
    served = bundle if "sg" in bundle.kinds else _NoSgHead(bundle)
    cal = json.loads((ws / "artifacts" / "calibration" / "eaai.json").read_text())
    mapping = Mapping({}, "none")  # G1..G9 command no robot; no SG is immediate
    tallies = [Tally() for _ in configs]
    skipped = 0
    for s in EAAI_SUBJECTS:
        for path in sorted((ws / "recordings" / s).glob("*.mcap")):
            blocks = pd.read_parquet(ws / "artifacts" / "segments" / s / f"{path.stem}.parquet")
            blocks = blocks[blocks["kind"] == "dynamic"]
            if len(blocks) != 9:
                skipped += 1
                continue
            truth = [(f"G{i + 1}", round(b.start_s * 1e9), round(b.stop_s * 1e9)) for i, b in enumerate(blocks.itertuples())]
            out = replay_configs(path, served, cal["thresholds"], cal["params"]["w"], cal["params"]["k_s"], mapping, configs)
            for t, r in zip(tallies, out):
                t.add(truth, r)
        print(f"  eaai {s} done", flush=True)
    return {f"S06-S10 (tuned on; {skipped} recordings not cut into 9 skipped)": tallies}


def merge(tallies: list[Tally]) -> Tally:
    return Tally(sum(t.hits for t in tallies), sum(t.false for t in tallies), sum(t.missed for t in tallies),
                 [x for t in tallies for x in t.latency_ms or []], [x for t in tallies for x in t.cost_s or []])


def gates(text: str) -> tuple[float, float]:
    low, high = text.split(":")
    return float(low), float(high)


def table(name: str, runs: list[dict[str, list[Tally]]], names: tuple[str, str]) -> list[str]:
    lines = [f"## {name}", "", "| subjects | method | F1 % | hits / false / missed | latency p50 / p99 ms | "
             "push p50 / p99 ms (median of runs) |", "|---|---|---|---|---|---|"]
    for group in runs[0]:
        cells = []
        for i, method in enumerate(names):
            t = runs[0][group][i]
            lat = np.percentile(t.latency_ms, [50, 99]) if t.latency_ms else [np.nan, np.nan]
            cost = np.median([np.percentile(r[group][i].cost_s, [50, 99]) for r in runs], axis=0) * 1e3
            cells.append((t.f1, lat, cost))
            lines.append(f"| {group} | {method} | {100 * t.f1:.1f} | {t.hits} / {t.false} / {t.missed} | "
                         f"{lat[0]:.0f} / {lat[1]:.0f} | {cost[0]:.3f} / {cost[1]:.3f} |")
        (f0, l0, c0), (f1, l1, c1) = cells
        lines.append(f"| {group} | early / eq. 1 | {100 * (f1 - f0):+.1f} points | | {l1[0] / l0[0]:.2f} / {l1[1] / l0[1]:.2f} | "
                     f"{c1[0] / c0[0]:.2f} / {c1[1] / c0[1]:.2f} |")
    return lines + [""]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sim", type=Path, help="simulator workspace after make demo (skipped if not given)")
    parser.add_argument("--eaai", type=Path, help="EAAI workspace with a bundle trained on S01-S05 (skipped if not given)")
    parser.add_argument("--confirm-s", type=float, default=0.25, help="early_end_s of the method")
    parser.add_argument("--confidence", type=float, default=0.95, help="early_confidence of the method")
    parser.add_argument("--sim-gates", type=gates, default=(3.0, 6.0), help="DG gates dg_min_s:dg_max_s on the simulator")
    parser.add_argument("--eaai-gates", type=gates, default=(0.2, 3.0), help="DG gates dg_min_s:dg_max_s on EAAI")
    parser.add_argument("--runs", type=int, default=3, help="runs, for the median of the per-batch cost")
    args = parser.parse_args()
    names = ("eq. 1", f"early end {args.confirm_s:g} s, confidence >= {args.confidence:g}")
    lines = [f"# Detection delay, {names[0]} against {names[1]}", ""]
    for name, run, ws, (low, high) in (("simulator", run_sim, args.sim, args.sim_gates),
                                       ("EAAI", run_eaai, args.eaai, args.eaai_gates)):
        if ws is None:
            continue
        base = RecognizerConfig(dg_min_s=low, dg_max_s=high)
        configs = (base, replace(base, early_end_s=args.confirm_s, early_confidence=args.confidence))
        runs = [run(ws, configs) for _ in range(args.runs)]
        lines += table(f"{name}, DG gates {low:g}-{high:g} s", runs, names)
    print("\n".join(lines))


if __name__ == "__main__":
    main()
