"""Start-up of the hri command against a bare ``import typer``, measured in the same run.

Usage: .venv/bin/python bench/startup.py [--runs 5]

Each run starts ``python -m cli.app --help``, ``python -m cli.app recordings ls`` in an empty
workspace, and ``python -c "import typer"`` as new processes (interleaved, so that the load is
shared) and times them on the wall clock; it prints the medians with their range and the ratios
to the bare import. Never pass/fail: tests/test_startup.py checks what start-up imports.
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


def wall(cmd: list[str]) -> float:
    t = time.perf_counter()
    subprocess.run(cmd, cwd=ROOT, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, check=False)
    return time.perf_counter() - t


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=5, help="runs of each command (at least 3 for a range)")
    args = ap.parse_args()
    with tempfile.TemporaryDirectory(prefix="hri-startup-") as empty:
        commands = {"import typer": [sys.executable, "-c", "import typer"],
                    "hri --help": [sys.executable, "-m", "cli.app", "--help"],
                    "hri recordings ls (empty workspace)": [sys.executable, "-m", "cli.app", "--workspace", empty, "recordings", "ls"]}
        times: dict[str, list[float]] = {name: [] for name in commands}
        for _ in range(args.runs):
            for name, cmd in commands.items():
                times[name].append(wall(cmd))
    base = float(np.median(times["import typer"]))
    for name, t in times.items():
        med = float(np.median(t))
        print(f"{name}: median {med:.3f} s ({min(t):.3f}-{max(t):.3f}, {len(t)} runs), {med / base:.1f}x import typer")


if __name__ == "__main__":
    main()
