"""The early end's falling confidence (``RecognizerConfig.early_floor_s``) and the merge of a
fragment with the block after it (``merge_s``), on synthetic streams whose answer is known.

- Falling confidence: from the confirmation (``early_end_s``) on, each still frame lowers the
  confidence a DG needs to be emitted, linearly from ``early_confidence`` to ``min_confidence``
  at ``early_floor_s``; a DG is emitted on the first still frame it meets it.
- Merge: a dynamic block too short for a DG (a gesture the segmentation split at an inner pause)
  and the block after it, the pause no longer than ``merge_s``, are classified as one block as
  well; the more confident reading wins.

Frames, stand-in bundle and online segmentation are those of test_recognizer_gates (technaid-5
at 25 Hz, w = 20, the default gates: a DG lasts 2-6 s).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pytest
from test_recognizer_gates import LAYOUT, PERIOD_NS, T0_NS, W, FakeBundle, batches

from pipeline.runtime.recognizer import Gesture, Recognizer, RecognizerConfig
from pipeline.segmentation.features import feature_names

CONFIRM, FLOOR = 5, 10  # frames of stillness: the first look (0.2 s) and where the needed confidence bottoms out (0.4 s)
FALLING = RecognizerConfig(early_end_s=CONFIRM / LAYOUT.rate_hz, early_confidence=0.95, min_confidence=0.6,
                           early_floor_s=FLOOR / LAYOUT.rate_hz, merge_s=None)
LEAD = 5  # still frames before the first motion


def at(frame: int) -> int:
    return T0_NS + frame * PERIOD_NS


def run(moving: list[bool], config: RecognizerConfig, bundle: FakeBundle) -> list[Gesture]:
    thresholds = {name: 0.1 for name in feature_names(LAYOUT)}
    r = Recognizer(bundle, LAYOUT, thresholds, W, 3.0, config)
    return [g for b in batches(moving) for g in r.push(b)]


# needed confidence after s still frames: 0.95 - 0.35 (s - 5) / 5 (0.95, 0.88, 0.81, 0.74, 0.67), 0.6 from s = 10 on
@pytest.mark.parametrize("confidence, still", [(0.97, CONFIRM), (0.95, CONFIRM), (0.9, 6), (0.85, 7), (0.7, 9), (0.6, FLOOR)])
def test_a_dg_is_emitted_on_the_first_still_frame_whose_needed_confidence_it_meets(confidence, still):
    n = 75  # a 3 s motion
    moving = [False] * LEAD + [True] * n + [False] * (W + 5)
    [g] = run(moving, FALLING, FakeBundle(confidence))
    assert (g.label, g.start_ns, g.stop_ns) == ("DG1", at(LEAD), at(LEAD + n))  # dated to the first still frame
    assert g.detected_ns == at(LEAD + n + still - 1)


def test_without_a_floor_a_dg_below_the_early_confidence_waits_for_eq_1():
    n = 75
    moving = [False] * LEAD + [True] * n + [False] * (W + 5)
    [g] = run(moving, RecognizerConfig(early_end_s=FALLING.early_end_s, early_floor_s=None, merge_s=None), FakeBundle(0.85))
    assert g.detected_ns == at(LEAD + n + W - 1)


def test_below_min_confidence_nothing_is_emitted_early_or_at_eq_1():
    moving = [False] * LEAD + [True] * 75 + [False] * (W + 5)
    assert run(moving, FALLING, FakeBundle(0.55)) == []


def test_motion_resuming_before_the_needed_confidence_is_met_keeps_one_block():
    """Still for 7 frames (needed 0.81 > 0.75), moving again: one DG over both motions, known on
    the 8th still frame after the second (needed 0.74)."""
    moving = [False] * LEAD + [True] * 40 + [False] * 7 + [True] * 30 + [False] * (W + 5)
    end = LEAD + 77
    [g] = run(moving, FALLING, FakeBundle(0.75))
    assert (g.start_ns, g.stop_ns, g.detected_ns) == (at(LEAD), at(end), at(end + 8 - 1))


@dataclass
class DgOnly(FakeBundle):
    """A DG head alone (EAAI's bundle): a still pose between two motions is no SG."""

    kinds: tuple[str, ...] = ("dg",)


SPLIT = [False] * LEAD + [True] * 30 + [False] * (W + 3) + [True] * 30 + [False] * (W + 5)  # 1.2 s, 0.92 s still, 1.2 s


@pytest.mark.parametrize("early_end_s", [None, FALLING.early_end_s])
def test_two_fragments_across_a_short_pause_are_one_dg(early_end_s):
    """Each motion is shorter than a DG (2 s); across a pause of w + 3 frames (< merge_s) their
    union (3.3 s) is one DG, from the first fragment's start to the second's end."""
    config = RecognizerConfig(early_end_s=early_end_s, early_floor_s=FALLING.early_floor_s, merge_s=1.5)
    [g] = run(SPLIT, config, DgOnly(0.9))
    assert (g.label, g.start_ns, g.stop_ns) == ("DG1", at(LEAD), at(LEAD + 30 + W + 3 + 30))


@pytest.mark.parametrize("merge_s", [None, 0.8])
def test_fragments_are_not_merged_when_merging_is_off_or_the_pause_is_longer(merge_s):
    assert run(SPLIT, RecognizerConfig(early_end_s=None, merge_s=merge_s), DgOnly(0.9)) == []


class ByCall(DgOnly):
    """A DG head answering a fixed sequence of (label, confidence), one per call."""

    def __init__(self, answers: list[tuple[str, float]]):
        super().__init__()
        self.answers = iter(answers)

    def predict(self, kind: str, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        label, confidence = next(self.answers)
        return np.array([label]), np.array([confidence])


@pytest.mark.parametrize("answers, want", [([("DG1", 0.7), ("DG2", 0.9)], ("DG2", LEAD)),
                                           ([("DG1", 0.9), ("DG2", 0.7)], ("DG1", LEAD + 30 + W + 3)),
                                           ([("DG1", 0.8), ("DG2", 0.8)], ("DG1", LEAD + 30 + W + 3))])
def test_a_block_after_a_fragment_is_read_alone_and_with_it_and_the_surer_reading_wins(answers, want):
    """A fragment (1.2 s), then a DG-long block (2.4 s): the block alone (first call) and with the
    fragment (second call) are classified; the more confident is emitted, the block alone on a tie."""
    moving = [False] * LEAD + [True] * 30 + [False] * (W + 3) + [True] * 60 + [False] * (W + 5)
    [g] = run(moving, RecognizerConfig(early_end_s=None, merge_s=1.5), ByCall(answers))
    assert (g.label, g.start_ns, g.stop_ns) == (want[0], at(want[1]), at(LEAD + 30 + W + 3 + 60))


@pytest.mark.parametrize("early_end, merge, want", [(None, None, (0.25, 1.5)), (0, None, (None, 1.5)), (None, 0, (0.25, None)),
                                                    (0, 0, (None, None)), (0.3, 1.0, (0.3, 1.0))])
def test_the_command_line_options_keep_the_default_or_switch_it_off_at_0(early_end, merge, want):
    config = RecognizerConfig.from_options(1.0, early_end, merge)
    assert (config.early_end_s, config.merge_s) == want and config.zone_m == 1.0
