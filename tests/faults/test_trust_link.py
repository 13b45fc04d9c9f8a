"""Trust boundaries of the PRTM link and the runtime's servers (issue 18, points 1 and 10).

- Nobody but the recognizer talks to the PRTM: a deploy run opens no listening port, and a local
  process that finds one and queues gestures moves nothing (the repro: one real DG1 followed by
  injected ``SG7, SG2, ...`` moved the robot to base_plate, past the zone gate).
- The TCP ``PrtmServer`` wants a per-run token on every connection, loopback too, and closes a
  connection on its first malformed line.
- The servers (``PrtmServer``, the screen) cap their connections, time idle ones out, keep
  accepting when a connection's thread cannot start, and the screen answers only the Host names
  of this machine (or its bind), so DNS rebinding cannot read ``/state``.
"""

import gc
import http.client
import json
import socket
import threading
import time
import weakref

import pytest

pytestmark = pytest.mark.faults

from conftest import run_scenario, wait_until  # noqa: E402
from prtm_peer import closed, connect  # noqa: E402

from pipeline.runtime.deploy import DeployConfig  # noqa: E402
from pipeline.runtime.link import MAX_LINE, PrtmServer  # noqa: E402
from pipeline.runtime.robots import open_robot  # noqa: E402
from pipeline.runtime.screen import Screen  # noqa: E402
from pipeline.runtime.tasks import load_mapping  # noqa: E402

MAPPING = load_mapping()
#: What the attacker queues: attention, then select and validate three times (BRING > PARTS > base plate).
INJECTED = [MAPPING.commands[c] for c in ("attention", *("select", "validation") * 3)]


def _line(seq: int, gesture: str) -> bytes:
    return json.dumps({"seq": seq, "gesture": gesture, "confidence": 1.0, "t": 0.0}).encode() + b"\n"


def _inject(address: tuple[str, int]) -> list[dict]:
    """Connect to ``address`` as another local process would and queue ``INJECTED``; the replies."""
    replies = []
    try:
        with socket.create_connection(address, timeout=1) as raw, raw.makefile("rb") as reader:
            for seq, gesture in enumerate(INJECTED, 1):
                raw.sendall(_line(seq, gesture))
                reply = reader.readline()
                if not reply:
                    break
                replies.append(json.loads(reply))
    except OSError:
        pass
    return replies


def test_a_second_local_client_cannot_make_the_robot_move(deploy_workspace, tmp_path, monkeypatch):
    """A short deploy (the worker walks in and calls for attention, nothing more) while another
    local process connects to every port the run listens on and queues select/validate gestures:
    no motion, and every gesture the PRTM acted on is one the recognizer emitted and sent."""
    listening: list[tuple[str, int]] = []
    listen = socket.socket.listen

    def recorded(self, *args):
        listen(self, *args)
        listening.append(self.getsockname()[:2])

    monkeypatch.setattr(socket.socket, "listen", recorded)
    replies: list[dict] = []

    def attack(entry: dict) -> None:  # as soon as the recognizer has its first gesture, before it is sent
        if entry["type"] == "gesture" and not replies:
            replies.extend(r for address in listening for r in _inject(address))
            replies.append({"attacked": len(listening)})

    script = tmp_path / "attention.yaml"
    script.write_text("subject: A\nsteps: [ready, DG1, rest]\n")
    runtime, _, entries = run_scenario(deploy_workspace, script, open_robot("dry"), DeployConfig(max_s=30),
                                       on_log=attack)
    assert replies, "the recognizer emitted no gesture"
    assert not [e for e in entries if e["type"] == "robot" and e["command"] == "move"]
    sent = [f"gesture {e['gesture']}" for e in entries if e["type"] == "gesture" and e["sent"]]
    acted = [e["cause"] for e in entries if e["type"] == "transition" and e["cause"].startswith("gesture ")]
    assert sent == ["gesture DG1"] and acted == sent, (sent, acted)
    assert runtime.prtm.state == "offering"
    assert listening == []  # the recognizer and the PRTM share the process: no port at all


# -- the PRTM's TCP socket: a token on every connection, closed on the first bad line ----------


def test_the_prtm_socket_on_loopback_wants_the_runs_token_and_acts_on_nothing_before_it():
    server = PrtmServer()
    try:
        assert server.address[0] == "127.0.0.1" and len(server.token) >= 16
        raw, reader = connect(server, authorise=False)
        with raw, reader:  # the repro's injection, now: refused at the first line, the rest unread
            raw.sendall(b"".join(_line(seq, g) for seq, g in enumerate(INJECTED, 1)))
            assert json.loads(reader.readline()) == {"error": "token required"} and closed(reader)
        assert server.drain() == [] and server.malformed == 1
    finally:
        server.close()


@pytest.mark.parametrize("bad", [b"not json", _line(1, "SG2")[:-1] + b" " * MAX_LINE, b'{"seq": 1}', _line(1, 7)[:-1],
                                 _line(0, "SG2")[:-1]], ids=["not-json", "oversized", "fields", "types", "seq"])
def test_a_malformed_line_closes_its_connection_after_an_error_reply(bad):
    server = PrtmServer()
    try:
        raw, reader = connect(server)
        with raw, reader:
            raw.sendall(_line(1, "SG2") + bad + b"\n" + _line(2, "SG2"))
            assert json.loads(reader.readline())["ack"] == 1
            assert "error" in json.loads(reader.readline()) and closed(reader)  # the line after went nowhere
        assert [m.seq for m in server.drain()] == [1] and server.malformed == 1
    finally:
        server.close()


# -- the servers: a connection cap, idle timeouts, an accept loop that survives -------------------

def _served(server: PrtmServer) -> bool:
    """A new connection to ``server`` gets its gesture acknowledged."""
    raw, reader = connect(server)
    with raw, reader:
        raw.sendall(_line(1, "SG2"))
        return json.loads(reader.readline())["ack"] == 1


def _get(screen: Screen, path: str = "/state", host: str = "127.0.0.1") -> tuple[int, bytes] | None:
    """One GET with ``host`` as its Host header: (status, body), or None when the screen hung up."""
    conn = http.client.HTTPConnection("127.0.0.1", screen.port, timeout=2)
    try:
        conn.request("GET", path, headers={"Host": host})
        response = conn.getresponse()
        return response.status, response.read()
    except (http.client.RemoteDisconnected, ConnectionResetError):
        return None
    finally:
        conn.close()


def _fail_one_thread_start(monkeypatch) -> list[threading.Thread]:
    """The next ``Thread.start`` raises as at the thread limit; the list gets the thread that failed."""
    start, failed = threading.Thread.start, []

    def start_or_fail(self):
        if failed:
            return start(self)
        failed.append(self)
        raise RuntimeError("can't start new thread")

    monkeypatch.setattr(threading.Thread, "start", start_or_fail)
    return failed


def test_the_prtm_socket_caps_its_connections_and_frees_a_slot_when_one_ends():
    server = PrtmServer(max_connections=2)
    try:
        held = [connect(server) for _ in range(2)]
        raw, reader = connect(server, authorise=False)
        with raw, reader:  # the kernel accepted it; the server closes it unheard
            assert closed(reader)
        assert server.refused == 1
        for raw, reader in held:
            reader.close()
            raw.close()
        assert wait_until(lambda: server._server.active == 0) and _served(server)
    finally:
        server.close()


def test_an_idle_connection_is_closed_and_its_thread_is_not_kept(monkeypatch):
    threads: list[weakref.ref] = []
    start = threading.Thread.start

    def recorded(self):
        threads.append(weakref.ref(self))
        start(self)

    server = PrtmServer(idle_s=0.1)
    monkeypatch.setattr(threading.Thread, "start", recorded)
    try:
        for authorise in (False, True):  # silent before the token, and after it
            raw, reader = connect(server, authorise)
            with raw, reader:
                began = time.monotonic()
                assert closed(reader) and time.monotonic() - began >= 0.05
        assert wait_until(lambda: server._server.active == 0) and len(threads) == 2
        gc.collect()
        assert [t() for t in threads] == [None, None]  # nobody holds a finished connection's thread
    finally:
        server.close()


def test_the_prtm_socket_goes_on_accepting_when_a_connections_thread_cannot_start(monkeypatch):
    server = PrtmServer()
    try:
        failed = _fail_one_thread_start(monkeypatch)
        raw, reader = connect(server, authorise=False)
        with raw, reader:
            assert closed(reader)
        assert len(failed) == 1 and server.refused == 1 and server._server.active == 0
        assert _served(server)  # the accept loop lives on
    finally:
        server.close()


def test_the_screen_caps_its_connections_times_idle_ones_out_and_survives_a_thread_that_cannot_start(monkeypatch):
    with Screen(max_connections=2, idle_s=0.2).start() as screen:
        screen.update({"robot": "idle at home"})
        idle = [socket.create_connection(("127.0.0.1", screen.port), timeout=2) for _ in range(2)]
        assert wait_until(lambda: screen._server.active == 2)
        assert _get(screen) is None and screen._server.refused == 1  # over the cap: closed unanswered
        for sock in idle:  # the idle ones are closed by the screen, not by their clients
            assert sock.recv(1) == b""
            sock.close()
        assert wait_until(lambda: screen._server.active == 0)
        status, body = _get(screen)
        assert status == 200 and json.loads(body)["robot"] == "idle at home"
        failed = _fail_one_thread_start(monkeypatch)
        assert _get(screen) is None and len(failed) == 1 and screen._server.refused == 2
        assert _get(screen)[0] == 200  # and the server serves the next one


@pytest.mark.parametrize("host", ["127.0.0.1", "127.0.0.1:8080", "localhost", "LOCALHOST:1", "[::1]", "[::1]:80"])
def test_the_screen_answers_requests_for_this_machines_loopback_names(host):
    with Screen().start() as screen:
        screen.update({"robot": "idle at home"})
        status, body = _get(screen, host=host)
        assert status == 200 and json.loads(body)["robot"] == "idle at home"


@pytest.mark.parametrize("host", ["rebound.example", "rebound.example:8080", "127.0.0.1.rebound.example",
                                  "localhost.rebound.example", "localhost.", "", "127.0.0.1:80:80", "user@127.0.0.1",
                                  "[::1", "::1", "127.0.0.2", "0.0.0.0"])
def test_the_screen_gives_a_rebound_name_nothing(host):
    """DNS rebinding: a page from ``rebound.example`` whose name now resolves to 127.0.0.1 polls
    ``/state`` with its own name as the Host. It gets a 4xx, and no content."""
    with Screen().start() as screen:
        screen.update({"robot": "moving to screwdriver"})
        for path in ("/", "/state", "/state?token=x", "/nothing"):
            status, body = _get(screen, path, host)
            assert 400 <= status < 500 and body == b"", (path, status, body)


@pytest.mark.parametrize("headers", [b"", b"Host: 127.0.0.1\r\nHost: rebound.example\r\n"], ids=["none", "two"])
def test_the_screen_wants_exactly_one_host(headers):
    with Screen().start() as screen, socket.create_connection(("127.0.0.1", screen.port), timeout=2) as sock:
        sock.sendall(b"GET /state HTTP/1.0\r\n" + headers + b"\r\n")
        with sock.makefile("rb") as reply:
            head, _, body = reply.read().partition(b"\r\n\r\n")
    assert head.split()[1] == b"421" and body == b""


def test_the_screen_answers_its_bind_name():
    with Screen(host="localhost").start() as screen:
        assert _get(screen, host=f"localhost:{screen.port}")[0] == 200
    from pipeline.runtime.access import host_ok

    assert host_ok(["cell-pc.lan:8080"], "cell-pc.lan") and host_ok(["[fe80::1]"], "fe80::1")
    assert not host_ok(["cell-pc.lan"], "127.0.0.1") and not host_ok(["cell-pc.lan"], "")
