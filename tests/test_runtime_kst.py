"""The live runtime against the fake KST 1.7 server (tests/fake_kst.py): the scripted worker's
screwdriver streamed through DirectServo, and a Stop that holds the arm, confirmed by readings."""

import time

import numpy as np
from conftest import causes, run_scenario
from fake_kst import FakeKstServer

from pipeline.runtime.robots import open_robot
from pipeline.runtime.robots.kst import KstRobot
from pipeline.runtime.tasks import load_tasks


def _home_joints():
    return load_tasks().poses["home"].joints


def test_the_same_scenario_against_the_kst_server_streams_the_path_and_arrives(deploy_workspace):
    with FakeKstServer(joints=_home_joints()) as server:
        robot = open_robot(f"kst://127.0.0.1:{server.port}", 1.0)
        runtime, _, entries = run_scenario(deploy_workspace, "bring-tool.yaml", robot)
        deadline = time.monotonic() + 5
        while "end" not in server.received and time.monotonic() < deadline:  # the server thread reads the last line
            time.sleep(0.01)
        received, joints, unknown, lost = list(server.received), server.joints, server.unknown, server.lost
    target = load_tasks().poses["screwdriver"].joints
    assert received[:3] == ["getJointsPositions", "startDirectServoJoints", "stopDirectServoJoints"]  # the mode probe
    motion = received[3:]
    assert motion[0] == "startDirectServoJoints" and motion.count("startDirectServoJoints") == 1
    assert sum(line.startswith("jf_") for line in motion) > 20 and motion[-1] == "end"
    assert "stopDirectServoJoints" in motion and not unknown and not lost
    assert np.abs(np.subtract(joints, target)).max() <= 1e-3
    connect = next(e for e in entries if e["type"] == "robot" and e["command"] == "connect")
    assert connect["mode"].startswith("servo (DirectServo")
    assert ("moving", "idle") in causes(entries)


def test_stop_during_the_motion_holds_the_kuka_arm_and_the_readings_confirm_it(deploy_workspace):
    """The worker's Stop while the arm is on its way: the fake arm halts within 100 ms plus one
    servo cycle of the client's stop, short of the target, and the transcript says so."""
    stops = []

    class Timed(KstRobot):
        def stop(self):
            stops.append(time.monotonic())
            super().stop()

    with FakeKstServer(joints=_home_joints(), cycle_s=0.005) as server:
        robot = Timed("127.0.0.1", server.port, 0.3)
        runtime, _, entries = run_scenario(deploy_workspace, "stop-during-motion.yaml", robot)
        joints, halted = server.joints, server.last_moved()
        assert not server.unknown and not server.lost
    moved = next(i for i, e in enumerate(entries) if e["type"] == "robot" and e["command"] == "move")
    robot_entries = [e["command"] for e in entries[moved:] if e["type"] == "robot"]
    assert robot_entries[:3] == ["move", "stop", "stop confirmed"]
    assert halted - stops[0] <= 0.1 + 0.005
    assert np.abs(np.subtract(joints, load_tasks().poses["hex_key"].joints)).max() > 0.05
    assert runtime.prtm.state == "idle"
