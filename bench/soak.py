"""Soak: the live runtime of ``hri deploy`` on the simulator, in real time at 25 Hz, for a long while.

Usage: .venv/bin/python bench/soak.py [WORKSPACE] [--duration 600] [--build DIR]

Runs what ``hri deploy --source sim --robot sim`` runs, in this process (so the runtime's stats
can be read): the simulated worker paced by the wall clock, the bundle, the PRTM socket, the
pybullet iiwa and the web screen on 127.0.0.1 with a client polling it five times a second as
the page does. The worker acts out ``pipeline/data/scenarios/soak.yaml`` over and over (a tool, a part stopped
on its way, the robot home); a cycle that stalls (a gesture misread, so the script waits in
vain) is abandoned with Stop and started again. The transcript goes to a temporary file, as
``hri deploy`` writes one. Measured:

- memory: the process's RSS every ``--sample-s`` s (psutil, else /proc/self/statm): start, end,
  max, and the growth from the end of the warm-up to the end (and per hour, by a linear fit);
- latency: the per-frame processing time (``Runtime.stats.frame_ms``) p50 / p99 per minute
  (windows of a third of the run when it is shorter than 2 min), and the drift of the p99 from
  the second half of the run after the warm-up against the first half (judged when each half has
  2,500 frames or more: a p99 of fewer is a handful of frames); also how far behind the
  sensor clock the loop ran (lag: wall clock minus the newest frame's stamp, when the pass is done);
- frames: every frame the source emitted (counted where the runtime reads it) is one the runtime
  processed (``stats.frames``); the gaps in the stamps are only the simulated link's packet losses.

It prints the figures and a verdict against the bounds below. It is a bench: it never fails
(exit 0 whatever the figures); a crash is a bug. WORKSPACE needs a bundle in
artifacts/bundles/ (``make demo``); without one, ``--build DIR`` makes a small one in DIR first
(about a minute: three simulated subjects, the experts' calibration, MLPs, export).
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import threading
import time
import urllib.request
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
SCRIPT = ROOT / "pipeline" / "data" / "scenarios" / "soak.yaml"
BOUNDS = {"growth_mb": 20.0, "p99_drift_ms": 1.0, "lag_p99_ms": 40.0}
MIN_HALF_FRAMES = 2500  # the drift is judged when each half after the warm-up has this many (100 s)


# -- measuring ---------------------------------------------------------------------------------

try:
    import psutil

    _PROCESS = psutil.Process()

    def rss_mb() -> float:
        return _PROCESS.memory_info().rss / 2**20

    RSS_FROM = "psutil"
except ImportError:  # pragma: no cover - psutil is optional
    _PAGE = os.sysconf("SC_PAGE_SIZE")

    def rss_mb() -> float:
        with open("/proc/self/statm") as f:
            return int(f.read().split()[1]) * _PAGE / 2**20

    RSS_FROM = "/proc/self/statm"


class CountingSource:
    """The source as the runtime sees it; counts the distinct frame stamps handed out and gaps."""

    def __init__(self, inner, frame_ns: int):
        self.inner, self.frame_ns = inner, frame_ns
        self.emitted = 0
        self.gaps = 0
        self.last_ns: int | None = None

    def read(self, until_ns=None):
        batch = self.inner.read(until_ns)
        stamps = sorted({int(s) for b in batch.imu for s in b.stamp_ns})
        for stamp in stamps:
            if self.last_ns is not None and stamp - self.last_ns > 1.5 * self.frame_ns:
                self.gaps += 1
            self.last_ns = stamp
        self.emitted += len(stamps)
        return batch

    def __getattr__(self, name):
        return getattr(self.inner, name)


class LoopingScript:
    """A ScriptRunner for the soak script, forever: its first step (``ready``) once, then the rest
    as a cycle. A cycle that stalls (the runner gives up waiting) restarts after a Stop."""

    def __init__(self, script, cue):
        from pipeline.runtime.script import Script, ScriptRunner, parse_script

        self._runner_cls = ScriptRunner
        self.cue = cue
        self.cycle = Script(script.name, script.subject, script.steps[1:])
        recover = parse_script({"steps": ["SG4", "rest"]}, "recover").steps
        self.recover = Script(script.name, script.subject, recover + script.steps[1:])
        self.runner = ScriptRunner(script, cue)
        self.cycles = 0
        self.stalls: list[str] = []

    done = False  # never: the bench decides when to stop

    @property
    def ready_at(self) -> float:
        return self.runner.ready_at

    def event(self, text: str, now: float) -> None:
        self.runner.event(text, now)

    def tick(self, now: float) -> None:
        from pipeline.errors import UserError

        try:
            self.runner.tick(now)
        except UserError as exc:
            self.stalls.append(f"{now:.0f} s: {exc}")
            self.runner = self._runner_cls(self.recover, self.cue)
            return
        if self.runner.done and now >= self.runner.ready_at:
            self.cycles += 1
            self.runner = self._runner_cls(self.cycle, self.cue)


class Poller(threading.Thread):
    """A browser's worth of load on the screen: GET /state every 200 ms."""

    def __init__(self, url: str):
        super().__init__(name="soak-poller", daemon=True)
        self.url, self.ok, self.failed = url + "state", 0, 0
        self.halt = threading.Event()

    def run(self) -> None:
        while not self.halt.wait(0.2):
            try:
                with urllib.request.urlopen(self.url, timeout=2) as r:
                    json.loads(r.read())
                self.ok += 1
            except Exception:  # noqa: BLE001 - counted, not fatal
                self.failed += 1


def pct(values, q) -> float:
    return float(np.percentile(values, q)) if len(values) else float("nan")


# -- a workspace with a bundle -----------------------------------------------------------------

def build_workspace(root: Path) -> None:
    """What tests/conftest.py's deploy_workspace builds: small gesture sessions of A, B and C,
    the experts' calibration, motion-segmented datasets, MLPs and a bundle."""
    from pipeline.protocol import expand, load_protocol
    from pipeline.recorder import record_session
    from pipeline.recording.writer import RecordingWriter
    from pipeline.sim.source import SimSource

    def simulate(path: Path, subject: str, proto) -> None:
        src = SimSource(subject, seed=0)
        src.connect()
        path.parent.mkdir(parents=True, exist_ok=True)
        with RecordingWriter(path, src.layout, {"subject": subject, "protocol": proto.name}, wall_clock=False) as w:
            record_session(src, proto, w)

    def hri(*args: str) -> None:
        env = {**os.environ, "PYTHONPATH": str(ROOT), "NO_COLOR": "1"}
        env.pop("HRI_WORKSPACE", None)
        proc = subprocess.run([sys.executable, "-m", "cli.app", *args], cwd=root, env=env, capture_output=True, text=True)
        if proc.returncode:
            sys.exit(f"hri {' '.join(args)} failed:\n{proc.stderr}")

    labels = [f"SG{i}" for i in range(1, 9)] + [f"DG{i}" for i in range(1, 5)]
    proto = expand({"name": "small", "seed": 0, "sections": [
        {"gestures": {"labels": labels, "repetitions": 8, "sg_s": 3.0, "dg_s": 5.0, "rest_s": 1.0}},
        {"composed": {"sequences": [["DG1", "SG2"], ["DG3", "SG7"]], "repetitions": 4, "step_s": 12}}]})
    for subject in ("A", "B", "C"):
        simulate(root / "recordings" / subject / "20260105T090000Z.mcap", subject, proto)
    hri("dataset", "build", "--subjects", "A,B,C", "--segmentation", "oracle")
    for subject in ("A", "B"):
        simulate(root / "recordings" / subject / "20260105T080000Z.mcap", subject, load_protocol("calibration"))
    hri("calibrate", "--subject", "experts", "--from", "A,B", "--generations", "20")
    hri("dataset", "build", "--subjects", "A,B,C", "--segmentation", "motion", "--calibration",
        "artifacts/calibration/experts.json")
    hri("train", "--subjects", "A,B", "--model", "mlp")
    hri("export")


def find_bundle(workspace: Path) -> Path | None:
    from pipeline.bundle.manifest import bundle_files

    found = bundle_files(workspace / "artifacts" / "bundles")
    return found[-1][1] if found else None


# -- the soak ----------------------------------------------------------------------------------

def soak(bundle_path: Path, duration: float, sample_s: float, warmup_s: float, window_s: float, seed: int,
         robot_spec: str, screen_on: bool, realtime: bool = True, keep_log: Path | None = None) -> dict:
    from pipeline.runtime import load_bundle
    from pipeline.runtime.deploy import DeployConfig, Runtime
    from pipeline.runtime.robots import open_robot
    from pipeline.runtime.screen import Screen
    from pipeline.runtime.script import load_script
    from pipeline.runtime.tasks import load_mapping, load_tasks
    from pipeline.sim.source import SimSource

    bundle = load_bundle(bundle_path)
    bundle.verify()
    seg = bundle.manifest["segmentation"]
    tasks, mapping = load_tasks(), load_mapping()
    script = load_script(SCRIPT)
    config = DeployConfig()
    frame_ns = int(config.frame_s * 1e9)
    source = CountingSource(SimSource(script.subject, seed=seed, realtime=realtime), frame_ns)
    looping = LoopingScript(script, source.cue)
    screen = Screen().start() if screen_on else None
    poller = Poller(screen.url) if screen else None
    tmp = tempfile.TemporaryDirectory(prefix="hri-soak-")
    log_path = Path(tmp.name) / "transcript.jsonl"
    with open(log_path, "w") as transcript:
        runtime = Runtime(bundle, source, open_robot(robot_spec, tasks.rel_vel), tasks, mapping, seg["thresholds"],
                          seg["w"], seg["k_s"], screen=screen, transcript=transcript, script=looping, config=config)
        samples: list[tuple[float, float]] = [(0.0, rss_mb())]  # (runtime s, RSS MB)
        windows: list[dict] = []
        lag: list[float] = []  # this window's
        start_index, next_window, warm_index = 0, window_s, None
        runtime.start()
        if poller:
            poller.start()
        wall0 = time.monotonic()
        until = source.now_ns()
        next_sample = sample_s
        try:
            while runtime.now < duration:
                until = runtime.advance(until)
                if source.last_ns is not None:
                    lag.append((source.now_ns() - source.last_ns) / 1e6)
                if runtime.now >= next_sample:
                    samples.append((runtime.now, rss_mb()))
                    next_sample += sample_s
                if warm_index is None and runtime.now >= warmup_s:
                    warm_index = len(runtime.stats.frame_ms)
                if runtime.now >= next_window or runtime.now >= duration:
                    frames = runtime.stats.frame_ms[start_index:]
                    windows.append({"end_s": runtime.now, "n": len(frames), "p50": pct(frames, 50),
                                    "p99": pct(frames, 99), "max": max(frames, default=float("nan")),
                                    "lag_p99": pct(lag, 99)})
                    start_index, lag, next_window = len(runtime.stats.frame_ms), [], next_window + window_s
            samples.append((runtime.now, rss_mb()))  # the last, before close() frees the robot and the rest
        finally:
            if poller:  # before the screen closes: a poll then would fail for the shutdown, not the screen
                poller.halt.set()
                poller.join()  # at most one poll away: urlopen's timeout bounds it
            runtime.close()
        wall = time.monotonic() - wall0
    entries = [json.loads(line) for line in log_path.read_text().splitlines()]
    transcript_mb = log_path.stat().st_size / 2**20
    if keep_log is not None:
        keep_log.parent.mkdir(parents=True, exist_ok=True)
        keep_log.write_bytes(log_path.read_bytes())
    tmp.cleanup()
    stats = runtime.stats
    count = lambda kind, **match: sum(1 for e in entries if e["type"] == kind  # noqa: E731
                                      and all(e.get(k) == v for k, v in match.items()))
    return {
        "bundle": bundle_path, "realtime": realtime, "duration": runtime.now, "wall": wall, "samples": samples, "windows": windows,
        "warmup_s": warmup_s, "window_s": window_s, "warm_index": warm_index or 0,
        "safe_causes": sorted({e["cause"] for e in entries if e["type"] == "transition" and e["target"] == "safe"}), "stats": stats, "emitted": source.emitted, "generated": source.inner._frames,
        "gaps": source.gaps, "cycles": looping.cycles, "stalls": looping.stalls,
        "moves": count("robot", command="move"), "stops": count("robot", command="stop"),
        "transitions": count("transition"), "safe": count("transition", target="safe"),
        "gestures_logged": count("gesture"), "transcript_mb": transcript_mb,
        "polls": (poller.ok, poller.failed) if poller else None,
    }


def report(r: dict) -> None:
    stats = r["stats"]
    samples = np.array(r["samples"])
    t, rss = samples[:, 0], samples[:, 1]
    after = t >= r["warmup_s"]
    base = rss[after][0] if after.any() else rss[-1]
    growth = rss[-1] - base
    slope = np.polyfit(t[after], rss[after], 1)[0] * 3600 if after.sum() >= 3 else float("nan")
    print(f"{r['bundle'].name}: {r['duration']:.0f} s of runtime in {r['wall']:.0f} s wall "
          f"({'real time' if r['realtime'] else 'FAST, not real time'}, 25 Hz frames), {r['cycles']} soak cycles "
          f"done, {len(r['stalls'])} stalled")
    print(f"  PRTM: {stats.gestures} gestures recognised, {stats.sent} sent; {r['transitions']} transitions, "
          f"{r['moves']} robot moves, {r['stops']} stops, {r['safe']} safe stops"
          f"{' (' + '; '.join(r['safe_causes']) + ')' if r['safe_causes'] else ''}; transcript {r['transcript_mb']:.2f} MB")
    if r["polls"]:
        print(f"  screen: {r['polls'][0]} polls answered, {r['polls'][1]} failed")
    print(f"memory (RSS, {RSS_FROM}, every {t[1] - t[0] if len(t) > 1 else 0:.0f} s, {len(t)} samples): "
          f"start {rss[0]:.1f} MB, end {rss[-1]:.1f} MB, max {rss.max():.1f} MB; "
          f"after the {r['warmup_s']:.0f} s warm-up {base:.1f} -> {rss[-1]:.1f} MB: {growth:+.2f} MB "
          f"({slope:+.1f} MB/h by a linear fit)")
    marks = np.arange(0.0, t[-1] + 1e-9, max(r["window_s"], t[1] - t[0] if len(t) > 1 else 1.0))
    series = [f"{m:.0f} s {rss[min(np.searchsorted(t, m), len(t) - 1)]:.1f}" for m in marks] + [f"end {rss[-1]:.1f}"]
    print("  RSS MB over the run: " + ", ".join(series))
    kept = len(stats.frame_ms) + len(stats.reaction_ms) + len(stats.command_ms)
    print(f"  of which Runtime.stats keeps {kept} floats in lists (~{kept * 32 / 2**20:.2f} MB; "
          f"+{25 * 3600 * 32 / 2**20:.1f} MB per hour at 25 Hz, by design)")
    print("per-frame processing, ms (window end: frames, p50 / p99 / max; loop lag behind the sensor clock p99):")
    for w in r["windows"]:
        print(f"  {w['end_s']:6.0f} s: {w['n']:5d} frames, {w['p50']:.3f} / {w['p99']:.3f} / {w['max']:.2f}; "
              f"lag p99 {w['lag_p99']:.1f}")
    steady = [w for w in r["windows"] if w["end_s"] > r["warmup_s"]] or r["windows"]
    p99s = [w["p99"] for w in steady]
    # drift: the p99 of the second half of the frames after the warm-up against the first half's. A
    # minute's p99 is its ~15 slowest frames, the ones that end a gesture, so it swings with how many
    # gestures that minute held; halves hold many cycles of the script each on a long run.
    after_warm = stats.frame_ms[r["warm_index"]:]
    half = len(after_warm) // 2
    first, second = after_warm[:half], after_warm[half:]
    drift, p50_drift = pct(second, 99) - pct(first, 99), pct(second, 50) - pct(first, 50)
    whole = stats.summary()["frame_ms"]
    print(f"  whole run: p50 {whole['p50']:.3f} ms, p99 {whole['p99']:.3f} ms, max {whole['max']:.2f} ms over "
          f"{whole['n']} passes; p99 after the warm-up {min(p99s):.3f}-{max(p99s):.3f} ms, "
          f"drift, second half against first half after it: p99 {pct(first, 99):.3f} -> {pct(second, 99):.3f} ms "
          f"({drift:+.3f} ms), p50 {p50_drift:+.3f} ms")
    lag99 = max(w["lag_p99"] for w in r["windows"])
    lost = r["generated"] - r["emitted"]  # the simulated hub loses a packet now and then (ImuSpec.drop_p)
    ok_frames = stats.frames == r["emitted"] and r["gaps"] <= lost
    print(f"frames: source emitted {r['emitted']}, runtime processed {stats.frames}: "
          f"{'all accounted for' if ok_frames else 'MISMATCH'} ({r['generated']} on the 25 Hz grid, {lost} lost "
          f"on the simulated Bluetooth link by design, {r['gaps']} gaps in the stamps)")
    for stall in r["stalls"][:5]:
        print(f"  stall at {stall[:200]}")
    out = []
    if growth >= BOUNDS["growth_mb"]:
        out.append(f"memory grew {growth:.1f} MB >= {BOUNDS['growth_mb']:g} MB")
    judged = half >= MIN_HALF_FRAMES  # a p99 of fewer frames is a handful of them: noise, not drift
    if judged and abs(drift) >= BOUNDS["p99_drift_ms"]:
        out.append(f"p99 drifted {drift:+.3f} ms (bound {BOUNDS['p99_drift_ms']:g} ms)")
    if lag99 >= BOUNDS["lag_p99_ms"]:
        out.append(f"the loop lagged {lag99:.1f} ms at p99 (bound {BOUNDS['lag_p99_ms']:g} ms)")
    if not ok_frames:
        out.append("frames not all accounted for")
    bounds = (f"memory growth after warm-up < {BOUNDS['growth_mb']:g} MB, |p99 drift| < {BOUNDS['p99_drift_ms']:g} ms, "
              f"lag p99 < {BOUNDS['lag_p99_ms']:g} ms, every frame processed")
    if not judged:
        bounds += (f"; p99 drift not judged: halves of {half} frames, under {MIN_HALF_FRAMES} "
                   f"(a p99 of {half} frames is its {max(1, half // 100)} slowest)")
    print(f"verdict: {'within bounds' if not out else 'OUT OF BOUNDS: ' + '; '.join(out)} ({bounds})")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("workspace", type=Path, nargs="?", default=Path("."), help="holds artifacts/bundles/hri-*.onnx")
    parser.add_argument("--duration", type=float, default=600.0, help="seconds of real-time runtime (CI: 30)")
    parser.add_argument("--sample-s", type=float, default=5.0, help="RSS sampling period")
    parser.add_argument("--warmup-s", type=float, default=None, help="default: a quarter of the run, at most 60 s")
    parser.add_argument("--window-s", type=float, default=None, help="latency windows (default: 60 s, or a third "
                        "of runs shorter than 2 min)")
    parser.add_argument("--seed", type=int, default=0, help="the simulated worker's seed")
    parser.add_argument("--robot", default="sim", help="sim (pybullet iiwa) or dry")
    parser.add_argument("--no-screen", action="store_true", help="no web screen (and no poller)")
    parser.add_argument("--log", type=Path, default=None, help="keep the transcript (JSON lines) here")
    parser.add_argument("--fast", action="store_true", help="as fast as the machine allows, to try a script out "
                        "(the latency and lag figures are then not those of real time)")
    parser.add_argument("--build", type=Path, default=None, help="build a small workspace with a bundle here if "
                        "WORKSPACE has none, and use it")
    args = parser.parse_args()
    bundle = find_bundle(args.workspace)
    if bundle is None and args.build is not None:
        bundle = find_bundle(args.build)
        if bundle is None:
            print(f"building a small workspace with a bundle in {args.build} ...", flush=True)
            t = time.monotonic()
            args.build.mkdir(parents=True, exist_ok=True)
            build_workspace(args.build)
            bundle = find_bundle(args.build)
            print(f"  built in {time.monotonic() - t:.0f} s", flush=True)
    if bundle is None:
        sys.exit(f"no bundle in {args.workspace / 'artifacts/bundles'}: run make demo, or pass --build DIR")
    warmup = args.warmup_s if args.warmup_s is not None else min(60.0, args.duration / 4)
    window = args.window_s if args.window_s is not None else (60.0 if args.duration >= 120 else args.duration / 3)
    result = soak(bundle, args.duration, args.sample_s, warmup, window, args.seed, args.robot, not args.no_screen,
                  realtime=not args.fast, keep_log=args.log)
    report(result)


if __name__ == "__main__":
    main()
