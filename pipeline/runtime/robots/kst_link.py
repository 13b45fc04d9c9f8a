"""The KUKA client's TCP connection to the KST server app, bounded so that the app can never stall
the live loop: a reader thread turns the bytes that arrive into reply lines, and the loop only
takes the lines already there; a line that cannot go out within ``SEND_S`` ends the connection.

The bounds, and why:

- ``MAX_REPLY`` bytes a line. KST 1.7's longest replies are seven ``Double.toString`` values,
  each followed by ``_`` (``sendJointsPositionsToClient`` and the torque replies in
  ``StateVariablesOfRobot.java``): at most 7 x 25 + 1 = 176 bytes, since a double prints in at
  most 24 characters ("-2.2250738585072014E-308"), one more on older Javas. 1024 leaves over
  five times that.
- ``MAX_UNREAD`` lines waiting. The client has at most one reading and one command outstanding,
  three lines at most (the reading, a PTP's ack and its arrival); 64 unread is a flood.
- ``SEND_S`` for a line to go out. The server reads every line at once in its reader thread, so a
  line the kernel cannot take within 20 ms means the app reads no more.

Breaking a bound ends the connection for good: the reader stops, so memory stays within about
``MAX_UNREAD * MAX_REPLY`` bytes, and ``fault`` says why in words. The KUKA client then holds the
arm by what it can still send and says to restart the app.
"""

from __future__ import annotations

import queue
import select
import socket
import threading
import time

MAX_REPLY = 1024
MAX_UNREAD = 64
SEND_S = 0.02
CLOSED = "the connection closed"
TOO_LONG = f"a reply longer than {MAX_REPLY} bytes, where KST's are under 200"
TOO_MANY = f"more than {MAX_UNREAD} replies unread: the app floods the link"
NOT_SENT = f"a line not sent within {SEND_S * 1e3:g} ms"
_RECV = 4096


class KstLink:
    """One TCP connection to the app: whole reply lines in, lines out. ``fault`` is None while it works."""

    def __init__(self, sock: socket.socket, sent: list[str]) -> None:
        self.sock, self.sent = sock, sent
        self.fault: str | None = None  # why the connection ended
        self.writable = True  # lines can still go out (the app may still act on them)
        self._replies: queue.Queue[str] = queue.Queue(MAX_UNREAD)
        self._lock = threading.Lock()
        sock.settimeout(None)  # the reader blocks until bytes come (no wake-ups); sends never block (see send)
        threading.Thread(target=self._read, name="kst reader", daemon=True).start()

    def send(self, line: str) -> None:
        """Send one line within ``SEND_S``; a line that cannot go out ends the connection (part of it
        may have gone, so nothing after it would be read right)."""
        if not self.writable:
            return
        self.sent.append(line)
        data, deadline = memoryview(f"{line}\n".encode("ascii")), time.monotonic() + SEND_S
        try:
            while data:
                try:
                    data = data[self.sock.send(data, socket.MSG_DONTWAIT):]
                except BlockingIOError:
                    left = deadline - time.monotonic()
                    if left <= 0 or not select.select([], [self.sock], [], left)[1]:
                        self._end(NOT_SENT, writable=False)
                        return
        except OSError:
            self._end(CLOSED, writable=False)

    def lines(self) -> list[str]:
        """The reply lines that have arrived, at once (at most ``MAX_UNREAD``; blank ones dropped)."""
        lines = []
        while True:
            try:
                line = self._replies.get_nowait()
            except queue.Empty:
                return lines
            if line:
                lines.append(line)

    def line(self, deadline: float) -> str:
        """The next reply line by ``deadline`` (monotonic), blocking: for connecting, off the live loop.
        TimeoutError if none comes, ConnectionError once the connection has ended."""
        while True:
            left = deadline - time.monotonic()
            try:
                line = self._replies.get(timeout=min(max(left, 0.0), 0.01))
            except queue.Empty:
                if self.fault is not None:
                    raise ConnectionError(self.fault) from None
                if left <= 0:
                    raise TimeoutError("no reply in time") from None
                continue
            if line:
                return line

    def close(self, farewell: bool) -> None:
        """Send ``end`` first if ``farewell`` and the app can still take it, then close. Never blocks
        beyond one send."""
        if farewell:
            self.send("end")
        self._end("closed by hri", writable=False)
        try:
            self.sock.shutdown(socket.SHUT_RDWR)  # wakes the reader
        except OSError:
            pass
        self.sock.close()

    def _end(self, fault: str, writable: bool) -> None:
        with self._lock:
            if self.fault is None:
                self.fault = fault
            self.writable = self.writable and writable

    def _read(self) -> None:
        """The reader thread: lines into the queue until the connection ends or a bound is broken."""
        rest = b""
        while self.fault is None:
            try:
                data = self.sock.recv(_RECV)
            except OSError:
                data = b""
            if not data:
                self._end(CLOSED, writable=False)
                return
            *lines, rest = (rest + data).split(b"\n")  # rest + data: at most MAX_REPLY + _RECV bytes
            fault = self._queue(lines) or (TOO_LONG if len(rest) > MAX_REPLY else None)
            if fault is not None:
                self._end(fault, writable=True)
                return

    def _queue(self, lines: list[bytes]) -> str | None:
        """Queue complete lines; the bound one of them breaks, if any."""
        for raw in lines:
            if len(raw) > MAX_REPLY:
                return TOO_LONG
            try:
                self._replies.put_nowait(raw.decode("ascii", errors="replace").strip())
            except queue.Full:
                return TOO_MANY
        return None
