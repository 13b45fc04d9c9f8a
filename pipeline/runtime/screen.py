"""The worker's screen: the PRTM's current layer, options, robot and last gesture as a local page.

The worker reads it from about 2 m away while gesturing, so the page is one self-contained HTML
file (inline CSS and JS, nothing fetched from elsewhere) in large type that polls ``/state``
every 200 ms and updates in place. The server is the standard library's, in a daemon thread, so
the cell PC needs nothing extra. It binds to loopback by default; any other address exposes the
robot's state to the network and so needs a token on every request. It answers only requests for
the Host names of this machine's loopback or its bind (no DNS rebinding), with a capped number of
connections at once (``pipeline.runtime.serving``).
"""

from __future__ import annotations

import json
import threading
from http import HTTPStatus
from http.server import BaseHTTPRequestHandler, HTTPServer
from typing import Self
from urllib.parse import parse_qs, urlsplit

from pipeline.runtime.access import check_bind, host_ok, token_ok
from pipeline.runtime.serving import CappedServer

_PAGE = b"""<!doctype html>
<html lang="en">
<head>
<meta charset="utf-8">
<meta name="viewport" content="width=device-width, initial-scale=1">
<title>hri screen</title>
<style>
  * { box-sizing: border-box; }
  html, body { margin: 0; height: 100%; }
  body { background: #111418; color: #e8eaed; font: 28px/1.25 system-ui, "DejaVu Sans", sans-serif;
         display: flex; flex-direction: column; padding: 28px 40px; gap: 24px; }
  header { display: flex; align-items: center; justify-content: space-between; gap: 24px; }
  #layer { margin: 0; font-size: 88px; letter-spacing: 0.04em; text-transform: uppercase; flex: 1; min-width: 0;
           white-space: nowrap; overflow: hidden; text-overflow: ellipsis; }
  #layer .path { font-size: 0.5em; color: #8a96a3; }
  #mode { font-size: 34px; font-weight: 700; padding: 8px 26px; border-radius: 999px;
          background: #2b3440; color: #cfd8e3; text-transform: uppercase; white-space: nowrap; flex-shrink: 0; }
  body[data-mode="offering"] #mode { background: #1f5fbf; color: #fff; }
  body[data-mode="validating"] #mode { background: #f2b01e; color: #111; }
  body[data-mode="stopped"] #mode, body[data-mode="safe"] #mode, body[data-mode="safe stop"] #mode
    { background: #d93025; color: #fff; }
  body[data-mode="safe"], body[data-mode="safe stop"] { box-shadow: inset 0 0 0 14px #d93025; }
  main { flex: 1; display: grid; grid-template-columns: 3fr 2fr; gap: 40px; min-height: 0; overflow: hidden; }
  #options { list-style: none; margin: 0; padding: 0; display: flex; flex-direction: column; gap: 14px; }
  #options li { font-size: 56px; padding: 12px 28px; border-radius: 14px; background: #1c2128;
                border: 4px solid transparent; color: #aab4bf; }
  #options:has(li:nth-child(5)) li { font-size: 40px; padding: 6px 24px; }
  #options:has(li:nth-child(7)) li { font-size: 30px; padding: 2px 20px; }
  #options li.highlighted { background: #f2b01e; color: #111; font-weight: 700; border-color: #fff3c4; }
  #options li.highlighted::before { content: "\\25B6\\00A0"; }
  #options li.empty { background: none; color: #6b7682; font-style: italic; }
  aside { display: flex; flex-direction: column; gap: 22px; }
  .label { font-size: 22px; color: #8a96a3; text-transform: uppercase; letter-spacing: 0.08em; }
  .value { font-size: 40px; font-weight: 600; }
  #confidence { color: #8fd18f; margin-left: 12px; }
  #message { font-size: 40px; padding: 16px 24px; border-radius: 12px; background: #1c2128;
             border-left: 10px solid #1f5fbf; }
  #message:empty { visibility: hidden; }
  #stale { display: none; font-size: 30px; font-weight: 700; color: #fff; background: #d93025;
           padding: 10px 24px; border-radius: 10px; }
  body.stale #stale { display: block; }
  body.stale main, body.stale header { opacity: 0.35; }
</style>
</head>
<body data-version="" data-mode="">
<div id="stale">No connection to the task manager: this screen is out of date</div>
<header><h1 id="layer">&mdash;</h1><div id="mode">&mdash;</div></header>
<main>
  <ul id="options"></ul>
  <aside>
    <div><div class="label">Robot</div><div class="value" id="robot">&mdash;</div></div>
    <div><div class="label">Next task</div><div class="value" id="next-task">&mdash;</div></div>
    <div><div class="label">Last gesture</div>
      <div class="value"><span id="gesture">&mdash;</span><span id="confidence"></span></div></div>
  </aside>
</main>
<div id="message"></div>
<script>
"use strict";
const $ = (id) => document.getElementById(id);
const text = (v) => (typeof v === "string" && v !== "" ? v : "\\u2014");
function fit(el, max, min) {  // shrink a one-line heading until it fits, then let it ellipsize
  let px = max;
  el.style.fontSize = px + "px";
  while (el.scrollWidth > el.clientWidth && px > min) el.style.fontSize = (px -= 4) + "px";
}
function render(s) {
  const path = document.createElement("span"), parts = text(s.layer).split(" > ");
  path.className = "path";  // the layers above, small: the current one is what the worker needs
  path.textContent = parts.slice(0, -1).map((p) => p + " > ").join("");
  $("layer").replaceChildren(path, parts[parts.length - 1]);
  $("mode").textContent = text(s.mode).replaceAll("_", " ");
  document.body.dataset.mode = typeof s.mode === "string" ? s.mode : "";
  $("robot").textContent = text(s.robot);
  $("next-task").textContent = text(s["next_task"]);
  $("gesture").textContent = text(s.gesture);
  $("confidence").textContent =
    typeof s.confidence === "number" ? Math.round(s.confidence * 100) + " %" : "";
  $("message").textContent = typeof s.message === "string" ? s.message : "";
  const items = (Array.isArray(s.options) ? s.options : []).map((o, i) => {
    const li = document.createElement("li");
    li.textContent = String(o);
    if (i === s.highlighted) li.className = "highlighted";
    return li;
  });
  if (!items.length) {
    const li = document.createElement("li");
    li.className = "empty";
    li.textContent = "no options";
    items.push(li);
  }
  $("options").replaceChildren(...items);
  document.body.dataset.version = String(s.version);
  fit($("layer"), 88, 40);  // last: the mode beside it is set by now
}
let shown = null;
async function poll() {
  try {
    const r = await fetch("/state" + location.search, { cache: "no-store" });
    if (!r.ok) throw new Error(String(r.status));
    const s = await r.json();
    if (s.version !== shown) { render(s); shown = s.version; }
    document.body.classList.remove("stale");
  } catch (e) {
    document.body.classList.add("stale");
  }
  setTimeout(poll, 200);
}
poll();
</script>
</body>
</html>
"""


class _Server(CappedServer, HTTPServer):
    def __init__(self, address: tuple[str, int], screen: Screen, max_connections: int, idle_s: float):
        self.screen = screen
        super().__init__(address, _Handler, "the screen", max_connections, idle_s)


class _Handler(BaseHTTPRequestHandler):
    server: _Server

    def do_GET(self) -> None:
        screen = self.server.screen
        url = urlsplit(self.path)
        if not host_ok(self.headers.get_all("Host", []), screen.host):  # a rebound name: nothing, not even why
            self.send_response(HTTPStatus.MISDIRECTED_REQUEST)
            self.send_header("Content-Length", "0")
            self.end_headers()
        elif not screen._authorised(self.headers.get("X-HRI-Token"), parse_qs(url.query).get("token", [])):
            self.send_error(403, "missing or wrong token")
        elif url.path == "/":
            self._send(_PAGE, "text/html; charset=utf-8")
        elif url.path == "/state":
            self._send(screen._state_json(), "application/json")
        else:
            self.send_error(404)

    def _send(self, body: bytes, content_type: str) -> None:
        self.send_response(200)
        self.send_header("Content-Type", content_type)
        self.send_header("Content-Length", str(len(body)))
        self.send_header("Content-Security-Policy",
                         "default-src 'none'; script-src 'unsafe-inline'; style-src 'unsafe-inline'; connect-src 'self'")
        self.end_headers()
        self.wfile.write(body)

    def end_headers(self) -> None:
        self.send_header("Cache-Control", "no-store")  # every reply, errors included: the state is live
        super().end_headers()

    def log_message(self, format: str, *args: object) -> None:
        """Silent: five polls a second would drown the runtime's own output."""


class Screen:
    """Serve the worker's screen; ``update`` replaces what it shows, from any thread.

    ``port=0`` picks a free port (see ``url`` after ``start``). A non-loopback ``host`` needs a
    ``token``; with one, every request must carry it as ``?token=`` or an ``X-HRI-Token`` header
    (open the page as ``url + "?token=..."``: its polls pass the query on). At most
    ``max_connections`` at once (a page polls on a new one five times a second); one silent for
    ``idle_s`` is closed.
    """

    def __init__(self, host: str = "127.0.0.1", port: int = 0, token: str | None = None, *,
                 max_connections: int = 128, idle_s: float = 5.0):
        check_bind(host, token, "the screen")
        self.host, self.port, self.token = host, port, token or None
        self.max_connections, self.idle_s = max_connections, idle_s
        self._lock = threading.Lock()
        self._state: dict = {}
        self._version = 0
        self._server: _Server | None = None

    def start(self) -> Self:
        """Bind and serve in a daemon thread; returns self so ``with Screen().start() as s`` works."""
        if self._server is not None:
            raise RuntimeError("screen already started")
        self._server = _Server((self.host, self.port), self, self.max_connections, self.idle_s)
        self.port = self._server.server_address[1]
        self._server.start("hri-screen")
        return self

    @property
    def url(self) -> str:
        host = f"[{self.host}]" if ":" in self.host else self.host
        return f"http://{host}:{self.port}/"

    @property
    def version(self) -> int:
        """How many times ``update`` was called: the page redraws when it changes."""
        with self._lock:
            return self._version

    def update(self, state: dict) -> int:
        """Show ``state`` instead of the previous one; returns the new version.

        The state is serialised here, so a value JSON cannot carry fails in the caller.
        """
        if not isinstance(state, dict):
            raise TypeError(f"screen state must be a dict, not {type(state).__name__}")
        snapshot = json.loads(json.dumps(state, allow_nan=False))
        with self._lock:
            self._version += 1
            self._state = snapshot
            return self._version

    def close(self) -> None:
        """Stop serving and wait for the server thread; safe to call twice or before ``start``."""
        if self._server is None:
            return
        self._server.stop()
        self._server = None

    def __enter__(self) -> Self:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def _state_json(self) -> bytes:
        with self._lock:
            return json.dumps({**self._state, "version": self._version}).encode()

    def _authorised(self, header: str | None, query: list[str]) -> bool:
        if self.token is None:
            return True
        given = [v for v in (header, *query) if v is not None]
        return any(token_ok(v, self.token) for v in given)
