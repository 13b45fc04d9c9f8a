"""The worker's motion in joint space: a timeline of smooth segments plus body shaking.

A segment maps times (s since the session start) to rows of ``CHANNELS``: the body's
``STATE`` plus the gain of the shaking. Every segment starts and ends at rest (zero velocity
and acceleration), so segments placed end to end are continuous up to acceleration and
finite-difference accelerometer signals stay physical. All functions of time are closed
form, so any time range can be evaluated in any order: generation is lazy and its result
does not depend on how reads split the session.
"""

from __future__ import annotations

import bisect
import dataclasses
import math
from dataclasses import dataclass
from typing import Protocol

import numpy as np
from scipy.interpolate import BSpline, make_interp_spline

from pipeline.sim.body import POSE_SLICE, STATE

CHANNELS = STATE + ("shake",)
GAIN = len(STATE)
_IDX = {name: i for i, name in enumerate(CHANNELS)}


def minimum_jerk(u: np.ndarray) -> np.ndarray:
    """The minimum-jerk profile 10u³ - 15u⁴ + 6u⁵ on [0, 1], clamped outside."""
    u = np.clip(u, 0.0, 1.0)
    return u**3 * (10.0 + u * (-15.0 + 6.0 * u))


class Segment(Protocol):
    t0: float
    t1: float  # inf while open: held until the next cue closes it
    label: str
    kind: str  # "static" or "dynamic"
    repetition: int

    def __call__(self, t: np.ndarray) -> np.ndarray:
        """States ``(n, len(CHANNELS))`` at times ``t``."""

    @property
    def end(self) -> np.ndarray:
        """The state the segment comes to rest in."""


class Open(Segment, Protocol):
    """A segment that lasts until closed: the end of every plan."""

    def close(self, t: float) -> Open:
        """This segment, ending at ``t`` or as soon after as it can."""


@dataclass(frozen=True, eq=False)
class Hold:
    """Keep a state. Open-ended until closed, and then lasting at least ``least`` seconds."""

    t0: float
    state: np.ndarray
    label: str
    repetition: int
    t1: float = math.inf
    least: float = 0.0
    kind: str = "static"

    def __call__(self, t: np.ndarray) -> np.ndarray:
        return np.broadcast_to(self.state, (len(t), len(CHANNELS))).copy()

    @property
    def end(self) -> np.ndarray:
        return self.state

    def close(self, t: float) -> Hold:
        return dataclasses.replace(self, t1=max(t, self.t0 + self.least))


@dataclass(frozen=True, eq=False)
class Ramp:
    """Minimum-jerk move from state ``a`` to state ``b``."""

    t0: float
    t1: float
    a: np.ndarray
    b: np.ndarray
    label: str
    kind: str
    repetition: int

    def __call__(self, t: np.ndarray) -> np.ndarray:
        u = minimum_jerk((t - self.t0) / (self.t1 - self.t0))
        return self.a + u[:, None] * (self.b - self.a)

    @property
    def end(self) -> np.ndarray:
        return self.b


@dataclass(frozen=True, eq=False)
class Spline:
    """A dynamic gesture: quintic spline through keyframe states, at rest at both ends."""

    t0: float
    t1: float
    curve: BSpline
    label: str
    repetition: int
    kind: str = "dynamic"

    @classmethod
    def through(cls, t0: float, times: np.ndarray, states: np.ndarray, label: str, repetition: int) -> Spline:
        """Spline through ``states`` at ``times`` (s from the start, first 0)."""
        rest = [(1, np.zeros(states.shape[1])), (2, np.zeros(states.shape[1]))]
        curve = make_interp_spline(times, states, k=5, bc_type=(rest, rest))
        return cls(t0, t0 + float(times[-1]), curve, label, repetition)

    def __call__(self, t: np.ndarray) -> np.ndarray:
        return self.curve(np.clip(t - self.t0, 0.0, self.t1 - self.t0))

    @property
    def end(self) -> np.ndarray:
        return self.curve(self.t1 - self.t0)


@dataclass(frozen=True, eq=False)
class Walk:
    """Walk straight from ``start`` along the current heading: smooth trapezoidal speed, gait on top.

    The gait (vertical bob at twice the stride frequency, counter-swinging arms, a little torso
    twist and forward lean) scales with speed, so it fades in and out with the walk.
    """

    t0: float
    t1: float
    start: np.ndarray  # state at rest where the walk begins
    speed: float  # top speed, m/s
    top: float  # the subject's usual top speed, m/s: the gait's amplitude reference
    ramp: float  # s to reach top speed
    stride: float  # m per gait cycle (two steps)
    repetition: int = 0
    label: str = "walk"
    kind: str = "dynamic"
    swing: float = 1.0  # of the arms' gait swing: little while carrying something

    @classmethod
    def over(cls, t0: float, start: np.ndarray, distance: float, speed: float, ramp: float, stride: float,
             label: str = "walk", swing: float = 1.0) -> Walk:
        v = min(speed, distance / ramp)
        return cls(t0, t0 + distance / v + ramp, start, v, speed, ramp, stride, label=label, swing=swing)

    def _profile(self, tau: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Distance walked and speed fraction at ``tau`` s into the walk."""
        duration, r = self.t1 - self.t0, self.ramp

        def area(u: np.ndarray) -> np.ndarray:  # integral of the minimum-jerk profile from 0 to u
            return u**4 * (2.5 + u * (-3.0 + u))

        u1, u2 = np.clip(tau / r, 0.0, 1.0), np.clip((duration - tau) / r, 0.0, 1.0)
        dist = self.speed * (r * area(u1) + np.clip(tau - r, 0.0, duration - 2 * r) + r * (0.5 - area(u2)))
        return dist, minimum_jerk(u1) * minimum_jerk(u2)

    def __call__(self, t: np.ndarray) -> np.ndarray:
        dist, frac = self._profile(t - self.t0)
        w = frac * self.speed / self.top
        phase = 2.0 * np.pi * dist / self.stride
        out = np.broadcast_to(self.start, (len(t), len(CHANNELS))).copy()
        heading = self.start[_IDX["heading"]]
        out[:, _IDX["x"]] += dist * np.cos(heading)
        out[:, _IDX["y"]] += dist * np.sin(heading)
        out[:, _IDX["bob"]] += 0.012 * w * (np.cos(2.0 * phase) - 1.0)
        swing = np.radians(14.0) * w * np.sin(phase) * self.swing
        out[:, _IDX["right.elevation"]] += swing
        out[:, _IDX["left.elevation"]] -= swing
        out[:, _IDX["torso.twist"]] -= 0.2 * swing
        out[:, _IDX["torso.lean"]] += np.radians(3.0) * w
        return out

    @property
    def end(self) -> np.ndarray:
        return self(np.array([self.t1]))[0]


@dataclass(frozen=True, eq=False)
class Wander:
    """Slow continuous motion of all joints about ``start`` (the calibration's motion samples).

    Incommensurate sinusoids under an envelope that rises over ``ramp`` seconds and, once the
    segment is closed, falls back to ``start`` over ``ramp`` seconds.
    """

    t0: float
    start: np.ndarray
    centre: np.ndarray  # pose offset the motion swings about, rad
    amplitude: np.ndarray  # per pose joint, rad
    frequency: np.ndarray  # per pose joint, Hz
    phase: np.ndarray  # per pose joint, rad
    ramp: float
    repetition: int
    stop: float = math.inf
    label: str = "calibration-motion"
    kind: str = "dynamic"

    @property
    def t1(self) -> float:
        return self.stop + self.ramp

    def __call__(self, t: np.ndarray) -> np.ndarray:
        tau = (t - self.t0)[:, None]
        env = minimum_jerk(tau / self.ramp) * minimum_jerk((self.t1 - t[:, None]) / self.ramp)
        out = np.broadcast_to(self.start, (len(t), len(CHANNELS))).copy()
        out[:, POSE_SLICE] += env * (self.centre + self.amplitude * np.sin(2.0 * np.pi * self.frequency * tau + self.phase))
        return out

    @property
    def end(self) -> np.ndarray:
        return self.start

    def close(self, t: float) -> Wander:
        return dataclasses.replace(self, stop=max(t, self.t0 + self.ramp))


@dataclass(frozen=True, eq=False)
class Shake:
    """Postural sway and tremor at gain 1 (an expert holding still): sums of sinusoids per joint.

    One sinusoid per log-spaced band between 0.1 and 2.5 Hz, at a random frequency within
    the band, amplitude falling as f^-1.5 (mostly slow sway); ``rms`` is each joint's rms angle.
    """

    amplitude: np.ndarray  # (joints, k) rad
    frequency: np.ndarray  # (joints, k) Hz
    phase: np.ndarray  # (joints, k) rad

    @classmethod
    def draw(cls, rng: np.random.Generator, rms: np.ndarray, k: int = 6) -> Shake:
        edges = np.linspace(np.log(0.1), np.log(2.5), k + 1)
        frequency = np.exp(rng.uniform(edges[:-1], edges[1:], (len(rms), k)))
        amplitude = frequency**-1.5
        amplitude *= (rms * np.sqrt(2.0) / np.linalg.norm(amplitude, axis=1))[:, None]
        return cls(amplitude, frequency, rng.uniform(0.0, 2.0 * np.pi, (len(rms), k)))

    def __call__(self, t: np.ndarray) -> np.ndarray:
        """Joint offsets ``(n, joints)`` at times ``t``."""
        arg = 2.0 * np.pi * self.frequency * t[:, None, None] + self.phase
        return np.einsum("njk,jk->nj", np.sin(arg), self.amplitude)


@dataclass(frozen=True)
class Span:
    """A finished stretch of one label: the ground truth behind an annotation."""

    label: str
    kind: str
    repetition: int
    t0: float
    t1: float


class Timeline:
    """Segments end to end; the last is open (a hold, or slow motion) until the next cue closes it.

    Consecutive segments with the same label and kind form one span of ground truth.
    """

    def __init__(self, first: Open, shake: Shake):
        self.shake = shake
        self._segments: list[Segment] = [first]
        self._starts: list[float] = [first.t0]
        self._open_span = (first.label, first.kind, first.repetition, first.t0)
        self._finished: list[Span] = []

    @property
    def last(self) -> Segment:
        return self._segments[-1]

    def release(self, t: float) -> float:
        """Close the open last segment at ``t`` or as soon after as it allows; when it ends."""
        self._segments[-1] = self.last.close(t)  # every plan ends in an ``Open`` segment
        return self.last.t1

    def append(self, segment: Segment) -> None:
        if self.last.t1 != segment.t0:
            raise ValueError(f"segment {segment.label} starts at {segment.t0}, not where the last ends ({self.last.t1})")
        label, kind, repetition, t0 = self._open_span
        if (segment.label, segment.kind) != (label, kind):
            self._finished.append(Span(label, kind, repetition, t0, segment.t0))
            self._open_span = (segment.label, segment.kind, segment.repetition, segment.t0)
        self._segments.append(segment)
        self._starts.append(segment.t0)

    def pop_finished(self, until: float) -> list[Span]:
        """Spans that ended by ``until`` and were not popped before."""
        n = 0
        while n < len(self._finished) and self._finished[n].t1 <= until:
            n += 1
        done, self._finished = self._finished[:n], self._finished[n:]
        return done

    def _plan(self, t: np.ndarray) -> np.ndarray:
        """Planned states ``(n, len(CHANNELS))`` at sorted times ``t``, before shaking."""
        out = np.empty((len(t), len(CHANNELS)))
        first = max(bisect.bisect_right(self._starts, t[0]) - 1, 0)
        last = max(bisect.bisect_right(self._starts, t[-1]) - 1, 0)
        bounds = np.searchsorted(t, self._starts[first + 1 : last + 1])
        lo = 0
        for segment, hi in zip(self._segments[first : last + 1], [*bounds, len(t)]):
            if hi > lo:
                out[lo:hi] = segment(t[lo:hi])
            lo = hi
        return out

    def state(self, t: np.ndarray) -> np.ndarray:
        """Body states ``(n, len(STATE))`` at sorted times ``t``, shaking included."""
        out = self._plan(t)
        out[:, POSE_SLICE] += out[:, GAIN, None] * self.shake(t)
        return out[:, :GAIN]


class PlanEnd:
    """Where the plan on ``self.timeline`` ends so far: for classes that append to it."""

    timeline: Timeline

    @property
    def _now(self) -> float:
        return self.timeline.last.t1

    @property
    def _state(self) -> np.ndarray:
        return self.timeline.last.end
