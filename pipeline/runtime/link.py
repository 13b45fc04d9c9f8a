"""The socket link between the recognizer and the PRTM (section 3: TCP/IP), as JSON lines.

The recognizer sends one line per gesture, ``{"seq": n, "gesture": "SG4", "confidence": 0.97,
"t": 12.34}``, and waits for the PRTM's reply, ``{"ack": n, "accepts": ["SG4", ...]}`` (the
gestures the PRTM acts on now, which the recognizer uses to gate what it sends), or
``{"error": "..."}`` for a line it rejects. The server binds to 127.0.0.1 unless told
otherwise; any other address needs a shared ``token``, which a client sends first as
``{"token": "..."}``. Malformed, oversized (over ``MAX_LINE`` bytes) and out-of-order messages
are counted and answered with an error, never acted on.
"""

from __future__ import annotations

import json
import math
import queue
import socket
import threading
from dataclasses import dataclass
from typing import Any

from pipeline.errors import UserError
from pipeline.runtime.access import check_bind, token_ok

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


class PrtmServer:
    """Accepts recognizer connections; valid messages go to ``messages`` (a queue) in order."""

    def __init__(self, host: str = "127.0.0.1", port: int = 0, token: str | None = None):
        check_bind(host, token, "the PRTM socket")
        self.token = token
        self.messages: queue.Queue[Message] = queue.Queue()
        self.accepts: list[str] = []  # replaced whole by the runtime loop (atomic)
        self.malformed = 0
        self._sock = socket.create_server((host, port))
        self.address = self._sock.getsockname()[:2]
        self._threads: list[threading.Thread] = []
        self._closed = threading.Event()
        self._accept = threading.Thread(target=self._serve, name="prtm-accept", daemon=True)
        self._accept.start()

    def _serve(self) -> None:
        while not self._closed.is_set():
            try:
                conn, _ = self._sock.accept()
            except OSError:
                return
            t = threading.Thread(target=self._client, args=(conn,), name="prtm-client", daemon=True)
            t.start()
            self._threads.append(t)

    def _client(self, conn: socket.socket) -> None:
        with conn, conn.makefile("rb") as reader:
            last_seq = 0
            authorised = self.token is None
            while True:
                try:
                    line = reader.readline(MAX_LINE + 2)
                except OSError:
                    return
                if not line:
                    return
                if not line.endswith(b"\n"):  # oversized: drop the rest of the line
                    self.malformed += 1
                    while line and not line.endswith(b"\n"):
                        line = reader.readline(MAX_LINE + 2)
                    self._reply(conn, {"error": f"line over {MAX_LINE} bytes"})
                    continue
                if not authorised:
                    try:
                        authorised = token_ok(json.loads(line).get("token"), self.token)
                    except (ValueError, AttributeError, RecursionError):
                        authorised = False
                    if not authorised:
                        self.malformed += 1
                        self._reply(conn, {"error": "token required"})
                        return
                    self._reply(conn, {"ok": True})
                    continue
                try:
                    message = parse(line.strip(), last_seq)
                except ValueError as exc:
                    self.malformed += 1
                    self._reply(conn, {"error": str(exc)})
                    continue
                last_seq = message.seq
                self.messages.put(message)
                self._reply(conn, {"ack": message.seq, "accepts": list(self.accepts)})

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
        self._closed.set()
        try:
            self._sock.close()
        except OSError:
            pass


class GestureClient:
    """The recognizer's end: send a gesture, wait for the PRTM's ack (and what it accepts now)."""

    def __init__(self, host: str, port: int, token: str | None = None, timeout_s: float = 1.0):
        try:
            self._sock = socket.create_connection((host, port), timeout=timeout_s)
        except OSError as exc:
            raise UserError(f"the PRTM at {host}:{port} is unreachable ({exc.strerror or exc})") from None
        self._reader = self._sock.makefile("rb")
        self.seq = 0
        if token is not None and "error" in self._request({"token": token}):
            self.close()
            raise UserError(f"the PRTM at {host}:{port} refused the token")

    def _request(self, data: dict[str, Any]) -> dict[str, Any]:
        self._sock.sendall((json.dumps(data) + "\n").encode())
        line = self._reader.readline(MAX_LINE + 2)
        if not line:
            raise UserError("the PRTM closed the link")
        return json.loads(line)

    def send(self, gesture: str, confidence: float, t: float) -> list[str]:
        """Deliver one gesture; the gestures the PRTM accepts after it."""
        self.seq += 1
        reply = self._request({"seq": self.seq, "gesture": gesture, "confidence": round(float(confidence), 6), "t": t})
        if "error" in reply:
            raise UserError(f"the PRTM refused gesture {gesture}: {reply['error']}")
        return list(reply.get("accepts", []))

    def close(self) -> None:
        try:
            self._reader.close()
            self._sock.close()
        except OSError:
            pass
