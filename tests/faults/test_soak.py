"""The CI-length soak: 30 s of `hri deploy` on the simulator in real time (bench/soak.py's run).

Only what must hold on any machine is asserted: the loop keeps up with the 25 Hz sensor clock
to the end, every frame the source emitted is processed, memory does not run away, and the
screen answered its polls. The latency figures are the bench's to print, not CI's to judge.
"""

import time

import pytest

from pipeline.runtime.screen import Screen

pytestmark = pytest.mark.faults

BUNDLE = "artifacts/bundles/hri-1.0.0.onnx"


def test_thirty_seconds_of_live_runtime_lose_no_frame(deploy_workspace, soak):
    r = soak.soak(deploy_workspace / BUNDLE, duration=30.0, sample_s=5.0, warmup_s=8.0,
                  window_s=10.0, seed=0, robot_spec="sim", screen_on=True)
    assert r["duration"] >= 29.9 and r["wall"] < 40  # real time, and it kept up
    assert r["emitted"] == r["stats"].frames > 700  # every frame the source emitted was processed
    rss = [mb for _, mb in r["samples"]]
    assert max(rss) - rss[0] < 200  # MB: no runaway (a steady run grows ~45 MB while pybullet and ORT warm up)
    ok, failed = r["polls"]
    # Every poll answered, and the poller ran throughout: at least one a second (it waits 200 ms
    # after each reply, as the page does; ~145 on an idle machine, 114 beside two CPU burners).
    assert failed == 0 and ok >= 30


def test_the_poller_stops_before_the_screen_closes(deploy_workspace, soak, monkeypatch):
    """A poll that reaches the screen as it shuts down fails, which says nothing about the
    screen: the soak stops its poller first. Here the screen, once it stops accepting, waits for
    the poller's next poll if the poller still runs (that poll then fails), so the order alone
    decides the count, not timing."""
    pollers = []

    class Tracked(soak.Poller):
        def __init__(self, url: str):
            super().__init__(url)
            pollers.append(self)

    close = Screen.close

    def close_after_a_late_poll(self: Screen) -> None:
        self._server.shutdown()  # no more accepts; a poll now waits for its timeout
        (poller,) = pollers
        tried = poller.ok + poller.failed
        while poller.is_alive() and poller.ok + poller.failed == tried:
            time.sleep(0.01)
        close(self)

    monkeypatch.setattr(soak, "Poller", Tracked)
    monkeypatch.setattr(Screen, "close", close_after_a_late_poll)
    r = soak.soak(deploy_workspace / BUNDLE, duration=2.0, sample_s=1.0, warmup_s=0.5, window_s=1.0, seed=0,
                  robot_spec="dry", screen_on=True)
    ok, failed = r["polls"]
    assert failed == 0 and ok >= 1
