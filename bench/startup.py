"""Start-up of the hri command against a bare ``import typer``, measured in the same run.

Usage: .venv/bin/python bench/startup.py [--runs 5] [--workspace DIR]

Each run starts ``python -m cli.app --help``, ``python -m cli.app recordings ls`` in an empty
workspace and in ``--workspace`` (default: this checkout, the ``make demo`` workspace; skipped
without recordings), and ``python -c "import typer"`` as new processes (interleaved, so that
the load is shared) and times them on the wall clock; it prints the medians with their range
and the ratios to the bare import, and the load average. Never pass/fail: tests/test_startup.py
and tests/test_fastls.py check what start-up and the listing import.
"""

from __future__ import annotations

import argparse
import os
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]


def timed(cmd: list[str]) -> tuple[float, float]:
    """Wall clock and CPU (user + system) seconds of one run of ``cmd``: CPU is what the load does not stretch."""
    before, t = resource.getrusage(resource.RUSAGE_CHILDREN), time.perf_counter()
    subprocess.run(cmd, cwd=ROOT, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, check=False)
    wall, after = time.perf_counter() - t, resource.getrusage(resource.RUSAGE_CHILDREN)
    return wall, after.ru_utime - before.ru_utime + after.ru_stime - before.ru_stime


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=5, help="runs of each command (at least 3 for a range)")
    ap.add_argument("--workspace", type=Path, default=ROOT, help="a workspace with recordings to list (default: this checkout)")
    args = ap.parse_args()
    recordings = sorted((args.workspace / "recordings").glob("**/*.mcap"))
    with tempfile.TemporaryDirectory(prefix="hri-startup-") as empty:
        commands = {"import typer": [sys.executable, "-c", "import typer"],
                    "hri --help": [sys.executable, "-m", "cli.app", "--help"],
                    "hri recordings ls (empty workspace)": [sys.executable, "-m", "cli.app", "--workspace", empty, "recordings", "ls"]}
        if recordings:
            size_mb = sum(p.stat().st_size for p in recordings) / 1e6
            commands[f"hri recordings ls ({len(recordings)} recordings, {size_mb:.0f} MB)"] = [
                sys.executable, "-m", "cli.app", "--workspace", str(args.workspace.resolve()), "recordings", "ls"]
        runs: dict[str, list[tuple[float, float]]] = {name: [] for name in commands}
        for _ in range(args.runs):
            for name, cmd in commands.items():
                runs[name].append(timed(cmd))
    print("load average (1, 5, 15 min): " + ", ".join(f"{x:.2f}" for x in os.getloadavg()))
    base = {k: float(np.median([r[k] for r in runs["import typer"]])) for k in (0, 1)}
    for name, rs in runs.items():
        wall, cpu = ([r[k] for r in rs] for k in (0, 1))
        med, cpu_med = float(np.median(wall)), float(np.median(cpu))
        print(f"{name}: median {med:.3f} s ({min(wall):.3f}-{max(wall):.3f}, {len(rs)} runs), {med / base[0]:.1f}x import typer; "
              f"CPU {cpu_med:.3f} s ({min(cpu):.3f}-{max(cpu):.3f}), {cpu_med / base[1]:.1f}x")


if __name__ == "__main__":
    main()
