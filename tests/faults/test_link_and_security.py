"""Fault injection: robot link faults end to end, the PRTM socket under arbitrary input, and security.

- A KUKA Sunrise link (the fake KST 1.7 server) whose arm faults, whose line garbles, which answers
  too late or which drops while the simulated worker's screwdriver is on its way: a safe stop said
  and shown, the arm held, a reconnect once the app is restarted after a lost link, and no motion
  command ever again without a new validation.
- A real ``PrtmServer`` fed arbitrary lines (hypothesis), what it accepts fed into a ``Prtm`` as
  ``deploy.py`` does: malformed lines are counted, answered with an error, close their connection
  and are never acted on.
- Loopback binds, the PRTM socket's token everywhere, the screen's off loopback, subject ids inside the workspace, bundles verified before
  ``hri deploy`` uses them, and no unsafe deserialisation or code evaluation in the sources.
"""

import ast
import functools
import http.client
import inspect
import io
import ipaddress
import json
import socket
import time
from pathlib import Path

import pytest

pytestmark = pytest.mark.faults

from conftest import PRTM_EVENTS, ROOT, invoke_hri, prtm_event  # noqa: E402
from fake_kst import FakeKstServer  # noqa: E402
from prtm_peer import closed, connect  # noqa: E402
from hypothesis import HealthCheck, given, settings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402

from pipeline.errors import UserError  # noqa: E402
from pipeline.runtime import load_bundle  # noqa: E402
from pipeline.runtime.deploy import DeployConfig, Runtime  # noqa: E402
from pipeline.runtime.link import MAX_LINE, GestureClient, PrtmServer  # noqa: E402
from pipeline.runtime.prtm import STATES, Prtm  # noqa: E402
from pipeline.runtime.robots.kst import KstRobot  # noqa: E402
from pipeline.runtime.screen import Screen  # noqa: E402
from pipeline.runtime.script import Script, ScriptRunner, load_script, parse_script  # noqa: E402
from pipeline.runtime.tasks import load_mapping, load_tasks  # noqa: E402
from pipeline.sim.source import SimSource  # noqa: E402
from pipeline.workspace import Workspace, check_subject  # noqa: E402

SCENARIOS = ROOT / "pipeline" / "data" / "scenarios"
MAPPING = load_mapping()
STOP = MAPPING.commands["stop"]
VALIDATE = MAPPING.commands["validation"]


def _entries(transcript: io.StringIO) -> list[dict]:
    return [json.loads(line) for line in transcript.getvalue().splitlines()]


def _tree(root: Path) -> set[Path]:
    return {p.relative_to(root) for p in root.rglob("*")}


# -- robot link faults, end to end -----------------------------------------------------------

KST_TIMEOUT_S = 0.5  # the client's reply timeout (wall clock); the default 2 s is ~50 s of fast runtime
LOST = "link lost: restart the KST application on the smartPAD; hri connects again when it answers"

#: mode: (the safety stop's reason, or its start, and what the worker waits for after it)
FAULTS = {
    "fault": ("the arm does not follow the streamed target", "state safe"),  # the servo loop ended on the robot
    "garbage": ("unexpected reply '%%#!'", "state safe"),
    "slow": (f"startDirectServoJoints: no reply within {KST_TIMEOUT_S:g} s", "state safe"),
    "drop": (LOST, "state idle"),  # safe, then idle once the app is restarted and the client is back
}


class _Faulty(KstRobot):
    """The KST client, with the fake server's fault played once: ``slow`` as the motion is asked
    for, the others once the client streams; after a drop the app is restarted 0.5 s later, as
    the worker would on the smartPAD."""

    def __init__(self, server: FakeKstServer, mode: str) -> None:
        super().__init__("127.0.0.1", server.port, rel_vel=0.1, timeout_s=KST_TIMEOUT_S, reconnect_s=0.2)
        self.server, self.fault_mode = server, mode
        self.played: float | None = None
        self.restarted = False

    def move_to(self, pose):
        if self.fault_mode == "slow" and self.played is None:
            self.server.delay_s, self.played = 6 * KST_TIMEOUT_S, time.monotonic()
        super().move_to(pose)

    def update(self, now_s: float) -> None:
        super().update(now_s)
        if self.played is None and any(line.startswith("jf_") for line in self.sent):
            self.played = time.monotonic()
            {"fault": self.server.fault, "garbage": lambda: self.server.inject("%%#!\n"),
             "drop": self.server.drop}[self.fault_mode]()
        if self.fault_mode == "drop" and self.played and not self.restarted and time.monotonic() - self.played > 0.5:
            self.server.restart()
            self.restarted = True
        if self.fault_mode == "slow" and self.state().motion == "failed":
            self.server.delay_s = 0.0  # the link is fast again; what was sent late still comes late


class _RecordingScreen:
    """Stands in for ``Screen``: keeps every view the runtime shows."""

    def __init__(self):
        self.views: list[dict] = []
        self.closed = False

    def update(self, view: dict) -> None:
        self.views.append(json.loads(json.dumps(view)))

    def close(self) -> None:
        self.closed = True


def _fault_script(mode: str, after: str) -> Script:
    """bring-tool up to the screwdriver's validation (the worker waits aside); then, once the fault
    has played out, the worker comes back to the station and shows the validation sign twice, as
    if to get the robot going again, then Stop (which acknowledges a robot fault on a live link)
    and the validation sign once more."""
    base = load_script(SCENARIOS / "bring-tool.yaml")
    tail = parse_script({"steps": [{"do": "ready", "when": after, "timeout_s": 200.0},
                                   VALIDATE, "rest", VALIDATE, "rest", STOP, "rest", VALIDATE, "rest",
                                   {"wait": 2.0}]}, "after the fault").steps
    assert base.steps[-1].when == "robot arrived"
    return Script(f"fault-{mode}", base.subject, base.steps[:-1] + tail)


@functools.cache
def _fault_run(workspace: Path, mode: str):
    """bring-tool against the fake KST server, its fault played in ``mode`` (once per mode): the
    runtime, the transcript, the views shown, the lines the server got, its connections and
    the lines it did not know."""
    _, after = FAULTS[mode]
    bundle = load_bundle(workspace / "artifacts/bundles/hri-1.0.0.onnx")
    seg = bundle.manifest["segmentation"]
    script = _fault_script(mode, after)
    source = SimSource(script.subject, seed=0)
    transcript, screen = io.StringIO(), _RecordingScreen()
    with FakeKstServer(joints=load_tasks().poses["home"].joints) as server:
        robot = _Faulty(server, mode)
        runtime = Runtime(bundle, source, robot, load_tasks(), MAPPING, seg["thresholds"], seg["w"], seg["k_s"],
                          screen=screen, transcript=transcript, script=ScriptRunner(script, source.cue),
                          config=DeployConfig(max_s=400))
        runtime.run()
        deadline = time.monotonic() + 5
        while "end" not in server.received and time.monotonic() < deadline:  # the server thread reads the last line
            time.sleep(0.01)
        received, connections, unknown = list(server.received), server.connections, server.unknown + server.lost
    return runtime, _entries(transcript), screen, received, connections, unknown


@pytest.mark.parametrize("mode", list(FAULTS))
def test_a_robot_link_fault_mid_motion_is_a_safe_stop_and_nothing_moves_again_without_a_validation(
        deploy_workspace, mode):
    reason, _ = FAULTS[mode]
    runtime, entries, screen, received, connections, unknown = _fault_run(deploy_workspace, mode)
    assert runtime.script.done and screen.closed
    assert runtime.link.token is None and not hasattr(runtime.link, "address")  # an in-process pair, no port
    assert not unknown  # every line sent was one the server has, and none was lost in its slot

    # the fault: moving -> safe, the robot stopped, the reason said and shown
    transitions = [(i, e) for i, e in enumerate(entries) if e["type"] == "transition"]
    fault_i, fault = next((i, e) for i, e in transitions if e["target"] == "safe")
    assert fault["source"] == "moving" and fault["cause"].startswith(reason)
    said = [e["text"] for e in entries[fault_i:] if e["type"] == "say"]
    assert said[0] == f"Safety stop: {fault['cause']}."
    assert any(e["type"] == "robot" and e["command"] == "stop" and e["t"] == fault["t"] for e in entries)
    motion = received[received.index("startDirectServoJoints", 2):]  # after the mode probe
    if mode in ("fault", "garbage"):  # the arm held: the servo loop ended by the client
        assert "stopDirectServoJoints" in motion
    elif mode == "slow":  # nothing overtakes the unanswered start: its late ack brings the stop, or `end` ends it
        assert "stopDirectServoJoints" in motion or motion == ["startDirectServoJoints", "end"]
    safe_views = [v for v in screen.views if v["mode"] == "safe"]
    assert safe_views and safe_views[0]["message"] == f"Safety stop: {fault['cause']}."

    # the link: back once the app was restarted if it was lost, else the same connection
    reconnects = [e for e in entries if e["type"] == "robot" and e["command"] == "reconnect"]
    left = {(e["source"], e["target"], e["cause"]) for _, e in transitions}
    if mode == "drop":
        assert connections == 2 and len(reconnects) == 1
        assert ("safe", "idle", "robot link back") in left
    else:  # a robot fault on a live link holds until the worker's Stop acknowledges it
        assert connections == 1 and not reconnects
        assert ("safe", "idle", f"gesture {STOP}: robot fault acknowledged") in left
    assert runtime.prtm.state == "idle"

    # no motion command again without a new validation
    validations = [e for _, e in transitions if (e["source"], e["target"]) == ("validating", "moving")]
    moves = [e for e in entries if e["type"] == "robot" and e["command"] == "move"]
    assert motion.count("startDirectServoJoints") == len(validations) == len(moves) == 1
    assert entries.index(validations[0]) < fault_i and entries.index(moves[0]) < fault_i
    tried = [e for e in entries[fault_i:] if e["type"] == "gesture" and e["gesture"] == VALIDATE]
    assert len(tried) == 3 and not any(e["sent"] for e in tried)  # the worker did validate; the PRTM wanted none


def test_the_screen_shows_the_safe_stop_of_a_dropped_link(deploy_workspace):
    _, entries, screen, *_ = _fault_run(deploy_workspace, "drop")
    assert any(e["type"] == "transition" and e["target"] == "safe" for e in entries)  # it did happen
    assert any(v["mode"] == "safe" for v in screen.views)


# -- the PRTM under arbitrary socket input ---------------------------------------------------

LABELS = sorted(MAPPING.gestures)


def _message(seq, gesture="SG2", confidence=0.9, t=1.0) -> bytes:
    return json.dumps({"seq": seq, "gesture": gesture, "confidence": confidence, "t": t}).encode()



#: One field of an otherwise valid message replaced by a value of the wrong type or range.
BAD_FIELDS = [("seq", v) for v in (True, "3", 2.5, None, [1], {"n": 1})] + \
             [("gesture", v) for v in (7, None, "", "S" * 33, ["SG4"], True)] + \
             [("confidence", v) for v in (True, "0.9", -0.01, 1.01, float("nan"), float("inf"), None, 10**400)] + \
             [("t", v) for v in (float("nan"), float("inf"), -float("inf"), "1.0", True, None, [0.0], 10**400)]

_no_newline = lambda b: b.replace(b"\n", b"")  # noqa: E731 - one line per input
_line = st.one_of(
    # valid messages, any label, sequence numbers in order (with gaps)
    st.tuples(st.just("valid"), st.one_of(st.sampled_from(LABELS), st.text(min_size=1, max_size=32)),
              st.integers(1, 4), st.floats(0.0, 1.0), st.floats(-1e9, 1e9)),
    # duplicated and out-of-order sequence numbers
    st.tuples(st.just("stale-seq"), st.sampled_from(LABELS), st.integers(-3, 0)),
    # wrong types and ranges, wrong keys, JSON that is no object, labels too long
    st.tuples(st.just("bad-field"), st.sampled_from(BAD_FIELDS)),
    st.tuples(st.just("keys"), st.sampled_from(["no seq", "no t", "extra", "empty"])),
    st.tuples(st.just("raw"), st.sampled_from([b"[]", b"null", b"1", b'"SG4"', b"true", b'[{"seq": 1}]', b"",
                                               b"{", b'{"seq": 1, "gesture": "SG4"', b"[" * 1500 + b"]" * 1500])),
    st.tuples(st.just("long-label"), st.text(min_size=33, max_size=60)),
    # oversized lines (a message that would be valid, padded), at and around MAX_LINE
    st.tuples(st.just("size"), st.one_of(st.sampled_from([MAX_LINE, MAX_LINE + 1, MAX_LINE + 2]),
                                         st.integers(MAX_LINE + 1, 3 * MAX_LINE))),
    # garbage: arbitrary text and bytes
    st.tuples(st.just("raw"), st.text(max_size=120).map(lambda s: _no_newline(s.encode("utf-8", "surrogatepass")))),
    st.tuples(st.just("raw"), st.binary(max_size=300).map(_no_newline)),
)
_mapped = st.tuples(st.just("valid"), st.sampled_from(LABELS), st.just(1), st.floats(0.0, 1.0), st.floats(0.0, 1e4))
_other = st.one_of(
    st.tuples(st.just("tick"), st.floats(0.0, 9.0)),
    st.tuples(st.just("arrive")),
    st.tuples(st.just("fault")),
    st.tuples(st.just("clear")),
    st.tuples(st.just("reconnect")),  # a new connection: its sequence numbers start again
)
# half mapped gestures (enough to get the robot moving), a third other lines, the rest clock and robot
_event = st.integers(0, 11).flatmap(lambda k: _mapped if k < 6 else _line if k < 10 else _other)


def _encode(event, last_seq: int) -> tuple[bytes, int | None, str | None]:
    """The line to send, and the (seq, gesture) the server must accept, or (None, None)."""
    kind = event[0]
    if kind == "valid":
        _, label, step, confidence, t = event
        return _message(last_seq + step, label, confidence, t), last_seq + step, label
    if kind == "stale-seq":
        return _message(last_seq + event[2], event[1]), None, None
    if kind == "bad-field":
        field, value = event[1]
        data = {"seq": last_seq + 1, "gesture": STOP, "confidence": 1.0, "t": 0.0, field: value}
        return json.dumps(data).encode(), None, None
    if kind == "keys":
        data = {"seq": last_seq + 1, "gesture": STOP, "confidence": 1.0, "t": 0.0}
        change = {"no seq": lambda: data.pop("seq"), "no t": lambda: data.pop("t"), "extra": lambda: data.update(x=1),
                  "empty": data.clear}
        change[event[1]]()
        return json.dumps(data).encode(), None, None
    if kind == "long-label":
        return _message(last_seq + 1, event[1]), None, None
    if kind == "size":
        head = _message(last_seq + 1, STOP)[:-1]  # without the closing brace
        line = head + b" " * (event[1] - len(head) - 1) + b"}"
        assert len(line) == event[1]
        return (line, last_seq + 1, STOP) if len(line) <= MAX_LINE else (line, None, None)
    return event[1], None, None  # raw


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])
@given(st.lists(_event, min_size=20, max_size=80), st.booleans())
def test_the_prtm_behind_its_socket_only_acts_on_valid_messages_and_keeps_its_rules(events, sequence):
    prtm = Prtm(load_tasks(), MAPPING, sequence_mode=sequence)
    prtm.outbox.clear()
    server = PrtmServer()
    server.accepts = prtm.accepted_gestures()
    raw, reader = connect(server)
    last_seq, malformed, now = 0, 0, 0.0
    try:
        for event in events:
            kind = event[0]
            if kind == "reconnect":
                reader.close()
                raw.close()
                (raw, reader), last_seq = connect(server), 0
                continue
            if kind in PRTM_EVENTS:
                now += event[1] if kind == "tick" else 0.04
                prtm_event(prtm, kind, now)
                assert not [e for e in prtm.outbox if e.get("robot") == "move"], (kind, prtm.state)
                assert prtm.state in STATES
                prtm.outbox.clear()
                server.accepts = prtm.accepted_gestures()
                continue
            line, seq, label = _encode(event, last_seq)
            accepts = list(server.accepts)
            raw.sendall(line + b"\n")
            reply = json.loads(reader.readline())
            got = server.drain()
            if seq is None:  # malformed: counted, refused with an error, never reaches the PRTM
                malformed += 1
                assert set(reply) == {"error"} and reply["error"], (event, reply)
                assert got == []
                assert closed(reader), event  # and the connection is closed
                reader.close()
                raw.close()
                (raw, reader), last_seq = connect(server), 0
            else:
                last_seq = seq
                assert reply == {"ack": seq, "accepts": accepts}, (event, reply)
                assert [(m.seq, m.gesture) for m in got] == [(seq, label)]
            assert server.malformed == malformed, event
            for message in got:  # as Runtime.step does
                now += 0.04
                before = prtm.state
                command = prtm.gesture(message.gesture, now, now - 1.0)
                moves = [e for e in prtm.outbox if e.get("robot") == "move"]
                if moves:
                    assert len(moves) == 1 and (command == "validation" and before == "validating"
                                                or prtm.sequence_mode and command == "next" and before == "sequence"), \
                        (before, command, moves)
                if message.gesture == STOP:
                    assert command == "stop" and {"robot": "stop"} in prtm.outbox, (before, prtm.outbox)
                assert prtm.state in STATES
                prtm.outbox.clear()
            server.accepts = prtm.accepted_gestures()
    finally:
        reader.close()
        raw.close()
        server.close()


@pytest.mark.parametrize("line", [_message(1, t=10**400), _message(1, confidence=0.5, t=-10**400),
                                  b"[" * 1500 + b"]" * 1500, b'{"token": ' + b"[" * 1500 + b"]" * 1500 + b"}"],
                         ids=["t-too-big-for-a-float", "t-too-small", "deep-nesting", "deep-nesting-as-token"])
def test_lines_that_break_the_parser_are_refused_and_close_the_connection(line):
    """Regression: these raised OverflowError / RecursionError in the connection's thread, which
    died without an error reply, uncounted."""
    server = PrtmServer()
    try:
        for authorise in (True, False):  # as the first gesture after the token, and as the token
            raw, reader = connect(server, authorise)
            with raw, reader:
                raw.sendall(line + b"\n" + _message(1, STOP) + b"\n")
                assert "error" in json.loads(reader.readline()) and closed(reader)
            raw, reader = connect(server)
            with raw, reader:  # a new connection is served
                raw.sendall(_message(1, STOP) + b"\n")
                assert json.loads(reader.readline())["ack"] == 1
        assert server.malformed == 2 and [m.gesture for m in server.drain()] == [STOP] * 2
    finally:
        server.close()


# -- security: binds and tokens ----------------------------------------------------------------

def _local_address() -> str | None:
    """A non-loopback IPv4 address of this host that can be bound, or None."""
    try:
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as probe:
            probe.connect(("192.0.2.1", 9))  # UDP: no packet is sent, this only picks the outgoing interface
            address = probe.getsockname()[0]
        if ipaddress.ip_address(address).is_loopback or address == "0.0.0.0":
            return None
        with socket.create_server((address, 0)):
            return address
    except OSError:
        return None


@pytest.fixture(params=["0.0.0.0", "local-address"])
def network_host(request) -> tuple[str, str]:
    """(address to bind, address to connect to) off loopback: all interfaces, or this host's address."""
    if request.param == "0.0.0.0":
        try:
            with socket.create_server(("0.0.0.0", 0)):
                pass
        except OSError as exc:
            pytest.skip(f"binding 0.0.0.0 is not permitted here ({exc.strerror or exc})")
        return "0.0.0.0", "127.0.0.1"
    address = _local_address()
    if address is None:
        pytest.skip("no non-loopback local address to bind on this host")
    return address, address


def test_every_server_binds_loopback_unless_told_otherwise():
    assert inspect.signature(PrtmServer).parameters["host"].default == "127.0.0.1"
    assert inspect.signature(Screen).parameters["host"].default == "127.0.0.1"
    for host in (None, "localhost"):
        server = PrtmServer() if host is None else PrtmServer(host=host)
        try:
            assert server.address[0] == "127.0.0.1" and server._server.socket.getsockname()[0] == "127.0.0.1"
            assert GestureClient.connect(*server.address, token=server.token).send(STOP, 1.0, 0.0) == []
        finally:
            server.close()
        with (Screen() if host is None else Screen(host=host)).start() as screen:
            assert screen._server.server_address[0] == "127.0.0.1"
            assert screen.url.startswith(f"http://{host or '127.0.0.1'}:")
    for host in ("0.0.0.0", "", "::"):  # every interface, however it is spelled
        for make in (lambda: Screen(host=host), lambda: PrtmServer(host=host, token=""), lambda: Screen(host=host, token="")):
            with pytest.raises(UserError) as refused:
                make()
            message = str(refused.value)
            assert "token" in message and "\n" not in message, message


def test_hri_deploy_serves_its_screen_on_loopback(deploy_workspace, tmp_path):
    code, out, err = invoke_hri("deploy", "--robot", "dry", "--screen", "web", "--screen-port", "0", "--speech", "none",
                             "--fast", "--duration", "1", "--log", tmp_path / "run.jsonl", cwd=deploy_workspace)
    assert code == 0, err
    screen = [line for line in out.splitlines() if line.startswith("screen: ")]
    assert len(screen) == 1 and screen[0].startswith("screen: http://127.0.0.1:"), out


def test_the_prtm_socket_off_loopback_needs_its_token_on_every_connection(network_host):
    host, reach = network_host
    made = PrtmServer(host=host)  # no token given: one is made for the run
    try:
        with pytest.raises(UserError, match="token required"):
            GestureClient.connect(reach, made.address[1]).send(STOP, 1.0, 0.0)
        assert GestureClient.connect(reach, made.address[1], token=made.token).send(STOP, 1.0, 0.0) == []
    finally:
        made.close()
    server = PrtmServer(host=host, token="s3cret")
    try:
        assert server.address[0] == host
        port = server.address[1]
        for attempt in range(3):
            for first in (_message(1, STOP), b'{"token": "wrong"}', b'{"token": "s3cre"}', b'{"token": 123}',
                          b'{"token": null}', b"s3cret"):
                with socket.create_connection((reach, port), timeout=5) as raw:
                    reader = raw.makefile("rb")
                    raw.sendall(first + b"\n" + _message(1, STOP) + b"\n")
                    assert json.loads(reader.readline()) == {"error": "token required"}
                    assert reader.readline() == b""  # and the connection is closed: the second line went nowhere
            with pytest.raises(UserError, match="refused the token"):
                GestureClient.connect(reach, port, token="wrong")
            client = GestureClient.connect(reach, port, token="s3cret")
            assert client.send(STOP, 1.0, float(attempt)) == []
            client.close()
        assert [m.gesture for m in server.drain()] == [STOP] * 3  # only the authorised connections' messages
        assert server.malformed == 3 * 7
    finally:
        server.close()


def test_the_screen_off_loopback_needs_its_token_on_every_request(network_host):
    host, reach = network_host
    with pytest.raises(UserError, match="token") as refused:
        Screen(host=host)
    assert "\n" not in str(refused.value)

    def get(path: str, headers: dict | None = None) -> tuple[int, bytes]:
        conn = http.client.HTTPConnection(reach, screen.port, timeout=5)  # a new connection every time
        try:
            conn.request("GET", path, headers=headers or {})
            response = conn.getresponse()
            return response.status, response.read()
        finally:
            conn.close()

    with Screen(host=host, token="s3cret").start() as screen:
        assert screen._server.server_address[0] == host
        screen.update({"mode": "moving", "robot": "moving to screwdriver"})
        for _ in range(3):
            for path in ("/", "/state"):
                for query, headers in (("", None), ("?token=wrong", None), ("?token=s3cre", None), ("?token=", None),
                                       ("", {"X-HRI-Token": "wrong"}), ("?token=s3cret%00", None)):
                    status, body = get(path + query, headers)
                    assert status == 403 and b"screwdriver" not in body, (path, query, headers)
            status, body = get("/state?token=s3cret")
            assert status == 200 and json.loads(body)["robot"] == "moving to screwdriver"
            assert get("/state", {"X-HRI-Token": "s3cret"})[0] == 200
            assert get("/?token=s3cret")[0] == 200


# -- security: subject ids, bundles -----------------------------------------------------------

BAD_SUBJECTS = ["../x", "a/b", "..", ".", "/etc", "x/../../y", "a\\b", "", " A", "A B", "-A", "A\n", "A\x00",
                "a" * 65, "A/", "~root"]


def test_subject_ids_cannot_escape_the_workspace(tmp_path):
    ws = Workspace(tmp_path / "ws")
    for bad in BAD_SUBJECTS + [str(tmp_path / "evil")]:
        for call in (check_subject, ws.new_recording, ws.subject_recordings):
            with pytest.raises(UserError, match="is not allowed") as refused:
                call(bad)
            assert "\n" not in str(refused.value), bad
    assert _tree(tmp_path) == set()
    for good in ("A", "S01", "experts", "a_b-c", "a" * 64):
        assert check_subject(good) == good
        path = ws.new_recording(good)
        assert path.parent == ws.recordings / good and path.resolve().is_relative_to(ws.recordings.resolve())


@pytest.mark.parametrize("args", [
    ("record", "--subject", "../evil"),
    ("record", "--subject", "{outside}"),
    ("record", "--subject", "a/b", "--protocol", "calibration"),
    ("calibrate", "--subject", "../x"),
    ("calibrate", "--subject", "{outside}"),
    ("calibrate", "--subject", "ok", "--from", "A,../x"),
], ids=lambda a: " ".join(a[:3]))
def test_the_cli_refuses_subject_ids_that_leave_the_workspace(tmp_path, args):
    ws = tmp_path / "ws"
    ws.mkdir()
    args = tuple(a.replace("{outside}", str(tmp_path / "outside")) for a in args)
    code, out, err = invoke_hri(*args, cwd=ws)
    assert code == 1 and "Traceback" not in err, err
    assert len(err.strip().splitlines()) == 1 and err.startswith("hri: error: subject id"), err
    assert _tree(tmp_path) == {Path("ws")}  # nothing inside the workspace, nothing beside it


@pytest.mark.parametrize("named", [True, False], ids=["bundle-named", "newest-bundle"])
def test_hri_deploy_refuses_a_tampered_bundle_before_starting_anything(deploy_workspace, tmp_path, named):
    ws = tmp_path / "ws"
    (ws / "artifacts/bundles").mkdir(parents=True)
    data = bytearray((deploy_workspace / "artifacts/bundles/hri-1.0.0.onnx").read_bytes())
    data[len(data) // 3] ^= 0x20  # one bit, in the weights
    bundle = ws / "artifacts/bundles/hri-1.0.0.onnx"
    bundle.write_bytes(bytes(data))
    before = _tree(tmp_path)
    with FakeKstServer() as robot:
        code, out, err = invoke_hri("deploy", *([bundle] if named else []), "--script", SCENARIOS / "bring-tool.yaml",
                                 "--robot", f"kst://127.0.0.1:{robot.port}", "--screen", "web", "--screen-port", "0",
                                 "--record", "--speech", "none", cwd=ws)
        time.sleep(0.05)
        connections, received = robot.connections, list(robot.received)
    assert code == 1 and "Traceback" not in err, err
    assert len(err.strip().splitlines()) == 1 and "content hash mismatch" in err and "hri-1.0.0.onnx" in err, err
    assert out == ""  # no screen URL: nothing was served
    assert connections == 0 and received == []  # the robot was never contacted
    assert _tree(tmp_path) == before  # no transcript, no recording


# -- security: no unsafe deserialisation or code evaluation in the sources --------------------

BANNED_MODULES = {"pickle", "cPickle", "_pickle", "marshal", "shelve", "dill", "cloudpickle", "joblib"}
YAML_UNSAFE = {"load", "load_all", "unsafe_load", "unsafe_load_all", "full_load", "full_load_all"}


def unsafe_uses(source: str, filename: str = "<source>") -> list[str]:
    """Imports of pickle-like modules, eval/exec, torch.load without weights_only=True, yaml's
    non-safe loaders, numpy loads with allow_pickle=True and pandas.read_pickle, as 'file:line what'.
    Comments and docstrings are not code, so words there never count."""
    tree = ast.parse(source, filename)
    names: dict[str, str] = {}  # local name -> what it was imported as
    found = []

    def where(node, what):
        found.append(f"{filename}:{node.lineno} {what}")

    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            for alias in node.names:
                names[alias.asname or alias.name.split(".")[0]] = alias.name if alias.asname else alias.name.split(".")[0]
                if alias.name.split(".")[0] in BANNED_MODULES:
                    where(node, f"import {alias.name}")
        elif isinstance(node, ast.ImportFrom) and node.module:
            for alias in node.names:
                names[alias.asname or alias.name] = f"{node.module}.{alias.name}"
            if node.module.split(".")[0] in BANNED_MODULES:
                where(node, f"from {node.module} import ...")

    def dotted(expr) -> str | None:
        if isinstance(expr, ast.Name):
            return names.get(expr.id, expr.id)
        if isinstance(expr, ast.Attribute):
            base = dotted(expr.value)
            return None if base is None else f"{base}.{expr.attr}"
        return None

    def keyword_is(call, name, value) -> bool:
        return any(k.arg == name and isinstance(k.value, ast.Constant) and k.value.value is value for k in call.keywords)

    for node in ast.walk(tree):
        if not isinstance(node, ast.Call):
            continue
        name = dotted(node.func) or ""
        if name in ("eval", "exec", "builtins.eval", "builtins.exec"):
            where(node, f"{name}(")
        elif name == "torch.load" and not keyword_is(node, "weights_only", True):
            where(node, "torch.load( without weights_only=True")
        elif name.startswith("yaml.") and name.split(".", 1)[1] in YAML_UNSAFE:
            where(node, f"{name}( (use yaml.safe_load)")
        elif name == "numpy.load" and keyword_is(node, "allow_pickle", True):
            where(node, "numpy.load(allow_pickle=True)")
        elif name.endswith("read_pickle"):
            where(node, f"{name}(")
        elif name in ("__import__", "importlib.import_module") and node.args and isinstance(node.args[0], ast.Constant) \
                and str(node.args[0].value).split(".")[0] in BANNED_MODULES:
            where(node, f"{name}({node.args[0].value!r})")
    return found


def test_the_unsafe_use_finder_finds_them_and_ignores_lookalikes():
    bad = '''
import pickle
import numpy as np, torch as T
from shelve import open as shelf
from yaml import load as yload
import yaml
from builtins import eval as e2
eval("1")
exec("x = 1")
e2("2")
T.load("m.pt")
T.load("m.pt", weights_only=False)
yaml.load(text, Loader=yaml.Loader)
yload(text)
np.load("a.npy", allow_pickle=True)
__import__("marshal")
'''
    assert len(unsafe_uses(bad)) == 11, unsafe_uses(bad)
    fine = '''
"""Never pickle; no eval(, exec( or yaml.load( here; torch.load( is only ever weights_only."""
import torch, yaml, numpy as np
# pickle, marshal, shelve, eval("x"), torch.load(path)
net = model.eval()
pattern.exec = 1
torch.load("m.pt", weights_only=True)
yaml.safe_load(text)
np.load("a.npy")
text = "import pickle; eval(x)"
'''
    assert unsafe_uses(fine) == []


def test_the_package_sources_use_no_unsafe_deserialisation_or_code_evaluation():
    files = sorted([*(ROOT / "pipeline").rglob("*.py"), *(ROOT / "cli").rglob("*.py")])
    assert len(files) > 30
    found = [hit for path in files for hit in unsafe_uses(path.read_text(), str(path.relative_to(ROOT)))]
    assert found == []
