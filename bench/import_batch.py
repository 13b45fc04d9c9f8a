"""Importing N annotated tables: one ``hri recordings import`` process for all against one per table.

Usage: .venv/bin/python bench/import_batch.py [--tables 20] [--runs 3] [--data DIR] [--layout YAML]

By default the first ``--tables`` EAAI inertial-gesture CSVs (../shared/datasets/, layouts/eaai.yaml),
each given a label file of 9 equal gesture spans (placeholders: the dataset has no boundary labels).
Each run imports them into a new workspace twice, interleaved so that both share the load: once as
one process with ``--annotations 'labels/{stem}.csv'``, once as one process per table with its own
``--annotations`` (the only way before templates). Wall clock; it prints the medians with their
range and the ratio. Never pass/fail.
"""

from __future__ import annotations

import argparse
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
EAAI = ROOT.parent / "shared" / "datasets" / "eaai-inertial-gestures"
MATCH = ("--match", r"subject(?P<s>\d+)_", "--subject", "S{s:0>2}")


def write_labels(table: Path, folder: Path, gestures: int = 9) -> Path:
    """``folder/<stem>.csv``: ``gestures`` equal spans over the table's time (last column, ms)."""
    t = np.loadtxt(table, delimiter=",", usecols=-1) / 1000
    edges = np.linspace(t[0], t[-1], gestures + 1)
    path = folder / f"{table.stem}.csv"
    path.write_text("start,stop,label,kind\n" + "".join(
        f"{a + 0.1:.3f},{b - 0.1:.3f},D{g + 1},dg\n" for g, (a, b) in enumerate(zip(edges[:-1], edges[1:]))))
    return path


def wall(commands: list[list[str]]) -> float:
    """Seconds to run ``commands`` one after the other; each must succeed."""
    t = time.perf_counter()
    for cmd in commands:
        subprocess.run(cmd, cwd=ROOT, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, check=True)
    return time.perf_counter() - t


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--tables", type=int, default=20, help="how many tables (the first, by name)")
    ap.add_argument("--runs", type=int, default=3, help="runs of each way (at least 3 for a range)")
    ap.add_argument("--data", type=Path, default=EAAI, help="folder of subject<S>_measurement<M>.csv tables")
    ap.add_argument("--layout", type=Path, default=ROOT / "layouts" / "eaai.yaml")
    args = ap.parse_args()
    tables = sorted(args.data.glob("subject*_measurement*.csv"))[: args.tables]
    if not tables:
        sys.exit(f"no subject*_measurement*.csv under {args.data}; pass --data")
    hri = [sys.executable, "-m", "cli.app"]
    times: dict[str, list[float]] = {"one process": [], "a process per table": []}
    with tempfile.TemporaryDirectory(prefix="hri-import-batch-") as tmp:
        labels = Path(tmp) / "labels"
        labels.mkdir()
        for table in tables:
            write_labels(table, labels)
        for run in range(args.runs):
            one, each = (str(Path(tmp) / f"{way}-{run}") for way in ("one", "each"))
            times["one process"].append(wall([[*hri, "-w", one, "recordings", "import", *map(str, tables), "--layout", str(args.layout),
                                               *MATCH, "--annotations", str(labels / "{stem}.csv")]]))
            times["a process per table"].append(wall([[*hri, "-w", each, "recordings", "import", str(t), "--layout", str(args.layout),
                                                       *MATCH, "--annotations", str(labels / f"{t.stem}.csv")] for t in tables]))
    med = {way: float(np.median(t)) for way, t in times.items()}
    for way, t in times.items():
        print(f"{len(tables)} tables, {way}: median {med[way]:.2f} s ({min(t):.2f}-{max(t):.2f}, {len(t)} runs), "
              f"{med[way] / len(tables):.3f} s per table")
    print(f"ratio: {med['a process per table'] / med['one process']:.1f}x (medians)")


if __name__ == "__main__":
    main()
