"""``SimSource``: a simulated worker wearing the technaid-5 IMUs and a UWB tag, as a ``Source``.

``cue(step)`` only plans the worker's motion; ``read(until_ns)`` then generates exactly the
IMU frames and UWB fixes stamped at or before ``until_ns`` that were not returned yet, and
the ground-truth annotations that ended by then. Every output is a function of (subject,
seed, cue times) alone, not of how reads split the session: the same subject and seed give
identical arrays. The clock is simulated (``now_ns`` is the time read up to) unless
``realtime``, when it is the wall clock since ``connect`` and reads wait for their frames.

Ground truth: ``Annotation(label, kind, repetition, start_ns, stop_ns)``, static for held
poses (``neutral``, ``SG<n>``, ``B-DG<n>``, ``E-DG<n>``) and dynamic for motions
(``transition``, ``DG<n>``, ``IGT``, ``walk``, ``calibration-motion``); in a ``work`` step, the
activity's label (``bins``, ``screw``, ...) for both. ``repetition`` is the step's. A hold
lasts until the worker reacts to the next cue, so its annotation comes with a later read; the
hold open when the source closes is never annotated.
"""

from __future__ import annotations

import time

import numpy as np

from pipeline.errors import UserError
from pipeline.frames import Annotation, Batch
from pipeline.layout import load_layout
from pipeline.protocol import Step
from pipeline.sim import subjects
from pipeline.sim.body import POSE_SLICE, SITES, Anthropometry, Body
from pipeline.sim.imu import ImuModel, ImuSpec
from pipeline.sim.library import load_library
from pipeline.rotations import exp
from pipeline.sim.streams import Streams
from pipeline.sim.uwb import UwbModel, UwbSpec
from pipeline.sim.worker import Worker

#: 2026-01-05T09:00:00Z, the default start of a simulated session.
START_NS = 1_767_603_600 * 10**9
_POLL_NS = 100_000_000  # a read without ``until_ns``, or a realtime wait, covers at most this


def _mounts(rng: np.random.Generator) -> np.ndarray:
    """Each sensor strapped on 1–3 degrees off its segment's frame, about a random axis."""
    axis = rng.normal(size=(len(SITES), 3))
    angle = np.radians(rng.uniform(1.0, 3.0, len(SITES)))
    return exp(axis / np.linalg.norm(axis, axis=1, keepdims=True) * angle[:, None])


class SimSource:
    def __init__(self, subject: str, seed: int = 0, realtime: bool = False, start_ns: int = START_NS):
        if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
            raise UserError(f"a simulator seed is a whole number >= 0, got {seed!r}")
        person = subjects.subject(subject)
        self.layout = load_layout("technaid-5")
        if self.layout.site_names != SITES:
            raise ValueError(f"the technaid-5 sites {self.layout.site_names} differ from the body's {SITES}")
        self.name = f"sim:{subject}"
        self.has_uwb = True
        self.subject = person
        self.realtime = realtime
        self.start_ns = int(start_ns)
        key = subjects.stable_key(subject)
        session = np.random.default_rng([key, seed, 0])  # how the sensors sit and err today
        body = Body(Anthropometry(person.height), _mounts(session))
        self.worker = Worker(person, load_library(), np.random.default_rng([key, seed, 1]), (key, seed))
        streams = Streams((key, seed, 2))
        self._imu = ImuModel(ImuSpec(), body, self.worker.timeline, streams, session, self.start_ns)
        self._uwb = UwbModel(UwbSpec(), body, self.worker.timeline, streams, session, self.start_ns)
        self._clock_ns = self.start_ns  # everything up to here has been returned
        self._frames = 0
        self._fixes = 0
        self._wall0: int | None = None
        self._closed = False

    def connect(self) -> None:
        if self._wall0 is None:
            self._wall0 = time.monotonic_ns()

    def now_ns(self) -> int:
        if self.realtime and self._wall0 is not None:
            return self.start_ns + time.monotonic_ns() - self._wall0
        return self._clock_ns

    def monotonic_ns(self) -> int:
        """The simulated clock is the host's too: virtual, or the monotonic clock when ``realtime``."""
        return self.now_ns()

    def _check(self) -> None:
        if self._wall0 is None or self._closed:
            raise UserError(f"{self.name}: connect() the source first" if self._wall0 is None else f"{self.name}: the source is closed")

    def cue(self, step: Step) -> None:
        """The worker hears the prompt for ``step`` now and acts it out."""
        self._check()
        self.worker.perform(step, (self.now_ns() - self.start_ns) / 1e9)

    def read(self, until_ns: int | None = None) -> Batch:
        self._check()
        if until_ns is None:
            until_ns = self.now_ns() if self.realtime else self._clock_ns + _POLL_NS
        if self.realtime:
            until_ns = self._pace(until_ns)
        until_ns = max(int(until_ns), self._clock_ns)
        j0, j1 = self._frames, self._imu.grid.count(until_ns)
        m0, m1 = self._fixes, self._uwb.grid.count(until_ns)
        imu = self._imu.frames(j0, j1) if j1 > j0 else ()
        uwb = self._uwb.fixes(m0, m1) if m1 > m0 else None
        spans = self.worker.timeline.pop_finished((until_ns - self.start_ns) / 1e9)
        self._frames, self._fixes, self._clock_ns = j1, m1, until_ns
        return Batch(imu=imu, uwb=uwb, annotations=tuple(
            Annotation(s.label, s.kind, s.repetition, self._ns(s.t0), self._ns(s.t1)) for s in spans
        ))

    def _pace(self, until_ns: int) -> int:
        """Wait (at most a poll interval) for the next frame due; how far the wall clock got."""
        due = min(until_ns, int(self._imu.grid.stamps(self._frames, self._frames + 1)[0]))
        wait = due - self.now_ns()
        if wait > 0:
            time.sleep(min(wait, _POLL_NS) / 1e9)
        return min(until_ns, self.now_ns())

    def _ns(self, t: float) -> int:
        return self.start_ns + round(t * 1e9)

    def truth_pose(self, stamp_ns: np.ndarray) -> np.ndarray:
        """True joint angles ``(n, 13)`` (``body.POSE``, shaking included) at sorted times already read."""
        return self.worker.timeline.state((np.asarray(stamp_ns) - self.start_ns) / 1e9)[:, POSE_SLICE]

    def truth_tag_position(self, stamp_ns: np.ndarray) -> np.ndarray:
        """True UWB tag positions ``(n, 3)`` at sorted times already read."""
        return self._uwb.truth(stamp_ns)

    def close(self) -> None:
        self._closed = True
