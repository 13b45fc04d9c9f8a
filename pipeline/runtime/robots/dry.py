"""A robot that only logs: runs the PRTM without hardware and shows what a real robot would be told.

Commands go to ``sent`` in the Sunrise toolbox's line format where one exists (``jp_..._``,
``doPTPinJS``, ``stopMotion``, ...), each motion preceded by ``move <pose name>``. A motion
"arrives" ``motion_s`` seconds of runtime clock (``update(now_s)``) after ``move_to``.
"""

from __future__ import annotations

from pipeline.runtime.robots.base import Pose, RobotError, RobotState
from pipeline.runtime.robots.kst import jp_line


class DryRobot:
    """Always connected after ``connect``; motions take ``motion_s`` and end at their target."""

    def __init__(self, motion_s: float = 2.0, name: str = "dry") -> None:
        self.motion_s, self.name = motion_s, name
        self.sent: list[str] = []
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
        self.sent.append(f"move {pose.name}")
        if pose.joints is not None:
            self.sent += [jp_line(pose.joints), "doPTPinJS"]
        self._motion, self._pose, self._target = "moving", pose.name, pose.joints
        self._due = None if self._now is None else self._now + self.motion_s

    def hand_guiding(self, on: bool) -> None:
        self.sent.append("startHandGuiding" if on else "endHandGuiding")
        self._hand = on

    def stop(self) -> None:
        self.sent.append("stopMotion")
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
