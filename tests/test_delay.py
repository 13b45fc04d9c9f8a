"""The early end of a dynamic gesture (``RecognizerConfig.early_end_s``): a DG block still for the
confirmation is classified up to where the stillness began and emitted then if confident, long
before eq. 1's end (w - 1 frames after the motion); a block is emitted once; off, nothing changes;
and ``replay_runs`` feeds several configs one pass as if each were replayed alone.

Frames, stand-in bundle and online segmentation are those of test_recognizer_gates: technaid-5
at 25 Hz, w = 20, a moving frame turns the torso at 1 rad/s, the bundle answers one label.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from test_recognizer_gates import LAYOUT, PERIOD_NS, T0_NS, W, FakeBundle, batches

from pipeline.runtime.recognizer import Gesture, Recognizer, RecognizerConfig
from pipeline.runtime.replay import FRAME_S, replay, replay_runs
from pipeline.runtime.tasks import Mapping
from pipeline.segmentation.features import feature_names

CONFIRM = 5  # frames: 0.2 s at 25 Hz
# the needed confidence held at early_confidence (the falling one: test_eaaiexact)
EARLY = RecognizerConfig(early_end_s=CONFIRM / LAYOUT.rate_hz, early_confidence=0.9, early_floor_s=None)
EQ1 = RecognizerConfig(early_end_s=None)  # the paper's: a DG is known at eq. 1's end only
LEAD = 5  # still frames before the first motion (a pose too short for an SG)


def run(moving: list[bool], config: RecognizerConfig = EQ1, confidence: float = 0.95) -> list[Gesture]:
    thresholds = {name: 0.1 for name in feature_names(LAYOUT)}
    r = Recognizer(FakeBundle(confidence), LAYOUT, thresholds, W, 3.0, config)
    return [g for b in batches(moving) for g in r.push(b)]


def at(frame: int) -> int:
    return T0_NS + frame * PERIOD_NS


def test_the_early_end_fires_at_the_confirmation_exactly():
    """A 3 s motion: the DG is known on the CONFIRM-th still frame, dated to the first still frame;
    eq. 1 knows the same block on the w-th."""
    n = 75
    moving = [False] * LEAD + [True] * n + [False] * (W + 5)
    end = LEAD + n  # the first still frame
    [early] = run(moving, EARLY)
    [late] = run(moving)
    assert (early.label, early.start_ns, early.stop_ns) == (late.label, late.start_ns, late.stop_ns) == ("DG1", at(LEAD), at(end))
    assert early.detected_ns == at(end + CONFIRM - 1) and late.detected_ns == at(end + W - 1)


@pytest.mark.parametrize("pause", [1, CONFIRM - 1])
def test_a_pause_shorter_than_the_confirmation_keeps_one_block(pause):
    """Motion resuming before the confirmation: one DG over both motions, known at the
    confirmation after the second."""
    moving = [False] * LEAD + [True] * 40 + [False] * pause + [True] * 30 + [False] * (W + 5)
    end = LEAD + 70 + pause
    [g] = run(moving, EARLY)
    assert (g.start_ns, g.stop_ns, g.detected_ns) == (at(LEAD), at(end), at(end + CONFIRM - 1))


def test_a_block_emitted_early_is_not_emitted_again_when_motion_resumes_within_w():
    """A pause of CONFIRM frames (< w) emits the DG; the motion resuming keeps it one block
    (no SG, no second DG), and eq. 1's end of that block emits nothing."""
    pause = CONFIRM
    moving = [False] * LEAD + [True] * 60 + [False] * pause + [True] * 30 + [False] * (W + 5)
    [g] = run(moving, EARLY)
    assert (g.stop_ns, g.detected_ns) == (at(LEAD + 60), at(LEAD + 60 + CONFIRM - 1))
    assert run(moving) == [replace(g, stop_ns=at(LEAD + 60 + pause + 30), detected_ns=at(LEAD + 95 + W - 1))]


@pytest.mark.parametrize("confidence", [0.85, 0.6])
def test_below_the_early_confidence_eq_1_decides(confidence):
    """Not sure enough at the confirmation: nothing then, and eq. 1's end emits as without early end."""
    moving = [False] * LEAD + [True] * 75 + [False] * (W + 5)
    assert run(moving, EARLY, confidence) == run(moving, EQ1, confidence) != []


def test_outside_the_dg_gates_nothing_is_emitted_early():
    moving = [False] * LEAD + [True] * 45 + [False] * (W + 5)  # 1.8 s: a transition
    assert run(moving, EARLY) == [] == run(moving)


@settings(max_examples=8, deadline=None)
@given(st.lists(st.tuples(st.booleans(), st.integers(1, 70)), min_size=1, max_size=6))
def test_an_early_end_never_sure_enough_gives_eq_1_events_exactly(runs):
    """Eq. 1 alone and an early end that is never sure enough emit the same events."""
    moving = [m for m, n in runs for _ in range(n)] + [False] * (W + 5)
    never = replace(EARLY, early_confidence=1.0)
    assert run(moving, never, 0.95) == run(moving)


class ServedBundle(FakeBundle):
    """The stand-in with what a replay checks first: labels and the layout."""

    labels = {"sg": ["SG1"], "dg": ["DG1"]}

    def check_layout(self, layout: dict, source: str) -> None:
        assert layout == LAYOUT.to_dict()


def test_configs_replayed_in_one_pass_are_each_what_their_own_replay_gives(technaid_file):
    thresholds = {name: 0.1 for name in feature_names(LAYOUT)}
    configs = (EQ1, EARLY)
    bundle = ServedBundle()
    together = replay_runs(technaid_file.path, tuple((bundle, c) for c in configs), thresholds, W, 3.0, Mapping({}, "none"))
    for config, r in zip(configs, together):
        alone = replay(technaid_file.path, ServedBundle(), thresholds, W, 3.0, Mapping({}, "none"), config)
        assert (r.gestures, r.counters, r.config) == (alone.gestures, alone.counters, alone.config)
        assert len(r.push_s) == len(alone.push_s) >= round(10.0 / FRAME_S) - 1 and min(r.push_s) > 0  # one per batch


class FirstNone(FakeBundle):
    """A DG head that calls the first block it sees ``none`` (the move into a start pose), then DG1."""

    def __init__(self) -> None:
        super().__init__(0.99)
        self.calls = 0

    def predict(self, kind: str, x):
        if kind == "dg":
            self.calls += 1
            if self.calls == 1:
                return np.array(["none"]), np.array([0.99])
        return super().predict(kind, x)


def test_an_early_end_that_finds_no_gesture_leaves_the_block_to_go_on():
    """At the confirmation the block so far is ``none``: nothing is decided, and eq. 1's end
    emits the DG the whole block is (had it been decided, the DG would be lost)."""
    moving = [False] * LEAD + [True] * 75 + [False] * (W + 5)
    thresholds = {name: 0.1 for name in feature_names(LAYOUT)}
    r = Recognizer(FirstNone(), LAYOUT, thresholds, W, 3.0, EARLY)
    got = [g for b in batches(moving) for g in r.push(b)]
    assert [(g.label, g.detected_ns) for g in got] == [("DG1", at(LEAD + 75 + W - 1))]


@pytest.mark.parametrize("composed, want", [(("DG1+SG1",), ["DG1", "DG1+SG1"]), (("DG3+SG6",), ["DG1", "SG1"]),
                                            (None, ["DG1", "DG1+SG1"])])
def test_a_dg_end_pose_and_sg_are_composed_only_when_composed_names_them(composed, want):
    """DG, its end pose, a short move, an SG: one composed gesture if it is one of ``composed``
    (live: the mapping's), else the SG on its own (the worker gave two commands)."""
    moving = [False] * LEAD + [True] * 75 + [False] * 30 + [True] * 12 + [False] * 30 + [True] * 12 + [False] * (W + 5)
    assert [g.label for g in run(moving, replace(EQ1, composed=composed), 0.99)] == want
