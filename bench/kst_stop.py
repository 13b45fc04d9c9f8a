"""Stop latency of the KUKA client against the fake KST 1.7 server: Stop to the arm halted.

Usage: .venv/bin/python bench/kst_stop.py [--stops 30] [--runs 3]

Each stop: the client streams a motion through DirectServo at rel_vel 0.5, a seeded random
0.2-0.8 s into it the runtime's Stop calls ``stop()``, and the latency is the time from that call
to the fake arm's last change of position (``FakeKstServer.last_moved``, its servo cycle 5 ms),
0 when the arm was already still. The fake's servo reaches a setpoint within milliseconds, so
at the runtime's pace (a setpoint per 40 ms pass) the arm is still most of the time; here the
client is updated, and streams, every 5 ms, so that the arm is moving when the Stop comes. The
figure is what hri and the server add; a real arm adds its own braking (DirectServo
interpolates over at least 40 ms, and the cabinet decelerates). Also counted: lines the server does not know (its
``unknown``) and lines lost in its command slot (``lost``). The goal is p99 <= 100 ms plus one
servo cycle. Per run p50, p99 and max; across runs the median of each with its range. The fake
is the tests' (:mod:`pipeline.sim.kst_server`). It is a bench: it never fails.
"""

from __future__ import annotations

import argparse
import time
import numpy as np

from pipeline.runtime.robots.base import Pose
from pipeline.runtime.robots.kst import KstRobot
from pipeline.sim.kst_server import FakeKstServer
CYCLE_S = 0.005
PASS_S = 0.005  # update and stream every 5 ms (see above)
A = Pose("a", joints=(0.0, 0.5, 0.0, -1.0, 0.0, 1.0, 0.0))
B = Pose("b", joints=(0.9, 0.2, -0.6, -0.6, 0.5, 0.4, 1.2))


def drive(robot: KstRobot, until, timeout: float = 20.0) -> None:
    deadline = time.monotonic() + timeout
    while not until(robot.state()):
        if time.monotonic() > deadline:
            raise RuntimeError(f"timed out in {robot.state()}")
        robot.update(time.monotonic())
        time.sleep(PASS_S)


def one_run(stops: int, seed: int) -> dict:
    rng = np.random.default_rng(seed)
    latencies = []
    with FakeKstServer(joints=A.joints, cycle_s=CYCLE_S) as fake:
        robot = KstRobot("127.0.0.1", fake.port, 0.5, stream_s=PASS_S)
        robot.connect()
        for i in range(stops):
            robot.move_to(B if i % 2 == 0 else A)
            started, wait = time.monotonic(), rng.uniform(0.2, 0.8)
            while time.monotonic() - started < wait:
                robot.update(time.monotonic())
                time.sleep(PASS_S)
            stopped = time.monotonic()
            robot.stop()
            drive(robot, lambda s: s.motion != "stopping")
            latencies.append(max(fake.last_moved() - stopped, 0.0))
        robot.disconnect()
        unknown, lost = len(fake.unknown), len(fake.lost)
    ms = np.array(latencies) * 1e3
    return {"p50": float(np.percentile(ms, 50)), "p99": float(np.percentile(ms, 99)), "max": float(ms.max()),
            "still": int((ms == 0).sum()), "unknown": unknown, "lost": lost}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--stops", type=int, default=30)
    parser.add_argument("--runs", type=int, default=3)
    args = parser.parse_args()
    runs = [one_run(args.stops, seed) for seed in range(args.runs)]
    for i, r in enumerate(runs):
        print(f"run {i}: {args.stops} stops, Stop to halted p50 {r['p50']:.1f} ms, p99 {r['p99']:.1f} ms, "
              f"max {r['max']:.1f} ms ({r['still']} already still); unknown lines {r['unknown']}, lost lines {r['lost']}")
    for key in ("p50", "p99", "max"):
        values = [r[key] for r in runs]
        print(f"{key}: median {np.median(values):.1f} ms (range {min(values):.1f}-{max(values):.1f}) over {len(runs)} runs")
    print(f"goal: p99 <= {100 + CYCLE_S * 1e3:.0f} ms (100 ms plus one {CYCLE_S * 1e3:.0f} ms servo cycle); "
          f"unknown lines {sum(r['unknown'] for r in runs)}, lost lines {sum(r['lost'] for r in runs)}")


if __name__ == "__main__":
    main()
