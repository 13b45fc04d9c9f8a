"""The CI-length soak: 30 s of `hri deploy` on the simulator in real time (bench/soak.py's run).

Only what must hold on any machine is asserted: the loop keeps up with the 25 Hz sensor clock
to the end, every frame the source emitted is processed, memory does not run away, and the
screen answered its polls. The latency figures are the bench's to print, not CI's to judge.
"""

import importlib.util
from pathlib import Path

import pytest

pytestmark = pytest.mark.faults

BENCH = Path(__file__).resolve().parents[2] / "bench" / "soak.py"


def test_thirty_seconds_of_live_runtime_lose_no_frame(deploy_workspace):
    spec = importlib.util.spec_from_file_location("soak", BENCH)
    soak = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(soak)
    r = soak.soak(deploy_workspace / "artifacts/bundles/hri-1.0.0.onnx", duration=30.0, sample_s=5.0, warmup_s=8.0,
                  window_s=10.0, seed=0, robot_spec="sim", screen_on=True)
    assert r["duration"] >= 29.9 and r["wall"] < 40  # real time, and it kept up
    assert r["emitted"] == r["stats"].frames > 700  # every frame the source emitted was processed
    rss = [mb for _, mb in r["samples"]]
    assert max(rss) - rss[0] < 200  # MB: no runaway (a steady run grows ~45 MB while pybullet and ORT warm up)
    ok, failed = r["polls"]
    assert ok > 100 and failed == 0
