"""The worker's screen: its HTTP API on loopback, the token rule, and the page in headless Chromium."""

from __future__ import annotations

import json
import socket
import threading
import urllib.error
import urllib.request

from concurrent.futures import ThreadPoolExecutor

import pytest
from chromium import dump_dom

from pipeline.errors import UserError
from pipeline.runtime.screen import Screen, _Server

TOOLS = {"layer": "TOOLS", "options": ["screwdriver", "wrench", "hex key"], "highlighted": 1,
         "robot": "idle at home", "next_task": "bring the wrench", "gesture": "SG7", "confidence": 0.97,
         "mode": "offering", "message": "Wrench?"}
BRING = {"layer": "BRING", "options": ["screwdriver", "wrench"], "highlighted": 0,
         "robot": "moving to screwdriver", "next_task": "hold the part", "gesture": "SG2", "confidence": 0.5,
         "mode": "validating"}


@pytest.fixture
def screen():
    with Screen().start() as s:
        yield s


def get(url: str, headers: dict[str, str] | None = None) -> tuple[int, dict[str, str], bytes]:
    try:
        with urllib.request.urlopen(urllib.request.Request(url, headers=headers or {}), timeout=5) as r:
            return r.status, dict(r.headers), r.read()
    except urllib.error.HTTPError as e:
        return e.code, dict(e.headers), e.read()


def test_state_follows_update_and_version_increases(screen):
    status, headers, body = get(screen.url + "state")
    assert status == 200 and headers["Content-Type"] == "application/json"
    assert json.loads(body) == {"version": 0}
    assert screen.update(TOOLS) == 1
    assert json.loads(get(screen.url + "state")[2]) == {**TOOLS, "version": 1}
    screen.update(BRING)
    assert json.loads(get(screen.url + "state")[2]) == {**BRING, "version": 2} and screen.version == 2


def test_update_copies_and_rejects_what_json_cannot_carry(screen):
    state = {"layer": "TOOLS", "options": ["wrench"]}
    screen.update(state)
    state["options"].append("changed after update")
    assert json.loads(get(screen.url + "state")[2])["options"] == ["wrench"]
    with pytest.raises(ValueError):
        screen.update({"confidence": float("nan")})
    with pytest.raises(TypeError):
        screen.update(["TOOLS"])
    assert screen.version == 1


def test_concurrent_updates_each_count_once(screen):
    threads = [threading.Thread(target=lambda: [screen.update({"layer": str(i)}) for i in range(50)]) for _ in range(4)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert screen.version == 200 and json.loads(get(screen.url + "state")[2])["version"] == 200


def _get_state(sock: socket.socket) -> dict:
    """One ``GET /state`` on a connected socket: the reply's JSON (the server closes the connection)."""
    sock.settimeout(30)
    sock.sendall(b"GET /state HTTP/1.0\r\nHost: 127.0.0.1\r\n\r\n")
    with sock, sock.makefile("rb") as reply:
        assert reply.readline().split()[1] == b"200"
        return json.loads(reply.read().split(b"\r\n\r\n", 1)[1])


def test_clients_that_connect_while_the_server_thread_is_held_up_are_all_answered(monkeypatch):
    """A busy cell PC may not run the screen's thread for a while (the loop, the GIL, other work):
    polls that connect meanwhile wait in the kernel's accept queue and are answered once it runs,
    none refused or left to time out. The thread is held here until every client has connected,
    so which connections the kernel keeps depends on its queue alone, not on the machine's speed."""
    held = threading.Event()
    serve = _Server.serve_forever

    def held_up(self, **kwargs):
        held.wait()
        serve(self, **kwargs)

    monkeypatch.setattr(_Server, "serve_forever", held_up)
    clients = 64  # a dozen open pages, each polling five times a second, held up for a second

    def connect(_):
        try:
            return socket.create_connection(("127.0.0.1", s.port), timeout=2)
        except OSError as exc:  # a full queue drops the SYN: the connect times out
            return exc

    with Screen().start() as s:
        s.update(TOOLS)
        with ThreadPoolExecutor(clients) as pool:
            socks = list(pool.map(connect, range(clients)))
        held.set()
        failed = [c for c in socks if isinstance(c, OSError)]
        assert not failed, f"{len(failed)} of {clients} connects failed: {failed[0]!r}"
        with ThreadPoolExecutor(clients) as pool:
            states = list(pool.map(_get_state, socks))
    assert all(state["layer"] == "TOOLS" for state in states)


def test_page_is_self_contained_uncached_and_unknown_paths_404(screen):
    status, headers, body = get(screen.url)
    page = body.decode()
    assert status == 200 and headers["Content-Type"].startswith("text/html")
    assert "://" not in page and " src=" not in page and " href=" not in page  # nothing fetched from elsewhere
    assert "default-src 'none'" in headers["Content-Security-Policy"]
    for id_ in ("layer", "options", "robot", "next-task", "gesture", "message", "mode"):
        assert f'id="{id_}"' in page
    assert "data-version" in page and 'fetch("/state"' in page
    for path in ("", "state"):
        assert get(screen.url + path)[1]["Cache-Control"] == "no-store"
    status, headers, _ = get(screen.url + "nope")
    assert status == 404 and headers["Cache-Control"] == "no-store"
    assert get(screen.url + "state/extra")[0] == 404


def test_requests_are_not_logged(screen, capfd):
    get(screen.url)
    get(screen.url + "state")
    get(screen.url + "missing")
    assert capfd.readouterr().err == ""


@pytest.mark.parametrize("host", ["0.0.0.0", "192.168.1.20", "::", "cell-pc.local"])
@pytest.mark.parametrize("token", [None, ""])
def test_non_loopback_without_token_is_refused(host, token):
    with pytest.raises(UserError, match="token") as e:
        Screen(host=host, token=token)  # refused before anything binds
    assert "\n" not in str(e.value)


@pytest.mark.parametrize("host", ["127.0.0.1", "127.0.0.2", "localhost", "::1"])
def test_loopback_needs_no_token(host):
    assert Screen(host=host).token is None


def test_token_is_required_on_every_request():
    with Screen(host="127.0.0.1", token="s3cret").start() as s:
        s.update(TOOLS)
        for path in ("", "state", "nope"):
            assert get(s.url + path)[0] == 403
            assert get(s.url + path + "?token=wrong")[0] == 403
            assert get(s.url + path, {"X-HRI-Token": "wrong"})[0] == 403
        assert get(s.url + "?token=s3cret")[0] == 200
        assert get(s.url + "state", {"X-HRI-Token": "s3cret"})[0] == 200
        status, _, body = get(s.url + "state?token=s3cret")
        assert status == 200 and json.loads(body)["layer"] == "TOOLS"
        assert get(s.url + "nope?token=s3cret")[0] == 404


def test_close_releases_the_port_and_is_idempotent():
    s = Screen().start()
    url, port = s.url, s.port
    assert url == f"http://127.0.0.1:{port}/" and port > 0
    s.close()
    s.close()
    with pytest.raises(urllib.error.URLError):
        urllib.request.urlopen(url, timeout=2)
    with Screen(port=port).start() as again:  # the port is free again
        assert get(again.url + "state")[0] == 200


def test_busy_port_is_a_user_error(screen):
    with pytest.raises(UserError, match=f"127.0.0.1:{screen.port}"):
        Screen(port=screen.port).start()


def test_page_in_chromium_shows_the_state_and_the_next_one(screen, tmp_path):
    screen.update(TOOLS)
    dom = dump_dom(screen.url, str(tmp_path / "profile"))
    assert dom.version == "1" and "stale" not in dom.body_class
    assert dom.text["layer"] == "TOOLS" and dom.text["mode"] == "offering"
    assert dom.options == [("screwdriver", ""), ("wrench", "highlighted"), ("hex key", "")]
    assert dom.text["robot"] == "idle at home" and dom.text["next-task"] == "bring the wrench"
    assert dom.text["gesture"] == "SG7" and dom.text["confidence"] == "97 %"
    assert dom.text["message"] == "Wrench?"

    screen.update(BRING)
    dom = dump_dom(screen.url, str(tmp_path / "profile"))
    assert dom.version == "2" and dom.text["layer"] == "BRING" and dom.text["mode"] == "validating"
    assert dom.options == [("screwdriver", "highlighted"), ("wrench", "")]
    assert dom.text["robot"] == "moving to screwdriver" and dom.text["confidence"] == "50 %"
    assert dom.text["message"] == ""


def test_open_page_redraws_in_place_when_the_state_changes(screen, tmp_path):
    """The update lands after the page's first poll, so only a later poll can show it."""
    screen.update(TOOLS)
    serve = screen._state_json

    def serve_then_update() -> bytes:
        body = serve()
        if screen.version == 1:
            screen.update(BRING)
        return body

    screen._state_json = serve_then_update
    dom = dump_dom(screen.url, str(tmp_path / "profile"))
    assert dom.version == "2" and dom.text["layer"] == "BRING"
    assert dom.options == [("screwdriver", "highlighted"), ("wrench", "")]


def test_tokened_page_passes_its_token_on_to_its_polls(tmp_path):
    with Screen(host="127.0.0.1", token="s3cret").start() as s:
        s.update(TOOLS)
        dom = dump_dom(s.url + "?token=s3cret", str(tmp_path / "profile"))
    assert dom.version == "1" and dom.text["layer"] == "TOOLS"


def test_page_says_it_is_stale_when_its_polls_fail(screen, tmp_path):
    def dropped() -> bytes:
        raise ConnectionResetError  # the task manager is gone: the poll's connection drops

    screen._state_json = dropped
    dom = dump_dom(screen.url, str(tmp_path / "profile"))
    assert "stale" in dom.body_class and "out of date" in dom.text["stale"]
