"""The simulated worker: acts out each prompted protocol step as segments on a timeline.

On a cue the worker reacts after a delay, lets any motion under way finish (and a shown pose
be held at least briefly), then acts the step, hurrying its transitions if that left them
behind the prompts; every plan ends in an open hold (or, during calibration, open slow
motion) that lasts until the next cue. The session starts at the bench, arms down, facing
the robot.

Ground truth rides on the segments' labels: held poses are static (``neutral``, ``SG<n>``,
``B-DG<n>``, ``E-DG<n>``), motions dynamic (``transition``, ``DG<n>``, ``IGT``, ``walk``,
``calibration-motion``); a ``work`` step's motions and holds carry its activity's label
(``pipeline.sim.work``).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence

import numpy as np

from pipeline.errors import UserError
from pipeline.protocol import Step
from pipeline.sim.body import POSE_SLICE, STATE
from pipeline.sim.cell import ASIDE, BENCH, STATION, facing_robot
from pipeline.sim.library import Library
from pipeline.sim.motion import CHANNELS, GAIN, Hold, PlanEnd, Ramp, Shake, Spline, Timeline, Walk, Wander
from pipeline.sim.subjects import Subject
from pipeline.sim.work import Work

_X, _Y, _HEADING = STATE.index("x"), STATE.index("y"), STATE.index("heading")
# Calibration motion (degrees): swing amplitudes and the pose offset they swing about, per joint.
_WANDER_AMPLITUDE = np.radians([8, 5, 4] + [25, 25, 20, 30, 30] * 2)
_WANDER_CENTRE = np.radians([0, 0, 0] + [15, 40, 0, 45, 0] * 2)
# Shaking of an expert holding still (rms degrees per joint); a subject's gain scales it.
_SHAKE_RMS = np.radians([0.15, 0.25, 0.2] + [0.3, 0.3, 0.4, 0.4, 0.5] * 2)
_WORK_SALT = 3  # after the source's 0, 1, 2: a work step's generator is (work_seed, salt, step index)


class Worker(PlanEnd):
    """One person in the cell, driven by protocol steps.

    ``rng`` drives every step but ``work``; each work step draws from its own generator seeded
    by ``work_seed`` and the step's index, so work leaves the other steps' draws alone.
    """

    def __init__(self, subject: Subject, library: Library, rng: np.random.Generator, work_seed: Sequence[int] = ()):
        self.subject = subject
        self.work_seed = tuple(work_seed)
        self.library = library
        self.rng = rng
        shake = Shake.draw(rng, _SHAKE_RMS)
        start = np.zeros(len(CHANNELS))
        start[_X], start[_Y] = BENCH
        start[_HEADING] = facing_robot(BENCH)
        start[POSE_SLICE] = self._pose("neutral")
        start[GAIN] = subject.shake
        self.timeline = Timeline(Hold(0.0, start, "neutral", 0), shake)
        self._neutral = True  # resting in a neutral pose, so a step asking for one keeps it
        self._hurry = 1.0
        self._plans: dict[str, Callable[[Step], None]] = {
            "ready": self._ready, "aside": self._aside, "walk": self._walk, "rest": self._rest,
            "calibration-static": self._calibration_static, "calibration-motion": self._calibration_motion,
            "sg": self._sg, "dg": self._dg, "composed": self._composed, "work": self._work,
        }
        self._step_rng = rng  # the generator of the step being planned
        self._step_end = 0.0  # when it is over, s

    def perform(self, step: Step, t: float) -> None:
        """Act ``step``, prompted at ``t`` s into the session."""
        if step.kind not in self._plans:
            raise UserError(f"the simulated worker cannot perform a {step.kind!r} step")
        for label in step.parts or ((step.label,) if step.kind in ("sg", "dg") else ()):
            if label.startswith("DG"):
                self.library.gesture(label)  # an unknown label fails here, before the plan changes
            else:
                self.library.pose(label)
        self._step_rng = np.random.default_rng([*self.work_seed, _WORK_SALT, step.index]) if step.kind == "work" else self.rng
        self._step_end = t + step.duration_s
        start = t + self.subject.draw_reaction(self._step_rng)
        # Still busy with the last step: hurry the transitions (up to 1.5x) to catch up.
        self._hurry = 1.0 + 0.25 * min(self.timeline.release(start) - start, 2.0)
        self._plans[step.kind](step)

    # -- poses --------------------------------------------------------------------------

    def _pose(self, label: str) -> np.ndarray:
        return self.library.pose(label) + self.subject.pose_offset(label, self.rng)

    # -- building blocks ------------------------------------------------------------------

    def _hold(self, label: str, repetition: int, seconds: float = math.inf) -> None:
        least = 0.2 if label == "neutral" else self.subject.min_hold_s
        self.timeline.append(Hold(self._now, self._state, label, repetition, t1=self._now + seconds, least=least))

    def _move(self, pose: np.ndarray, label: str, repetition: int, gain: float | None = None) -> None:
        """Minimum-jerk move to ``pose``, overshooting and settling back if the person is sloppy."""
        a = self._state
        b = a.copy()
        b[POSE_SLICE] = pose
        b[GAIN] = self.subject.shake if gain is None else gain
        extent = float(np.max(np.abs(b[POSE_SLICE] - a[POSE_SLICE])))
        duration = (0.3 + 0.3 * extent) / (self.subject.draw_speed(self.rng) * self._hurry)
        overshoot = self.subject.draw_overshoot(self.rng)
        t = self._now
        if overshoot > 0:
            past = b.copy()
            past[POSE_SLICE] += overshoot * (b[POSE_SLICE] - a[POSE_SLICE])
            self.timeline.append(Ramp(t, t + 0.8 * duration, a, past, label, "dynamic", repetition))
            a, t, duration = past, t + 0.8 * duration, 0.3 * duration
        self.timeline.append(Ramp(t, t + duration, a, b, label, "dynamic", repetition))

    def _settle(self, gain: float | None = None) -> None:
        """Get to a neutral pose (keeping the current one if neutral already), shaking at ``gain``."""
        gain = self.subject.shake if gain is None else gain
        if not self._neutral:
            self._move(self._pose("neutral"), "transition", 0, gain)
            self._neutral = True
        elif self._state[GAIN] != gain:
            b = self._state.copy()
            b[GAIN] = gain
            self.timeline.append(Ramp(self._now, self._now + 1.0, self._state, b, "neutral", "static", 0))

    def _turn(self, heading: float, label: str = "walk") -> None:
        turn = (heading - self._state[_HEADING] + math.pi) % (2 * math.pi) - math.pi
        if abs(turn) > math.radians(1.0):
            b = self._state.copy()
            b[_HEADING] += turn
            self.timeline.append(Ramp(self._now, self._now + 0.35 + 0.35 * abs(turn), self._state, b, label, "dynamic", 0))

    def _walk_to(self, xy: np.ndarray, heading: float | None, label: str = "walk", swing: float = 1.0) -> None:
        """Turn towards ``xy``, walk there (arms swinging by ``swing`` of the gait's), then turn to ``heading`` (if given)."""
        way = xy - self._state[[_X, _Y]]
        distance = float(np.hypot(*way))
        if distance > 0.05:
            self._turn(math.atan2(way[1], way[0]), label)
            self.timeline.append(Walk.over(self._now, self._state, distance, self.subject.walk_speed, 0.8,
                                           0.83 * self.subject.height, label, swing))
        if heading is not None:
            self._turn(heading, label)

    def _station(self) -> tuple[np.ndarray, float]:
        """Where the worker stands this time, and the heading that faces the robot."""
        xy = STATION + self.rng.normal(0.0, 0.04, 2)
        return xy, facing_robot(xy) + self.rng.normal(0.0, math.radians(2.0))

    def _dynamic(self, label: str, repetition: int, pause: float, end: float = math.inf) -> None:
        """Move to the start pose of ``label``, hold it ``pause`` s, perform it, hold its end ``end`` s."""
        gesture = self.library.gesture(label)
        begin = gesture.begin + self.subject.pose_offset(label, self.rng)
        poses = begin + self.subject.draw_amplitude(self.rng) * (gesture.poses - gesture.begin)
        intervals = self.subject.jitter(np.diff(gesture.times), self.rng)
        intervals *= gesture.duration / self.subject.draw_speed(self.rng) / intervals.sum()
        self._move(begin, "transition", repetition)
        self._hold(f"B-{label}", repetition, pause)
        states = np.tile(self._state, (len(poses), 1))
        states[:, POSE_SLICE] = poses
        self.timeline.append(Spline.through(self._now, np.concatenate([[0.0], np.cumsum(intervals)]), states, label, repetition))
        self._hold(f"E-{label}", repetition, end)
        self._neutral = False

    # -- one plan per step kind -----------------------------------------------------------

    def _ready(self, step: Step) -> None:
        self._settle()
        xy, heading = self._station()
        if np.hypot(*(self._state[[_X, _Y]] - STATION)) > 0.15:
            self._walk_to(xy, heading)
        self._hold("neutral", 0)

    def _aside(self, step: Step) -> None:
        """Step aside and face as at the station (so gestures shown there look the same to the IMUs)."""
        self._settle()
        self._walk_to(ASIDE + self.rng.normal(0.0, 0.04, 2), facing_robot(STATION) + self.rng.normal(0.0, math.radians(2.0)))
        self._hold("neutral", 0)

    def _walk(self, step: Step) -> None:
        self._settle()
        self._walk_to(BENCH + self.rng.normal(0.0, 0.05, 2), None)
        self._walk_to(*self._station())
        self._hold("neutral", 0)

    def _rest(self, step: Step) -> None:
        self._settle()
        self._hold("neutral", 0)

    def _calibration_static(self, step: Step) -> None:
        self._settle(gain=1.0)  # asked to hold still, everyone manages an expert's steadiness
        self._hold("neutral", 0)

    def _calibration_motion(self, step: Step) -> None:
        self._settle()
        n = len(_WANDER_AMPLITUDE)
        self.timeline.append(Wander(
            self._now, self._state, _WANDER_CENTRE, _WANDER_AMPLITUDE,
            self.rng.uniform(0.15, 0.3, n), self.rng.uniform(0.0, 2 * math.pi, n), 1.5, step.repetition,
        ))

    def _sg(self, step: Step) -> None:
        self._move(self._pose(step.label), "transition", step.repetition)
        self._hold(step.label, step.repetition)
        self._neutral = False

    def _dg(self, step: Step) -> None:
        self._dynamic(step.label, step.repetition, float(self.subject.jitter(self.subject.pause_s, self.rng)))

    def _work(self, step: Step) -> None:
        Work(self.timeline, self.subject, self.library.neutral, self._step_rng, self._walk_to, step.label, self._step_end).plan()
        self._neutral = False

    def _composed(self, step: Step) -> None:
        dg, sg = step.parts
        holds = self.subject.jitter([self.subject.hold_s] * 2, self.rng)
        self._dynamic(dg, step.repetition, float(holds[0]), float(holds[1]))
        self._move(self._pose(sg), "IGT", step.repetition)
        self._hold(sg, step.repetition)
