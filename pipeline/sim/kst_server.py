"""A stand-in for the KUKA Sunrise Toolbox server app, KST 1.7, on 127.0.0.1: the fake the KUKA
client is tested against (``tests/fake_kst.py``) and measured against (``bench/kst_stop.py``).

It behaves as the published server source does, inconvenient parts included, so a client
tested against it meets what the cell will do. Source: repository
``Modi1987/KST-Kuka-Sunrise-Toolbox``, folder
``KUKA_Sunrise_server_source_code/KST_1.7_iiwa_universal_noFlange_LTS/`` (and, for one helper
that folder lacks, ``KUKA_Sunrise_server_source_code/StringManipulationFunctions.java``):

``BackgroundTask.java`` (``run``, ``updateJointsPositionArray``, ``dataAqcuisitionRequest``,
``getTheJoints``, ``getTheJointsf``, ``sendCommand``), the reader thread:
  - one client: ``accept`` with a 60 s timeout; on timeout the listening socket is closed and
    the app ends. It never accepts again: a client that leaves (``hasNextLine`` false; a cut
    link reads the same, Scanner swallows the IOException) leaves the reader spinning with both
    sockets open, so later connects sit in the kernel backlog, unanswered.
  - every line (``Scanner.nextLine``: ends at ``\\n``, ``\\r\\n``, ``\\r``, U+2028, U+2029,
    U+0085) overwrites the one shared ``daCommand``. The reader itself handles, by prefix and
    in this order: ``jf_`` (joint target ``jpos``, no reply), ``end`` (any line *starting* with
    "end": closes both sockets, ends the app), ``jp_`` (target, ``done``), ``jpJP_`` (target,
    the joints), ``stopDirectServoJoints`` (ends the servo loop, ``done``),
    ``getJointsPositions`` (the joints); other lines wait in ``daCommand`` for the main loop.
  - numbers go through ``StringTokenizer(_)`` (empty fields vanish; only the first 7 are read)
    and ``Double.parseDouble``, uncaught there: a malformed number kills the reader thread
    after the joints before it were stored, and nothing on that connection is read again.
``MatlabToolboxServer.java`` (``run``, ``directServoStartJoints``, ``getTheDisplacment``):
  - the main loop takes ``daCommand`` as soon as it is set (it polls in a busy loop) and
    knows ``startDirectServoJoints`` (``done``, then the servo loop, blocking),
    ``handGuiding`` and ``preciseHandGuiding`` (``done``, bodies commented out), ``doPTPinJS``
    (``done``, a blocking PTP, then ``daCommand`` cleared: lines that came meanwhile are
    dropped), ``jRelVel`` (``done``), ``Eef_pos`` (exact match: the flange pose). The
    "Unrecognized instruction" branch is commented out: an unknown line is never answered.
  - any exception in the main loop clears ``daCommand`` and sends ``nak``: a PTP cut by a
    fault, a bad ``jRelVel`` number, ``startDirectServoJoints`` without the Servoing option.
  - the servo loop sets ``jpos`` to the current joints, then every 1 ms moves each joint by
    ``signum(dj) * 0.07 * (1 - exp(-(dj / 0.0525)**2))`` toward ``jpos``, until the flag is
    cleared (``stopDirectServoJoints`` or ``end``); an exception inside it ends it silently.
  - ``jpos`` starts at zeros and ``jRelVel`` at 0.0 (never set) when the app starts.
``PTPmotionClass.java`` (``PTPmotionJointSpace``): ``ptp(jpos).setJointVelocityRel(jRelVel)``,
  blocking, then ``done``.
``StateVariablesOfRobot.java`` (``sendJointsPositionsToClient``, ``sendEEfPositionToClient``):
  replies are ``Double.toString`` values each followed by ``_``, ended by ``\\n``; the joints
  are the measured ones (not the target); the flange pose is x_y_z (mm) a_b_c (rad).
``StringManipulationFunctions.java`` (``jointRelativeVelocity``): the second ``_`` field.

What the fake adds, since the source leaves it to the robot: a PTP is synchronized, at
constant speed, ``max_k |dq_k| / (jRelVel * MAX_SPEED[k])`` long; a relative speed outside
(0, 1], a target beyond the joint limits or a non-finite one ends it with ``nak`` (the
robot refuses the motion); the servo loop also caps each joint at ``MAX_SPEED`` and treats a
step beyond the limits as a robot-side fault; a stop is instantaneous (no braking ramp).
``MAX_SPEED`` and ``LIMITS`` are the iiwa 7 R800's (:mod:`pipeline.runtime.robots.sim`).
Numbers: replies use the shortest round-trip digits (as Java 19+; older Javas sometimes print
one digit more). Lines are decoded as UTF-8. Commands the real server knows but the fake does
not implement are recorded in ``unsupported`` and get no reply.

Faults it plays on request, for the tests: a robot-side fault (``fault``), a cut link
(``drop``), late replies (``delay_s``), replies sent a byte at a time (``drip_s``), unasked text
(``inject``) and a flood of bytes (``flood``).
"""

from __future__ import annotations

import codecs
import math
import queue
import re
import socket
import threading
import time
from collections.abc import Iterable
from dataclasses import dataclass, field
from decimal import Decimal

from pipeline.runtime.robots.sim import LIMITS, MAX_SPEED, SimRobot

SOURCE_TICK_S = 0.001  # the real servo loop's Thread.sleep(1)
_DISP_MAX = 0.07  # getTheDisplacment's a: the most a joint moves in one tick (rad)
_DISP_WIDTH = 0.75 * _DISP_MAX  # its b
_LINE_END = re.compile("\r\n|[\n\r\u2028\u2029\u0085]")
_JAVA_DOUBLE = re.compile(
    r"[+-]?(NaN|Infinity|((\d+\.?\d*|\.\d+)([eE][+-]?\d+)?"
    r"|0[xX]([0-9a-fA-F]+\.?[0-9a-fA-F]*|\.[0-9a-fA-F]+)[pP][+-]?\d+)[fFdD]?)"
)

# The reader thread's commands (BackgroundTask.run), by prefix, first match wins.
_READER = (
    ("jf_", "jf"), ("end", "end"), ("jp_", "jp"), ("jpJP_", "jpJP"),
    ("stopDirectServoJoints", "stop_servo"), ("getJointsPositions", "get_joints"),
)
_READER_UNSUPPORTED = (
    "jpExT_", "jpMT_", "jpEEfP_", "jpEEfFrelEEF_", "velJDC_", "velJDCExT_", "velJDCMT_", "velJDCEEfP_",
    "velJDCJP_", "cArtixanPosition", "DcSeCar_", "DcSeCarExT_", "DcSeCarMT_", "DcSeCarEEfP_", "DcSeCarJP_",
    "DcSeCarEEfFrelEEF_", "blueOn", "blueOff", "pin1on", "pin1off", "pin11on", "pin11off", "pin2on",
    "pin2off", "pin12on", "pin12off", "getPin10", "getPin16", "getPin13", "getPin3", "getPin4",
)
# The main loop's commands (MatlabToolboxServer.run), by prefix, first match wins.
_MAIN = (
    ("startDirectServoJoints", "servo"), ("handGuiding", "ack"), ("preciseHandGuiding", "ack"),
    ("doPTPinJS", "ptp"), ("jRelVel", "rel_vel"),
)
_MAIN_UNSUPPORTED = (
    "TFtrans", "stDcEEf_", "stVelDcJoint_", "startSmartImpedneceJoints", "doPTPinCSRelEEF", "doPTPinCSRelBase",
    "doPTPinCSCircle1", "doPTPinCS", "doPTP!inJS", "doPTP!inCS", "doPTP!CSCircle1", "Torques_ext_J", "Torques_m_J",
)
_MAIN_EXACT = {"Eef_pos": "eef", "Eef_force": "unsupported", "Eef_moment": "unsupported"}


def closed_port() -> int:
    """A loopback port where nothing listens, so connecting is refused."""
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def java_double(x: float) -> str:
    """``Double.toString(x)``: decimal for 1e-3 <= |x| < 1e7, else ``d.dddE[-]n``; always a digit after the point."""
    if math.isnan(x):
        return "NaN"
    if math.isinf(x):
        return "Infinity" if x > 0 else "-Infinity"
    sign = "-" if math.copysign(1.0, x) < 0 else ""
    if x == 0:
        return sign + "0.0"
    _, digit_tuple, exponent = Decimal(repr(abs(float(x)))).as_tuple()
    digits = "".join(map(str, digit_tuple)).rstrip("0")
    point = len(digit_tuple) + int(exponent)  # digits before the decimal point
    if 1e-3 <= abs(x) < 1e7:
        if point <= 0:
            return f"{sign}0.{'0' * -point}{digits}"
        whole = digits[:point].ljust(point, "0")
        return f"{sign}{whole}.{digits[point:] or '0'}"
    return f"{sign}{digits[0]}.{digits[1:] or '0'}E{point - 1}"


def java_parse_double(text: str) -> float:
    """``Double.parseDouble(text)``; ValueError where Java throws NumberFormatException (e.g. "inf", "nan")."""
    s = text.strip("".join(map(chr, range(33))))  # Java trims every char <= ' '
    if not _JAVA_DOUBLE.fullmatch(s):
        raise ValueError(f"not a Java double: {text!r}")
    if s.endswith(("NaN", "Infinity")):
        return float(s.replace("Infinity", "inf"))
    body = s[:-1] if s[-1] in "fFdD" else s
    return float.fromhex(body) if "x" in body.lower() else float(body)


def fields(values: tuple[float, ...]) -> str:
    """``v1_v2_..._``, the toolbox's number-list reply (``Double.toString`` each)."""
    return "".join(f"{java_double(v)}_" for v in values)


def _displacement(dj: float) -> float:
    """``getTheDisplacment``: how far the servo loop moves a joint ``dj`` from its target in one tick."""
    return math.copysign(_DISP_MAX * (1.0 - math.exp(-((dj / _DISP_WIDTH) ** 2))), dj) if dj else 0.0


def _kind(line: str, table: tuple[tuple[str, str], ...], unsupported: tuple[str, ...]) -> str | None:
    """The kind of the first prefix in ``table`` that ``line`` starts with, else "unsupported" or None."""
    for prefix, kind in table:
        if line.startswith(prefix):
            return kind
    return "unsupported" if line.startswith(unsupported) else None


def _main_kind(line: str) -> str | None:
    """What the main loop does with ``line`` (None: nothing, it stays in ``daCommand``)."""
    return _MAIN_EXACT.get(line) or _kind(line, _MAIN, _MAIN_UNSUPPORTED)


def _in_limits(q: list[float] | tuple[float, ...]) -> bool:
    """Finite and within the R800's joint limits: what the robot accepts as a destination."""
    return all(math.isfinite(v) and abs(v) <= limit for v, limit in zip(q, LIMITS))


@dataclass
class _Life:
    """One run of the app, from its start (or restart) to its end."""

    listener: socket.socket
    killed: threading.Event = field(default_factory=threading.Event)
    client: socket.socket | None = None
    outbox: queue.Queue = field(default_factory=queue.Queue)  # (due, bytes), sent in order
    send_lock: threading.Lock = field(default_factory=threading.Lock)
    threads: list[threading.Thread] = field(default_factory=list)


class FakeKstServer:
    """The KST 1.7 server app on a loopback port; see the module docstring for what it does."""

    def __init__(self, *, servoing: bool = True, joints: tuple[float, ...] = (0.0,) * 7,
                 accept_timeout_s: float = 60.0, cycle_s: float = 0.005, delay_s: float = 0.0,
                 drip_s: float = 0.0, port: int = 0) -> None:
        self.servoing, self.accept_timeout_s, self.cycle_s, self.delay_s = servoing, accept_timeout_s, cycle_s, delay_s
        self.drip_s = drip_s  # > 0: each reply goes out a byte at a time, drip_s apart
        self.flood_at: float | None = None  # time.monotonic() of a flood's first byte
        self.received: list[str] = []
        self.unknown: list[str] = []
        self.unsupported: list[str] = []
        self.lost: list[str] = []
        self.trajectory: list[tuple[float, tuple[float, ...]]] = []
        self.connections = 0
        self.port = port
        self._cond = threading.Condition()
        self._q = tuple(float(v) for v in joints)
        self._sim: SimRobot | None = None  # for Eef_pos's forward kinematics, made on first use
        self._life: _Life | None = None
        self._start()

    # -- the API -------------------------------------------------------------------------------

    @property
    def joints(self) -> tuple[float, ...]:
        with self._cond:
            return self._q

    @joints.setter
    def joints(self, q: tuple[float, ...]) -> None:
        with self._cond:
            if self.mode != "idle":
                raise RuntimeError(f"the fake arm is in {self.mode}; set its joints when idle")
            self._q = tuple(float(v) for v in q)

    def last_moved(self) -> float | None:
        """``time.monotonic()`` of the last cycle the arm changed position; None if it never moved."""
        with self._cond:
            return self.trajectory[-1][0] if self.trajectory else None

    def fault(self) -> None:
        """A robot-side fault now (e.g. a Sunrise safety stop): a PTP ends with ``nak``, the servo loop silently."""
        with self._cond:
            self._fault = self.mode != "idle"

    def drop(self) -> None:
        """Cut the link to the accepted client (none yet: nothing); the app then behaves as after a client left."""
        client = self._life.client if self._life is not None else None
        if client is not None:
            _shut(client)

    def inject(self, text: str) -> None:
        """Write ``text`` to the client now, unasked (line noise)."""
        life = self._life
        if life is not None:
            with life.send_lock:
                if life.client is not None:
                    life.client.sendall(text.encode())

    def flood(self, chunks: Iterable[bytes]) -> None:
        """Send ``chunks`` to the client from a thread of its own, as fast as it takes them, and
        no reply meanwhile (an app or a line gone wrong: KST itself never does this). Returns at once."""
        life = self._life
        if life is None:
            return

        def send() -> None:
            with life.send_lock:
                self.flood_at = time.monotonic()
                for chunk in chunks:
                    while True:
                        try:
                            life.client.sendall(chunk)
                            break
                        except TimeoutError:  # the client reads no more; some of the chunk may have gone
                            if life.killed.is_set():
                                return
                        except (OSError, AttributeError):  # the client has gone
                            return

        thread = threading.Thread(target=send, name="fake kst flood", daemon=True)
        life.threads.append(thread)
        thread.start()

    def stop_app(self) -> None:
        """Stop the app as the smartPAD does: the motion stops, both sockets close, connects are refused."""
        life, self._life = self._life, None
        if life is None:
            return
        life.killed.set()
        with self._cond:
            self._cond.notify_all()
        if life.client is not None:
            _shut(life.client)
        for thread in life.threads:
            thread.join(timeout=5.0)
        for sock in (life.client, life.listener):
            if sock is not None:
                sock.close()
        with self._cond:
            self.mode, self.ended = "idle", True

    def restart(self) -> None:
        """Start the app again on the same port: a new single-client life (the arm stays where it is)."""
        self.stop_app()
        self._start()

    def close(self) -> None:
        self.stop_app()
        if self._sim is not None:
            self._sim.disconnect()

    def __enter__(self) -> FakeKstServer:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    # -- one life of the app -------------------------------------------------------------------

    def _start(self) -> None:
        """``initialize``: fresh variables and a listening socket; then the reader, main loop and sender."""
        listener = socket.socket()
        listener.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        listener.bind(("127.0.0.1", self.port))
        listener.listen(8)
        self.port = listener.getsockname()[1]
        life = _Life(listener)
        with self._cond:
            self._slot, self._pending = "", False  # daCommand, and whether the main loop has yet to take it
            self._jpos = [0.0] * 7
            self.rel_vel: float | None = None
            self._servo_flag = self._terminate = self._fault = False
            self.mode, self.ended = "idle", False
        for target in (self._reader, self._main, self._sender):
            life.threads.append(threading.Thread(target=target, args=(life,), name=f"fake kst {target.__name__}",
                                                 daemon=True))
        self._life = life
        for thread in life.threads:
            thread.start()

    def _reply(self, life: _Life, text: str) -> None:
        """``sendCommand``: queue ``text`` plus ``\\n``, due after ``delay_s``. Caller holds the lock."""
        life.outbox.put((time.monotonic() + self.delay_s, (text + "\n").encode("ascii")))

    def _sender(self, life: _Life) -> None:
        while not life.killed.is_set():
            try:
                due, data = life.outbox.get(timeout=0.05)
            except queue.Empty:
                continue
            if life.killed.wait(max(0.0, due - time.monotonic())):
                return
            with life.send_lock:
                try:
                    for part in [data[i:i + 1] for i in range(len(data))] if self.drip_s else [data]:
                        if life.client is None:
                            break
                        life.client.sendall(part)
                        if self.drip_s and life.killed.wait(self.drip_s):
                            break
                except OSError:  # the client has gone: sendCommand's write fails and returns false
                    pass

    def _reader(self, life: _Life) -> None:
        """``BackgroundTask.run``: accept one client within the timeout, then read its lines."""
        deadline = time.monotonic() + self.accept_timeout_s
        while True:
            left = deadline - time.monotonic()
            if left <= 0:
                life.listener.close()
                with self._cond:
                    self._terminate = True
                    self._cond.notify_all()
                return
            life.listener.settimeout(min(left, 0.05))
            try:
                client, _ = life.listener.accept()
                break
            except TimeoutError:
                if life.killed.is_set():
                    return
            except OSError:
                return
        client.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        client.settimeout(0.05)
        with self._cond:
            life.client = client
            self.connections += 1
        decoder = codecs.getincrementaldecoder("utf-8")(errors="replace")
        buffer = ""
        while not life.killed.is_set():
            try:
                data = client.recv(4096)
            except TimeoutError:
                continue
            except OSError:
                data = b""
            buffer += decoder.decode(data, final=not data)
            held = "\r" if data and buffer.endswith("\r") else ""  # maybe the start of "\r\n": wait
            lines = _LINE_END.split(buffer.removesuffix(held) if held else buffer)
            buffer = lines.pop() + held
            if not data and buffer:  # Scanner gives the unterminated rest at the end of input
                lines.append(buffer)
            with self._cond:
                for line in lines:
                    if not self._read_line(life, line):
                        return
                self._cond.notify_all()
            if not data:
                return  # the client left: the reader spins on, reading nothing; sockets stay open

    def _read_line(self, life: _Life, line: str) -> bool:
        """Handle one line as the reader thread does; False once the reader is gone. Caller holds the lock."""
        self.received.append(line)
        if self._pending and _main_kind(self._slot) is not None:
            self.lost.append(self._slot)  # overwritten before the main loop took it
        self._slot, self._pending = line, True
        kind = _kind(line, _READER, _READER_UNSUPPORTED)
        if kind is None:
            if _main_kind(line) is None:
                self.unknown.append(line)
            elif _main_kind(line) == "unsupported":
                self.unsupported.append(line)
            return True  # it waits in daCommand for the main loop
        self._slot, self._pending = "", False
        if kind == "unsupported":
            self.unsupported.append(line)
        elif kind == "end":
            self._servo_flag, self._terminate = False, True
            self._cond.notify_all()
            with life.send_lock:  # sendCommand on a closed socket sends nothing
                life.client.close()
                life.client = None
            life.listener.close()
            return False
        elif kind == "stop_servo":
            self._servo_flag = False
            self._reply(life, "done")
        elif kind == "get_joints":
            self._reply(life, fields(self._q))
        else:  # jf, jp, jpJP: the joint target
            for j, token in enumerate([t for t in line.split("_") if t][1:8]):
                try:
                    self._jpos[j] = java_parse_double(token)
                except ValueError:
                    return False  # an uncaught NumberFormatException: the reader thread dies
            if kind != "jf":
                self._reply(life, "done" if kind == "jp" else fields(self._q))
        return True

    def _main(self, life: _Life) -> None:
        """``MatlabToolboxServer.run``: take each command from ``daCommand`` until the app ends."""
        while True:
            with self._cond:
                while not (life.killed.is_set() or self._terminate or self._pending):
                    self._cond.wait(0.05)
                if life.killed.is_set():
                    return
                if self._terminate:
                    self.ended = True
                    return
                command, self._pending = self._slot, False
                kind = _main_kind(command)
                if kind in ("ack", "unsupported", "rel_vel"):
                    self._slot = ""
                if kind == "ack":
                    self._reply(life, "done")
                elif kind == "rel_vel":
                    self._set_rel_vel(life, command)
            if kind == "ptp":
                self._ptp(life)
            elif kind == "servo":
                self._servo(life)
            elif kind == "eef":
                self._eef(life)

    def _set_rel_vel(self, life: _Life, command: str) -> None:
        """``jRelVel``: its second field, else ``nak`` (the main loop's catch). Caller holds the lock."""
        tokens = [t for t in command.split("_") if t]
        try:
            self.rel_vel = java_parse_double(tokens[1] if len(tokens) > 1 else tokens[0])
        except ValueError:
            self._reply(life, "nak")
            return
        self._reply(life, "done")

    def _clear_slot(self) -> None:
        """``daCommand = ""`` after a motion or reply: a command that came meanwhile is lost. Caller holds the lock."""
        if self._pending and _main_kind(self._slot) is not None:
            self.lost.append(self._slot)
        self._slot, self._pending = "", False

    def _eef(self, life: _Life) -> None:
        """``Eef_pos``: the flange pose, x y z in mm and A B C (about z, y', x'') in rad."""
        with self._cond:
            q = self._q
        if self._sim is None:
            self._sim = SimRobot()
            self._sim.connect()
        position, rpy = self._sim.forward(q)
        with self._cond:
            self._reply(life, fields(tuple(1000.0 * v for v in position) + (rpy[2], rpy[1], rpy[0])))
            self._clear_slot()

    def _ptp(self, life: _Life) -> None:
        """``doPTPinJS``: ``done``, a blocking synchronized PTP to ``jpos``, ``done`` (or ``nak``), then clear."""
        with self._cond:
            self._reply(life, "done")
            start, target, rel = self._q, tuple(self._jpos), self.rel_vel
            if rel is None or not 0 < rel <= 1 or not _in_limits(target):
                self._reply(life, "nak")
                self._clear_slot()
                return
            duration = max(abs(b - a) / (rel * float(s)) for a, b, s in zip(start, target, MAX_SPEED))
            self.mode, self._fault, t0 = "ptp", False, time.monotonic()
        while True:
            killed = duration > 0 and life.killed.wait(self.cycle_s)
            with self._cond:
                if killed:
                    return
                if self._fault:
                    self.mode, self._fault = "idle", False
                    self._reply(life, "nak")
                    self._clear_slot()
                    return
                now = time.monotonic()
                s = min(1.0, (now - t0) / duration) if duration > 0 else 1.0
                self._move(now, tuple(a + s * (b - a) for a, b in zip(start, target)))
                if s >= 1.0:
                    self.mode = "idle"
                    self._reply(life, "done")
                    self._clear_slot()
                    return

    def _servo(self, life: _Life) -> None:
        """``startDirectServoJoints``: ``done``, then follow ``jpos`` every tick until the flag is cleared."""
        with self._cond:
            self._servo_flag = True
            self._reply(life, "done")
            self._clear_slot()
            self._jpos = list(self._q)
            if not self.servoing:  # moveAsync(DirectServo) throws: the main loop's catch
                self._reply(life, "nak")
                self._clear_slot()
                return
            self.mode, self._fault, last = "servo", False, time.monotonic()
        while True:
            killed = life.killed.wait(self.cycle_s)
            with self._cond:
                if killed:
                    return
                if not self._servo_flag or self._fault:
                    self.mode, self._fault = "idle", False
                    return
                now = time.monotonic()
                q = self._servo_step(now - last)
                last = now
                if not _in_limits(q):  # the robot rejects the destination: an exception, caught silently
                    self.mode = "idle"
                    return
                self._move(now, q)

    def _servo_step(self, elapsed_s: float) -> tuple[float, ...]:
        """The joints after ``elapsed_s`` of 1 ms ticks toward ``jpos``, each capped at ``MAX_SPEED``."""
        ticks = max(1, round(elapsed_s / SOURCE_TICK_S))
        q = list(self._q)
        for _ in range(ticks):
            for k, (target, speed) in enumerate(zip(self._jpos, MAX_SPEED)):
                cap = float(speed) * elapsed_s / ticks
                q[k] += max(-cap, min(cap, _displacement(target - q[k])))
        return tuple(q)

    def _move(self, now: float, q: tuple[float, ...]) -> None:
        """The arm is at ``q`` at ``now``; a change is logged in ``trajectory``. Caller holds the lock."""
        if q != self._q:
            self._q = q
            self.trajectory.append((now, q))


def _shut(sock: socket.socket) -> None:
    """Shut both directions (wakes a thread blocked on it); it may already be closed."""
    try:
        sock.shutdown(socket.SHUT_RDWR)
    except OSError:
        pass
