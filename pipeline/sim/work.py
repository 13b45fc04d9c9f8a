"""Ordinary assembly work between commands: the simulated worker's ``work`` steps.

Each activity repeats short cycles of motion through random poses in its own envelope
(degrees, ranges per joint; joint meanings in ``pipeline.sim.body``) until the step is nearly
over, then holds: reaching into bins and placing the part in front, driving screws with
quick forearm rotations, carrying a box in from a few metres away, walking about and looking
around, talking to someone beside with moving hands, scratching the head between idle weight
shifts. Motions are quintic splines through the poses at the subject's speed, so they start
and end at rest like every other segment. Every segment is labelled with the activity.

All randomness comes from the step's own generator, so a work step never changes what the
worker's other steps draw.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from pipeline.sim.body import POSE, POSE_SLICE
from pipeline.sim.cell import STATION, facing_robot
from pipeline.sim.motion import Hold, PlanEnd, Spline, Timeline
from pipeline.sim.subjects import Subject

_JOINT = {name: i for i, name in enumerate(POSE)}
Envelope = dict[str, tuple[float, float]]  # "torso.lean" or an arm joint like "elbow": degrees lo, hi

#: Hands at the work surface in front (both arms), and arm envelopes of the activities (one arm).
_FRONT: Envelope = {"torso.lean": (5, 20), "plane": (0, 25), "elevation": (20, 40), "axial": (0, 30), "elbow": (60, 95), "pronation": (-30, 40)}
_BIN = {"plane": (20, 70), "elevation": (35, 75), "axial": (-10, 20), "elbow": (10, 45), "pronation": (-40, 40)}
_SCREW = {"plane": (10, 25), "elevation": (25, 40), "elbow": (75, 100), "pronation": (-45, -20)}
_BEND = {"torso.lean": (35, 55), "plane": (0, 15), "elevation": (25, 45), "elbow": (15, 40), "pronation": (40, 70)}
_HOLD_BOX = {"torso.lean": (0, 8), "plane": (0, 15), "elevation": (10, 25), "elbow": (70, 95), "pronation": (50, 80)}
_PUT_DOWN = {"torso.lean": (10, 25), "plane": (0, 15), "elevation": (30, 45), "elbow": (40, 60), "pronation": (40, 70)}
_TALK = {"plane": (0, 50), "elevation": (10, 45), "axial": (-10, 40), "elbow": (50, 110), "pronation": (-60, 60)}
_HANDS_DOWN = {"plane": (0, 20), "elevation": (4, 20), "elbow": (10, 50), "pronation": (-20, 20)}
_HEAD = {"plane": (40, 70), "elevation": (110, 140), "axial": (0, 30), "elbow": (115, 140), "pronation": (-20, 20)}
_IDLE = {"torso.roll": (-4, 4), "torso.twist": (-5, 5), "plane": (0, 20), "elevation": (4, 15), "elbow": (8, 30), "pronation": (-15, 15)}


@dataclass
class Work(PlanEnd):
    """Plans one work step on ``timeline`` until about ``until`` s; ``walk_to(xy, heading, label, swing)``."""

    timeline: Timeline
    subject: Subject
    neutral: np.ndarray  # the library's neutral pose, rad
    rng: np.random.Generator
    walk_to: Callable[[np.ndarray, float | None, str, float], None]
    label: str
    until: float

    def plan(self) -> None:
        """Cycles while one fits in the step (about), idle weight shifts while there is time, then an open hold."""
        cycle, need = {"bins": (self._bins, 3.0), "screw": (self._screw, 4.0), "carry": (self._carry, 9.0),
                       "walk": (self._walk, 6.5), "talk": (self._talk, 5.0), "scratch": (self._scratch, 6.0)}[self.label]
        if self.label not in ("carry", "walk") and np.hypot(*(self._state[:2] - STATION)) > 0.3:
            self._to_station()
        while self._left > need:
            cycle()
        while self._left > 2.5:
            self._relax()
            self._hold(0.5, 1.5)
        self.timeline.append(Hold(self._now, self._state, self.label, 0))  # open, as every plan ends

    # -- building blocks ------------------------------------------------------------------

    @property
    def _left(self) -> float:
        return self.until - self._now

    def _pose(self, arms: dict[str, Envelope], base: np.ndarray | None = None) -> np.ndarray:
        """A pose drawn from envelopes per side (``right``, ``left``; torso keys apply to the body)."""
        pose = (self._state[POSE_SLICE] if base is None else base).copy()
        for side, envelope in arms.items():
            for joint, (lo, hi) in envelope.items():
                pose[_JOINT[joint if "." in joint else f"{side}.{joint}"]] = math.radians(self.rng.uniform(lo, hi))
        return pose

    def _through(self, poses: list[np.ndarray], intervals: list[float] | None = None) -> None:
        """Move through ``poses`` (at rest at the last), each leg timed by its extent unless given."""
        states = np.tile(self._state, (len(poses) + 1, 1))
        states[1:, POSE_SLICE] = poses
        if intervals is None:
            extent = np.max(np.abs(np.diff(states[:, POSE_SLICE], axis=0)), axis=1)
            intervals = list((0.3 + 0.3 * extent) / self.subject.draw_speed(self.rng))
        times = np.concatenate([[0.0], np.cumsum(intervals)])
        self.timeline.append(Spline.through(self._now, times, states, self.label, 0))

    def _hold(self, lo: float, hi: float) -> None:
        self.timeline.append(Hold(self._now, self._state, self.label, 0, t1=self._now + self.rng.uniform(lo, hi)))

    def _arm(self) -> tuple[str, str]:
        """The working arm (mostly the right) and the other."""
        return ("right", "left") if self.rng.random() < 0.75 else ("left", "right")

    def _to_station(self, swing: float = 1.0) -> None:
        xy = STATION + self.rng.normal(0.0, 0.05, 2)
        self.walk_to(xy, facing_robot(xy) + math.radians(self.rng.normal(0.0, 8.0)), self.label, swing)

    def _away(self, lo: float, hi: float) -> np.ndarray:
        """A spot ``lo``–``hi`` m from the station, on the side away from the robot."""
        angle = math.radians(self.rng.uniform(-100.0, 100.0))
        return STATION + self.rng.uniform(lo, hi) * np.array([math.cos(angle), math.sin(angle)])

    def _relax(self) -> None:
        self._through([self._pose({"right": _IDLE, "left": _IDLE}, self.neutral)])

    # -- one cycle per activity -----------------------------------------------------------

    def _bins(self) -> None:
        arm, other = self._arm()
        reach = self._pose({arm: _BIN, other: _FRONT})
        reach[_JOINT["torso.twist"]] = math.radians(self.rng.uniform(15, 40) * (-1 if arm == "right" else 1))
        reach[_JOINT["torso.lean"]] = math.radians(self.rng.uniform(10, 30))
        self._through([reach])
        self._hold(0.2, 0.5)
        self._through([self._pose({"right": _FRONT, "left": _FRONT}, self.neutral)])
        self._hold(0.5, 1.5)

    def _screw(self) -> None:
        arm, other = self._arm()
        start = self._pose({arm: _SCREW, other: _FRONT}, self.neutral)
        self._through([start])
        turn = _JOINT[f"{arm}.pronation"]
        poses, intervals = [], []
        turns = min(int(self.rng.integers(6, 17)), max(4, int((self._left - 2.0) / 0.35)))
        for k in range(turns):  # half-turns of the wrist, forth and back
            pose = start.copy()
            pose[turn] += math.radians(self.rng.uniform(30, 50)) * (k % 2 == 0)
            pose[_JOINT[f"{arm}.elbow"]] += math.radians(self.rng.normal(0.0, 2.0))
            poses.append(pose)
            intervals.append(self.rng.uniform(0.25, 0.4) / self.subject.speed)
        self._through(poses, intervals)
        self._hold(0.5, 2.0)

    def _carry(self) -> None:
        self._relax()
        self.walk_to(self._away(0.8, float(np.clip((self._left - 8.0) * 0.4, 1.0, 2.5))), self.rng.uniform(-math.pi, math.pi), self.label, 1.0)
        both = {"right": _BEND, "left": _BEND}
        self._through([self._pose(both, self.neutral)])
        self._hold(0.3, 0.6)
        self._through([self._pose({"right": _HOLD_BOX, "left": _HOLD_BOX}, self.neutral)])
        self._to_station(swing=0.15)
        self._through([self._pose({"right": _PUT_DOWN, "left": _PUT_DOWN}, self.neutral)])
        self._hold(0.3, 0.6)
        self._through([self._pose({"right": _FRONT, "left": _FRONT}, self.neutral)])

    def _walk(self) -> None:
        self._relax()
        self.walk_to(self._away(0.8, float(np.clip((self._left - 5.0) * 0.4, 1.0, 3.0))), None, self.label, 1.0)
        look = self._state[POSE_SLICE].copy()
        look[_JOINT["torso.twist"]] = math.radians(self.rng.uniform(20, 50) * self.rng.choice([-1, 1]))
        self._through([look])
        self._hold(0.5, 2.0)
        self._through([self._pose({"right": _IDLE, "left": _IDLE}, self.neutral)])
        self._to_station()

    def _talk(self) -> None:
        here = self._state[:2].copy()
        self.walk_to(here, facing_robot(here) + math.radians(self.rng.uniform(50, 110) * self.rng.choice([-1, 1])), self.label, 1.0)
        arm, other = self._arm()
        both = self.rng.random() < 0.4
        words = min(int(self.rng.integers(4, 9)), max(2, int((self._left - 4.0) / 0.6)))
        phrase = [self._pose({arm: _TALK, other: _TALK if both else _HANDS_DOWN}) for _ in range(words)]
        self._through(phrase, list(self.rng.uniform(0.35, 0.8, len(phrase)) / self.subject.speed))
        self._through([self._pose({"right": _HANDS_DOWN, "left": _HANDS_DOWN}, self.neutral)])
        self._hold(0.5, 2.0)
        if self._left < 7.0:
            self.walk_to(here, facing_robot(here), self.label, 1.0)

    def _scratch(self) -> None:
        arm, _ = self._arm()
        head = self._pose({arm: _HEAD})
        self._through([head])
        strokes = []
        for k in range(int(self.rng.integers(6, 15))):
            pose = head.copy()
            pose[_JOINT[f"{arm}.elbow"]] += math.radians(self.rng.uniform(5, 10)) * (k % 2 == 0)
            pose[_JOINT[f"{arm}.pronation"]] += math.radians(self.rng.uniform(10, 20)) * (k % 2 == 0)
            strokes.append(pose)
        self._through(strokes, list(self.rng.uniform(0.12, 0.18, len(strokes))))
        self._relax()
        self._hold(1.0, 3.0)
        self._relax()  # a weight shift
        self._hold(1.0, 2.0)
