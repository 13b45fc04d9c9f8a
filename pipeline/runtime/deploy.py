"""The live loop of ``hri deploy``: source -> recognizer -> socket -> PRTM -> robot, speech, screen.

One thread runs the loop, a sensor frame period (40 ms at 25 Hz) per pass: read frames, check
safety, recognise, send gestures to the PRTM over its socket, run the PRTM's timers, update
the robot, then carry out the PRTM's effects. Every recognised gesture, PRTM transition, spoken
line and robot command goes to the transcript (JSON lines) and, with a writer, into the MCAP.

The clock, one rule: the runtime clock ``now`` is the source's host clock,
``Source.monotonic_ns()``, in seconds since the first pass. A live source gives the host's
``time.monotonic_ns()``, so the PRTM's dwell and validation timers, the frame watchdog, the
UWB timeout and the robot's updates measure real time whatever the hub's clock does; the
simulator and a replay give their own virtual clock (the time read up to; real time when
paced), so a simulated session runs as fast as the machine allows and gives the same
transcript every time. Device stamps only date the frames: the recognizer's durations are the
signal's own. A jump of the hub's clock (its newest stamp advancing more or less than the host
clock did between two passes, beyond ``clock_tolerance_s``) is logged (``clock``), is a safe
stop until the next pass that keeps time, drops that pass's frames, and moves later stamps
back onto the timeline by the jump (``t0_ns`` is the device stamp at ``now`` = 0).
``pipeline.runtime.launch`` assembles a :class:`Runtime` from the command's options.
"""

from __future__ import annotations

import json
import time
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from typing import Any, TextIO

import numpy as np

from pipeline.bundle.load import Bundle
from pipeline.frames import Annotation, Batch
from pipeline.runtime.link import GestureClient, PrtmLink
from pipeline.runtime.prtm import Prtm
from pipeline.runtime.recognizer import Gesture, RecognizerConfig, live_recognizer
from pipeline.runtime.robots.base import Robot, RobotError, RobotState
from pipeline.runtime.safety import DeviceClock, FrameWatchdog, newest_stamp
from pipeline.runtime.ssm import SpeedSeparation, SsmConfig, link_speed
from pipeline.runtime.script import ScriptRunner, event_text
from pipeline.runtime.tasks import Mapping, Tasks


@dataclass(frozen=True)
class DeployConfig:
    """Knobs of the live loop: recognition gates, safety limits, how long to run."""

    recognizer: RecognizerConfig = RecognizerConfig()
    ssm: SsmConfig = SsmConfig()  # speed and separation monitoring (ISO/TS 15066)
    uwb_timeout_s: float = 0.5  # a fix older than this is no fix: the arm may not move
    frame_timeout_s: float = 0.2
    clock_tolerance_s: float = 0.5  # device against host progress between passes: more is a jump of the hub's clock
    frame_s: float = 0.04
    max_s: float | None = None  # stop after this much runtime (None: until the script ends or Ctrl-C)
    linger_s: float = 1.0  # after the script's last step


@dataclass
class Stats:
    """What the run measured: per-pass processing time and gesture-to-command latency (ms)."""

    frames: int = 0
    frame_ms: list[float] = field(default_factory=list)
    command_ms: list[float] = field(default_factory=list)
    reaction_ms: list[float] = field(default_factory=list)  # frame in -> the PRTM's reaction to a gesture done
    gestures: int = 0
    sent: int = 0

    def summary(self) -> dict[str, Any]:
        def pct(values: list[float]) -> dict[str, float]:
            return {"p50": float(np.percentile(values, 50)), "p99": float(np.percentile(values, 99)),
                    "max": float(np.max(values)), "n": len(values)} if values else {"n": 0}

        return {"frames": self.frames, "gestures": self.gestures, "sent": self.sent,
                "frame_ms": pct(self.frame_ms), "gesture_to_command_ms": pct(self.command_ms),
                "gesture_to_reaction_ms": pct(self.reaction_ms)}


class Runtime:
    """Everything ``hri deploy`` runs, wired together; ``run()`` until the end, then ``close()``.

    ``screen`` is a started :class:`~pipeline.runtime.screen.Screen` (or None); it is updated
    every pass and closed with the runtime."""

    def __init__(self, bundle: Bundle, source: Any, robot: Robot, tasks: Tasks, mapping: Mapping,
                 thresholds: dict[str, float], w: int, k_s: float, *, speak: Callable[[str], None] | None = None,
                 screen: Any = None, transcript: TextIO | None = None, writer: Any = None,
                 script: ScriptRunner | None = None, sequence_mode: bool = False, config: DeployConfig = DeployConfig(),
                 on_log: Callable[[dict[str, Any]], None] | None = None,
                 snapshot: Any = None):
        self.bundle, self.source, self.robot, self.tasks = bundle, source, robot, tasks
        self.config, self.screen, self.transcript, self.writer, self.script = config, screen, transcript, writer, script
        self.speak = speak or (lambda text: None)
        self.on_log = on_log
        self.snapshot = snapshot
        self.mapping = mapping
        self.prtm = Prtm(tasks, mapping, sequence_mode)
        self.thresholds, self.w, self.k_s = thresholds, w, k_s
        self.ssm = SpeedSeparation(config.ssm)
        self._fixes: list[tuple[float, np.ndarray]] = []  # the UWB fixes of the monitor's window: runtime time, x y
        self._arm: tuple[float, tuple[float, ...]] | None = None  # the arm's joints at the last pass
        self.watchdog = FrameWatchdog(config.frame_timeout_s)
        self.clock = DeviceClock(config.clock_tolerance_s)
        self._host0_ns: int | None = None  # the host clock at the first pass: now = 0
        self._rebase_ns = 0  # added to the hub's stamps: the jumps of its clock undone
        self.stats = Stats()
        self.link: PrtmLink | None = None
        self.client: GestureClient | None = None
        self.t0_ns: int | None = None
        self.now = 0.0
        self.last_gesture: Gesture | None = None
        self.message = ""
        self._shown: dict[str, Any] | None = None
        self._wall_batch = 0.0
        self._reasons: set[str] = set()

    # -- life cycle -------------------------------------------------------------------------

    def start(self) -> None:
        self.source.connect()
        self.recognizer = live_recognizer(self.bundle, self.source, self.mapping, self.thresholds, self.w, self.k_s,
                                          self.config.recognizer)
        self.robot.connect()
        mode = self.robot.state().extra.get("mode")
        self._log("robot", command="connect", **({"mode": mode} if mode else {}))
        self.link = PrtmLink()  # a socket pair: no port another process could reach
        self.client = self.link.pair()
        self.link.accepts = self.prtm.accepted_gestures()
        self._effects()

    def close(self) -> None:
        """Stop the robot (fail safe), take the requested snapshot (of a run that started),
        close every link; also after a ``start()`` that failed half-way."""
        self.robot.stop()
        if self.snapshot is not None and self.started:
            self.robot.snapshot(self.snapshot)
        self.robot.disconnect()
        for part in (self.client, self.link, self.screen):
            if part is not None:
                part.close()
        self.source.close()

    @property
    def recognizer_config(self) -> RecognizerConfig:
        """The gates the run recognises with (after ``start()``)."""
        return self.recognizer.config

    @property
    def started(self) -> bool:
        """``start()`` went through: source, bundle, robot and link all up."""
        return self.link is not None

    @property
    def finished(self) -> bool:
        if self.config.max_s is not None and self.now >= self.config.max_s:
            return True
        if getattr(self.source, "exhausted", False):  # a replay ends with its recording
            return True
        return self.script is not None and self.script.done and self.now >= self.script.ready_at + self.config.linger_s

    def run(self) -> Stats:
        """Pass after pass until the script ends, ``max_s`` runs out, or Ctrl-C (robot stopped)."""
        try:
            self.start()
            until = self.source.now_ns()
            while not self.finished:
                until = self.advance(until)
        finally:
            self.close()
        return self.stats

    def advance(self, until_ns: int) -> int:
        """One pass: read the frames up to a frame period past ``until_ns``, or, when the loop fell
        behind the source's clock (a stall of the host), everything up to now, and step; the new
        horizon. The pass's host time is the horizon's, taken before the read: the device clock
        check then compares the frames' progress with the host's up to the same instant, so a
        stall anywhere in the loop is not taken for a jump of the hub (a safe stop, and the
        pass's frames dropped), whereas reading a stall's backlog a period at a time was."""
        host_ns = self.source.monotonic_ns()
        until_ns = max(until_ns + int(self.config.frame_s * 1e9), self.source.now_ns())
        self.step(self.source.read(until_ns), host_ns)
        return until_ns

    # -- one pass ---------------------------------------------------------------------------

    def step(self, batch: Batch, host_ns: int | None = None) -> None:
        """Process one batch read at ``host_ns`` on the source's host clock (default: now)."""
        wall = time.perf_counter()
        self._wall_batch = wall
        host_ns = self.source.monotonic_ns() if host_ns is None else host_ns
        self._host0_ns = host_ns if self._host0_ns is None else self._host0_ns
        self.now = (host_ns - self._host0_ns) / 1e9
        batch = self._safety(batch, host_ns)
        stamps = np.unique(np.concatenate([b.stamp_ns for b in batch.imu])).tolist() if batch.imu else []
        if stamps:
            self.t0_ns = newest_stamp(batch.imu) - round(self.now * 1e9)
        if self.writer is not None:
            self.writer.write(batch)
        accepts = set(self.link.accepts)
        for g in self.recognizer.push(batch):
            self.stats.gestures += 1
            self.last_gesture = g
            self._log("gesture", gesture=g.label, gesture_kind=g.kind, confidence=round(g.confidence, 4),
                      start=round((g.start_ns - self.t0_ns) / 1e9, 3), sent=g.label in accepts)
            if g.label in accepts:
                self.stats.sent += 1
                accepts = set(self.client.send(g.label, g.confidence, self.now))
                for message in self.link.drain():
                    self.prtm.gesture(message.gesture, self.now, (g.start_ns - self.t0_ns) / 1e9)
                self._effects()
                self.stats.reaction_ms.append((time.perf_counter() - wall) * 1e3)
        self.prtm.tick(self.now)
        self.robot.update(self.now)
        self._separation(batch)
        state = self.robot.state()
        self._robot_changes(state)
        self.prtm.robot(state, self.now)
        self._effects()
        self.link.accepts = self.prtm.accepted_gestures()
        if self.script is not None:
            self.script.tick(self.now)
        if self.screen is not None:
            self._show()
        if stamps:
            self.stats.frames += len(stamps)
            self.stats.frame_ms.append((time.perf_counter() - wall) * 1e3 / len(stamps))

    def _robot_changes(self, state: RobotState) -> None:
        """Log what the robot itself reports, against what the PRTM saw last pass: a stop its joint
        readings confirmed, and its link coming back (a robot reconnects by itself, KST once its
        app answers again); the PRTM leaves ``safe`` only on the latter."""
        if self.prtm.robot_motion == "stopping" and state.motion == "idle":
            self._log("robot", command="stop confirmed", joints=[round(q, 5) for q in state.joints])
        if not self.prtm.robot_connected and state.connected:
            self._log("robot", command="reconnect")
            self._clear("robot link back")

    def _safety(self, batch: Batch, host_ns: int) -> Batch:
        """The hub's clock, then the frame watchdog, on the device stamps as they came: a trip is a
        safe stop, a clear may end it. The batch to go on with, on the runtime's timeline (see
        the module docstring; UWB fixes come on the tag's own clock and are left alone)."""
        newest = newest_stamp(batch.imu)
        jumped = False
        if newest is not None:
            change = self.clock.frames(newest, host_ns)
            jumped = self.clock.tripped  # this pass's frames jumped
            if jumped:
                self._log("clock", jump_s=round(self.clock.jump_ns / 1e9, 3), tolerance_s=self.config.clock_tolerance_s)
                self._rebase_ns -= self.clock.jump_ns
            self._trip(change, "sensor clock jumped")
        self._trip(self.watchdog.frames(batch.imu, host_ns / 1e9), "sensor frames stopped")
        if jumped:
            return replace(batch, imu=())  # frames of two time bases
        if not self._rebase_ns:
            return batch
        return replace(batch, imu=tuple(replace(b, stamp_ns=b.stamp_ns + self._rebase_ns) for b in batch.imu))

    def _separation(self, batch: Batch) -> None:
        """Speed and separation monitoring, right after the robot's update (its joints are this
        pass's): a trip is a safe stop, a clear may end it, and the speed limit goes to the robot."""
        state = self.robot.state()
        if len(state.joints) != 7:
            return  # no arm to keep the worker from (the dry robot)
        joints, arm, self._arm = state.joints, self._arm, (self.now, state.joints)
        speed = link_speed(arm[1], joints, self.now - arm[0]) if arm is not None and self.now > arm[0] else 0.0
        check = self.ssm.update(self._worker(batch), joints, speed, under_way=state.motion == "moving")
        self.robot.speed_limit = check.limit
        if check.change is not None:
            self._log("ssm", change=check.change, distance_m=round(check.distance, 3),
                      protective_m=round(check.protective, 3), speed_m_s=round(speed, 3),
                      **({"fault": check.fault} if check.fault else {}))
        fault = {"no fix": f" (no UWB fix for {self.config.uwb_timeout_s:g} s)", "": ""}.get(check.fault, f" ({check.fault})")
        self._trip(check.change, "worker inside the protective separation distance", fault)

    def _worker(self, batch: Batch) -> np.ndarray:
        """The worker's fixes for the monitor, ``(n, 2)``: every fix that arrived in the last
        ``uwb_window_s`` before the newest; none once the newest is older than ``uwb_timeout_s``
        (no fix: the arm may not move, and a motion under way stops)."""
        if batch.uwb is not None and len(batch.uwb):
            self._fixes += [(self.now, np.asarray(p[:2], dtype=float)) for p in batch.uwb.pos]
        if not self._fixes or self.now - self._fixes[-1][0] > self.config.uwb_timeout_s:
            return np.empty((0, 2))
        window = self.config.ssm.uwb_window_s
        self._fixes = [f for f in self._fixes if self._fixes[-1][0] - f[0] <= window]
        return np.array([xy for _, xy in self._fixes])

    def _trip(self, change: str | None, reason: str, detail: str = "") -> None:
        if change == "trip":
            self._reasons.add(reason)
            self.prtm.safe_stop(reason + detail, self.now)
        elif change == "clear":
            self._reasons.discard(reason)
            self._clear(f"{reason}: cleared")

    def _clear(self, cause: str) -> None:
        """Leave the safe state when no safety condition holds and the robot is connected."""
        if not self._reasons and self.robot.state().connected:
            self.prtm.clear(self.now, cause)

    def _effects(self) -> None:
        """Carry out what the PRTM asked for, in order; log its transitions."""
        while self.prtm.outbox:
            effect = self.prtm.outbox.pop(0)
            if "say" in effect:
                self._log("say", text=effect["say"])
                self.speak(effect["say"])
                self.message = effect["say"]
            elif "robot" in effect:
                self._robot(effect)
            elif "event" in effect:
                if self.script is not None:
                    self.script.event(event_text(effect), self.now)
                if effect["event"] == "state":
                    self._log("transition", source=effect["source"], target=effect["state"], cause=effect["cause"])
                else:
                    self._log("event", text=event_text(effect))

    def _robot(self, effect: dict[str, Any]) -> None:
        action = effect["robot"]
        try:
            if action == "move":
                self.robot.move_to(self.tasks.poses[effect["pose"]])
                self.stats.command_ms.append((time.perf_counter() - self._wall_batch) * 1e3)
            elif action == "stop":
                self.robot.stop()
                self.stats.command_ms.append((time.perf_counter() - self._wall_batch) * 1e3)
            elif action == "hand_guiding":
                self.robot.hand_guiding(bool(effect["on"]))
            self._log("robot", command=action, **{k: v for k, v in effect.items() if k != "robot"})
        except RobotError as exc:
            self._log("robot", command=action, error=str(exc))
            self.prtm.safe_stop(str(exc), self.now)

    def _show(self) -> None:
        view = self.prtm.view()
        state = self.robot.state()
        robot = "link lost" if not state.connected else (
            f"{state.motion} {'to' if state.motion == 'moving' else 'at'} {state.pose}" if state.pose else state.motion)
        view |= {"robot": robot, "message": self.message}
        if self.last_gesture is not None:
            view |= {"gesture": self.last_gesture.label, "confidence": self.last_gesture.confidence}
        if view != self._shown:  # the page redraws only when something changed
            self.screen.update(view)
            self._shown = view

    def _log(self, entry_type: str, **fields: Any) -> None:
        entry = {"t": round(self.now, 3), "type": entry_type, **fields}
        if self.transcript is not None:
            self.transcript.write(json.dumps(entry) + "\n")
        if self.on_log is not None:
            self.on_log(entry)
        if self.writer is not None and self.t0_ns is not None:
            stamp = self.t0_ns + int(self.now * 1e9)
            label = json.dumps({k: v for k, v in fields.items()}, sort_keys=True)
            self.writer.annotate(Annotation(label, f"live-{entry_type}", 0, stamp, stamp))
