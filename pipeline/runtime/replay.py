"""A recording replayed through the live recognizer, as ``hri deploy --source replay:`` feeds it.

The frames come from :class:`~pipeline.sources.replay.ReplaySource` in the batches of the live
loop (``frame_s``, 40 ms), into a :class:`~pipeline.runtime.recognizer.Recognizer` built with
the same checks and gates (:func:`~pipeline.runtime.recognizer.live_recognizer`): ``hri eval stream`` scores
what a deploy on that recording would have recognised, with no offline shortcut.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from pathlib import Path

from pipeline.bundle.load import Bundle
from pipeline.recording.reader import Recording
from pipeline.runtime.recognizer import Counters, Gesture, RecognizerConfig, live_recognizer
from pipeline.runtime.tasks import Mapping
from pipeline.sources.replay import ReplaySource

FRAME_S = 0.04  # the live loop's pass (pipeline.runtime.deploy.DeployConfig.frame_s)


@dataclass(frozen=True)
class Replayed:
    """What the recognizer emitted on one recording, with the recording, its counters, and the wall
    time of each batch's ``push``."""

    recording: Recording
    gestures: tuple[Gesture, ...]
    counters: Counters
    config: RecognizerConfig
    push_s: tuple[float, ...] = ()


def replay(recording: str | Path | Recording, bundle: Bundle, thresholds: dict[str, float], w: int, k_s: float,
           mapping: Mapping, config: RecognizerConfig = RecognizerConfig(), frame_s: float = FRAME_S) -> Replayed:
    """Every gesture the live recognizer emits on a recording (a path, or one already read),
    frame batch by frame batch."""
    return replay_runs(recording, ((bundle, config),), thresholds, w, k_s, mapping, frame_s)[0]


def replay_runs(recording: str | Path | Recording, runs: tuple[tuple[Bundle, RecognizerConfig], ...],
                thresholds: dict[str, float], w: int, k_s: float, mapping: Mapping,
                frame_s: float = FRAME_S) -> tuple[Replayed, ...]:
    """:func:`replay` with one recognizer per (bundle, config), all fed the same batches in one pass
    (the recording is read once), e.g. a baseline and a method, or bundles trained with and without
    a class, compared in the same run, each push timed beside the others'."""
    source = ReplaySource(recording.path, recording=recording) if isinstance(recording, Recording) else ReplaySource(recording)
    source.connect()
    recognizers = [live_recognizer(b, source, mapping, thresholds, w, k_s, c) for b, c in runs]
    found: list[list[Gesture]] = [[] for _ in runs]
    costs: list[list[float]] = [[] for _ in runs]
    until = source.now_ns()
    while not source.exhausted:
        until += int(frame_s * 1e9)
        batch = source.read(until)
        for recognizer, gestures, cost in zip(recognizers, found, costs):
            t = time.perf_counter()
            gestures += recognizer.push(batch)
            cost.append(time.perf_counter() - t)
    return tuple(Replayed(source.recording, tuple(g), r.counters, r.config, tuple(t))
                 for r, g, t in zip(recognizers, found, costs))
