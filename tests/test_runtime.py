"""The live runtime: PRTM rules, configuration, socket link, safety, and scripted scenarios end to end."""

import io
import json
import socket
import time

import numpy as np
import pytest
from conftest import PRTM_EVENTS, causes, invoke_hri, prtm_event, run_scenario
from chromium import dump_dom
from hypothesis import given, settings
from hypothesis import strategies as st

from pipeline.errors import UserError
from pipeline.frames import ImuBatch
from pipeline.runtime import load_bundle
from pipeline.runtime.deploy import DeployConfig, Runtime
from pipeline.runtime.link import MAX_LINE, GestureClient, PrtmServer
from pipeline.runtime.prtm import STATES, Prtm
from pipeline.runtime.robots import open_robot
from pipeline.runtime.robots.base import RobotState
from pipeline.runtime.safety import FrameWatchdog
from pipeline.runtime.screen import Screen
from pipeline.runtime.script import ScriptRunner, load_script, parse_script
from pipeline.runtime.tasks import (
    COMMANDS,
    load_mapping,
    load_tasks,
    parse_mapping,
    parse_tasks,
)
from pipeline.sim.source import SimSource

SCENARIOS = __import__("pathlib").Path(__file__).resolve().parents[1] / "pipeline" / "data" / "scenarios"


def _prtm(sequence=False):
    return Prtm(load_tasks(), load_mapping(), sequence_mode=sequence)


def _moves(p):
    out = [e for e in p.outbox if e.get("robot") == "move"]
    p.outbox.clear()
    return out


# -- PRTM -----------------------------------------------------------------------------------

def test_bring_a_tool_layer_by_layer():
    p = _prtm()
    p.command("attention", 0.0)
    assert p.state == "offering" and p.view()["options"] == ["BRING", "KINESTHETIC"] and p.view()["highlighted"] == 0
    p.command("select", 1.0)
    assert p.state == "validating" and not _moves(p)
    p.command("validation", 2.0)
    assert p.state == "offering" and p.view()["options"] == ["PARTS", "TOOLS"]
    p.tick(2.0 + p.tasks.dwell_s)  # TOOLS is offered next
    p.command("select", 7.0)
    p.command("validation", 8.0)
    assert p.view()["options"] == ["screwdriver", "wrench", "hex key"]
    p.command("select", 9.0)
    assert not _moves(p)
    p.command("validation", 10.0)
    assert p.state == "moving" and _moves(p) == [{"robot": "move", "pose": "screwdriver"}]
    p.robot(RobotState(True, "arrived", "screwdriver"), 15.0)
    assert p.state == "idle" and any(e.get("say") == "Here is the screwdriver." for e in p.outbox)
    assert [t.target for t in p.log] == ["offering", "validating", "offering", "validating", "offering",
                                         "validating", "moving", "idle"]


def test_select_takes_the_option_offered_when_the_gesture_began():
    p = _prtm()
    p.command("attention", 0.0)
    p.tick(p.tasks.dwell_s)  # KINESTHETIC now
    p.gesture("SG7", p.tasks.dwell_s + 1.0, started=p.tasks.dwell_s - 0.5)
    assert p.selected.name == "BRING"


def test_dwell_runs_three_passes_then_gives_up_and_validation_times_out():
    p = _prtm()
    p.command("attention", 0.0)
    t = 0.0
    for _ in range(2 * p.tasks.passes - 1):
        t += p.tasks.dwell_s
        p.tick(t)
        assert p.state == "offering"
    p.tick(t + p.tasks.dwell_s)
    assert p.state == "idle" and p.log[-1].cause == "no option chosen in 3 passes"
    p.command("attention", 100.0)
    p.command("select", 101.0)
    p.tick(101.0 + p.tasks.validation_s)
    assert p.state == "offering" and p.log[-1].cause == "not validated in time" and p.view()["highlighted"] == 1


def test_stop_from_every_state_stops_the_robot_and_returns_to_the_first_layer():
    for setup in ([], ["attention"], ["attention", "select"], ["attention", "select", "validation"]):
        p = _prtm()
        for i, c in enumerate(setup):
            p.command(c, float(i))
        p.outbox.clear()
        p.gesture("SG4", 10.0)
        assert {"robot": "stop"} in p.outbox and p.state == "idle"


def test_hand_guiding_initialize_and_abort():
    p = _prtm()
    p.command("attention", 0.0)
    p.tick(p.tasks.dwell_s)
    p.command("select", 5.0)
    p.command("validation", 6.0)
    assert p.state == "hand_guiding" and {"robot": "hand_guiding", "on": True} in p.outbox
    p.command("abort", 7.0)
    assert p.state == "idle" and {"robot": "hand_guiding", "on": False} in p.outbox
    p.outbox.clear()
    p.gesture("DG3+SG6", 8.0)  # initialize, composed
    assert p.state == "validating" and not _moves(p)
    p.command("validation", 9.0)
    assert _moves(p) == [{"robot": "move", "pose": "home"}]


def test_sequence_mode_moves_on_next_without_validation():
    p = _prtm(sequence=True)
    assert p.state == "sequence" and p.view()["next_task"] == "bring the base plate"
    p.gesture("DG2", 1.0)
    assert p.state == "moving" and _moves(p) == [{"robot": "move", "pose": "base_plate"}]
    p.robot(RobotState(True, "arrived", "base_plate"), 5.0)
    assert p.state == "sequence" and p.view()["next_task"] == "bring the screwdriver"


def test_a_robot_fault_is_a_safe_stop_until_cleared_and_then_needs_a_new_validation():
    p = _prtm()
    for i, c in enumerate(["attention", "select", "validation"]):
        p.command(c, float(i))
    p.outbox.clear()
    p.robot(RobotState(False, "failed", error="link lost"), 5.0)
    assert p.state == "safe" and {"robot": "stop"} in p.outbox
    p.robot(RobotState(False, "failed", error="link lost"), 5.04)  # the same fault: no new stop
    p.outbox.clear()
    p.gesture("SG2", 6.0)
    assert p.state == "safe" and not _moves(p)
    p.clear(8.0, "robot link back")
    assert p.state == "idle"
    p.robot(RobotState(True, "failed", error="link lost"), 8.5)  # the failure lingers after the reconnect
    assert p.state == "idle"
    p.command("initialize", 9.0)
    p.command("validation", 10.0)  # the robot moves home
    p.robot(RobotState(True, "moving", pose="home"), 11.0)
    p.robot(RobotState(True, "failed", error="doPTPinJS refused (nak)"), 12.0)  # a fault on a live link
    assert p.state == "safe"
    p.gesture("SG4", 13.0)  # Stop acknowledges it
    assert p.state == "idle" and p.log[-1].cause.endswith("robot fault acknowledged")


@settings(max_examples=150, deadline=None)
@given(st.lists(st.tuples(st.sampled_from(COMMANDS + PRTM_EVENTS), st.floats(0.0, 9.0)), max_size=60),
       st.booleans())
def test_prtm_never_moves_without_validation_and_stop_always_stops(events, sequence):
    p = _prtm(sequence)
    now = 0.0
    for name, dt in events:
        now += dt
        before = p.state
        if name in PRTM_EVENTS:
            prtm_event(p, name, now)
        else:
            p.command(name, now)
        moves = _moves(p) if name != "stop" else []
        assert p.state in STATES
        if moves:
            assert name == "validation" and before == "validating" or name == "next" and before == "sequence"
        if name == "stop":
            assert {"robot": "stop"} in p.outbox and p.state in ("idle", "sequence", "safe")
        p.outbox.clear()


# -- configuration --------------------------------------------------------------------------

@pytest.mark.parametrize("data, needle", [
    ({"menu": {"A": "x"}}, "field 'poses'"),
    ({"poses": {"home": {"joints_deg": [0] * 6}}, "menu": {"A": "home"}}, "7 finite angles"),
    ({"poses": {"home": {"joints_deg": [0] * 7}}, "menu": {"A": "nowhere"}}, "menu.A"),
    ({"poses": {"home": {"joints_deg": [0] * 7}}, "menu": {"A": "home"}, "dwell_s": -1}, "dwell_s"),
    ({"poses": {"home": {"joints_deg": [0] * 7}}, "menu": {"A": "hand-guiding"}, "sequence": ["A"]}, "not an item"),
])
def test_bad_task_files_name_the_field(data, needle):
    with pytest.raises(UserError, match=needle):
        parse_tasks(data, "tasks.yaml")


@pytest.mark.parametrize("data, needle", [
    ({"attention": "DG1", "select": "SG7", "validation": "SG2"}, "no gesture for stop"),
    ({"attention": "DG1", "select": "SG7", "validation": "SG2", "stop": "SG7"}, "both select and stop"),
    ({"attention": "DG1", "select": "SG7", "validation": "SG2", "stop": "wave hand"}, "a label of the bundle"),
    ({"attention": "DG1", "select": "SG7", "validation": "SG2", "stop": "DG1+SG2+SG3"}, "joined by"),
    ({"attention": "DG1", "select": "SG7", "validation": "SG2", "stop": "SG4", "initialize": "DG1+SG6"}, "start of a composed"),
    ({"attention": "DG1", "select": "SG7", "validation": "SG2", "stop": "SG4", "dance": "DG2"}, "unknown command"),
])
def test_bad_mappings_are_refused(data, needle):
    with pytest.raises(UserError, match=needle):
        parse_mapping(data, "gestures.yaml")


def test_the_cells_taught_joints_and_cartesian_poses_agree():
    robot = open_robot("sim")
    robot.connect()
    for name, pose in load_tasks().poses.items():
        if pose.position is not None:
            position, _ = robot.forward(pose.joints)
            assert np.linalg.norm(np.subtract(position, pose.position)) < 0.005, name
    robot.disconnect()


def test_scripts_are_checked():
    with pytest.raises(UserError, match="do must be"):
        parse_script({"steps": [{"do": "dance"}]}, "s.yaml")
    with pytest.raises(UserError, match="hold_s"):
        parse_script({"steps": [{"do": "SG1", "hold_s": "long"}]}, "s.yaml")
    script = load_script(SCENARIOS / "bring-tool.yaml")
    assert script.subject == "A" and script.steps[0].kind == "ready" and script.steps[3].when == "offer BRING"


# -- the socket link ------------------------------------------------------------------------

def test_link_delivers_in_order_and_closes_on_a_bad_message():
    server = PrtmServer()
    server.accepts = ["SG4"]
    client = GestureClient.connect(*server.address, token=server.token)
    assert client.send("DG1", 0.9, 1.0) == ["SG4"]
    for bad in (b"not json\n", b'{"seq": 1}\n', b'{"seq": 1, "gesture": "SG4", "confidence": 7, "t": 0}\n',
                b"x" * (MAX_LINE + 100) + b"\n", b'{"seq": 5, "gesture": "SG4", "confidence": 1.0, "t": 2.0}\n' * 2):
        with socket.create_connection(server.address) as raw, raw.makefile("rb") as reader:
            raw.sendall(json.dumps({"token": server.token}).encode() + b"\n" + bad)
            assert json.loads(reader.readline()) == {"ok": True}
            if bad.count(b"\n") == 2:  # a duplicate: the first is delivered
                assert json.loads(reader.readline())["ack"] == 5
            assert "error" in json.loads(reader.readline()) and reader.readline() == b""  # and closed
    assert client.send("SG4", 1.0, 2.0) == ["SG4"]  # the good connection lives on
    assert [m.gesture for m in server.drain()] == ["DG1", "SG4", "SG4"] and server.malformed == 5
    client.close()
    server.close()


def test_the_prtm_socket_needs_its_token_loopback_too():
    given = PrtmServer(token="s3cret")
    assert given.token == "s3cret"
    given.close()
    server = PrtmServer()
    assert len(server.token) >= 16  # made for the run
    with pytest.raises(UserError, match="refused"):
        GestureClient.connect(*server.address, token="wrong")
    with pytest.raises(UserError, match="token required"):
        GestureClient.connect(*server.address).send("SG4", 1.0, 0.0)
    assert GestureClient.connect(*server.address, token=server.token).send("SG4", 1.0, 0.0) == []
    with pytest.raises(UserError, match="must not be empty"):
        PrtmServer(token="")
    server.close()


# -- safety ---------------------------------------------------------------------------------

def test_the_watchdog_trips_on_silence():
    def frames(*stamps):
        return (ImuBatch("torso", np.array(stamps), np.array(stamps)),)

    w = FrameWatchdog(0.2)
    assert w.frames(frames(0, 40_000_000), 0.0) is None and w.check(0.15) is None and w.check(0.25) == "trip"
    assert w.frames(frames(80_000_000), 0.3) == "clear"
    assert w.frames(frames(400_000_000), 0.31) == "trip"  # 320 ms between device stamps


# -- scenarios end to end -------------------------------------------------------------------

def _flange(joints):
    """Where the R800's flange is at ``joints`` (the robot under test is disconnected by now)."""
    robot = open_robot("sim")
    robot.connect()
    position, _ = robot.forward(joints)
    robot.disconnect()
    return np.asarray(position)


def test_a_scripted_worker_gets_the_screwdriver_from_the_simulated_iiwa(deploy_workspace, tmp_path):
    robot = open_robot("sim", 0.1)
    snapshot = tmp_path / "iiwa.png"
    runtime, stats, entries = run_scenario(deploy_workspace, "bring-tool.yaml", robot, snapshot=snapshot)
    assert runtime.script.done and runtime.now < 100
    assert causes(entries) == [("idle", "offering"), ("offering", "validating"), ("validating", "offering"),
                                ("offering", "validating"), ("validating", "offering"), ("offering", "validating"),
                                ("validating", "moving"), ("moving", "idle")]
    moves = [e for e in entries if e["type"] == "robot" and e["command"] == "move"]
    assert [m["pose"] for m in moves] == ["screwdriver"]
    target = load_tasks().poses["screwdriver"].position
    assert np.linalg.norm(_flange(robot.state().joints) - target) < 0.005  # the flange is at the taught pose
    assert snapshot.stat().st_size > 5000
    summary = stats.summary()
    assert summary["frames"] > 1000  # how fast a command follows its gesture is bench/runtime.py's to measure
    assert runtime.prtm.rejected == 0


def test_a_simulated_session_gives_the_same_transcript_every_time(deploy_workspace):
    """The runtime's clock is the simulator's virtual host clock: every transcript field, ``t``
    included, is simulated time or content (the wall-clock timings are in ``Stats``, not the
    transcript), and the frame watchdog runs on that clock too, so a loaded machine cannot trip it."""
    config = DeployConfig(max_s=150)
    first, second = (run_scenario(deploy_workspace, "bring-tool.yaml", open_robot("dry"), config)[2] for _ in range(2))
    assert {"gesture", "transition", "say", "robot"} <= {e["type"] for e in first}
    assert first == second


def test_stop_during_the_motion_stops_the_robot_short_of_its_target(deploy_workspace):
    robot = open_robot("sim", 0.1)
    runtime, _, entries = run_scenario(deploy_workspace, "stop-during-motion.yaml", robot)
    commands = [e["command"] for e in entries if e["type"] == "robot"]
    assert commands[-2:] == ["move", "stop"] or commands[-3:-1] == ["move", "stop"]
    state = robot.state()
    assert state.motion == "idle" and state.pose == "hex_key" and runtime.prtm.state == "idle"
    assert np.linalg.norm(_flange(state.joints) - load_tasks().poses["hex_key"].position) > 0.05


def test_deploy_command_writes_transcript_recording_and_refuses_bad_input(deploy_workspace, tmp_path, partial_file):
    log = tmp_path / "run.jsonl"
    code, out, err = invoke_hri("deploy", "--script", SCENARIOS / "bring-tool.yaml", "--robot", "dry", "--screen", "none",
                             "--log", log, "--record", cwd=deploy_workspace)
    assert code == 0, err
    assert "move screwdriver" in out and "gesture to robot command p99" in out
    entries = [json.loads(line) for line in log.read_text().splitlines()]
    assert {"gesture", "transition", "say", "robot", "event"} <= {e["type"] for e in entries}
    assert json.loads(log.with_suffix(".summary.json").read_text())["frames"] > 1000
    from pipeline.recording.reader import read_recording

    recorded = next(p for p in (deploy_workspace / "recordings/A").glob("*.mcap") if "2026010" not in p.name)
    rec = read_recording(recorded)
    kinds = {a.kind for a in rec.annotations}
    assert {"live-gesture", "live-transition", "live-robot"} <= kinds and len(rec.imu["torso"]) > 1000
    files = lambda: sorted(deploy_workspace.rglob("*"))  # noqa: E731  (files and folders)
    before = files()
    for args, needle in [(("--robot", "kst://127.0.0.1:1", "--allow-unsigned", "--record"), "unreachable"),  # unsigned bundle
                         (("--robot", "teleport", "--allow-unsigned"), "unknown robot"),  # not sim or dry: treated as real
                         (("--gestures", tmp_path / "none.yaml"), "not found"),
                         (("--source", f"replay:{tmp_path / 'missing.mcap'}"), "missing.mcap"),
                         (("--source", f"replay:{partial_file.path}"), "trained on layout 'technaid-5'")]:
        code, _, err = invoke_hri("deploy", "--screen", "none", "--duration", "1", *args, cwd=deploy_workspace)
        assert code == 1 and needle in err and "Traceback" not in err, err
        assert files() == before, args  # a run that never began leaves no transcript, summary, recording or folder


def test_the_screen_follows_the_prtm_in_chromium(deploy_workspace, tmp_path):
    """The page a worker sees, loaded in headless Chromium, changes as the PRTM moves."""
    bundle = load_bundle(deploy_workspace / "artifacts/bundles/hri-1.0.0.onnx")
    seg = bundle.manifest["segmentation"]
    script = load_script(SCENARIOS / "bring-tool.yaml")
    source = SimSource(script.subject, seed=0)
    screen = Screen().start()
    runtime = Runtime(bundle, source, open_robot("dry"), load_tasks(), load_mapping(), seg["thresholds"], seg["w"], seg["k_s"],
                      screen=screen, script=ScriptRunner(script, source.cue))
    runtime.start()
    until = source.now_ns()
    seen = []
    try:
        for wanted in ("offering", "validating"):
            while runtime.prtm.state != wanted:
                until = runtime.advance(until)
            seen.append(dump_dom(screen.url, str(tmp_path / "profile")))
    finally:
        runtime.close()
    offering, validating = seen
    assert offering.text["mode"] == "offering" and offering.options == [("BRING", "highlighted"), ("KINESTHETIC", "")]
    assert offering.text["gesture"] == "DG1" and offering.text["message"] == "BRING?"
    assert validating.text["mode"] == "validating" and validating.text["message"] == "BRING. Validate?"
    assert validating.text["gesture"] == "SG7" and int(validating.version) > int(offering.version)


def test_the_live_runtime_imports_nothing_from_training():
    import subprocess
    import sys

    from conftest import ROOT

    code = ("import sys, pipeline.runtime.deploy, pipeline.runtime.robots.kst, pipeline.runtime.robots.dry, "
            "pipeline.runtime.screen, pipeline.runtime.launch, pipeline.sim.source, cli.deploy; "
            "heavy = {'torch', 'sklearn', 'deap', 'pandas', 'skl2onnx', 'aeon'} & set(sys.modules); assert not heavy, heavy")
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=ROOT, timeout=120, check=False)
    assert proc.returncode == 0, proc.stderr


def test_a_start_that_fails_after_the_robot_connected_still_disconnects_it(deploy_workspace, monkeypatch):
    """``run()`` closes what ``start()`` opened, whichever step of it failed."""
    from pipeline.runtime.link import PrtmLink

    def broken(self):
        raise OSError("no socket pair")

    monkeypatch.setattr(PrtmLink, "pair", broken)
    robot = open_robot("dry")
    with pytest.raises(OSError, match="no socket pair"):
        run_scenario(deploy_workspace, "bring-tool.yaml", robot)
    assert robot.sent[-2:] == ["stop", "end"] and not robot.state().connected
