"""The link between the recognizer and the PRTM (section 3: TCP/IP), as JSON lines.

The recognizer sends one line per gesture, ``{"seq": n, "gesture": "SG4", "confidence": 0.97,
"t": 12.34}``, and waits for the PRTM's reply, ``{"ack": n, "accepts": ["SG4", ...]}`` (the
gestures the PRTM acts on now, which the recognizer uses to gate what it sends), or
``{"error": "..."}`` for a line it rejects. A malformed, oversized (over ``MAX_LINE`` bytes) or
out-of-order line is counted, answered with an error and closes its connection; it is never
acted on.

Nobody but the recognizer may talk to the PRTM. When both run in one process (``hri deploy``),
:meth:`PrtmLink.pair` joins them by a socket pair: no port, nothing another process can reach.
:class:`PrtmServer` serves the same protocol over TCP for a recognizer on another machine; every
connection there starts with the run's token, ``{"token": "..."}``, loopback included, since
any local process can reach a loopback port. Both serve a connection with the same code.
"""

from __future__ import annotations

import json
import math
import queue
import secrets
import socket
import socketserver
import threading
from dataclasses import dataclass
from typing import Any

from pipeline.errors import UserError
from pipeline.runtime.access import token_ok
from pipeline.runtime.serving import CappedServer

MAX_LINE = 4096


@dataclass(frozen=True)
class Message:
    seq: int
    gesture: str
    confidence: float
    t: float


def _finite(x: int | float) -> bool:
    try:
        return math.isfinite(x)
    except OverflowError:  # an int too large for a float
        return False


def parse(line: bytes, last_seq: int) -> Message:
    """One gesture line, validated; ValueError saying what is wrong."""
    if len(line) > MAX_LINE:
        raise ValueError(f"line of {len(line)} bytes (limit {MAX_LINE})")
    try:
        data = json.loads(line)
    except (json.JSONDecodeError, UnicodeDecodeError, RecursionError):  # RecursionError: nested too deep
        raise ValueError("not JSON") from None
    if not isinstance(data, dict) or set(data) != {"seq", "gesture", "confidence", "t"}:
        raise ValueError("a gesture message has exactly seq, gesture, confidence and t")
    seq, gesture, confidence, t = data["seq"], data["gesture"], data["confidence"], data["t"]
    if isinstance(seq, bool) or not isinstance(seq, int) or seq <= last_seq:
        raise ValueError(f"sequence number {seq!r} after {last_seq}")
    if not isinstance(gesture, str) or not 0 < len(gesture) <= 32:
        raise ValueError("gesture must be a short string")
    if isinstance(confidence, bool) or not isinstance(confidence, (int, float)) or not 0.0 <= confidence <= 1.0:
        raise ValueError("confidence must be in [0, 1]")
    if isinstance(t, bool) or not isinstance(t, (int, float)) or not _finite(t):
        raise ValueError("t must be a finite number")
    return Message(seq, gesture, float(confidence), float(t))


class PrtmLink:
    """The PRTM's end: what the recognizer's connections deliver, validated, to ``messages`` in order.

    ``token`` (None: none) is asked for first on every connection. ``accepts`` is replaced whole
    by the runtime loop (atomic), and every ack carries it."""

    def __init__(self, token: str | None = None):
        self.token = token
        self.messages: queue.Queue[Message] = queue.Queue()
        self.accepts: list[str] = []
        self.malformed = 0
        self._conns: set[socket.socket] = set()  # open now; close() ends them
        self._lock = threading.Lock()

    def pair(self, timeout_s: float = 1.0) -> GestureClient:
        """The recognizer's end of an in-process link: a socket pair, its other end served here."""
        mine, theirs = socket.socketpair()
        threading.Thread(target=self.serve, args=(mine,), name="prtm-link", daemon=True).start()
        theirs.settimeout(timeout_s)
        return GestureClient(theirs, self.token, "the PRTM link")

    def serve(self, conn: socket.socket) -> None:
        """One connection, until it ends, goes silent (its timeout) or sends a line it may not."""
        with self._lock:
            self._conns.add(conn)
        try:
            with conn, conn.makefile("rb") as reader:
                self._lines(conn, reader)
        finally:
            with self._lock:
                self._conns.discard(conn)

    def _lines(self, conn: socket.socket, reader: Any) -> None:
        last_seq, authorised = 0, self.token is None
        while True:
            try:
                line = reader.readline(MAX_LINE + 2)
            except OSError:  # the idle timeout, a reset, close()
                return
            if not line:
                return
            try:
                if not line.endswith(b"\n"):
                    raise ValueError(f"line over {MAX_LINE} bytes")
                if not authorised:
                    self._check_token(line)
                    authorised = True
                    self._reply(conn, {"ok": True})
                    continue
                message = parse(line.strip(), last_seq)
            except ValueError as exc:
                self.malformed += 1
                self._reply(conn, {"error": str(exc)})
                return
            last_seq = message.seq
            self.messages.put(message)
            self._reply(conn, {"ack": message.seq, "accepts": list(self.accepts)})

    def _check_token(self, line: bytes) -> None:
        try:
            given = json.loads(line).get("token")
        except (ValueError, AttributeError, RecursionError):  # not JSON, no object, nested too deep
            given = None
        if not token_ok(given, self.token):
            raise ValueError("token required")

    @staticmethod
    def _reply(conn: socket.socket, data: dict[str, Any]) -> None:
        try:
            conn.sendall((json.dumps(data) + "\n").encode())
        except OSError:
            pass

    def drain(self) -> list[Message]:
        out = []
        while True:
            try:
                out.append(self.messages.get_nowait())
            except queue.Empty:
                return out

    def close(self) -> None:
        """End every open connection."""
        with self._lock:
            conns = list(self._conns)
        for conn in conns:
            try:
                conn.shutdown(socket.SHUT_RDWR)
            except OSError:
                pass


class _Connection(socketserver.BaseRequestHandler):
    server: _TcpServer

    def handle(self) -> None:
        self.server.link.serve(self.request)


class _TcpServer(CappedServer):
    link: PrtmServer


class PrtmServer(PrtmLink):
    """The link over TCP, for a recognizer on another machine (section 3).

    Every connection must send ``token`` first: the one given, or one made for this run
    (``self.token``; tell the recognizer). At most ``max_connections`` at once; one silent for
    ``idle_s`` is closed (the recognizer connects again)."""

    def __init__(self, host: str = "127.0.0.1", port: int = 0, token: str | None = None, *,
                 max_connections: int = 8, idle_s: float = 60.0):
        if token == "":
            raise UserError("the PRTM socket's token must not be empty (give none to have one made)")
        super().__init__(secrets.token_urlsafe(16) if token is None else token)
        self._server = _TcpServer((host, port), _Connection, "the PRTM socket", max_connections, idle_s)
        self._server.link = self
        self.address = self._server.server_address[:2]
        self._server.start("prtm-accept")

    @property
    def refused(self) -> int:
        """Connections closed for the cap or a thread that would not start."""
        return self._server.refused

    def close(self) -> None:
        self._server.stop()
        super().close()


class GestureClient:
    """The recognizer's end: send a gesture, wait for the PRTM's ack (and what it accepts now).

    ``sock`` is connected (see :meth:`connect`, :meth:`PrtmLink.pair`); ``token``, if any, is
    sent first."""

    def __init__(self, sock: socket.socket, token: str | None = None, where: str = "the PRTM"):
        self._sock, self._where = sock, where
        self._reader = sock.makefile("rb")
        self.seq = 0
        if token is not None and "error" in self._request({"token": token}):
            self.close()
            raise UserError(f"{where} refused the token")

    @classmethod
    def connect(cls, host: str, port: int, token: str | None = None, timeout_s: float = 1.0) -> GestureClient:
        """A client of the :class:`PrtmServer` at ``host:port``."""
        try:
            sock = socket.create_connection((host, port), timeout=timeout_s)
        except OSError as exc:
            raise UserError(f"the PRTM at {host}:{port} is unreachable ({exc.strerror or exc})") from None
        return cls(sock, token, f"the PRTM at {host}:{port}")

    def _request(self, data: dict[str, Any]) -> dict[str, Any]:
        try:
            self._sock.sendall((json.dumps(data) + "\n").encode())
            line = self._reader.readline(MAX_LINE + 2)
        except OSError as exc:
            raise UserError(f"{self._where} did not answer ({exc.strerror or exc})") from None
        if not line:
            raise UserError(f"{self._where} closed the link")
        try:
            return dict(json.loads(line))
        except (ValueError, TypeError, RecursionError):
            raise UserError(f"{self._where} sent a reply that is no JSON object") from None

    def send(self, gesture: str, confidence: float, t: float) -> list[str]:
        """Deliver one gesture; the gestures the PRTM accepts after it."""
        self.seq += 1
        reply = self._request({"seq": self.seq, "gesture": gesture, "confidence": round(float(confidence), 6), "t": t})
        if "error" in reply:
            raise UserError(f"{self._where} refused gesture {gesture}: {reply['error']}")
        return list(reply.get("accepts", []))

    def close(self) -> None:
        try:
            self._reader.close()
            self._sock.close()
        except OSError:
            pass
