"""False activations during work and recall of commands, live, with and without the ``none`` class.

Usage: .venv/bin/python bench/notgesture.py [--from WORKSPACE] [--subjects A,B,...] [--seeds 0,1,2]
       [--work DIR] [--no-full]

In a temporary workspace (or ``--work DIR``): every subject's ``full``, ``segmentation`` and
``shift`` sessions are recorded (``--from`` copies the recordings and the experts' calibration a
workspace already has, e.g. after ``make demo``, and records only what is missing), the experts'
thresholds calibrated, and two dataset builds made: ``--no-none`` (the baseline) and ``--none``
(blocks of the shift's work stretches as ``none`` samples). For each and each training seed,
``hri train --model mlp`` on params.yaml's subjects.train and ``hri export``, then every
subject's shift and full session replayed through the live recognizer
(:func:`pipeline.runtime.replay.replay`, default gesture mapping, the bundle's segmentation).

Scored per subject: false activations (emitted gestures whose block overlaps a ``work`` step
and matches no command) per hour of work; recall of the shift's four commands and of the full
session's gesture blocks (an emitted gesture of the right label, the SG of a composed one
included, whose block overlaps the truth block widened by 0.5 s). Prints mean ± sd over seeds
per subject group (the training subjects are marked seen); never passes or fails.
"""

from __future__ import annotations

import argparse
import re
import shutil
import sys
import tempfile
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from bench.real_data import hri  # noqa: E402
from pipeline.bundle.load import load  # noqa: E402
from pipeline.params import Params  # noqa: E402
from pipeline.recording.reader import Recording  # noqa: E402
from pipeline.runtime.recognizer import Gesture  # noqa: E402
from pipeline.runtime.replay import replay  # noqa: E402
from pipeline.runtime.tasks import load_mapping  # noqa: E402

PROTOCOLS = ("full", "segmentation", "shift")
VARIANTS = {"baseline": "--no-none", "none": "--none"}
SLACK_NS = 500_000_000  # a gesture's block may miss its truth block by 0.5 s
_GESTURE = re.compile(r"^[SD]G\d+$")


def _overlaps(a: tuple[int, int], b: tuple[int, int], slack: int = 0) -> bool:
    return a[0] < b[1] + slack and b[0] < a[1] + slack


def score(rec: Recording, gestures: tuple[Gesture, ...]) -> dict[str, float]:
    """Commands found of the truth blocks, false activations in work, other gestures that match no
    truth block (spurious) and the seconds of work."""
    truth = [(a.kind, a.label, (a.start_ns, a.stop_ns)) for a in rec.annotations
             if a.kind in ("static", "dynamic") and _GESTURE.match(a.label)]
    work = [(a.start_ns, a.stop_ns) for a in rec.annotations if a.kind == "work"]

    def hit(g: Gesture, label: str, span: tuple[int, int]) -> bool:
        parts = g.label.split("+")
        return label in parts and _overlaps((g.start_ns, g.stop_ns), span, SLACK_NS)

    found = sum(any(hit(g, label, span) for g in gestures) for _, label, span in truth)
    unmatched = [g for g in gestures if not any(hit(g, label, span) for _, label, span in truth)]
    false = sum(any(_overlaps((g.start_ns, g.stop_ns), w) for w in work) for g in unmatched)
    return {"truth": len(truth), "found": found, "false": false, "spurious": len(unmatched) - false,
            "work_s": sum(b - a for a, b in work) / 1e9}


def prepare(work: Path, source: Path | None, subjects: list[str]) -> Path:
    """A workspace with every subject's sessions and the experts' calibration in ``work``/recordings."""
    shared = work / "shared"
    for s in subjects:
        for protocol in PROTOCOLS:
            out = shared / "recordings" / s / f"{protocol}.mcap"
            there = source / "recordings" / s / f"{protocol}.mcap" if source else None
            if out.is_file():
                continue
            out.parent.mkdir(parents=True, exist_ok=True)
            if there and there.is_file():
                shutil.copy(there, out)
            else:
                hri(shared, "record", "--subject", s, "--protocol", protocol, "--no-speech", "--out", out)
    calibration = shared / "artifacts" / "calibration" / "experts.json"
    if not calibration.is_file():
        known = source / "artifacts" / "calibration" / "experts.json" if source else None
        if known and known.is_file():
            calibration.parent.mkdir(parents=True, exist_ok=True)
            shutil.copy(known, calibration)
        else:
            hri(shared, "calibrate", "--subject", "experts")
    return shared


def bundles(work: Path, shared: Path, seeds: list[int]) -> dict[tuple[str, int], Path]:
    """Per (variant, seed) an exported bundle, trained as ``hri train`` does."""
    out = {}
    for variant, flag in VARIANTS.items():
        ws = work / variant
        (ws / "artifacts").mkdir(parents=True, exist_ok=True)
        for name in ("recordings", "artifacts/calibration"):
            if not (ws / name).exists():
                (ws / name).symlink_to(shared / name)
        hri(ws, "dataset", "build", flag)
        for seed in seeds:
            hri(ws, "train", "--model", "mlp", "--seed", str(seed))
            made = Path(hri(ws, "export", "--model", "mlp", "--version", "1.0.0").split()[-1])
            out[(variant, seed)] = made.rename(work / f"{variant}-{seed}.onnx")
    return out


def measure(path: Path, recordings: Path, subjects: list[str], full: bool) -> dict[tuple[str, str], dict]:
    """The scores of one bundle on every subject's shift (and full) session."""
    bundle, mapping = load(path), load_mapping("default")
    seg = bundle.manifest["segmentation"]
    out = {}
    for s in subjects:
        for protocol in ("shift", "full") if full else ("shift",):
            r = replay(recordings / s / f"{protocol}.mcap", bundle, seg["thresholds"], seg["w"], seg["k_s"], mapping)
            out[(s, protocol)] = score(r.recording, r.gestures) | {"not_gesture": r.counters.not_gesture}
    return out


def _pooled(scores: dict, group: list[str], protocol: str) -> tuple[float, float]:
    """False activations per hour of work and recall (%) pooled over ``group``."""
    rows = [scores[(s, protocol)] for s in group if (s, protocol) in scores]
    work_h = sum(r["work_s"] for r in rows) / 3600
    fa = sum(r["false"] for r in rows) / work_h if work_h else float("nan")
    return fa, 100 * sum(r["found"] for r in rows) / max(1, sum(r["truth"] for r in rows))


def report(results: dict[tuple[str, int], dict], groups: dict[str, list[str]], full: bool) -> None:
    print("\nmean ± sd over training seeds; FA/h: false activations per hour of work (shift), recall of the "
          "shift's commands and of the full session's gestures")
    for name, group in groups.items():
        for variant in VARIANTS:
            runs = [v for (var, _), v in results.items() if var == variant]
            cols = [("FA/h", [_pooled(r, group, "shift")[0] for r in runs]),
                    ("shift recall %", [_pooled(r, group, "shift")[1] for r in runs])]
            if full:
                cols.append(("full recall %", [_pooled(r, group, "full")[1] for r in runs]))
            text = ", ".join(f"{label} {np.mean(v):.2f} ± {np.std(v, ddof=1) if len(v) > 1 else 0:.2f}" for label, v in cols)
            print(f"{name:<24} {variant:<9} {text}")
    base = [v for (var, _), v in results.items() if var == "baseline"]
    ours = [v for (var, _), v in results.items() if var == "none"]
    everyone = [s for g in groups.values() for s in g]
    ratio = np.mean([_pooled(r, everyone, "shift")[0] for r in ours]) / max(1e-9, np.mean([_pooled(r, everyone, "shift")[0] for r in base]))
    print(f"FA/h with none / without, all subjects: {ratio:.3f}")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--from", dest="source", type=Path, help="a workspace whose recordings and calibration to reuse")
    ap.add_argument("--subjects", default="A,B,C,D,E,F,G")
    ap.add_argument("--seeds", default="0,1,2")
    ap.add_argument("--work", type=Path, help="keep the workspaces here (default: a temporary folder)")
    ap.add_argument("--no-full", dest="full", action="store_false", help="replay the shift sessions only")
    args = ap.parse_args()
    subjects, seeds = args.subjects.split(","), [int(s) for s in args.seeds.split(",")]
    train = Params.load(ROOT).get("subjects.train")
    groups = {f"seen ({','.join(s for s in subjects if s in train)})": [s for s in subjects if s in train],
              f"unseen ({','.join(s for s in subjects if s not in train)})": [s for s in subjects if s not in train]}
    groups = {k: v for k, v in groups.items() if v}
    with tempfile.TemporaryDirectory(prefix="hri-notgesture-") as tmp:
        work = args.work or Path(tmp)
        shared = prepare(work, args.source, sorted(set(subjects) | set(train)))
        made = bundles(work, shared, seeds)
        results = {}
        for key, path in made.items():
            print(f"replay {key[0]} seed {key[1]}", flush=True)
            results[key] = measure(path, shared / "recordings", subjects, args.full)
            for (s, protocol), r in sorted(results[key].items()):
                print(f"  {s} {protocol:<5} false {r['false']:3d} in {r['work_s']:.0f} s of work, found {r['found']}/{r['truth']},"
                      f" {r['spurious']} other unmatched, {r['not_gesture']} blocks none", flush=True)
        report(results, groups, args.full)


if __name__ == "__main__":
    main()
