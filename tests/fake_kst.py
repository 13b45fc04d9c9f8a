"""A stand-in KUKA Sunrise Toolbox server on 127.0.0.1: the protocol ``KstRobot`` speaks.

One client at a time, served in a background thread. Every line it gets lands in
``received``. Behaviour is set by attributes a test may change at any time: ``mode`` ("ok",
"nak", "garbage" or "drop" for the reply to doPTPinJS; "slow" delays every reply by
``delay_s``), ``motion_s`` (between doPTPinJS's two ``done``), ``coalesce`` (both ``done`` in one
packet when ``motion_s`` is 0), ``chunk_bytes`` (send replies in pieces that small,
``chunk_gap_s`` apart), ``stopped_reply`` (a motion cut short by stopMotion ends with
``stopped``, else never). ``halt()`` cuts a motion short as the smartPAD's stop would.
``joints`` is where the robot is; a finished motion updates it. Loopback only, ephemeral port.
"""

from __future__ import annotations

import select
import socket
import threading
import time
from dataclasses import dataclass


def closed_port() -> int:
    """A loopback port where nothing listens, so connecting is refused."""
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def fields(values: tuple[float, ...]) -> str:
    """``v1_v2_..._``, the toolbox's number-list reply."""
    return "".join(f"{v!r}_" for v in values)


@dataclass
class _Reply:
    due: float  # monotonic time to send it
    text: str  # without the final line end
    motion_end: bool = False  # stopMotion cancels it
    joints: tuple[float, ...] | None = None  # where the robot is once it is sent
    drop: bool = False  # close the connection once it is sent


class FakeKstServer:
    """Listens on an ephemeral loopback port and answers like the KST server app."""

    def __init__(self, *, mode: str = "ok", motion_s: float = 0.1, delay_s: float = 0.0, coalesce: bool = False,
                 chunk_bytes: int = 0, chunk_gap_s: float = 0.003, stopped_reply: bool = True,
                 joints: tuple[float, ...] = (0.0,) * 7,
                 eef: tuple[float, ...] = (500.0, 0.0, 600.0, 3.14159, 0.0, 3.14159)) -> None:
        self.mode, self.motion_s, self.delay_s, self.coalesce = mode, motion_s, delay_s, coalesce
        self.chunk_bytes, self.chunk_gap_s, self.stopped_reply = chunk_bytes, chunk_gap_s, stopped_reply
        self.joints, self.eef = joints, eef
        self.received: list[str] = []
        self.rel_vel: float | None = None
        self.hand_guiding = False
        self.connections = 0
        self._target: tuple[float, ...] | None = None
        self._server = socket.socket()
        self._server.bind(("127.0.0.1", 0))
        self._server.listen()
        self._server.settimeout(0.02)
        self.port: int = self._server.getsockname()[1]
        self._closed = threading.Event()
        self._halt = threading.Event()
        self._thread = threading.Thread(target=self._accept, name="fake kst", daemon=True)
        self._thread.start()

    def __enter__(self) -> FakeKstServer:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def close(self) -> None:
        self._closed.set()
        self._server.close()
        self._thread.join(timeout=2.0)

    def halt(self) -> None:
        """End the motion under way with ``stopped``, unasked, as a stop on the smartPAD would."""
        self._halt.set()

    def _accept(self) -> None:
        while not self._closed.is_set():
            try:
                client, _ = self._server.accept()
            except TimeoutError:
                continue
            except OSError:  # the listening socket was closed
                return
            self.connections += 1
            with client:
                client.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
                self._serve(client)

    def _serve(self, client: socket.socket) -> None:
        """Read lines and send the replies due, until the client leaves, says ``end``, or a drop."""
        buf = b""
        outbox: list[_Reply] = []
        while not self._closed.is_set():
            now = time.monotonic()
            if self._halt.is_set():
                self._halt.clear()
                if any(r.motion_end for r in outbox):
                    outbox = [r for r in outbox if not r.motion_end] + [_Reply(now, "stopped")]
            for reply in sorted((r for r in outbox if r.due <= now), key=lambda r: r.due):
                outbox.remove(reply)
                if not self._send(client, reply.text + "\n") or reply.drop:
                    return
                if reply.joints is not None:
                    self.joints = reply.joints
            wait = min([r.due for r in outbox] + [now + 0.01]) - now
            if not select.select([client], [], [], max(wait, 0.0))[0]:
                continue
            try:
                data = client.recv(4096)
            except OSError:
                return
            if not data:
                return
            *lines, buf = (buf + data).split(b"\n")
            for raw in lines:
                line = raw.decode("ascii", errors="replace").strip()
                self.received.append(line)
                if line == "end":
                    return
                outbox += self._answer(line, now + (self.delay_s if self.mode == "slow" else 0.0), outbox)

    def _answer(self, line: str, due: float, outbox: list[_Reply]) -> list[_Reply]:
        head, *args = line.split("_")
        try:
            if head == "jRelVel":
                self.rel_vel = float(args[0])
            elif head == "jp":
                target = tuple(float(a) for a in args if a)
                if len(target) != 7:
                    return [_Reply(due, "nak")]
                self._target = target
        except (ValueError, IndexError):
            return [_Reply(due, "nak")]
        if head in ("jRelVel", "jp"):
            return [_Reply(due, "done")]
        if line == "doPTPinJS":
            if self.mode in ("nak", "garbage"):
                return [_Reply(due, "nak" if self.mode == "nak" else "%%#!")]
            if self.mode == "drop":
                return [_Reply(due, "done", drop=True)]
            if self._target is None:
                return [_Reply(due, "nak")]
            if self.coalesce and self.motion_s == 0:
                return [_Reply(due, "done\ndone", motion_end=True, joints=self._target)]
            return [_Reply(due, "done"), _Reply(due + self.motion_s, "done", motion_end=True, joints=self._target)]
        if line == "stopMotion":
            cut = [r for r in outbox if r.motion_end]
            for reply in cut:
                outbox.remove(reply)
            ended = [_Reply(due, "stopped")] if cut and self.stopped_reply else []
            return ended + [_Reply(due, "done")]
        if line == "getJointsPositions":
            return [_Reply(due, fields(self.joints))]
        if line == "Eef_pos":
            return [_Reply(due, fields(self.eef))]
        if line in ("startHandGuiding", "endHandGuiding"):
            self.hand_guiding = line == "startHandGuiding"
            return [_Reply(due, "done")]
        return [_Reply(due, "nak")]

    def _send(self, client: socket.socket, text: str) -> bool:
        """Send, in ``chunk_bytes`` pieces if set; False if the client has gone."""
        size = self.chunk_bytes or len(text)
        try:
            for start in range(0, len(text), size):
                client.sendall(text[start:start + size].encode())
                if self.chunk_bytes:
                    time.sleep(self.chunk_gap_s)
        except OSError:
            return False
        return True
