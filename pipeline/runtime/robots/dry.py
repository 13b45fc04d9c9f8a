"""A robot that only logs: runs the PRTM without hardware and shows what a robot would be told.

What it is told goes to ``sent`` in words: ``move <pose> <joints_deg>``, ``stop``,
``hand guiding on``/``off``, ``end``. A motion "arrives" ``motion_s`` seconds of runtime clock
(``update(now_s)``) after ``move_to``; a stop is confirmed at once.
"""

from __future__ import annotations

import math

from pipeline.runtime.robots.base import Pose, RobotError, RobotState


class DryRobot:
    """Always connected after ``connect``; motions take ``motion_s`` and end at their target."""

    def __init__(self, motion_s: float = 2.0, name: str = "dry") -> None:
        self.motion_s, self.name = motion_s, name
        self.sent: list[str] = []
        self.speed_limit = math.inf  # the speed-and-separation monitor's; a logger has no arm to slow
        self._connected = False
        self._motion, self._pose, self._target = "idle", None, None
        self._hand = False
        self._joints: tuple[float, ...] = ()
        self._now: float | None = None  # the last update's clock: where a motion starts
        self._due: float | None = None

    def connect(self) -> None:
        self._connected = True

    def move_to(self, pose: Pose) -> None:
        """Log the motion; like the KST client, refuse one while another is under way."""
        if not self._connected:
            raise RobotError(f"robot {self.name}: not connected (call connect)")
        if self._motion == "moving":
            raise RobotError(
                f"robot {self.name}: cannot move to {pose.name!r} while moving to {self._pose!r}; stop first"
            )
        joints = "" if pose.joints is None else " " + " ".join(f"{math.degrees(q):.1f}" for q in pose.joints)
        self.sent.append(f"move {pose.name}{joints}")
        self._motion, self._pose, self._target = "moving", pose.name, pose.joints
        self._due = None if self._now is None else self._now + self.motion_s

    def hand_guiding(self, on: bool) -> None:
        self.sent.append(f"hand guiding {'on' if on else 'off'}")
        self._hand = on

    def stop(self) -> None:
        self.sent.append("stop")
        self._motion = "idle"

    def update(self, now_s: float) -> None:
        self._now = now_s
        if self._motion != "moving":
            return
        if self._due is None:  # moved before the first update: start the clock now
            self._due = now_s + self.motion_s
        if now_s >= self._due:
            self._motion = "arrived"
            if self._target is not None:
                self._joints = self._target

    def state(self) -> RobotState:
        return RobotState(self._connected, self._motion, self._pose, self._hand, self._joints)

    def disconnect(self) -> None:
        if self._connected:
            self.sent.append("end")
        self._connected = False
