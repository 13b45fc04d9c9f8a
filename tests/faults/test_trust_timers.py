"""Issue 18, points 2 and 4: the UWB monitor fails safe, and real-world timers run on the host's clock.

Point 2, from the review's reproduction (rebuilt on the simulated worker's frames with a tag the
test places and a seven-joint arm that follows the monitor's speed limit):
- the tag goes silent while a motion is under way: on main an arm held at limit 0 stayed held with
  no stop, and went on to arrive once a fix came back; now no fix for ``uwb_timeout_s`` (0.5 s)
  while a motion is under way or the arm moves is a safe stop;
- a fix too far to compute (1e308, which overflows to inf) after a 5 cm trip cleared the stop on
  main (the mean of the window overflowed far away); now a non-finite fix, or one whose distance
  overflows, is a trip and never a clear;
- two fixes in one batch (5 cm, then far): main judged their mean; now the nearest fix of the
  window counts.

Point 4: a hub whose device clock jumps 30 s back, then forward. On main the runtime's clock was
the device stamps, so an 8 s validation window lasted 38 s of real time and the frame watchdog
saw nothing. Now the clock is the source's host clock (the simulator's virtual one here), the
jump is logged (``clock``) and is a safe stop, cleared on the next pass that keeps time.
"""

from __future__ import annotations

import io
import json
import math
import time
from dataclasses import replace

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

pytestmark = pytest.mark.faults

from pipeline.frames import Batch, ImuBatch, UwbBatch  # noqa: E402
from pipeline.runtime import load_bundle  # noqa: E402
from pipeline.runtime.deploy import DeployConfig, Runtime  # noqa: E402
from pipeline.runtime.robots.dry import DryRobot  # noqa: E402
from pipeline.runtime.robots.base import Pose, RobotState  # noqa: E402
from pipeline.runtime.safety import DeviceClock, FrameWatchdog  # noqa: E402
from pipeline.runtime.ssm import SpeedSeparation, SsmConfig, distance_to_arm  # noqa: E402
from pipeline.runtime.tasks import load_mapping, load_tasks  # noqa: E402
from pipeline.sim.source import SimSource  # noqa: E402
from pipeline.sources.kio import KioReader, WithUwb  # noqa: E402
from pipeline.sources.techmcs import TechMcsFrame, TechMcsReading, TechMcsSource  # noqa: E402

PASS_NS = 40_000_000
R = SsmConfig().link_radius
UPRIGHT = np.zeros(7)
NEAR = (0.5, 0.0)  # 0.42 m from the upright arm: inside S_p(0) = 0.67 m, where a motion is held
FAR = (3.0, 0.0)
FIVE_CM = (0.05 + R, 0.0)
SEPARATION = "worker inside the protective separation distance"


@pytest.fixture(scope="module")
def bundle(deploy_workspace):
    return load_bundle(deploy_workspace / "artifacts/bundles/hri-1.0.0.onnx")


class Cell:
    """Worker A's simulated frames, with the tag where the test puts it and the hub's clock as the test sets it.

    ``xy``: every fix's position (None: the tag is silent); ``batch``: the positions of the next
    read's fixes instead. ``shift_ns``: the hub clock's error, added to every IMU stamp; ``rate``:
    how fast the hub's clock runs against the host's. The host clock is the simulator's."""

    def __init__(self) -> None:
        self.inner = SimSource("A", seed=0)
        self.layout, self.name, self.has_uwb = self.inner.layout, "cell", True
        self.xy: tuple[float, float] | None = FAR
        self.batch: list[tuple[float, float]] = []
        self.shift_ns, self.rate = 0, 1.0

    def connect(self) -> None:
        self.inner.connect()

    def now_ns(self) -> int:
        return self.inner.now_ns()

    def monotonic_ns(self) -> int:
        return self.inner.now_ns()  # the simulator's clock is the host's

    def cue(self, step) -> None:
        self.inner.cue(step)

    def read(self, until_ns: int) -> Batch:
        b = self.inner.read(until_ns)
        origin = self.inner.start_ns
        imu = tuple(replace(i, stamp_ns=origin + ((i.stamp_ns - origin) * self.rate).astype(np.int64) + self.shift_ns)
                    for i in b.imu)
        n = 0 if b.uwb is None else len(b.uwb)
        xy, self.batch = self.batch or ([] if self.xy is None else [self.xy] * n), []
        t = np.full(len(xy), until_ns, dtype=np.int64)
        uwb = UwbBatch(t, t, np.array([[x, y, 1.0] for x, y in xy]).reshape(-1, 3)) if xy else None
        return Batch(imu=imu, uwb=uwb)

    def close(self) -> None:
        self.inner.close()


class Arm:
    """Seven joints from upright to the pose's at ``rate`` rad/s per joint, while the monitor's
    speed limit is above 0 (at 0 it holds, as the robots' followers do); a stop holds at once."""

    name = "arm"

    def __init__(self, rate: float = 0.25) -> None:
        self.rate, self.speed_limit = rate, math.inf
        self.q, self.target, self.pose, self.motion = UPRIGHT.copy(), None, None, "idle"
        self.moved_after_stop = False
        self._last: float | None = None

    def connect(self) -> None: ...

    def disconnect(self) -> None: ...

    def hand_guiding(self, on: bool) -> None: ...

    def move_to(self, pose: Pose) -> None:
        self.target, self.pose, self.motion = np.array(pose.joints), pose.name, "moving"

    def stop(self) -> None:
        self.motion = "idle" if self.motion == "moving" else self.motion

    def update(self, now_s: float) -> None:
        dt, self._last = 0.0 if self._last is None else now_s - self._last, now_s
        if self.motion == "moving" and self.speed_limit > 0:
            self.q = self.q + np.clip(self.target - self.q, -self.rate * dt, self.rate * dt)
            self.motion = "arrived" if np.allclose(self.q, self.target) else "moving"

    def state(self) -> RobotState:
        return RobotState(True, self.motion, self.pose, joints=tuple(self.q))


class Live:
    """A started runtime on a :class:`Cell`, stepped a pass at a time."""

    def __init__(self, bundle, robot, tasks=load_tasks(), config: DeployConfig = DeployConfig()) -> None:
        seg = bundle.manifest["segmentation"]
        self.source, self.robot, self.transcript = Cell(), robot, io.StringIO()
        self.runtime = Runtime(bundle, self.source, robot, tasks, load_mapping(), seg["thresholds"], seg["w"],
                               seg["k_s"], transcript=self.transcript, config=config)
        self.runtime.start()
        self.until = self.source.now_ns()

    def step(self, passes: int = 1) -> None:
        for _ in range(passes):
            self.until = self.runtime.advance(self.until)

    def command(self, *commands: str) -> None:
        """As the gestures would give them; the next pass carries out what they ask."""
        for c in commands:
            self.runtime.prtm.command(c, self.runtime.now)

    def host_s(self) -> float:
        """The host clock (the simulator's), read apart from the runtime's own."""
        return self.source.monotonic_ns() / 1e9

    def entries(self) -> list[dict]:
        return [json.loads(line) for line in self.transcript.getvalue().splitlines()]

    def safe_causes(self) -> list[str]:
        return [e["cause"] for e in self.entries() if e["type"] == "transition" and e["target"] == "safe"]

    def close(self) -> None:
        self.runtime.close()


@pytest.fixture
def cell(bundle):
    live = Live(bundle, Arm())
    yield live
    live.close()


# -- point 2: the UWB monitor fails safe -------------------------------------------------------

@pytest.mark.parametrize("held", [True, False], ids=["held-at-limit-0", "moving"])
def test_a_silent_tag_stops_a_motion_under_way_within_the_stated_time(cell, held):
    cell.step(10)
    cell.source.xy = NEAR if held else FAR
    cell.step(10)  # the window holds only these
    cell.command("initialize", "validation")  # to the home pose, as the gestures would
    cell.step(10)
    assert cell.runtime.prtm.state == "moving" and cell.robot.motion == "moving"
    assert np.array_equal(cell.robot.q, UPRIGHT) == held  # a worker that close holds the arm at 0
    cell.source.xy = None
    silent_at = cell.runtime.now
    passes = 0
    while cell.runtime.prtm.state != "safe" and passes < 40:
        cell.step()
        passes += 1
    assert cell.runtime.prtm.state == "safe"
    assert cell.runtime.now - silent_at <= DeployConfig().uwb_timeout_s + 0.1 + 2 * PASS_NS / 1e9  # fix period + 2 passes
    assert cell.safe_causes() == [f"{SEPARATION} (no UWB fix for 0.5 s)"]
    ssm = [e for e in cell.entries() if e["type"] == "ssm"]
    assert ssm[-1]["change"] == "trip" and ssm[-1]["fault"] == "no fix"
    q = cell.robot.q.copy()
    cell.source.xy = FAR  # the tag back, the worker well away: nothing moves without a new validation
    cell.step(50)
    assert cell.runtime.prtm.state == "idle" and cell.robot.motion == "idle" and np.array_equal(cell.robot.q, q)
    assert any(e["type"] == "transition" and e["cause"] == f"{SEPARATION}: cleared" for e in cell.entries())


def test_a_non_finite_or_overflowing_fix_after_a_near_trip_never_clears_the_stop(cell):
    cell.command("initialize", "validation")
    cell.step(10)
    cell.source.xy = FIVE_CM
    cell.step(10)
    assert cell.runtime.ssm.tripped and cell.runtime.prtm.state == "safe"
    for fix in [(1e308, 0.0), (math.inf, 0.0), (-math.inf, math.inf), (math.nan, 0.0)]:
        cell.source.xy = fix
        cell.step(15)  # 0.6 s: past the window, only the bad fix left in it
        assert cell.runtime.ssm.tripped and cell.runtime.prtm.state == "safe", fix
    assert cell.safe_causes() == [SEPARATION]


def test_a_non_finite_fix_is_a_trip_even_with_the_arm_at_rest(cell):
    cell.step(10)
    cell.source.xy = (math.inf, 0.0)
    cell.step(3)
    assert cell.runtime.prtm.state == "safe" and cell.safe_causes() == [f"{SEPARATION} (a fix not finite)"]


def test_a_near_fix_counts_whatever_else_its_batch_holds(cell):
    cell.command("initialize", "validation")
    cell.step(20)
    assert cell.robot.motion == "moving" and not np.array_equal(cell.robot.q, UPRIGHT)
    cell.source.batch = [FIVE_CM, FAR, FAR, FAR]  # the near one first, then far ones (main: their mean, 2.3 m)
    cell.step()
    assert cell.runtime.prtm.state == "safe" and cell.safe_causes() == [SEPARATION]


fixes = st.tuples(st.floats(-4.0, 4.0), st.floats(-4.0, 4.0))


@settings(derandomize=True, deadline=None, max_examples=25)
@given(st.lists(fixes, min_size=1, max_size=4), fixes, st.floats(0.0, 1.0))
def test_more_fixes_never_show_the_worker_farther(window, extra, speed):
    """The monitor judges the nearest fix: adding a fix to the window never increases the distance
    it sees, and it is exactly the nearest fix's."""
    cfg = SsmConfig()
    seen = SpeedSeparation(cfg).update(window, UPRIGHT, speed).distance
    assert seen == min(distance_to_arm(f, UPRIGHT, cfg) for f in window)
    for at in range(len(window) + 1):
        assert SpeedSeparation(cfg).update(window[:at] + [extra] + window[at:], UPRIGHT, speed).distance <= seen


def test_a_fix_too_far_to_compute_is_no_distance_at_all():
    assert distance_to_arm((1e308, 1e308), UPRIGHT, SsmConfig()) == 0.0


# -- point 4: timers on the host's monotonic clock -------------------------------------------

#: The cell's tasks with shorter timers (the cell's are 4 s and 8 s), so that the tests run fewer passes.
QUICK = replace(load_tasks(), dwell_s=1.0, validation_s=2.0)


@pytest.fixture
def dry(bundle):
    live = Live(bundle, DryRobot(motion_s=60.0), QUICK)
    yield live
    live.close()


def within_a_pass(measured: float, expected: float) -> bool:
    """A timer of ``expected`` s ran out at the first pass at or after it (a float's rounding aside)."""
    return expected - 1e-9 <= measured <= expected + PASS_NS / 1e9 + 1e-9


def _validating_for(live: Live, command: str = "initialize") -> float:
    """From ``command`` now: how long (host s) the PRTM stays ``validating``."""
    live.command(command)
    start = live.host_s()
    while live.runtime.prtm.state == "validating" and live.host_s() - start < 60:
        live.step()
    return live.host_s() - start


@pytest.mark.parametrize("jump_s", [-30.0, 30.0], ids=["back", "forward"])
def test_a_jump_of_the_hub_clock_is_logged_and_a_safe_stop_and_validation_still_runs_on_time(dry, jump_s):
    dry.step(5)
    dry.command("initialize", "validation")
    dry.step(2)
    assert dry.runtime.prtm.state == "moving"
    dry.source.shift_ns += int(jump_s * 1e9)
    dry.step()
    jumped = [e for e in dry.entries() if e["type"] == "clock"]
    assert len(jumped) == 1 and jumped[0]["jump_s"] == pytest.approx(jump_s, abs=0.05)
    assert dry.runtime.prtm.state == "safe" and dry.safe_causes() == ["sensor clock jumped"]
    assert dry.robot.sent[-1] == "stop"
    dry.step(3)  # the clock keeps time again: cleared, and nothing moves by itself
    assert dry.runtime.prtm.state == "idle"
    assert [s for s in dry.robot.sent if s.startswith("move")] == ["move home 0.0 30.0 0.0 -60.0 0.0 60.0 0.0"]
    assert within_a_pass(_validating_for(dry), QUICK.validation_s)


def test_a_validation_window_never_outlasts_its_host_time_when_the_hub_clock_jumps_back(dry):
    """The review's repro (with a 2 s window for 8 s): on main the window ran on the device
    stamps and lasted 30 s longer."""
    dry.step(5)
    dry.command("initialize")
    start = dry.host_s()
    dry.step(10)
    dry.source.shift_ns -= 30 * 10**9
    while dry.runtime.prtm.state == "validating" and dry.host_s() - start < 60:
        dry.step()
    assert dry.host_s() - start < QUICK.validation_s and dry.safe_causes() == ["sensor clock jumped"]


def test_validation_and_dwell_run_on_the_host_clock_whatever_pace_the_hub_keeps(dry):
    """A hub clock at half speed (never a jump between two passes): the host clock decides."""
    dry.source.rate = 0.5
    dry.step(5)
    dry.command("attention")
    start = dry.host_s()
    while dry.runtime.prtm.index == 0 and dry.host_s() - start < 20:
        dry.step()
    assert within_a_pass(dry.host_s() - start, QUICK.dwell_s)
    assert within_a_pass(_validating_for(dry, "select"), QUICK.validation_s)
    assert not dry.safe_causes()


class _StallingRobot(DryRobot):
    """A dry robot whose update blocks once, for ``stall_s``, after ``at_s`` of host time (a
    blocking robot call, a collection, the host descheduling the loop)."""

    def __init__(self, at_s: float, stall_s: float) -> None:
        super().__init__()
        self.at_s, self.stall_s, self.stalled = at_s, stall_s, False

    def update(self, now: float) -> None:
        if now >= self.at_s and not self.stalled:
            self.stalled = True
            time.sleep(self.stall_s)
        super().update(now)


@pytest.mark.parametrize("stall_s", [0.7, 2.0])
def test_a_stall_of_the_loop_is_not_a_jump_of_the_hub_clock_and_loses_no_frame(bundle, soak, stall_s):
    """The CI soak's lost frame: on main a pass that stalled over the clock tolerance had the next
    pass read one period of the backlog, whose stamps advanced less than the host clock did: a
    "sensor clock jumped" safe stop, and that pass's frame dropped. Now the next pass reads the
    backlog up to the host's now, and the check compares both up to the same instant."""
    seg = bundle.manifest["segmentation"]
    source = soak.CountingSource(SimSource("A", seed=0, realtime=True), PASS_NS)  # the real-time hub, its frames counted
    robot, transcript = _StallingRobot(at_s=0.5, stall_s=stall_s), io.StringIO()
    runtime = Runtime(bundle, source, robot, load_tasks(), load_mapping(), seg["thresholds"], seg["w"], seg["k_s"],
                      transcript=transcript)
    runtime.start()
    try:
        until = source.now_ns()
        while runtime.now < 1.0 + stall_s:
            until = runtime.advance(until)
    finally:
        runtime.close()
    entries = [json.loads(line) for line in transcript.getvalue().splitlines()]
    assert robot.stalled and not [e for e in entries if e["type"] in ("clock", "transition") and
                                  (e["type"] == "clock" or e["target"] == "safe")], entries
    assert runtime.stats.frames == source.emitted >= 25 * (1.0 + stall_s) - 3


class _Hub:
    """A Tech-MCS driver whose hub sends what ``frames`` holds at the next poll."""

    def __init__(self) -> None:
        self.frames: list[TechMcsFrame] = []

    def open(self, port: str) -> None: ...

    def imu_ids(self) -> list[int]:
        return [1, 2, 3, 4, 5]

    def start(self, rate_hz: float) -> None: ...

    def poll(self) -> list[TechMcsFrame]:
        frames, self.frames = self.frames, []
        return frames

    def stop(self) -> None: ...

    def close(self) -> None: ...


def test_a_live_hub_gives_the_host_monotonic_clock_and_never_holds_frames_back_for_a_jump():
    hub = _Hub()
    source = TechMcsSource(hub, "COM3")
    source.connect()
    still = {i: TechMcsReading((0.0, 0.0, 0.0), (0.0, 0.0, 9.81), (0.0, 0.0, 0.0)) for i in range(1, 6)}
    try:
        assert abs(source.monotonic_ns() - time.monotonic_ns()) < 50_000_000
        assert abs(WithUwb(source, KioReader("tcp://127.0.0.1:1")).monotonic_ns() - time.monotonic_ns()) < 50_000_000
        hub.frames = [TechMcsFrame(0, still)]
        first = source.read().imu[0].stamp_ns[-1]
        hub.frames = [TechMcsFrame(30 * 10**9 + PASS_NS, still)]  # its clock 30 s on: main held it 30 s
        assert source.read(first + 300_000_000).imu[0].stamp_ns[-1] == first + 30 * 10**9 + PASS_NS
    finally:
        source.close()


def _imu(*stamps_ns: int) -> tuple[ImuBatch, ...]:
    t = np.array(stamps_ns, dtype=np.int64)
    return (ImuBatch("torso", t, t),)


@pytest.mark.parametrize("step_s", [-30.0, -0.3, 0.3, 30.0])
def test_the_frame_watchdog_trips_on_device_stamps_that_step_back_or_skip(step_s):
    dog = FrameWatchdog(0.2)
    assert dog.frames(_imu(0, PASS_NS), 0.0) is None
    after = PASS_NS + int(step_s * 1e9)
    assert dog.frames(_imu(after), 0.04) == "trip"
    assert dog.frames(_imu(after + PASS_NS), 0.08) == "clear"  # from the jumped stamp on, in order
    assert dog.frames(_imu(after + 2 * PASS_NS, after - 10**9), 0.12) == "trip"  # inside a batch too


def test_the_device_clock_check_tolerates_the_frames_delay_and_drift_but_not_a_jump():
    clock = DeviceClock(0.5)
    host = device = 0
    assert clock.frames(device, host) is None
    for i in range(1, 2000):  # 80 s: a hub 100 ppm fast, each pass's newest frame 0-300 ms late
        host += PASS_NS
        assert clock.frames(int(i * PASS_NS * 1.0001) - (i * 7919 % 300) * 10**6, host) is None
        device = int(i * PASS_NS * 1.0001)
    assert clock.frames(device - 30 * 10**9, host + PASS_NS) == "trip" and clock.jump_ns < -29 * 10**9
    assert clock.frames(device - 30 * 10**9 + PASS_NS, host + 2 * PASS_NS) == "clear"
