"""Latency of the live runtime: per-frame processing and gesture-to-robot-command, p50/p99.

Usage: .venv/bin/python bench/runtime.py WORKSPACE [--runs N] [--realtime]   (a workspace with a
bundle in artifacts/bundles/, e.g. after `make demo`). Runs the scripted scenarios
(pipeline/data/scenarios/bring-tool.yaml and stop-during-motion.yaml) with the simulated iiwa, seeds 0..N-1,
and measures on the wall clock, inside the same runs:

- per frame: the loop's work for one 25 Hz sensor frame (features, segmentation, and on the
  frames that end a block: features of the block, the bundle, the socket round trip to the
  PRTM, its effects, the robot's IK), against the 40 ms frame period;
- gesture to command: from the arrival of the frame that ends a gesture's block to the robot
  command it causes (validation -> move, stop -> stop), and to the PRTM's reaction for every
  gesture sent. The segmentation itself knows a dynamic block ended w - 1 frames after the
  motion did (eq. 1): that delay is the method's, printed separately.

By default the runtime runs as fast as it can (the same code and clock as live, minus the
waiting); --realtime paces the simulated worker at 25 Hz, as on the cell PC.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np

from pipeline.bundle.load import newest
from pipeline.runtime import load_bundle
from pipeline.runtime.deploy import DeployConfig, Runtime
from pipeline.runtime.robots import open_robot
from pipeline.runtime.script import ScriptRunner, load_script
from pipeline.runtime.tasks import load_mapping, load_tasks
from pipeline.sim.source import SimSource

SCENARIOS = Path(__file__).resolve().parents[1] / "pipeline" / "data" / "scenarios"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("workspace", type=Path, nargs="?", default=Path("."))
    parser.add_argument("--runs", type=int, default=5, help="seeds per scenario")
    parser.add_argument("--realtime", action="store_true", help="pace the simulated worker at 25 Hz")
    args = parser.parse_args()
    bundle_path = newest(args.workspace / "artifacts" / "bundles")
    bundle = load_bundle(bundle_path)
    seg = bundle.manifest["segmentation"]
    tasks, mapping = load_tasks(), load_mapping()
    frame, command, reaction, done, wall, simulated = [], [], [], 0, 0.0, 0.0
    for name in ("bring-tool.yaml", "stop-during-motion.yaml"):
        for seed in range(args.runs):
            script = load_script(SCENARIOS / name)
            source = SimSource(script.subject, seed=seed, realtime=args.realtime)
            runtime = Runtime(bundle, source, open_robot("sim", tasks.rel_vel), tasks, mapping, seg["thresholds"], seg["w"],
                              seg["k_s"], script=ScriptRunner(script, source.cue), config=DeployConfig(max_s=150))
            t = time.perf_counter()
            stats = runtime.run()
            wall += time.perf_counter() - t
            simulated += runtime.now
            done += runtime.script.done
            frame += stats.frame_ms
            command += stats.command_ms
            reaction += stats.reaction_ms
    runs = 2 * args.runs
    print(f"{bundle_path.name}: {runs} scripted runs ({done} completed), {simulated:.0f} s of sessions in {wall:.1f} s "
          f"({'real time' if args.realtime else f'{simulated / wall:.0f}x real time'})")
    p = lambda v: np.percentile(v, [50, 99])  # noqa: E731
    f50, f99 = p(frame)
    print(f"per frame ({len(frame)} frames): p50 {f50:.2f} ms, p99 {f99:.2f} ms, max {max(frame):.2f} ms; "
          f"p99 is {40 / f99:.0f}x inside the 40 ms frame period")
    c50, c99 = p(command)
    print(f"gesture to robot command ({len(command)} commands): p50 {c50:.1f} ms, p99 {c99:.1f} ms")
    r50, r99 = p(reaction)
    print(f"gesture to PRTM reaction ({len(reaction)} gestures): p50 {r50:.1f} ms, p99 {r99:.1f} ms")
    print(f"segmentation delay of a dynamic block's end (the method's, eq. 1): w - 1 = {seg['w'] - 1} frames = "
          f"{(seg['w'] - 1) * 40} ms at 25 Hz; a static block's end is known on its first moving frame")


if __name__ == "__main__":
    main()
