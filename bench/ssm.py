"""Speed and separation monitoring on the simulator: a worker who walks into the moving arm's path.

Usage: .venv/bin/python bench/ssm.py [WORKSPACE] [--seeds 0,1,2]

Two scenarios, each run once per seed with ``hri deploy``'s runtime, the simulated worker and the
pybullet iiwa at the cell's ``rel_vel``:

- ``bring-tool`` (the baseline): the worker validates the screwdriver, waits aside while the arm
  moves, and comes back once it has arrived.
- ``walk-in``: the same, but the worker walks back to the station while the arm is on its way,
  straight into its path, stays there a few seconds, and steps aside again.

For every runtime pass in which the arm moved (its fastest point's speed since the last pass,
:func:`pipeline.runtime.ssm.link_speed`, above 0), it compares the worker's *true* tag position
(the simulator's, not the noisy UWB fix the monitor sees) with the protective separation distance
S_p at the arm's speed:

- ``below S_p``: passes with the true distance below S_p(v) while the arm moves (the goal is 0);
- ``below S_p - Z_d``: the same against S_p without the UWB uncertainty term, which the
  monitor adds only because its fix may be off by that much.

It also counts the passes in which the monitor saw the worker inside S_p of a moving arm (its own
measure; the pass that trips excepted), the monitor's trips (each a safe stop, which needs a new
validation) and the time the arm was held still by a speed limit of 0 during the motion, and
gives the time from the move command to the arrival or the stop, with the time lost against the
baseline of the same seed. Figures are medians over the seeds with their range. The
simulation is deterministic per seed, so these figures repeat exactly on any machine with the
same packages. It is a bench: it never fails. WORKSPACE needs a bundle (``make demo``).
"""

from __future__ import annotations

import argparse
import io
import json
import sys
from pathlib import Path

import numpy as np

from pipeline.bundle.load import newest
from pipeline.runtime import load_bundle
from pipeline.runtime.deploy import DeployConfig, Runtime
from pipeline.runtime.robots import open_robot
from pipeline.runtime.script import Script, ScriptRunner, load_script, parse_script
from pipeline.runtime.ssm import distance_to_arm, link_speed, protective_distance
from pipeline.runtime.tasks import load_mapping, load_tasks
from pipeline.sim.source import SimSource

ROOT = Path(__file__).resolve().parents[1]


def scenarios() -> dict[str, Script]:
    """The baseline and the walk-in (the worker back to the station while the arm moves, then aside again)."""
    base = load_script("bring-tool")
    aside = next(i for i, s in enumerate(base.steps) if s.kind == "aside")
    walk_in = parse_script({"steps": [{"do": "ready", "when": "robot moving", "hold_s": 4.0}, "aside",
                                      {"do": "ready", "when": "state idle", "timeout_s": 120.0}]}, "walk-in").steps
    return {"bring-tool": base, "walk-in": Script("walk-in", base.subject, base.steps[:aside + 1] + walk_in)}


def run(bundle_path: Path, script: Script, seed: int) -> dict:
    """One run: passes below S_p while the arm moved, trips, and the move-to-end time (runtime s)."""
    bundle = load_bundle(bundle_path)
    seg = bundle.manifest["segmentation"]
    tasks = load_tasks()
    source = SimSource(script.subject, seed=seed)
    robot = open_robot("sim", tasks.rel_vel)
    config = DeployConfig(max_s=200)
    transcript = io.StringIO()
    runtime = Runtime(bundle, source, robot, tasks, load_mapping(), seg["thresholds"], seg["w"], seg["k_s"],
                      transcript=transcript, script=ScriptRunner(script, source.cue), config=config)
    ssm = config.ssm
    counts = {"moving passes": 0, "below S_p": 0, "below S_p - Z_d": 0, "closest margin m": np.inf, "held s": 0.0,
              "seen below S_p": 0}
    check = runtime.ssm.update

    def seen(fixes, joints, speed, **kw):
        c = check(fixes, joints, speed, **kw)
        counts["seen below S_p"] += speed > 0 and c.distance < c.protective and c.change != "trip"
        return c

    runtime.ssm.update = seen
    step, last = runtime.step, {}

    def measured(batch):
        step(batch)
        joints, now = robot.state().joints, runtime.now
        if runtime.prtm.state == "moving" and robot.speed_limit == 0:
            counts["held s"] += config.frame_s
        before = last.get("arm")
        last["arm"] = (now, joints)
        if before is None or now <= before[0] or runtime.t0_ns is None:
            return
        speed = link_speed(before[1], joints, now - before[0])
        if speed <= 0:
            return
        truth = source.truth_tag_position(np.array([runtime.t0_ns + int(now * 1e9)]))[0][:2]
        distance, needed = distance_to_arm(truth, joints, ssm), protective_distance(speed, ssm)
        counts["moving passes"] += 1
        counts["below S_p"] += distance < needed
        counts["below S_p - Z_d"] += distance < needed - ssm.uwb_uncertainty
        counts["closest margin m"] = min(counts["closest margin m"], distance - needed)

    runtime.step = measured
    try:
        runtime.run()
    except Exception as exc:  # a script that waits in vain: the run's figures so far still count
        counts["error"] = str(exc)
    entries = [json.loads(line) for line in transcript.getvalue().splitlines()]
    moved = next((e["t"] for e in entries if e["type"] == "robot" and e["command"] == "move"), None)
    ended = next((e for e in entries if e["type"] == "transition" and e["source"] == "moving"), None)
    trips = sum(e["type"] == "ssm" and e["change"] == "trip" for e in entries)
    return {**counts, "trips": trips, "end": ended["cause"] if ended else "never",
            "move to end s": (ended["t"] - moved) if ended and moved is not None else float("nan")}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("workspace", nargs="?", type=Path, default=Path("."))
    parser.add_argument("--seeds", default="0,1,2", help="simulated worker seeds (comma-separated)")
    args = parser.parse_args()
    bundles = args.workspace / "artifacts" / "bundles"
    try:
        bundle_path = newest(bundles)
    except Exception as exc:
        sys.exit(f"no bundle in {bundles}: run make demo first ({exc})")
    seeds = [int(s) for s in args.seeds.split(",")]
    results = {name: [run(bundle_path, script, seed) for seed in seeds] for name, script in scenarios().items()}
    print(f"speed and separation monitoring, seeds {seeds} (true tag positions against S_p at the arm's speed)")
    for name, runs in results.items():
        print(f"\n{name}:")
        for seed, r in zip(seeds, runs):
            print(f"  seed {seed}: {r['moving passes']} moving passes; true position {r['below S_p']} below S_p, "
                  f"{r['below S_p - Z_d']} below S_p - Z_d, closest {r['closest margin m']:+.2f} m from S_p; "
                  f"as the monitor saw it {r['seen below S_p']} below S_p; {r['trips']} trips; held {r['held s']:.2f} s; "
                  f"move to end {r['move to end s']:.2f} s ({r['end']})"
                  + (f"; {r['error']}" if "error" in r else ""))
    lost = [w["move to end s"] - b["move to end s"] for b, w in zip(results["bring-tool"], results["walk-in"])]
    for name, runs in results.items():
        t = [r["move to end s"] for r in runs]
        print(f"{name}: move to end median {np.median(t):.2f} s (range {min(t):.2f}-{max(t):.2f}); "
              f"trips {sum(r['trips'] for r in runs)}; moving passes below S_p: true {sum(r['below S_p'] for r in runs)}, "
              f"below S_p - Z_d {sum(r['below S_p - Z_d'] for r in runs)}, seen {sum(r['seen below S_p'] for r in runs)}")
    print(f"walk-in against bring-tool, same seed: {np.median(lost):+.2f} s median (range {min(lost):+.2f} to {max(lost):+.2f})")


if __name__ == "__main__":
    main()
