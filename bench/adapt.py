"""``hri adapt`` end to end on new simulated people: their five minutes, then their work.

Usage: .venv/bin/python bench/adapt.py --from WORKSPACE [--split development|test] [--people P01,P02] [--work DIR]

``--from`` is a workspace after ``make demo`` (datasets of A-G, heads trained on A, B, bundle
1.0.0 with the experts' thresholds). Its recordings and artifacts are copied to ``--work``/train;
nothing in it is written. The people are new to the simulator and to hri's design: any id other
than A-G is a first-timer drawn from its name (pipeline.sim.subjects); P01-P05 are the development
people, P06-P10 the test ones (run once, after the choices).

Per person, as a user would, in the train workspace: ``hri record --protocol adapt`` (seed 0), then
the bundles compared, all from the same base:

- base: the base bundle as it is (0 shots, the experts' thresholds): the baseline of the same run;
- own thresholds: the base heads with the person's thresholds (``hri export --calibration``);
- adapted k: ``hri adapt --shots k`` for k = 1, 3, 5 (heads refit, the base's thresholds: the default);
- adapted 5, own thresholds: ``hri adapt --shots 5 --thresholds own`` (the person's thresholds too).

Tested on sessions recorded after it, each in a workspace of its own so that nothing of the adapt
recording is scored: ``bench/adapt-test.yaml`` (seed 1: the 12 gestures 10 times, 3 s of rest) and
a ``shift`` (seed 1: 6.3 min of work with 4 commands). ``hri eval --bundle`` scores the heads on the
gesture session's blocks cut with the bundle's own thresholds (accuracy of the blocks scored, and
how many there were for the prompts: a gesture cut in two gives two); ``hri eval stream`` replays
both sessions through the live recognizer (event F1, false activations per hour of work). ``hri adapt``'s wall time is measured for every run.
Writes ``artifacts/reports/adapt-<split>.{md,json}`` under the repository; never passes or fails.
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from bench.real_data import copy_demo, hri  # noqa: E402
from pipeline.fileio import write_atomic, write_json  # noqa: E402

SPLITS = {"development": [f"P{i:02d}" for i in range(1, 6)], "test": [f"P{i:02d}" for i in range(6, 11)]}
TEST_PROTOCOL = ROOT / "bench" / "adapt-test.yaml"
SHOTS = (1, 3, 5)
BASE = "1.0.0"


def recorded(ws: Path, printed: str) -> Path:
    """The path ``hri record``, ``adapt`` or ``export`` printed last, absolute."""
    path = Path(printed.strip().splitlines()[-1])
    return path if path.is_absolute() else ws / path


def variants(train: Path, person: str, seconds: list[float]) -> dict[str, Path]:
    """The bundles compared for ``person``: name -> path (module docstring); each adapt's wall time
    goes to ``seconds``."""
    folder = train / "artifacts" / "bundles"
    base = folder / f"hri-{BASE}.onnx"
    out = {"base": base}

    def adapt(*args: str) -> Path:
        t = time.perf_counter()
        path = recorded(train, hri(train, "adapt", "--subject", person, "--bundle", base, *args))
        seconds.append(time.perf_counter() - t)
        return path

    for k in SHOTS:
        out[f"adapted {k}"] = adapt("--shots", str(k))
    out["adapted 5, own thresholds"] = adapt("--shots", "5", "--thresholds", "own")  # writes the person's calibration
    out["own thresholds"] = recorded(train, hri(train, "export", "--calibration", train / "artifacts" / "calibration" / f"{person}.json"))
    return out


def score(test: Path, person: str, bundle: Path, sessions: list[Path]) -> dict:
    """The bundle on the person's test sessions: offline accuracy per head and the stream's events."""
    from pipeline.bundle.load import read_manifest

    version = read_manifest(bundle)["version"]
    hri(test, "eval", "--bundle", bundle, "--subjects", person)
    offline = json.loads((test / "artifacts" / "reports" / f"eval-bundle-{version}.json").read_text())["pooled"]
    hri(test, "eval", "stream", *sessions, "--bundle", bundle, "--no-timelines")
    summary = json.loads((test / "artifacts" / "reports" / "stream.json").read_text())["summary"]["pooled"]
    heads = {kind: next(iter(cells.values())) for kind, cells in offline.items()}
    return {"accuracy": {k: c["accuracy"] for k, c in heads.items()}, "blocks": {k: c["n"] for k, c in heads.items()},
            "f1": summary["f1"]["value"], "precision": summary["precision"]["value"], "recall": summary["recall"]["value"],
            "false_activations": summary["false_activations"]["k"], "work_h": summary["false_activations"]["work_h"]}


def table(results: dict[str, dict[str, dict]], prompts: dict[str, int]) -> str:
    """Mean over the people of each bundle's figures, and the difference to the base's per person."""
    names = list(next(iter(results.values())))
    lines = ["| bundle | SG acc % | DG acc % | blocks scored (SG, DG), of the prompts | stream F1 % | Δ F1 vs base, points (range) | FA in work |",
             "|---|---|---|---|---|---|---|"]
    people = list(results)
    for name in names:
        rows = [results[p][name] for p in people]
        delta = [100 * (r["f1"] - results[p]["base"]["f1"]) for p, r in zip(people, rows)]
        acc = {k: 100 * np.mean([r["accuracy"][k] for r in rows]) for k in ("sg", "dg")}
        found = {k: sum(r["blocks"][k] for r in rows) for k in ("sg", "dg")}
        lines.append(f"| {name} | {acc['sg']:.1f} | {acc['dg']:.1f} | {found['sg']}/{prompts['sg']}, {found['dg']}/{prompts['dg']} | "
                     f"{100 * np.mean([r['f1'] for r in rows]):.1f} | {np.mean(delta):+.1f} ({min(delta):+.1f} to {max(delta):+.1f}) | "
                     f"{sum(r['false_activations'] for r in rows)} in {sum(r['work_h'] for r in rows):.2f} h |")
    return "\n".join(lines)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--from", dest="source", type=Path, required=True, help="a workspace after make demo")
    parser.add_argument("--split", choices=tuple(SPLITS), default="development")
    parser.add_argument("--people", help="comma-separated ids (default: the split's)")
    parser.add_argument("--work", type=Path, help="where the workspaces go (default: a temporary folder)")
    args = parser.parse_args()
    people = args.people.split(",") if args.people else SPLITS[args.split]
    work = args.work or Path(tempfile.mkdtemp(prefix="hri-adapt-"))
    train, test, shift = work / "train", work / "test", work / "shift"
    copy_demo(args.source, train)
    started = time.perf_counter()
    results: dict[str, dict[str, dict]] = {}
    seconds: list[float] = []
    for person in people:
        hri(train, "record", "--subject", person, "--protocol", "adapt", "--seed", "0")
        sessions = [recorded(ws, hri(ws, "record", "--subject", person, "--protocol", p, "--seed", "1"))
                    for ws, p in ((test, TEST_PROTOCOL), (shift, "shift"))]
        bundles = variants(train, person, seconds)
        results[person] = {name: score(test, person, path, sessions) for name, path in bundles.items()}
    prompts = {"sg": 8 * 10 * len(people), "dg": 4 * 10 * len(people)}  # the gesture sessions' steps
    text = "\n".join([
        f"# hri adapt on new simulated people ({args.split}: {', '.join(people)})", "",
        f"From `{args.source}` (base bundle {BASE}); test sessions: {TEST_PROTOCOL.name} and shift, seed 1, per person. "
        "Accuracy is of the blocks each bundle's thresholds found; F1 of the live recognizer's events on both sessions.", "",
        table(results, prompts), "",
        f"hri adapt wall time: median {np.median(seconds):.1f} s (range {min(seconds):.1f}-{max(seconds):.1f}, {len(seconds)} runs), "
        f"the whole bench {(time.perf_counter() - started) / 60:.1f} min.", ""])
    out = ROOT / "artifacts" / "reports"
    write_atomic(out / f"adapt-{args.split}.md", lambda tmp: tmp.write_text(text))
    write_json(out / f"adapt-{args.split}.json", {"people": people, "results": results, "adapt_seconds": seconds, "prompts": prompts})
    print(text)


if __name__ == "__main__":
    main()
