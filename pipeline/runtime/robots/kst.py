"""A client for the KUKA Sunrise Toolbox (KST 1.7) server app on an iiwa's Sunrise cabinet.

The server (``MatlabToolboxServer.java`` and ``BackgroundTask.java`` in
Modi1987/KST-Kuka-Sunrise-Toolbox, ``KST_1.7_iiwa_universal_noFlange_LTS``) has two threads and one
command slot. Its reader thread takes every line and answers a few itself at once: ``jf_q1_…_q7_``
(the servo target, no reply), ``jp_…`` (the target, ``done``), ``getJointsPositions`` (the joints,
``q1_…_q7_``), ``stopDirectServoJoints`` (``done``) and ``end``. Every other line waits in the slot
for the main loop, which the next line overwrites, and which a blocking motion holds: ``doPTPinJS``
acks ``done``, moves, says ``done`` on arrival and then clears the slot, so lines sent meanwhile are
lost. ``startDirectServoJoints`` acks ``done`` and runs a servo loop that follows the streamed
target until ``stopDirectServoJoints``; it is the only way to halt the arm mid-motion. Unknown
lines get no answer. The app serves one client and ends when it sends ``end``; after a lost link
it must be restarted on the smartPAD.

So this client sends nothing but those commands, never a second line while a main-loop command is
unanswered, and moves in one of two modes, chosen at connect:

- ``servo`` (the cabinet has the Sunrise.Servoing option): the trajectory
  (:mod:`~pipeline.runtime.robots.trajectory`, at ``rel_vel``, within the joint speed and
  acceleration limits) is planned here and streamed as ``jf_`` setpoints, one per
  ``stream_s`` at most, with a ``getJointsPositions`` reading outstanding at all times. A stop
  makes the latest reading the target, then sends ``stopDirectServoJoints``.
- ``ptp`` (no servoing: ``startDirectServoJoints`` is refused or unanswered): the same trajectory
  cut into joint PTPs of at most ``segment_s`` of motion each; a stop takes effect at the end of
  the segment under way.

Either way a stop is confirmed by joint readings (two in a row ``still_rad`` apart at most, after
the server acknowledged the stop), and an arrival by the readings reaching the target. Every reply
has a deadline on the host's monotonic clock: ``timeout_s``, and for a PTP's arrival its segment's
``segment_s`` more. The socket is read by the link's own thread (:mod:`.kst_link`, which bounds a
reply's length, the replies waiting and each send), so ``update``, ``state`` and ``stop`` only
take what has arrived and never wait on the network. A lost link is final for that app: the arm
is held by what can still be sent, the state says why and to restart the app on the smartPAD,
and ``update`` tries a new connection every ``reconnect_s``, which counts only once the app
answers ``getJointsPositions`` again (an app that lost its client still accepts TCP connections
and never answers them).
"""

from __future__ import annotations

import math
import socket
import time
from concurrent.futures import Future, ThreadPoolExecutor
from dataclasses import dataclass, field

import numpy as np

from pipeline.runtime.robots.base import Pose, RobotError, RobotState
from pipeline.runtime.robots.kst_link import CLOSED, KstLink
from pipeline.runtime.robots.trajectory import MAX_SPEED, Follower, JointPath

MODES = ("auto", "servo", "ptp")
#: What each mode means for the worker, as ``hri deploy`` says it.
MODE_TEXT = {"servo": "servo (DirectServo: the trajectory is streamed and a Stop holds the arm at once)",
             "ptp": "ptp (no DirectServo: PTP segments of at most 0.1 s; a Stop takes effect when the segment under way ends)"}
RESTART = "restart the KST application on the smartPAD; hri connects again when it answers"
_JOINTS = "getJointsPositions"
_ARRIVED = "doPTPinJS (arrival)"  # the second ``done`` of a PTP, due once its segment has been moved
_LAG_S = 0.1  # how far a reading may trail the streamed setpoint: a setpoint, a reading, a pass


def joints_line(head: str, joints: tuple[float, ...] | np.ndarray) -> str:
    """A joint-target command, ``jf_q1_..._q7_`` or ``jp_...`` (rad, repr floats)."""
    return head + "_" + "".join(f"{float(q)!r}_" for q in joints)


def _floats(line: str, n: int) -> tuple[float, ...] | None:
    """The ``n`` finite numbers of a ``v1_v2_..._`` reply, or None if it is not one."""
    fields = line.removesuffix("_").split("_")
    try:
        values = tuple(float(f) for f in fields)
    except ValueError:
        return None
    return values if len(values) == n and all(math.isfinite(v) for v in values) else None


def _name(command: str) -> str:
    """A command as an error names it: ``jp_0.1_…`` is ``jp``, a PTP's arrival ``doPTPinJS``."""
    return command.split("_")[0].split(" ")[0]


def _reason(exc: BaseException) -> str:
    text = getattr(exc, "strerror", None) or str(exc) or type(exc).__name__
    return " ".join(text.split())


@dataclass
class _Motion:
    """A motion under way: its path, phase and what its replies owe."""

    pose: str
    follower: Follower
    phase: str  # servo: starting, streaming, settling, finishing; ptp: segment
    segments: list[np.ndarray] = field(default_factory=list)  # ptp: the targets still to go
    stop: bool = False  # a stop was asked while a reply it must not overtake was awaited
    last_setpoint: float = -math.inf  # monotonic time of the last jf_
    last_step: float | None = None  # monotonic time the follower last advanced
    settle_by: float | None = None  # servo: the path has ended; the readings must reach the target by then


class KstRobot:
    """An iiwa behind the KST 1.7 server; poses need ``joints``. See the module docstring."""

    def __init__(self, host: str, port: int = 30001, rel_vel: float = 0.2, *, mode: str = "auto",
                 timeout_s: float = 2.0, stream_s: float = 0.02, segment_s: float = 0.1,
                 reconnect_s: float = 2.0, probe_s: float = 0.3, arrive_rad: float = 1e-3,
                 still_rad: float = 1e-4, follow_rad: float = 0.05, name: str = "kst") -> None:
        if not 0.0 < rel_vel <= 1.0:
            raise RobotError(f"robot {name}: rel_vel must be in (0, 1], got {rel_vel}")
        if mode not in MODES:
            raise RobotError(f"robot {name}: mode must be one of {', '.join(MODES)}, got {mode!r}")
        self.host, self.port, self.rel_vel, self.name = host, port, float(rel_vel), name
        self.mode, self.timeout_s, self.stream_s, self.segment_s = mode, timeout_s, stream_s, segment_s
        self.reconnect_s, self.probe_s = reconnect_s, probe_s
        self.arrive_rad, self.still_rad, self.follow_rad = arrive_rad, still_rad, follow_rad
        self._where = f"{host}:{port}"
        self.sent: list[str] = []  # every line sent, for logs and tests
        self.speed_limit = math.inf  # m/s at the arm's fastest point, set by the speed-and-separation monitor
        self._link: KstLink | None = None
        self._status, self._pose, self._error = "idle", None, None
        self._joints: tuple[float, ...] = ()
        self._reading_at = -math.inf  # monotonic time of the newest joint reading
        self._motion: _Motion | None = None
        self._done: tuple[str, float | None] | None = None  # the command whose ``done`` is awaited, its deadline
        self._asked: list[float] = []  # when each outstanding getJointsPositions was sent
        self._stopping: dict | None = None  # a stop being confirmed: readings seen, deadline
        self._lost_at: float | None = None  # monotonic time the link was lost or last tried
        self._redial: Future | None = None  # a new connection being tried in the background
        self._dialer: ThreadPoolExecutor | None = None

    # --- the Robot protocol ---------------------------------------------------------------

    def connect(self) -> None:
        """Open the link, read the joints and find the motion mode; blocks up to a few ``timeout_s``."""
        if self._link is not None:
            return
        self._adopt(*_dial(self.host, self.port, self.timeout_s, self.sent))
        if self.mode == "auto":
            self.mode = self._probe_servo()

    def move_to(self, pose: Pose) -> None:
        """Plan the path to the pose's joints from the latest reading and start it."""
        if pose.joints is None:
            raise RobotError(f"robot {self.name}: pose {pose.name!r} has no joints_deg (KST moves in joint space)")
        self._usable()
        if self._status in ("moving", "stopping") or self._done is not None:
            if self._status not in ("moving", "stopping") and self._done[1] is None:  # a late reply: stop cannot help
                raise RobotError(f"robot {self.name}: cannot move to {pose.name!r}: {_name(self._done[0])} never answered; "
                                 "check the arm on the smartPAD, or restart the KST application")
            doing = self._status if self._status in ("moving", "stopping") else f"waiting for {self._done[0]}"
            raise RobotError(f"robot {self.name}: cannot move to {pose.name!r} while {doing}; stop first")
        path = JointPath.plan(np.array(self._joints), np.array(pose.joints), self.rel_vel)
        self._status, self._pose, self._error = "moving", pose.name, None
        if self.mode == "servo":
            self._motion = _Motion(pose.name, Follower(path), "starting")
            self._main("startDirectServoJoints")
        else:
            self._motion = _Motion(pose.name, Follower(path), "segment", self._segments(path))
            self._main(f"jRelVel_{self.rel_vel!r}_")

    def hand_guiding(self, on: bool) -> None:
        """KST 1.7 has no hand guiding: its ``handGuiding`` acks and does nothing. Refused in one line
        (switching it off has nothing to end)."""
        if on:
            raise RobotError("hand guiding is not available through KST 1.7 (its handGuiding command does nothing); "
                         "use the smartPAD's hand guiding")

    def stop(self) -> None:
        """Hold the arm now and confirm it by readings; safe at any time."""
        m = self._motion
        if m is None or self._link is None or self._status == "stopping":
            return
        self._status = "stopping"
        if self.mode == "ptp":
            m.segments.clear()  # the segment under way cannot be cut: the stop comes at its end
            if self._done is None:
                self._confirm_stop()
        elif self._done is not None and self._done[0] == "startDirectServoJoints":
            m.stop = True  # a line now could overwrite the start in the server's slot: hold on its ack
        elif m.phase in ("streaming", "settling"):
            self._hold()

    def update(self, now_s: float) -> None:
        """Read the replies, check deadlines, stream the next setpoint or segment; reconnect when lost."""
        if self._link is None:
            self._try_reconnect()
            return
        now = time.monotonic()
        for line in self._link.lines():
            self._take(line, now)
        if self._link.fault is not None:
            self._lose_link()
            return
        if self._done is not None and self._done[1] is not None and now >= self._done[1]:
            command = self._done[0]
            self._done = (command, None)  # late is failed once; a reply still coming is consumed
            self._fail(f"doPTPinJS: no arrival within {self.segment_s + self.timeout_s:g} s (the app waits for the arm: "
                       "check it on the smartPAD, or restart the KST application)" if command == _ARRIVED
                       else f"{_name(command)}: no reply within {self.timeout_s:g} s")
        if self._asked and now - self._asked[0] >= self.timeout_s:
            self._asked = []
            self._fail(f"{_JOINTS}: no reply within {self.timeout_s:g} s")
        self._drive(now)

    def state(self) -> RobotState:
        return RobotState(connected=self._link is not None, motion=self._status, pose=self._pose,
                          joints=self._joints, error=self._error, extra={"mode": MODE_TEXT.get(self.mode, self.mode)})

    def disconnect(self) -> None:
        """Confirm a stop under way (up to ``timeout_s``), then send ``end`` and close. Never raises."""
        if self._dialer is not None:
            if self._redial is not None:
                self._redial.add_done_callback(_discard)
            self._dialer.shutdown(wait=False, cancel_futures=True)
            self._dialer, self._redial = None, None
        if self._link is None:
            return
        deadline = time.monotonic() + self.timeout_s
        while self._status == "stopping" and self._link is not None and time.monotonic() < deadline:
            self.update(0.0)
            time.sleep(0.002)
        if self._link is not None:
            self._link.close(farewell=True)
            self._link = None
        if self._status in ("moving", "stopping"):
            self._status, self._error = "failed", "disconnected before the arm was confirmed still"
        self._motion = None

    # --- connecting -----------------------------------------------------------------------

    def _adopt(self, link: KstLink, joints: tuple[float, ...]) -> None:
        self._link, self._joints, self._reading_at = link, joints, time.monotonic()
        self._status, self._error = "idle", None

    def _probe_servo(self) -> str:
        """``servo`` if the app starts a DirectServo motion (which holds the arm where it is) and no
        ``nak`` follows within ``probe_s``, else ``ptp``; the servo loop is ended again either way."""
        link = self._link
        try:
            link.send("startDirectServoJoints")
            try:
                first = link.line(time.monotonic() + self.timeout_s)
            except TimeoutError:
                return "ptp"  # unanswered: this app has no DirectServo
            refused = first != "done"
            try:
                refused = link.line(time.monotonic() + self.probe_s) == "nak" or refused
            except TimeoutError:
                pass
            link.send("stopDirectServoJoints")
            line = link.line(time.monotonic() + self.timeout_s)
            if line != "done":
                raise RobotError(f"KUKA Sunrise server at {self._where}: stopDirectServoJoints answered {line[:40]!r}")
            return "ptp" if refused else "servo"
        except OSError as exc:  # the connection ended, or the stop was not answered
            link.close(farewell=False)
            self._link = None
            raise RobotError(f"KUKA Sunrise server at {self._where}: link lost while finding the motion mode "
                             f"({_reason(exc)})") from None

    def _try_reconnect(self) -> None:
        """After a lost link: a new connection every ``reconnect_s``, tried in the background so the
        live loop goes on, and kept once the app answers (a dead app's port never does)."""
        if self._redial is not None:
            if not self._redial.done():
                return
            future, self._redial = self._redial, None
            try:
                self._adopt(*future.result())
            except RobotError:
                return
            self._lost_at = None
            return
        if self._lost_at is not None and time.monotonic() - self._lost_at >= self.reconnect_s:
            self._lost_at = time.monotonic()
            self._dialer = self._dialer or ThreadPoolExecutor(1, thread_name_prefix="kst-redial")
            self._redial = self._dialer.submit(_dial, self.host, self.port, self.timeout_s, self.sent)

    # --- the exchange ---------------------------------------------------------------------

    def _usable(self) -> None:
        if self._link is None:
            raise RobotError(f"KUKA Sunrise server at {self._where}: not connected ({self._error or 'call connect'})")

    def _main(self, line: str, deadline: bool = True) -> None:
        """Send a line whose ``done`` is awaited (nothing else goes out until it comes)."""
        self._done = (line, time.monotonic() + self.timeout_s if deadline else None)
        self._link.send(line)

    def _ask_joints(self, now: float) -> None:
        """A reading, unless one is on its way or a main-loop command still sits in the server's slot
        (any line would overwrite it there)."""
        waiting = self._done[0] if self._done is not None else _ARRIVED
        unread = waiting != _ARRIVED and waiting.startswith(("jRelVel", "doPTPinJS", "startDirectServoJoints"))
        if not self._asked and not unread:
            self._asked.append(now)
            self._link.send(_JOINTS)

    def _take(self, line: str, now: float) -> None:
        """One reply: a joint reading, or the ``done``/``nak`` of the command awaited."""
        joints = _floats(line, 7)
        if joints is not None and self._asked:
            self._asked.pop(0)
            self._joints, self._reading_at = joints, now
            if self._stopping is not None:
                self._stopping["readings"].append(joints)
            return
        if line in ("done", "nak") and self._done is not None:
            command = self._done[0]
            self._done = None
            if line == "nak":
                self._fail(f"{_name(command)} refused by the robot (nak)")
            else:
                self._acked(command)
            return
        self._fail(f"unexpected reply {line[:40]!r}")

    def _acked(self, command: str) -> None:
        m = self._motion
        if command == "startDirectServoJoints" and m is None:  # its motion failed meanwhile: end the servo loop
            self._main("stopDirectServoJoints")
            return
        if m is None:
            return  # the stop that ended a failed motion
        if command == "startDirectServoJoints":
            m.phase, m.last_step = "streaming", None
            if m.stop:
                self._hold()
        elif command == "stopDirectServoJoints":
            if m.phase == "finishing":
                self._arrive()
            # else a held stop, which the readings confirm (see _drive)
        elif self._status == "stopping":  # ptp: the segment under way has ended, or none started
            self._confirm_stop()
        elif command.startswith("jp_"):
            self._main("doPTPinJS")
        elif command == "doPTPinJS":  # the blocking motion: at most segment_s of the path (see _segments)
            self._done = (_ARRIVED, time.monotonic() + self.segment_s + self.timeout_s)
        elif m.segments:
            self._main(joints_line("jp", m.segments.pop(0)))
        else:
            self._arrive()

    def _drive(self, now: float) -> None:
        """Per update: stream (servo), check the arm follows, and confirm arrivals and stops."""
        m = self._motion
        if m is None or self._link is None:
            return
        if self._stopping is not None:
            self._ask_joints(now)
            readings = self._stopping["readings"]
            if self._done is None and len(readings) >= 2 and np.abs(np.subtract(readings[-1], readings[-2])).max() <= self.still_rad:
                self._motion, self._stopping, self._status = None, None, "idle"
            elif now >= self._stopping["deadline"]:
                self._fail(f"stop not confirmed: the joints did not settle within {self.timeout_s:g} s")
            return
        if m.phase in ("streaming", "settling") and self._status == "moving":
            dt = 0.0 if m.last_step is None else min(now - m.last_step, 0.1)  # a stalled loop does not jump
            m.last_step = now
            setpoint = m.follower.advance(dt, self.speed_limit)
            if now - m.last_setpoint >= self.stream_s or m.follower.done:
                self._link.send(joints_line("jf", setpoint))
                m.last_setpoint = now
            self._ask_joints(now)
            error = float(np.abs(np.subtract(self._joints, setpoint)).max())
            lag = self.follow_rad + self.rel_vel * float(MAX_SPEED.max()) * _LAG_S
            if m.follower.done:
                m.phase, m.settle_by = "settling", m.settle_by or now + self.timeout_s
                if error <= self.arrive_rad:
                    m.phase = "finishing"
                    self._main("stopDirectServoJoints")
                elif now >= m.settle_by:
                    self._fail(f"the arm did not reach {m.pose!r} ({math.degrees(error):.2f} deg off after the path ended)")
            elif error > lag:
                self._fail(f"the arm does not follow the streamed target ({math.degrees(error):.1f} deg off)")
        elif m.phase == "segment":
            self._ask_joints(now)

    def _hold(self) -> None:
        """Servo stop: the latest reading becomes the target, then the servo loop ends."""
        self._link.send(joints_line("jf", self._joints))
        self._main("stopDirectServoJoints")
        self._confirm_stop()

    def _confirm_stop(self) -> None:
        self._status = "stopping"
        self._stopping = {"readings": [], "deadline": time.monotonic() + self.timeout_s}

    def _segments(self, path: JointPath) -> list[np.ndarray]:
        """PTP targets along the path, ``segment_s`` of its time apart, the target last."""
        n = max(1, math.ceil(path.duration_s / self.segment_s))
        return [path.at(path.duration_s * (i + 1) / n) for i in range(n)]

    def _arrive(self) -> None:
        self._motion, self._status = None, "arrived"

    def _fail(self, error: str) -> None:
        """The motion fails (the first error stays) and the arm is held: a servo motion as any stop
        (a servo start not yet acknowledged is ended once it is: a line now could overwrite it in the
        server's slot), a PTP at the end of its segment (whose ``done`` is still awaited)."""
        if self._status != "failed":
            self._error = error
        m, self._motion, self._stopping, self._status = self._motion, None, None, "failed"
        starting = self._done is not None and self._done[0] == "startDirectServoJoints"
        if m is not None and m.phase in ("streaming", "settling") and self._link is not None:
            self._link.send(joints_line("jf", self._joints))
            self._main("stopDirectServoJoints")
        elif self._done is not None and self._done[0] != _ARRIVED and not starting:
            self._done = None

    def _lose_link(self) -> None:
        """The connection has ended (:attr:`KstLink.fault`): the arm held by what can still be sent
        (a servo motion as any failure, then ``end``, which also ends the servo loop), the reason
        said in one line, a new connection tried later."""
        link = self._link
        error = f"link lost: {RESTART}" if link.fault == CLOSED else f"link lost ({link.fault}): {RESTART}"
        if link.writable:
            self._fail(error)
        link.close(farewell=True)
        self._link = None
        self._motion, self._stopping, self._done, self._asked = None, None, None, []
        self._status, self._error = "failed", error
        self._lost_at = time.monotonic()


def _dial(host: str, port: int, timeout_s: float, sent: list[str]) -> tuple[KstLink, tuple[float, ...]]:
    """Connect and read the joints, blocking up to ``timeout_s``; RobotError in one line if not."""
    where = f"{host}:{port}"
    deadline = time.monotonic() + timeout_s
    try:
        sock = socket.create_connection((host, port), timeout=timeout_s)
        sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
    except OSError as exc:
        raise RobotError(f"KUKA Sunrise server at {where} unreachable ({_reason(exc)}): start the KST application "
                         "on the smartPAD (it serves one client and ends with it)") from None
    link = KstLink(sock, sent)
    try:
        link.send(_JOINTS)
        line = link.line(deadline)
        joints = _floats(line, 7)
        if joints is None:
            raise ValueError(f"it answered {line[:40]!r}")
    except TimeoutError:
        reason = f"no reply within {timeout_s:g} s"
    except (OSError, ValueError) as exc:
        reason = _reason(exc)
    else:
        return link, joints
    link.close(farewell=False)
    raise RobotError(f"KUKA Sunrise server at {where} did not answer {_JOINTS} ({reason})")


def _discard(redial: Future) -> None:
    """Close the connection a redial made after its robot was disconnected."""
    if not redial.cancelled() and redial.exception() is None:
        redial.result()[0].close(farewell=False)
