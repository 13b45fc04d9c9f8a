"""The KUKA Sunrise Toolbox client against the fake KST 1.7 server (tests/fake_kst.py, written
from the server's published source), and the dry robot."""

from __future__ import annotations

import math
import time

import numpy as np
import pytest

from fake_kst import FakeKstServer, closed_port
from pipeline.errors import UserError
from pipeline.runtime.robots import open_robot
from pipeline.runtime.robots.base import Pose, RobotError
from pipeline.runtime.robots.dry import DryRobot
from pipeline.runtime.robots.kst import KstRobot
from pipeline.runtime.robots.trajectory import MAX_SPEED, JointPath

START = (0.0, 0.5, 0.0, -1.0, 0.0, 1.0, 0.0)
HOME = Pose("home", joints=(0.1, 0.3, 0.2, -1.4, 0.1, 1.2, 0.5))
FAR = Pose("far", joints=(0.9, 0.2, -0.6, -0.6, 0.5, 0.4, 1.2))
CYCLE_S = 0.005  # the fake's servo cycle
REL_VEL = 0.5


def drive(robot, until, timeout: float = 10.0) -> list[str]:
    """Call ``update`` every 5 ms (a live runtime calls it every 40 ms) until ``until(state)``;
    the motion states seen on the way."""
    seen = []
    deadline = time.monotonic() + timeout
    while not until(robot.state()):
        assert time.monotonic() < deadline, f"timed out; state {robot.state()}"
        robot.update(time.monotonic())
        if not seen or seen[-1] != robot.state().motion:
            seen.append(robot.state().motion)
        time.sleep(0.005)
    return seen


def run_for(robot, seconds: float) -> None:
    deadline = time.monotonic() + seconds
    while time.monotonic() < deadline:
        robot.update(time.monotonic())
        time.sleep(0.005)


def idle(fake: FakeKstServer, timeout: float = 1.0) -> bool:
    """Whether the fake's main loop is idle within ``timeout`` (its servo loop ends at its next cycle)."""
    deadline = time.monotonic() + timeout
    while fake.mode != "idle" and time.monotonic() < deadline:
        time.sleep(0.002)
    return fake.mode == "idle"


def streaming(robot: KstRobot) -> bool:
    """Whether the client streams setpoints: a ``jf_`` sent since the last servo start."""
    start = len(robot.sent) - robot.sent[::-1].index("startDirectServoJoints")
    return any(line.startswith("jf_") for line in robot.sent[start:])


def only_known_commands(fake: FakeKstServer) -> None:
    assert fake.unknown == [] and fake.unsupported == [], (fake.unknown, fake.unsupported)
    assert fake.lost == [], fake.lost  # no line ever overwrote or outlived a main-loop command


@pytest.fixture
def fake():
    with FakeKstServer(joints=START, cycle_s=CYCLE_S) as server:
        yield server
        only_known_commands(server)


@pytest.fixture
def robot(fake):
    r = KstRobot("127.0.0.1", fake.port, REL_VEL, timeout_s=1.0)
    r.connect()
    yield r
    r.disconnect()


def test_connect_reads_the_joints_and_finds_directservo(fake, robot):
    assert robot.state().connected and robot.state().motion == "idle"
    assert robot.state().joints == START and robot.mode == "servo"
    assert robot.state().extra["mode"].startswith("servo (DirectServo")
    assert robot.sent == ["getJointsPositions", "startDirectServoJoints", "stopDirectServoJoints"] == fake.received
    assert idle(fake) and fake.joints == START  # the probe held the arm where it was


def test_without_directservo_the_client_falls_back_to_ptp_segments():
    with FakeKstServer(joints=START, servoing=False, cycle_s=CYCLE_S) as fake:
        robot = KstRobot("127.0.0.1", fake.port, REL_VEL, timeout_s=1.0)
        robot.connect()
        assert robot.mode == "ptp" and robot.state().extra["mode"].startswith("ptp (no DirectServo")
        robot.move_to(HOME)
        assert drive(robot, lambda s: s.motion != "moving")[-1] == "arrived"
        path = JointPath.plan(np.array(START), np.array(HOME.joints), REL_VEL)
        jp = [line for line in fake.received if line.startswith("jp_")]
        assert len(jp) == math.ceil(path.duration_s / 0.1) and fake.received.count("doPTPinJS") == len(jp)
        assert np.allclose(fake.joints, HOME.joints, atol=1e-9)
        robot.disconnect()
        only_known_commands(fake)


def test_a_servo_motion_streams_the_path_within_the_speed_limits_and_arrives(fake, robot):
    path = JointPath.plan(np.array(START), np.array(HOME.joints), REL_VEL)
    started = time.monotonic()
    robot.move_to(HOME)
    assert robot.state().motion == "moving" and robot.state().pose == "home"
    seen = drive(robot, lambda s: s.motion != "moving")
    assert seen[-1] == "arrived" and time.monotonic() - started >= path.duration_s
    assert np.abs(np.subtract(fake.joints, HOME.joints)).max() <= 1e-3 and idle(fake)
    streamed = [line for line in robot.sent if line.startswith("jf_")]
    assert len(streamed) >= path.duration_s / 0.05  # at least one setpoint per 50 ms
    t = np.array([s[0] for s in fake.trajectory])
    q = np.array([s[1] for s in fake.trajectory])
    speed = np.abs(np.diff(q, axis=0)) / np.maximum(np.diff(t), 1e-9)[:, None]
    assert (speed <= MAX_SPEED * 1.001).all()  # the fake's own limit: the arm never had to be clamped past it
    assert robot.sent[-1] == "stopDirectServoJoints"


@pytest.mark.parametrize("when", [0.3, 0.7])
def test_a_stop_mid_motion_halts_the_arm_within_100_ms_and_one_servo_cycle(fake, robot, when):
    path = JointPath.plan(np.array(START), np.array(FAR.joints), REL_VEL)
    robot.move_to(FAR)
    drive(robot, lambda s: streaming(robot))
    run_for(robot, when * path.duration_s)
    stopped_at = time.monotonic()
    robot.stop()
    assert robot.state().motion == "stopping"
    assert robot.sent[-2].startswith("jf_") and robot.sent[-1] == "stopDirectServoJoints"
    seen = drive(robot, lambda s: s.motion != "stopping")
    assert seen[-1] == "idle"  # confirmed by two still readings, not assumed
    assert fake.last_moved() - stopped_at <= 0.1 + CYCLE_S
    assert np.abs(np.subtract(fake.joints, FAR.joints)).max() > 0.05  # short of the target
    assert np.allclose(robot.state().joints, fake.joints) and idle(fake)
    robot.move_to(HOME)  # moving again needs a new command, and works
    assert drive(robot, lambda s: s.motion != "moving")[-1] == "arrived"


def test_a_stop_in_ptp_mode_takes_effect_when_the_segment_under_way_ends():
    with FakeKstServer(joints=START, cycle_s=CYCLE_S) as fake:
        robot = KstRobot("127.0.0.1", fake.port, REL_VEL, mode="ptp", timeout_s=1.0)
        robot.connect()
        assert robot.sent == ["getJointsPositions"]  # a given mode is not probed
        robot.move_to(FAR)
        drive(robot, lambda s: fake.mode == "ptp")
        run_for(robot, 0.35)
        stopped_at, segments = time.monotonic(), fake.received.count("doPTPinJS")
        robot.stop()
        assert drive(robot, lambda s: s.motion != "stopping")[-1] == "idle"
        assert fake.received.count("doPTPinJS") == segments  # no segment after the stop
        assert fake.last_moved() - stopped_at <= 0.1 + 0.05  # at most one segment of motion, and some slack
        assert np.abs(np.subtract(fake.joints, FAR.joints)).max() > 0.05
        robot.disconnect()
        only_known_commands(fake)


def test_a_stop_sent_before_the_servo_start_is_acknowledged_waits_for_it(fake, robot):
    robot.move_to(FAR)
    robot.stop()  # the start's ack is not in yet: a line now could overwrite it in the server's slot
    assert robot.sent[-1] == "startDirectServoJoints"
    assert drive(robot, lambda s: s.motion != "stopping")[-1] == "idle"
    after = robot.sent[robot.sent.index("startDirectServoJoints", 2) + 1:]
    assert after[0].startswith("jf_") and after[1] == "stopDirectServoJoints" and idle(fake)
    assert set(after[2:]) == {"getJointsPositions"}  # the readings that confirm the stop


def test_a_fault_inside_the_servo_loop_is_noticed_from_the_readings(fake, robot):
    robot.move_to(FAR)
    drive(robot, lambda s: streaming(robot))
    run_for(robot, 0.3)
    fake.fault()  # the server ends its servo loop and says nothing
    seen = drive(robot, lambda s: s.motion != "moving")
    assert seen[-1] == "failed" and "does not follow" in robot.state().error
    assert robot.sent[-1] == "stopDirectServoJoints"


def test_a_fault_during_a_ptp_segment_is_its_nak():
    with FakeKstServer(joints=START, servoing=False, cycle_s=CYCLE_S) as fake:
        robot = KstRobot("127.0.0.1", fake.port, REL_VEL, mode="ptp", timeout_s=1.0)
        robot.connect()
        robot.move_to(FAR)
        drive(robot, lambda s: fake.mode == "ptp")
        fake.fault()
        assert drive(robot, lambda s: s.motion != "moving")[-1] == "failed"
        assert robot.state().error == "doPTPinJS refused by the robot (nak)"
        robot.disconnect()


def test_line_noise_is_a_failure_that_holds_the_arm(fake, robot):
    robot.move_to(FAR)
    drive(robot, lambda s: streaming(robot))
    fake.inject("%%#!\n")
    assert drive(robot, lambda s: s.motion != "moving")[-1] == "failed"
    assert robot.state().error == "unexpected reply '%%#!'" and robot.state().connected
    assert idle(fake)


def test_a_slow_link_fails_on_the_reply_deadline():
    with FakeKstServer(joints=START, cycle_s=CYCLE_S) as fake:
        robot = KstRobot("127.0.0.1", fake.port, REL_VEL, timeout_s=0.3)
        robot.connect()
        fake.delay_s = 1.0
        robot.move_to(HOME)
        assert drive(robot, lambda s: s.motion != "moving")[-1] == "failed"
        assert robot.state().error == "startDirectServoJoints: no reply within 0.3 s"
        robot.disconnect()


def test_a_lost_link_says_restart_the_app_and_comes_back_only_when_it_answers(fake):
    robot = KstRobot("127.0.0.1", fake.port, REL_VEL, timeout_s=0.3, reconnect_s=0.2)
    robot.connect()
    robot.move_to(FAR)
    drive(robot, lambda s: streaming(robot))
    fake.drop()  # the cable: the app keeps its listening socket but will never serve anyone again
    seen = drive(robot, lambda s: not s.connected)
    state = robot.state()
    assert seen[-1] == "failed" and "restart the KST application on the smartPAD" in state.error
    run_for(robot, 1.5)  # new connections reach the old app's backlog and are never answered
    assert not robot.state().connected and fake.connections == 1
    fake.restart()
    drive(robot, lambda s: s.connected, timeout=5.0)
    assert robot.state().motion == "idle" and fake.connections == 2
    assert fake.received.count("startDirectServoJoints") == 2  # the probe and the motion: nothing resent
    robot.disconnect()


def test_hand_guiding_is_refused_in_one_line_and_sends_nothing(fake, robot):
    sent = list(robot.sent)
    with pytest.raises(RobotError, match="hand guiding is not available through KST 1.7") as refused:
        robot.hand_guiding(True)
    assert "\n" not in str(refused.value)
    robot.hand_guiding(False)  # nothing to end
    assert robot.sent == sent


def test_disconnect_confirms_the_stop_then_ends_the_app(fake, robot):
    robot.move_to(FAR)
    drive(robot, lambda s: streaming(robot))
    run_for(robot, 0.2)
    robot.stop()
    robot.disconnect()
    assert robot.state().motion == "idle" and not robot.state().connected
    assert robot.sent[-1] == "end" and idle(fake)
    deadline = time.monotonic() + 2
    while not fake.ended and time.monotonic() < deadline:
        time.sleep(0.01)
    assert fake.ended


def test_unreachable_server_or_a_wrong_spec_is_one_line():
    with pytest.raises(RobotError, match="unreachable") as refused:
        KstRobot("127.0.0.1", closed_port(), timeout_s=0.5).connect()
    assert "\n" not in str(refused.value)
    with pytest.raises(UserError, match="kst://HOST"):
        open_robot("kst://127.0.0.1:30001?mode=fast")
    assert open_robot("kst://127.0.0.1:30001?mode=ptp").mode == "ptp"


def test_a_pose_without_joints_or_a_second_motion_is_refused(fake, robot):
    with pytest.raises(RobotError, match="no joints_deg"):
        robot.move_to(Pose("shelf", position=(0.5, 0.0, 0.4)))
    robot.move_to(FAR)
    with pytest.raises(RobotError, match="cannot move to 'home' while moving"):
        robot.move_to(HOME)
    robot.stop()
    drive(robot, lambda s: s.motion != "stopping")


def test_dry_robot_arrives_after_motion_s_and_logs_in_words():
    robot = DryRobot(motion_s=2.0)
    robot.connect()
    robot.update(10.0)
    robot.move_to(HOME)
    robot.update(11.9)
    assert robot.state().motion == "moving" and robot.state().connected
    robot.update(12.0)
    assert robot.state().motion == "arrived" and robot.state().joints == HOME.joints
    robot.move_to(Pose("shelf", position=(0.5, 0.0, 0.4)))
    robot.stop()
    robot.update(20.0)
    assert robot.state().motion == "idle"
    assert robot.sent == ["move home 5.7 17.2 11.5 -80.2 5.7 68.8 28.6", "move shelf", "stop"]
