"""A recording replayed through the live recognizer, as ``hri deploy --source replay:`` feeds it.

The frames come from :class:`~pipeline.sources.replay.ReplaySource` in the batches of the live
loop (``frame_s``, 40 ms), into a :class:`~pipeline.runtime.recognizer.Recognizer` built with
the same gates (:func:`~pipeline.runtime.recognizer.live_config`): ``hri eval stream`` scores
what a deploy on that recording would have recognised, with no offline shortcut.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from pipeline.bundle.load import Bundle
from pipeline.recording.reader import Recording
from pipeline.runtime.recognizer import Counters, Gesture, Recognizer, RecognizerConfig, live_config
from pipeline.runtime.tasks import Mapping
from pipeline.sources.replay import ReplaySource

FRAME_S = 0.04  # the live loop's pass (pipeline.runtime.deploy.DeployConfig.frame_s)


@dataclass(frozen=True)
class Replayed:
    """What the recognizer emitted on one recording, with the recording and its counters."""

    recording: Recording
    gestures: tuple[Gesture, ...]
    counters: Counters
    config: RecognizerConfig


def replay(recording: str | Path | Recording, bundle: Bundle, thresholds: dict[str, float], w: int, k_s: float,
           mapping: Mapping, config: RecognizerConfig = RecognizerConfig(), frame_s: float = FRAME_S) -> Replayed:
    """Every gesture the live recognizer emits on a recording (a path, or one already read),
    frame batch by frame batch."""
    source = ReplaySource(recording.path, recording=recording) if isinstance(recording, Recording) else ReplaySource(recording)
    source.connect()
    bundle.check_layout(source.layout.to_dict(), source.name)
    mapping.check(bundle.labels, bundle.source)
    live = live_config(config, mapping, source.has_uwb, bundle)
    recognizer = Recognizer(bundle, source.layout, thresholds, w, k_s, live)
    found: list[Gesture] = []
    until = source.now_ns()
    while not source.exhausted:
        until += int(frame_s * 1e9)
        found += recognizer.push(source.read(until))
    return Replayed(source.recording, tuple(found), recognizer.counters, live)
