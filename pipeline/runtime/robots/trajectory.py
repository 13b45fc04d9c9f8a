"""Joint trajectories the robots follow: planned on the host, advanced setpoint by setpoint.

A motion is a synchronized rest-to-rest minimum-jerk path in joint space from where the arm is to
the target. Its duration is the shortest that keeps every joint within ``rel_vel`` of its maximum
speed and within its acceleration limit (the minimum-jerk profile peaks at 15/8 of its mean speed
and at 10/sqrt(3) D/T^2 in acceleration). :class:`Follower` walks along it, slowed so that no
point of the arm moves faster than the speed-and-separation monitor allows, so the simulated
iiwa and the KUKA client stream the same setpoints: the same path, slowed the same way,
stopped the same way.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from pipeline.runtime.ssm import link_speed

#: iiwa 7 R800 maximum joint speeds (rad/s), KUKA's data sheet.
MAX_SPEED = np.radians([98, 98, 100, 130, 140, 180, 180])
#: Joint accelerations hri plans within (rad/s^2). KUKA publishes no acceleration limits for the
#: R800's joints; 2 rad/s^2 is a conservative figure well inside what the arm does.
MAX_ACCEL = np.full(7, 2.0)
PEAK_SPEED = 15 / 8  # minimum-jerk peak speed over mean speed
PEAK_ACCEL = 10 / math.sqrt(3)  # minimum-jerk peak acceleration over D / T^2


def _min_jerk(tau: float) -> float:
    """Progress 0..1 of a rest-to-rest minimum-jerk profile at time fraction ``tau`` in 0..1."""
    return tau**3 * (10 - 15 * tau + 6 * tau**2)


@dataclass(frozen=True)
class JointPath:
    """From ``start`` to ``target`` (rad, 7 joints) in ``duration_s``, minimum jerk, all joints together."""

    start: np.ndarray
    target: np.ndarray
    duration_s: float

    @classmethod
    def plan(cls, start: np.ndarray, target: np.ndarray, rel_vel: float) -> JointPath:
        """The fastest path within ``rel_vel`` of the joint speeds and within the acceleration limits."""
        start, target = np.asarray(start, dtype=float), np.asarray(target, dtype=float)
        travel = np.abs(target - start)
        by_speed = PEAK_SPEED * travel / (rel_vel * MAX_SPEED)
        by_accel = np.sqrt(PEAK_ACCEL * travel / MAX_ACCEL)
        return cls(start, target, float(max(by_speed.max(), by_accel.max())))

    def at(self, t_s: float) -> np.ndarray:
        """The joints ``t_s`` seconds into the path (clamped to its ends)."""
        if self.duration_s <= 0 or t_s >= self.duration_s:
            return self.target.copy()
        return self.start + _min_jerk(max(t_s, 0.0) / self.duration_s) * (self.target - self.start)


class Follower:
    """Where along a :class:`JointPath` the setpoint is. ``advance(dt, limit)`` moves it on by
    ``dt`` seconds of path time, or fewer where the arm's fastest point (the link ends of
    :func:`~pipeline.runtime.ssm.link_speed`) would go faster than ``limit`` m/s: the same
    path, slowed; a limit of 0 holds it."""

    def __init__(self, path: JointPath) -> None:
        self.path = path
        self.t_s = 0.0

    @property
    def done(self) -> bool:
        return self.t_s >= self.path.duration_s

    def advance(self, dt_s: float, limit: float = math.inf) -> np.ndarray:
        here = self.path.at(self.t_s)
        if dt_s <= 0 or self.done:
            return here
        ahead = min(self.t_s + dt_s, self.path.duration_s)
        step = ahead - self.t_s
        speed = link_speed(here, self.path.at(ahead), step) if step > 0 else 0.0
        scale = 1.0 if speed <= limit else max(limit, 0.0) / speed
        self.t_s = min(self.t_s + dt_s * scale, self.path.duration_s)
        return self.path.at(self.t_s)
