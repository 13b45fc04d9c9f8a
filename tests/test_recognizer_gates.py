"""The live recognizer's gates at their edges (README, The live runtime): an SG is a pose held
0.6 s, a DG a motion of 2-6 s, nothing below 60 % confidence or from a block begun outside the
1 m zone, and a stuck sensor (a reading repeated exactly in the next 5 frames) counts as motion.

Frames are hand-made technaid-5 frames at 25 Hz (40 ms apart), fed one per batch as a live
source delivers them, through the real online segmentation (threshold 0.1 per feature, k_s 3):
a still frame carries sensor noise only, a moving frame turns the torso at 1 rad/s. The
bundle is a stand-in that answers one label with a set confidence, so the gates alone decide.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import pytest

from pipeline.features.spec import FeatureSpec
from pipeline.frames import Batch, ImuBatch, UwbBatch
from pipeline.layout import load_layout
from pipeline.runtime.recognizer import Recognizer
from pipeline.segmentation.features import feature_names

LAYOUT = load_layout("technaid-5")
PERIOD_NS = 40_000_000
T0_NS = 1_765_875_600_000_000_000
W = 20
#: Arms raised forward (90 deg about x), torso upright: a pose, not rest.
RAISED = np.array([np.cos(np.pi / 4), np.sin(np.pi / 4), 0.0, 0.0])
UPRIGHT = np.array([1.0, 0.0, 0.0, 0.0])
INSIDE_M, OUTSIDE_M = 0.95, 1.05


def frames_of(seconds: float) -> int:
    return round(seconds * LAYOUT.rate_hz)


@dataclass
class FakeBundle:
    """What the recognizer uses of a bundle: two heads, the feature spec, and ``predict``."""

    confidence: float = 0.9
    kinds: tuple[str, ...] = ("sg", "dg")
    source: str = "fake.onnx"
    manifest: dict = field(default_factory=lambda: {"feature_spec": FeatureSpec().to_dict()})

    def predict(self, kind: str, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        assert np.isfinite(x).all()
        return np.array([f"{kind.upper()}1"]), np.array([self.confidence])


def batches(moving: list[bool], uwb: dict[int, float] | None = None, stuck: range = range(0), seed: int = 0) -> list[Batch]:
    """One batch per frame; ``uwb`` maps a frame index to the tag's distance from the robot base
    then (default: inside the zone from the first frame); frames in ``stuck`` repeat the right
    forearm's previous reading exactly."""
    rng = np.random.default_rng(seed)
    uwb = {0: INSIDE_M} if uwb is None else uwb
    out, last = [], {}
    for i, move in enumerate(moving):
        stamp = np.array([T0_NS + i * PERIOD_NS])
        imu = []
        for site in LAYOUT.sites:
            quat = UPRIGHT if site.name == "torso" else RAISED
            gyr = rng.normal(0, 0.01, 3) + (np.array([1.0, 0.0, 0.0]) if move and site.name == "torso" else 0.0)
            w, x, _, _ = quat  # gravity in the sensor frame for a rotation about x
            acc = 9.81 * np.array([0.0, 2 * w * x, 1 - 2 * x * x]) + rng.normal(0, 0.02, 3)
            reading = last[site.name] if i in stuck and site.name == "right_forearm" else (quat, gyr, acc)
            last[site.name] = reading
            imu.append(ImuBatch(site.name, stamp, stamp + 5_000_000, *(a[None, :] for a in reading)))
        fix = UwbBatch(stamp, stamp, np.array([[uwb[i], 0.0, 1.0]])) if i in uwb else None
        out.append(Batch(imu=tuple(imu), uwb=fix))
    return out


def recognizer(confidence: float = 0.9) -> Recognizer:
    thresholds = {name: 0.1 for name in feature_names(LAYOUT)}
    return Recognizer(FakeBundle(confidence), LAYOUT, thresholds, W, 3.0)  # the default gates


def run(moving: list[bool], confidence: float = 0.9, **kw) -> tuple[list, Recognizer]:
    r = recognizer(confidence)
    gestures = [g for b in batches(moving, **kw) for g in r.push(b)]
    return gestures, r


def pose_then_motion(hold: int) -> list[bool]:
    """A pose of ``hold`` frames, then a motion long enough to end it."""
    return [False] * hold + [True] * 5


def motion(n: int) -> list[bool]:
    """A short pose (no SG), a motion of ``n`` frames, then still until segmentation sees it end:
    m(i) falls w frames after the last moving frame and dates the end back by w - 1 frames, so
    the dynamic block lasts exactly ``n`` frames."""
    return [False] * 5 + [True] * n + [False] * (W + 5)


@pytest.mark.parametrize("hold_s, found", [(0.56, []), (0.6, ["SG1"]), (0.64, ["SG1"])])
def test_a_pose_held_0_6_s_is_an_sg(hold_s, found):
    gestures, r = run(pose_then_motion(frames_of(hold_s)))
    assert [g.label for g in gestures] == found and r.counters.rest == 0
    for g in gestures:
        assert g.kind == "sg" and (g.stop_ns - g.start_ns) / 1e9 == pytest.approx(hold_s)


@pytest.mark.parametrize("seconds, found", [(1.96, []), (2.0, ["DG1"]), (6.0, ["DG1"]), (6.04, [])])
def test_a_motion_of_2_to_6_s_is_a_dg(seconds, found):
    gestures, _ = run(motion(frames_of(seconds)))
    assert [g.label for g in gestures] == found
    for g in gestures:
        assert g.kind == "dg" and (g.stop_ns - g.start_ns) / 1e9 == pytest.approx(seconds)


@pytest.mark.parametrize("confidence, sent", [(np.nextafter(0.6, 0.0), False), (0.6, True)])
@pytest.mark.parametrize("moving", [pose_then_motion(frames_of(1.0)), motion(frames_of(3.0))], ids=["sg", "dg"])
def test_nothing_below_60_percent_confidence_is_sent(moving, confidence, sent):
    gestures, r = run(moving, confidence)
    assert len(gestures) == sent and r.counters.low_confidence == (not sent)


@pytest.mark.parametrize("uwb, sent", [
    ({0: INSIDE_M}, True),  # inside from the pose's first frame
    ({0: OUTSIDE_M, 1: INSIDE_M}, False),  # came inside one frame after the pose began
    ({0: INSIDE_M, 10: OUTSIDE_M, 11: INSIDE_M}, False),  # stepped out and back in during the pose
    ({}, False),  # no UWB fix yet is outside
])
def test_a_block_begun_outside_the_1_m_zone_sends_nothing(uwb, sent):
    gestures, r = run(pose_then_motion(frames_of(1.0)), uwb=uwb)
    assert len(gestures) == sent and r.counters.outside_zone == (not sent)


@pytest.mark.parametrize("repeats", [4, 5])
def test_a_reading_repeated_5_times_in_a_row_counts_as_motion(repeats):
    """A pose held 1 s, then the right forearm repeats its last reading in the next ``repeats``
    frames (``repeats + 1`` identical frames): the 5th repeat is motion, which ends the pose there."""
    hold = frames_of(1.0)
    gestures, r = run([False] * (hold + 10), stuck=range(hold, hold + repeats))
    if repeats < 5:
        assert gestures == [] and r.counters.blocks == 0  # still one pose
    else:
        [sg] = gestures
        assert sg.label == "SG1" and sg.stop_ns == T0_NS + (hold + repeats - 1) * PERIOD_NS
