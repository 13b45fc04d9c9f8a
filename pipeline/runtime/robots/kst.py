"""A client for the KUKA Sunrise Toolbox (KST) server app on an iiwa's Sunrise cabinet.

Wire protocol: TCP, ASCII lines ending in ``\\n``; a parameterised command is its fields joined
by ``_`` with a trailing ``_``. The commands used here and their replies::

    jRelVel_0.2_                        done            relative joint velocity of PTP motions
    jp_q1_q2_q3_q4_q5_q6_q7_            done            target joints (rad) of the next PTP
    doPTPinJS                           done ... done   accepted; later, the motion ended
                                                        (``stopped`` if stopMotion cut it short)
    getJointsPositions                  q1_..._q7_      joints (rad)
    Eef_pos                             x_y_z_a_b_c_    flange pose (mm, rad)
    startHandGuiding / endHandGuiding   done            hand guiding on / off
    stopMotion                          done            halt now
    end                                                 close the session

The two hand-guiding commands are the toolbox's hand-guiding switch as implemented here (the
test fake speaks the same). Commands go out one at a time, the next once the previous one's
reply is in, so a refused command never lets a later one through: no motion starts at a stale
speed or target, and a failed motion is never resent (the PRTM decides). ``update`` reads what
has arrived without blocking; reply timeouts run on the host's monotonic clock, not the runtime
clock, because they are about the real link.

After a stop or a failure the replies still on their way are unknown (a motion's end may come
as ``done``, ``stopped`` or never; a late reply may still arrive), so the client resynchronises:
it asks ``getJointsPositions`` and skips every line until the joints come back. A stop does
this at once; a failure does it before the next command.
"""

from __future__ import annotations

import math
import socket
import time
from collections import deque

from pipeline.runtime.robots.base import Pose, RobotError, RobotState

_MARKER = "getJointsPositions"  # its reply, seven numbers, cannot be mistaken for any other


def jp_line(joints: tuple[float, ...]) -> str:
    """The toolbox's target-joints command, ``jp_q1_..._q7_`` (rad, repr floats)."""
    return "jp_" + "".join(f"{float(q)!r}_" for q in joints)


def _floats(line: str, n: int) -> tuple[float, ...] | None:
    """The ``n`` finite numbers of a ``v1_v2_..._`` reply, or None if it is not one."""
    fields = line.removesuffix("_").split("_")
    try:
        values = tuple(float(f) for f in fields)
    except ValueError:
        return None
    return values if len(values) == n and all(math.isfinite(v) for v in values) else None


def _reason(exc: BaseException) -> str:
    text = getattr(exc, "strerror", None) or str(exc) or type(exc).__name__
    return " ".join(text.split())


class KstRobot:
    """An iiwa driven through the Sunrise toolbox's joint-space PTP; poses need ``joints``.

    ``state().joints`` is read at connect and after every motion, with the flange pose in
    ``state().extra["eef_mm_rad"]``. A failure stays in ``state()`` until the next ``move_to``.
    """

    def __init__(self, host: str, port: int = 30001, rel_vel: float = 0.2, timeout_s: float = 2.0,
                 name: str = "kst") -> None:
        if not 0.0 < rel_vel <= 1.0:
            raise RobotError(f"robot {name}: rel_vel must be in (0, 1], got {rel_vel}")
        self.host, self.port, self.rel_vel, self.timeout_s, self.name = host, port, float(rel_vel), timeout_s, name
        self._where = f"{host}:{port}"
        self.sent: list[str] = []  # every command line sent, for logs and tests
        self._sock: socket.socket | None = None
        self._motion, self._pose, self._error = "idle", None, None
        self._hand = False
        self._joints: tuple[float, ...] = ()
        self._eef: tuple[float, ...] | None = None
        self._reset_link()

    def _reset_link(self) -> None:
        self._buf = bytearray()  # bytes of a reply not yet complete
        self._todo: deque[str] = deque()  # commands waiting for their turn
        self._pending: str | None = None  # the command whose reply is awaited
        self._deadline: float | None = None  # monotonic time by which that reply must be in
        self._running = False  # doPTPinJS was accepted: its end has no deadline
        self._skipping = False  # replies are out of order until the marker's comes back
        self._marker_sent = False
        self._owed = 0  # joints replies still to come before the marker's, itself included

    # --- the Robot protocol ---------------------------------------------------------------

    def connect(self) -> None:
        """Open the link and read the joints once; blocks up to ``timeout_s`` in all."""
        if self._sock is not None:
            return
        deadline = time.monotonic() + self.timeout_s
        try:
            sock = socket.create_connection((self.host, self.port), timeout=self.timeout_s)
        except OSError as exc:
            raise RobotError(f"KUKA Sunrise server at {self._where} unreachable ({_reason(exc)})") from None
        try:
            joints, rest = self._handshake(sock, deadline)
        except TimeoutError:
            reason = f"no reply within {self.timeout_s:g} s"
        except (OSError, ValueError) as exc:
            reason = _reason(exc)
        else:
            sock.setblocking(False)
            self._reset_link()
            self._sock, self._joints, self._buf = sock, joints, bytearray(rest)
            return
        sock.close()
        raise RobotError(f"KUKA Sunrise server at {self._where} did not answer {_MARKER} ({reason})")

    def move_to(self, pose: Pose) -> None:
        """Queue jRelVel, jp and doPTPinJS; RobotError if the pose has no joints or a motion is under way."""
        if pose.joints is None:
            raise RobotError(
                f"robot {self.name}: pose {pose.name!r} has no joints_deg (the Sunrise toolbox moves in joint space)"
            )
        self._usable()
        if self._motion == "moving":
            raise RobotError(
                f"robot {self.name}: cannot move to {pose.name!r} while moving to {self._pose!r}; stop first"
            )
        self._motion, self._pose, self._error = "moving", pose.name, None
        self._todo.extend((f"jRelVel_{self.rel_vel!r}_", jp_line(pose.joints), "doPTPinJS"))
        self._advance()

    def hand_guiding(self, on: bool) -> None:
        """Queue startHandGuiding or endHandGuiding; ``state().hand_guiding`` follows the robot's reply."""
        self._usable()
        self._todo.append("startHandGuiding" if on else "endHandGuiding")
        self._advance()

    def stop(self) -> None:
        """Send stopMotion now, drop queued commands and resynchronise; a motion under way ends idle."""
        if self._motion in ("moving", "arrived"):
            self._motion = "idle"
        if self._sock is None:
            return
        if self._pending == _MARKER and not self._skipping:
            self._owed += 1  # its reply is now a leftover to skip
        self._todo.clear()
        self._running = False
        self._skipping = self._marker_sent = True
        self._owed += 1
        self._pending, self._deadline = "stopMotion", time.monotonic() + self.timeout_s
        self._send("stopMotion")
        self._send(_MARKER)

    def update(self, now_s: float) -> None:
        """Take the replies that have arrived, check the reply deadline, send the next command."""
        if self._sock is None:
            return
        data, closed = self._receive()
        self._buf += data
        *lines, rest = self._buf.split(b"\n")
        self._buf = bytearray(rest)
        for raw in lines:
            line = raw.decode("ascii", errors="replace").strip()
            if line:
                self._take(line)
        if closed:
            self._lose_link()
            return
        if self._deadline is not None and time.monotonic() >= self._deadline:
            if self._pending == _MARKER and not self._skipping:
                self._owed += 1
            self._fail(f"{self._pending.split('_')[0]}: no reply within {self.timeout_s:g} s")
        self._advance()

    def state(self) -> RobotState:
        return RobotState(
            connected=self._sock is not None, motion=self._motion, pose=self._pose, hand_guiding=self._hand,
            joints=self._joints, error=self._error, extra={"eef_mm_rad": self._eef} if self._eef else {},
        )

    def disconnect(self) -> None:
        """Send ``end`` and close; a motion still under way shows as failed. Never raises."""
        sock, self._sock = self._sock, None
        if sock is None:
            return
        self.sent.append("end")
        try:
            sock.sendall(b"end\n")
        except OSError:
            pass
        sock.close()
        self._reset_link()
        if self._motion == "moving":
            self._motion, self._error = "failed", "disconnected during the motion"

    # --- the exchange ---------------------------------------------------------------------

    def _handshake(self, sock: socket.socket, deadline: float) -> tuple[tuple[float, ...], bytes]:
        """Ask the joints, blocking: proves a KST server listens and gives the start pose."""
        sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        self.sent.append(_MARKER)
        sock.sendall(f"{_MARKER}\n".encode())
        buf = b""
        while b"\n" not in buf:
            sock.settimeout(max(deadline - time.monotonic(), 1e-3))
            data = sock.recv(4096)
            if not data:
                raise ConnectionError("it closed the connection")
            buf += data
        line, _, rest = buf.partition(b"\n")
        text = line.decode("ascii", errors="replace").strip()
        joints = _floats(text, 7)
        if joints is None:
            raise ValueError(f"it answered {text[:40]!r}")
        return joints, rest

    def _usable(self) -> None:
        if self._sock is None:
            raise RobotError(f"KUKA Sunrise server at {self._where}: not connected ({self._error or 'call connect'})")

    def _send(self, line: str) -> None:
        if self._sock is None:
            return
        self.sent.append(line)
        try:
            self._sock.sendall(f"{line}\n".encode("ascii"))
        except OSError:
            self._lose_link()

    def _advance(self) -> None:
        """Send the next command if no reply is awaited; after a failure, the marker first."""
        if self._sock is None or self._pending is not None or not self._todo:
            return
        if self._skipping:
            line, self._owed, self._marker_sent = _MARKER, self._owed + 1, True
        else:
            line = self._todo.popleft()
        self._pending, self._deadline = line, time.monotonic() + self.timeout_s
        self._send(line)

    def _receive(self) -> tuple[bytes, bool]:
        """Everything readable now, and whether the peer closed the link."""
        chunks = []
        while True:
            try:
                data = self._sock.recv(65536)
            except BlockingIOError:
                return b"".join(chunks), False
            except OSError:
                return b"".join(chunks), True
            if not data:
                return b"".join(chunks), True
            chunks.append(data)

    def _take(self, line: str) -> None:
        """One reply line: skip it while resynchronising, else check it against the awaited command."""
        if self._skipping:
            joints = _floats(line, 7)
            if joints is not None and self._owed:
                self._owed -= 1
                self._joints = joints
                if not self._owed and self._marker_sent:  # the marker's reply: back in order
                    self._skipping = self._marker_sent = False
                    self._pending = self._deadline = None
            return
        command = self._pending
        if command is None:
            self._fail(f"unexpected reply {line[:40]!r} with no command outstanding")
            return
        name = command.split("_")[0]
        values = None
        if self._running:  # the end of the motion doPTPinJS started
            ok = line in ("done", "stopped")
        elif command in (_MARKER, "Eef_pos"):
            values = _floats(line, 7 if command == _MARKER else 6)
            ok = values is not None
        else:
            ok = line == "done"
        if not ok:
            self._fail(f"{name} refused by the robot (nak)" if line == "nak"
                       else f"{name}: unexpected reply {line[:40]!r}")
            return
        if self._running:
            self._motion = "arrived" if line == "done" else "idle"
            self._running = False
            self._todo.extend((_MARKER, "Eef_pos"))  # where it really is now
        elif command == "doPTPinJS":  # accepted: the motion's end comes when it comes
            self._running, self._deadline = True, None
            return
        elif command == _MARKER:
            self._joints = values
        elif command == "Eef_pos":
            self._eef = values
        elif command in ("startHandGuiding", "endHandGuiding"):
            self._hand = command == "startHandGuiding"
        self._pending = self._deadline = None

    def _fail(self, error: str) -> None:
        """The motion fails (the first error stays), queued commands go, and the replies are out of order."""
        if self._motion != "failed":
            self._motion, self._error = "failed", error
        self._todo.clear()
        self._pending = self._deadline = None
        self._running = False
        self._skipping, self._marker_sent = True, False

    def _lose_link(self) -> None:
        if self._sock is not None:
            self._sock.close()
            self._sock = None
        self._reset_link()
        self._motion, self._error = "failed", "link lost"
