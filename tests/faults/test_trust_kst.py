"""Issue 18, point 5: the KUKA link never stalls the live loop.

The repro: the KST app answered ``done`` to ``doPTPinJS`` and then sent 300 MiB without a line
end. One ``update()`` took 2.3 s (the safety loop, the frame watchdog and Stop recognition with
it), memory grew to 1.2 GB, and nothing was reported. Here the same against the fake KST server
(8 MiB, or endless), and the other ways the app's bytes go wrong: one line too long, too many
lines, a reply that never comes, a reply a byte at a time, and lines the app does not take.
Each ends in the robot's ``failed`` state with one line saying why (the PRTM turns it into a
safe stop): a flood within 100 ms of its first byte, a missing reply on its deadline. No
``update()`` call takes more than 50 ms, and the client's memory stays bounded.
"""

from __future__ import annotations

import itertools
import socket
import threading
import time
import tracemalloc

import pytest

pytestmark = pytest.mark.faults

from conftest import wait_until  # noqa: E402
from fake_kst import FakeKstServer  # noqa: E402
from hypothesis import given, settings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402

from pipeline.runtime.robots.base import Pose, RobotError  # noqa: E402
from pipeline.runtime.robots.kst import KstRobot  # noqa: E402
from pipeline.runtime.robots.kst_link import (  # noqa: E402
    CLOSED, MAX_REPLY, MAX_UNREAD, NOT_SENT, SEND_S, TOO_LONG, TOO_MANY, KstLink)

START = (0.0, 0.5, 0.0, -1.0, 0.0, 1.0, 0.0)
FAR = Pose("far", joints=(0.9, 0.2, -0.6, -0.6, 0.5, 0.4, 1.2))
TIMEOUT_S = 0.3  # the client's reply deadline
PASS_S = 0.005  # update() every 5 ms (the live loop: every 40 ms)
UPDATE_S = 0.05  # the longest one update() may take
SAFE_S = 0.1  # flood to failed
CHUNK = 1 << 16
MANY = 8 << 20  # the repro's 300 MiB, shorter
RESTART = "restart the KST application on the smartPAD"

#: what the app sends, and the start of the error it must end in
FLOODS = {
    "no line end": (lambda: itertools.repeat(b"7" * CHUNK, MANY // CHUNK),
                    f"link lost (a reply longer than {MAX_REPLY} bytes"),
    "one over-long line": (lambda: [b"0.5_" * MAX_REPLY + b"\n"], f"link lost (a reply longer than {MAX_REPLY} bytes"),
    "short lines": (lambda: itertools.repeat(b"7\n" * (CHUNK // 2), MANY // CHUNK),
                    f"link lost (more than {MAX_UNREAD} replies unread"),
}


class _FloodsAfterPtp(FakeKstServer):
    """The repro's app: ``done`` to the first ``doPTPinJS``, then ``chunks`` instead of its arrival."""

    def __init__(self, chunks) -> None:
        super().__init__(joints=START, servoing=False, cycle_s=0.005)
        self.chunks = chunks

    def _ptp(self, life) -> None:
        self.flood(itertools.chain([b"done\n"], self.chunks))
        life.killed.wait()


class _NeverArrives(FakeKstServer):
    """``done`` to ``doPTPinJS``, then nothing: the blocking motion never ends (readings still come)."""

    def _ptp(self, life) -> None:
        with self._cond:
            self._reply(life, "done")
        life.killed.wait()


def _run(robot: KstRobot, seconds: float, until) -> tuple[float, float | None]:
    """``update()`` every ``PASS_S`` for up to ``seconds`` until ``until(state)``: the slowest
    call, and when ``until`` first held (None if it never did)."""
    slowest, deadline = 0.0, time.monotonic() + seconds
    while time.monotonic() < deadline:
        called = time.monotonic()
        robot.update(called)
        slowest = max(slowest, time.monotonic() - called)
        if until(robot.state()):
            return slowest, time.monotonic()
        time.sleep(PASS_S)
    return slowest, None


def _failed(state) -> bool:
    return state.motion == "failed"


def _readers() -> int:
    return sum(t.name == "kst reader" for t in threading.enumerate())


def _one_line(error: str | None) -> str:
    assert error is not None and "\n" not in error and len(error) < 200, error
    return error


@pytest.mark.parametrize("flood", list(FLOODS))
def test_a_flood_after_the_ptp_ack_fails_the_robot_within_100_ms_and_no_update_waits_for_it(flood):
    chunks, error = FLOODS[flood]
    readers = _readers()
    with _FloodsAfterPtp(chunks()) as fake:
        robot = KstRobot("127.0.0.1", fake.port, 0.5, timeout_s=TIMEOUT_S)
        robot.connect()
        assert robot.mode == "ptp"
        tracemalloc.start()
        try:
            robot.move_to(FAR)
            slowest, failed = _run(robot, 2.0, _failed)
            peak = tracemalloc.get_traced_memory()[1]
        finally:
            tracemalloc.stop()
        assert failed is not None and failed - fake.flood_at <= SAFE_S, (failed, fake.flood_at)
        assert slowest < UPDATE_S
        assert peak < 1 << 20  # the reader stops at the first bound it meets: at most MAX_UNREAD short lines
        state = robot.state()
        assert _one_line(state.error).startswith(error) and RESTART in state.error and not state.connected
        assert fake.received.count("doPTPinJS") == 1 and robot.sent[-1] == "end"  # no segment after it; the app ended
        robot.disconnect()
    assert wait_until(lambda: _readers() == readers)  # the link's reader thread has ended


def test_a_flood_while_streaming_holds_the_arm_within_100_ms():
    with FakeKstServer(joints=START, cycle_s=0.005) as fake:
        robot = KstRobot("127.0.0.1", fake.port, 0.5, timeout_s=TIMEOUT_S)
        robot.connect()
        robot.move_to(FAR)
        _, streaming = _run(robot, 2.0, lambda s: any(line.startswith("jf_") for line in robot.sent))
        assert streaming is not None
        _run(robot, 0.3, lambda s: False)
        fake.flood(itertools.repeat(b"7" * CHUNK))  # endless
        slowest, failed = _run(robot, 1.0, _failed)
        assert failed is not None and failed - fake.flood_at <= SAFE_S and slowest < UPDATE_S
        assert _one_line(robot.state().error).startswith(f"link lost (a reply longer than {MAX_REPLY} bytes")
        assert robot.sent[-3].startswith("jf_") and robot.sent[-2:] == ["stopDirectServoJoints", "end"]  # held, then ended
        assert wait_until(lambda: fake.mode == "idle") and fake.last_moved() - fake.flood_at <= SAFE_S + 0.005
        robot.disconnect()


def test_a_ptp_arrival_that_never_comes_fails_on_its_deadline():
    with _NeverArrives(joints=START, servoing=False, cycle_s=0.005) as fake:
        robot = KstRobot("127.0.0.1", fake.port, 0.5, mode="ptp", timeout_s=TIMEOUT_S)
        robot.connect()
        started = time.monotonic()
        robot.move_to(FAR)
        slowest, failed = _run(robot, 3.0, _failed)
        allowed = robot.segment_s + TIMEOUT_S  # a segment's motion and the reply deadline
        assert failed is not None and allowed <= failed - started <= allowed + SAFE_S
        assert _one_line(robot.state().error).startswith(f"doPTPinJS: no arrival within {allowed:g} s (the app waits")
        assert slowest < UPDATE_S and robot.state().connected  # the readings still came: the link is up
        robot.stop()
        with pytest.raises(RobotError, match="doPTPinJS never answered; check the arm on the smartPAD, or restart"):
            robot.move_to(FAR)  # the app's main loop is still in that PTP: a Stop cannot free it, and the line says so
        robot.disconnect()


def test_a_reply_that_drips_in_fails_on_its_deadline_and_no_update_waits_for_it():
    with FakeKstServer(joints=START, servoing=False, cycle_s=0.005) as fake:
        robot = KstRobot("127.0.0.1", fake.port, 0.5, mode="ptp", timeout_s=TIMEOUT_S)
        robot.connect()
        fake.drip_s = 0.1  # "done\n" takes 0.5 s
        started = time.monotonic()
        robot.move_to(FAR)
        slowest, failed = _run(robot, 2.0, _failed)
        assert failed is not None and TIMEOUT_S <= failed - started <= TIMEOUT_S + SAFE_S
        assert _one_line(robot.state().error) == f"jRelVel: no reply within {TIMEOUT_S:g} s"
        assert slowest < UPDATE_S
        robot.disconnect()


def test_lines_the_app_does_not_take_end_the_link_within_the_send_deadline():
    with socket.create_server(("127.0.0.1", 0)) as server:
        server.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 4096)
        ours = socket.create_connection(server.getsockname())
        ours.setsockopt(socket.SOL_SOCKET, socket.SO_SNDBUF, 4096)
        theirs, _ = server.accept()  # and never read
        link = KstLink(ours, sent := [])
        slowest = 0.0
        with theirs:
            for _ in range(10_000):
                called = time.monotonic()
                link.send("jf_" + "0.5_" * 100)
                slowest = max(slowest, time.monotonic() - called)
                if link.fault is not None:
                    break
            assert link.fault == NOT_SENT and not link.writable
            assert slowest <= SEND_S + 0.03 and len(sent) > 1
            link.close(farewell=True)
            assert sent[-1].startswith("jf_")  # no farewell on a link that takes nothing


_LINE = st.one_of(st.binary(max_size=12).map(lambda b: b.replace(b"\n", b"")),
                  st.integers(MAX_REPLY - 1, MAX_REPLY + 1).map(lambda n: b"7" * n))  # about the bound
#: some lines, a run of readings (up to the unread bound, so that the lines about it may pass it), some more
_RUNS = st.sampled_from([0, 3, MAX_UNREAD - 8, MAX_UNREAD - 1, MAX_UNREAD])
_LINES = st.tuples(st.lists(_LINE, max_size=6), _RUNS, st.lists(_LINE, max_size=4)).map(
    lambda t: t[0] + [b"0.5_" * 7] * t[1] + t[2])


@settings(max_examples=60, deadline=None, derandomize=True, database=None)
@given(_LINES, st.randoms(use_true_random=False))
def test_the_link_gives_whole_lines_until_the_first_bound_broken_and_names_it(lines, rng):
    data = b"".join(line + b"\n" for line in lines)
    cuts = sorted(rng.sample(range(1, len(data)), min(5, len(data) - 1))) if len(data) > 1 else []
    broken = next((i for i, line in enumerate(lines) if len(line) > MAX_REPLY or i >= MAX_UNREAD), None)
    ours, theirs = socket.socketpair()
    link = KstLink(ours, [])
    with theirs:
        theirs.settimeout(1.0)
        try:
            for start, end in zip([0, *cuts], [*cuts, len(data)]):
                theirs.sendall(data[start:end])
            theirs.shutdown(socket.SHUT_WR)
        except (TimeoutError, BrokenPipeError):  # the reader stopped at a bound
            assert broken is not None
        assert wait_until(lambda: link.fault is not None)
        kept = lines if broken is None else lines[:broken]
        assert link.lines() == [s for s in (line.decode("ascii", "replace").strip() for line in kept) if s]
        assert link.fault == (CLOSED if broken is None else TOO_LONG if len(lines[broken]) > MAX_REPLY else TOO_MANY)
        link.close(farewell=False)
