"""The robot protocol every robot kind implements, and the taught poses it moves to.

The PRTM only ever calls these methods. Motions are asynchronous: ``move_to`` starts one and
returns; ``update(now_s)`` is called once per runtime tick (every sensor frame) and is where a
robot advances along its planned path (:mod:`~pipeline.runtime.robots.trajectory`) or reads its
link's replies; ``state()`` tells whether the motion is still under way, being stopped, finished,
or failed. ``stop`` must start holding the arm at once and is safe to call at any time, connected
or not; a robot that has to confirm the stop reports ``stopping`` until it has. ``speed_limit``
(m/s at the arm's fastest point, set by the speed-and-separation monitor) slows the path being
followed.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Protocol

from pipeline.errors import UserError


@dataclass(frozen=True)
class Pose:
    """A taught robot pose: joint angles (rad, 7 of them), a Cartesian flange pose, or both.

    ``position`` is metres in the robot base frame, ``rpy`` the flange's roll, pitch, yaw (rad,
    extrinsic xyz, pybullet's convention). Robots that need joints (the Sunrise toolbox's
    joint-space PTP) use ``joints``; the simulation reaches ``position``/``rpy`` by IK when given.
    """

    name: str
    joints: tuple[float, ...] | None = None
    position: tuple[float, float, float] | None = None
    rpy: tuple[float, float, float] | None = None

    def __post_init__(self) -> None:
        if self.joints is None and self.position is None:
            raise UserError(f"pose {self.name!r} needs joints_deg or position")
        if self.joints is not None and (len(self.joints) != 7 or not all(math.isfinite(q) for q in self.joints)):
            raise UserError(f"pose {self.name!r}: joints_deg must be 7 finite angles, got {self.joints}")
        if self.position is not None and len(self.position) != 3:
            raise UserError(f"pose {self.name!r}: position must be [x, y, z] in metres")
        if self.rpy is not None and len(self.rpy) != 3:
            raise UserError(f"pose {self.name!r}: rpy_deg must be [roll, pitch, yaw]")

    @classmethod
    def from_dict(cls, name: str, data: object, source: str = "tasks") -> Pose:
        """From YAML: ``{joints_deg: [7 numbers]}`` and/or ``{position: [x, y, z], rpy_deg: [r, p, y]}``."""
        if not isinstance(data, dict) or not set(data) <= {"joints_deg", "position", "rpy_deg"}:
            raise UserError(f"{source}: pose {name!r} is a mapping of joints_deg, position and rpy_deg")

        def numbers(key: str, scale: float = 1.0) -> tuple[float, ...] | None:
            values = data.get(key)
            if values is None:
                return None
            if not isinstance(values, list) or not all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in values):
                raise UserError(f"{source}: pose {name!r}: {key} must be a list of numbers")
            return tuple(float(v) * scale for v in values)

        return cls(name, numbers("joints_deg", math.pi / 180), numbers("position"), numbers("rpy_deg", math.pi / 180))


@dataclass(frozen=True)
class RobotState:
    """What the PRTM and the screen know of the robot.

    ``motion`` is ``idle`` (never moved, or stopped and confirmed still), ``moving``, ``stopping``
    (held, not yet confirmed), ``arrived`` (the last motion ended at its target) or ``failed``
    (with ``error``). ``pose`` names the last target.
    """

    connected: bool
    motion: str = "idle"
    pose: str | None = None
    hand_guiding: bool = False
    joints: tuple[float, ...] = ()
    error: str | None = None
    extra: dict = field(default_factory=dict)


class RobotError(UserError):
    """The robot or its link failed (unreachable, refused a command, dropped the link)."""


class Robot(Protocol):
    """Connect, move to a named pose, hand-guiding on/off, stop, state, disconnect."""

    name: str
    speed_limit: float

    def connect(self) -> None:
        """Open the link; RobotError with one clear line if the robot is unreachable."""

    def move_to(self, pose: Pose) -> None:
        """Start a motion to ``pose`` and return; progress shows in ``state()``."""

    def hand_guiding(self, on: bool) -> None:
        """Switch the kinesthetic (hand-guiding) mode on or off."""

    def stop(self) -> None:
        """Hold the arm now (``stopping`` until confirmed, if the robot confirms). Never raises."""

    def update(self, now_s: float) -> None:
        """Advance to ``now_s`` (runtime clock, seconds): simulate, or read the link's replies."""

    def state(self) -> RobotState:
        """The current state (never raises; a broken link shows as ``connected=False``)."""

    def disconnect(self) -> None:
        """Close the link. Never raises."""

