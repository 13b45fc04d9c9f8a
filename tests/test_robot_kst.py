"""The KUKA Sunrise Toolbox client against a fake KST server on loopback, and the dry robot."""

from __future__ import annotations

import socket
import time

import pytest

from fake_kst import FakeKstServer, closed_port
from pipeline.runtime.robots.base import Pose, RobotError
from pipeline.runtime.robots.dry import DryRobot
from pipeline.runtime.robots.kst import KstRobot

HOME = Pose("home", joints=(0.1, -0.2, 0.3, -1.5, 0.0, 1.2, 0.7))
HOME_JP = "jp_0.1_-0.2_0.3_-1.5_0.0_1.2_0.7_"
MOVE = ["jRelVel_0.2_", HOME_JP, "doPTPinJS"]


def drive(robot, until, timeout: float = 3.0) -> list[str]:
    """Call ``update`` every 2 ms until ``until(state)``; the motion states seen on the way."""
    seen = []
    deadline = time.monotonic() + timeout
    while not until(robot.state()):
        if time.monotonic() > deadline:
            raise AssertionError(f"timed out; state {robot.state()}")
        robot.update(time.monotonic())
        if not seen or seen[-1] != robot.state().motion:
            seen.append(robot.state().motion)
        time.sleep(0.002)
    return seen


def idle_for(robot, seconds: float) -> None:
    deadline = time.monotonic() + seconds
    while time.monotonic() < deadline:
        robot.update(time.monotonic())
        time.sleep(0.002)


def wait_for(predicate, timeout: float = 3.0) -> None:
    deadline = time.monotonic() + timeout
    while not predicate():
        if time.monotonic() > deadline:
            raise AssertionError("timed out waiting")
        time.sleep(0.002)


@pytest.fixture
def fake():
    with FakeKstServer() as server:
        yield server


@pytest.fixture
def robot(fake):
    r = KstRobot("127.0.0.1", fake.port, timeout_s=0.5)
    r.connect()
    yield r
    r.disconnect()


def test_connect_reads_joints(fake):
    fake.joints = (0.5, 0.4, 0.3, 0.2, 0.1, 0.0, -0.1)
    r = KstRobot("127.0.0.1", fake.port)
    r.connect()
    assert r.state().connected and r.state().motion == "idle"
    assert r.state().joints == fake.joints
    assert fake.received == ["getJointsPositions"] == r.sent
    r.disconnect()


def test_move_sends_the_kst_commands_and_arrives_after_the_second_done(fake, robot):
    fake.motion_s = 0.3
    started = time.monotonic()
    robot.move_to(HOME)
    assert robot.state().motion == "moving" and robot.state().pose == "home"
    seen = drive(robot, lambda s: s.motion != "moving")
    assert time.monotonic() - started >= 0.3
    assert seen[-1] == "arrived" and "failed" not in seen
    assert fake.received[1:4] == MOVE and robot.sent[1:4] == MOVE
    assert fake.rel_vel == 0.2
    drive(robot, lambda s: s.joints == HOME.joints and "eef_mm_rad" in s.extra)  # re-read after arrival
    assert robot.state().extra["eef_mm_rad"] == fake.eef
    assert fake.received[4:] == ["getJointsPositions", "Eef_pos"]
    assert robot.state().error is None


def test_commands_wait_for_the_previous_reply(fake, robot):
    robot.move_to(HOME)  # no update(): the client has not read jRelVel's done yet
    wait_for(lambda: "jRelVel_0.2_" in fake.received)
    time.sleep(0.05)
    assert fake.received == ["getJointsPositions", "jRelVel_0.2_"]


def test_two_replies_in_one_packet_are_both_taken():
    with FakeKstServer(motion_s=0.0, coalesce=True) as fake:
        robot = KstRobot("127.0.0.1", fake.port, timeout_s=0.5)
        robot.connect()
        robot.move_to(HOME)
        drive(robot, lambda s: robot.sent[-1] == "doPTPinJS")
        wait_for(lambda: fake.joints == HOME.joints)  # both done sent, in one packet
        robot.update(time.monotonic())  # one read, two lines
        assert robot.state().motion == "arrived"
        robot.disconnect()


def test_replies_split_across_packets_are_joined():
    joints = (0.123456789, -1.0, 2.5e-05, 0.0, -0.75, 1.5, 3.0)
    with FakeKstServer(chunk_bytes=2, joints=joints, motion_s=0.0) as fake:
        robot = KstRobot("127.0.0.1", fake.port, timeout_s=1.0)
        robot.connect()  # the handshake's reply comes two bytes at a time too
        assert robot.state().joints == joints
        robot.move_to(HOME)
        assert drive(robot, lambda s: s.motion != "moving")[-1] == "arrived"
        drive(robot, lambda s: s.joints == HOME.joints and "eef_mm_rad" in s.extra)
        assert robot.state().extra["eef_mm_rad"] == fake.eef and robot.state().error is None
        robot.disconnect()


@pytest.mark.parametrize(
    ("mode", "words"), [("nak", ["doPTPinJS", "refused", "nak"]), ("garbage", ["doPTPinJS", "%%#!"])]
)
def test_a_refused_or_garbled_motion_fails_and_is_not_resent(fake, robot, mode, words):
    fake.mode = mode
    robot.move_to(HOME)
    drive(robot, lambda s: s.motion == "failed")
    idle_for(robot, 0.3)
    state = robot.state()
    assert state.motion == "failed" and state.connected
    assert all(w in state.error for w in words) and "\n" not in state.error
    assert fake.received == ["getJointsPositions", *MOVE]


def test_no_reply_within_the_timeout_fails_and_late_replies_do_not_confuse_the_next_move(fake):
    robot = KstRobot("127.0.0.1", fake.port, timeout_s=0.2)
    robot.connect()
    fake.mode, fake.delay_s = "slow", 0.4
    robot.move_to(HOME)
    drive(robot, lambda s: s.motion == "failed")
    assert robot.state().error == "jRelVel: no reply within 0.2 s"
    idle_for(robot, 0.4)  # the late done arrives and is left alone
    assert robot.state().motion == "failed" and robot.state().error == "jRelVel: no reply within 0.2 s"
    assert fake.received == ["getJointsPositions", "jRelVel_0.2_"]  # nothing more was sent
    fake.mode = "ok"
    robot.move_to(HOME)  # resynchronises first, then moves
    assert drive(robot, lambda s: s.motion != "moving")[-1] == "arrived"
    assert fake.received[2:6] == ["getJointsPositions", *MOVE]
    robot.disconnect()


def test_a_dropped_link_fails_with_link_lost(fake, robot):
    fake.mode = "drop"
    robot.move_to(HOME)
    drive(robot, lambda s: s.motion == "failed")
    state = robot.state()
    assert (state.connected, state.error) == (False, "link lost")
    robot.stop()  # link down: no raise
    with pytest.raises(RobotError, match="not connected"):
        robot.move_to(HOME)
    assert fake.received.count("doPTPinJS") == 1


@pytest.mark.parametrize("stopped_reply", [True, False])
def test_stop_during_a_motion_sends_stop_motion_and_ends_idle(fake, robot, stopped_reply):
    fake.motion_s, fake.stopped_reply = 5.0, stopped_reply
    robot.move_to(HOME)
    drive(robot, lambda s: "doPTPinJS" in fake.received)
    idle_for(robot, 0.05)
    assert robot.state().motion == "moving"
    robot.stop()
    assert robot.state().motion == "idle"
    assert robot.sent[-2:] == ["stopMotion", "getJointsPositions"]
    idle_for(robot, 0.2)  # done, maybe stopped, and the joints come back: none of it is an error
    assert robot.state().motion == "idle" and robot.state().error is None
    assert "stopMotion" in fake.received and fake.joints != HOME.joints
    fake.motion_s = 0.05
    robot.move_to(HOME)  # the exchange is back in order
    assert drive(robot, lambda s: s.motion != "moving")[-1] == "arrived"
    assert fake.received.count("doPTPinJS") == 2


def test_a_motion_stopped_at_the_robot_ends_idle_and_is_not_resent(fake, robot):
    fake.motion_s = 5.0
    robot.move_to(HOME)
    drive(robot, lambda s: "doPTPinJS" in fake.received)
    idle_for(robot, 0.05)
    fake.halt()  # the motion's end comes as stopped, unasked
    drive(robot, lambda s: s.motion != "moving")
    idle_for(robot, 0.1)
    assert robot.state().motion == "idle" and robot.state().error is None
    assert fake.received.count("doPTPinJS") == 1 and "stopMotion" not in robot.sent


def test_hand_guiding_on_and_off(fake, robot):
    robot.hand_guiding(True)
    drive(robot, lambda s: s.hand_guiding)
    assert fake.hand_guiding
    robot.hand_guiding(False)
    drive(robot, lambda s: not s.hand_guiding)
    assert fake.received[1:] == ["startHandGuiding", "endHandGuiding"]


def test_disconnect_sends_end_and_never_raises(fake, robot):
    robot.disconnect()
    wait_for(lambda: "end" in fake.received)
    assert not robot.state().connected and robot.sent[-1] == "end"
    robot.disconnect()
    robot.stop()


def test_unreachable_server_is_one_line_naming_host_and_port():
    port = closed_port()
    with pytest.raises(RobotError) as err:
        KstRobot("127.0.0.1", port, timeout_s=0.5).connect()
    text = str(err.value)
    assert text.startswith(f"KUKA Sunrise server at 127.0.0.1:{port} unreachable (") and "\n" not in text


def test_a_server_that_never_answers_fails_connect_within_the_timeout():
    with socket.socket() as silent:  # listens, never accepts: the handshake gets no reply
        silent.bind(("127.0.0.1", 0))
        silent.listen()
        port = silent.getsockname()[1]
        started = time.monotonic()
        with pytest.raises(RobotError, match=f"127.0.0.1:{port} did not answer getJointsPositions"):
            KstRobot("127.0.0.1", port, timeout_s=0.3).connect()
        assert time.monotonic() - started < 1.0


def test_move_without_joints_or_while_moving_is_refused(fake, robot):
    with pytest.raises(RobotError, match="'shelf'"):
        robot.move_to(Pose("shelf", position=(0.5, 0.0, 0.4)))
    assert fake.received == ["getJointsPositions"] and robot.state().motion == "idle"
    fake.motion_s = 5.0
    robot.move_to(HOME)
    with pytest.raises(RobotError, match="stop first"):
        robot.move_to(HOME)


def test_dry_robot_arrives_after_motion_s_and_logs():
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
    assert robot.sent == ["move home", HOME_JP, "doPTPinJS", "move shelf", "stopMotion"]
