"""The shift protocol: ordinary work between sparse commands, acted by the simulated worker.

Sessions are short custom protocols (a minute of work or less), the one with every activity
recorded once per module.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import yaml
from hypothesis import given, settings
from hypothesis import strategies as st

from conftest import invoke_hri, simulate
from pipeline.datasets import gesture_blocks
from pipeline.errors import UserError
from pipeline.protocol import WORK_ACTIVITIES, expand, load_protocol
from pipeline.recording.reader import Recording, read_recording
from pipeline.segmentation.features import motion_features
from pipeline.segmentation.motion import OfflineMotion
from pipeline.segmentation.session import MotionParams, calibration_blocks, fit_thresholds
from pipeline.sim import SimSource
from pipeline.sim.body import SITES

CALIBRATION = {"calibration": {"static_s": 5, "motion_s": 5}}
WORK = {"work": {"seconds": 60, "activities": list(WORK_ACTIVITIES)}}
COMMANDS = {"gestures": {"labels": ["SG7", "DG1"], "repetitions": 1, "ready_s": 2.0}}


@pytest.fixture(scope="module")
def shift(tmp_path_factory) -> Recording:
    """Calibration, a minute of work (10 s per activity: a carry takes that long), then two commands; subject C."""
    proto = expand({"name": "short-shift", "sections": [CALIBRATION, WORK, COMMANDS]})
    return read_recording(simulate(tmp_path_factory.mktemp("shift") / "C.mcap", "C", proto))


def test_builtin_shift_alternates_long_work_with_sparse_commands():
    p = load_protocol("shift")
    work = [s for s in p.steps if s.kind == "work"]
    commands = [s for s in p.steps if s.kind in ("sg", "dg", "composed")]
    assert [s.label for s in commands] == ["DG1", "SG7", "SG2", "SG4"]
    assert {s.label for s in work} == set(WORK_ACTIVITIES)
    assert sum(s.duration_s for s in work) >= 300 and sum(s.duration_s for s in work) / p.duration_s > 0.9
    between = [i for i, s in enumerate(p.steps) if s.kind in ("sg", "dg")]
    assert all(any(s.kind == "work" for s in p.steps[a:b]) for a, b in zip(between, between[1:]))


@settings(deadline=None)
@given(seconds=st.floats(0.5, 600), activities=st.lists(st.sampled_from(WORK_ACTIVITIES), min_size=1, max_size=8))
def test_a_work_section_is_one_work_step_per_activity_sharing_its_seconds(seconds, activities):
    p = expand({"name": "w", "sections": [{"work": {"seconds": seconds, "activities": activities}}]})
    assert [(s.kind, s.label) for s in p.steps] == [("work", a) for a in activities]
    assert sum(s.duration_s for s in p.steps) == pytest.approx(seconds)


@pytest.mark.parametrize("section, field", [
    ({"activities": ["bins", "juggle"]}, "activities"),
    ({"activities": []}, "activities"),
    ({"activities": "bins"}, "activities"),
    ({"seconds": 0}, "seconds"),
    ({"seconds": -5}, "seconds"),
    ({"seconds": "long"}, "seconds"),
])
def test_bad_work_sections_are_one_line_naming_the_field(section, field):
    with pytest.raises(UserError, match=rf"field 'sections\[0\]\.work\.{field}'") as e:
        expand({"name": "w", "sections": [{"work": section}]})
    assert "\n" not in str(e.value)


def test_hri_record_refuses_an_unknown_activity_in_one_line(tmp_path):
    bad = tmp_path / "bad.yaml"
    bad.write_text(yaml.safe_dump({"name": "bad", "sections": [{"work": {"activities": ["juggle"]}}]}))
    code, _, err = invoke_hri("record", "--subject", "A", "--protocol", str(bad), cwd=tmp_path)
    assert code == 1 and "juggle" in err and "bins, screw, carry, walk, talk, scratch" in err
    assert len(err.strip().splitlines()) == 1 and not list(tmp_path.rglob("*.mcap"))


def test_work_steps_are_annotated_and_their_motion_labelled_with_the_activity(shift):
    steps = [a for a in shift.annotations if a.kind == "work"]
    assert [a.label for a in steps] == list(WORK_ACTIVITIES)
    assert all(a.stop_ns == b.start_ns for a, b in zip(steps, steps[1:]))  # one unbroken stretch
    assert steps[-1].stop_ns - steps[0].start_ns == 60 * 10**9
    truth = [a for a in shift.annotations if a.kind in ("static", "dynamic")]
    for step in steps:
        covered = {}
        for a in truth:
            overlap = min(a.stop_ns, step.stop_ns) - max(a.start_ns, step.start_ns)
            if overlap > 0:
                covered[a.label] = covered.get(a.label, 0) + overlap
        assert covered[step.label] > 0.7 * (step.stop_ns - step.start_ns), covered
    assert not any(a.label[:2] in ("SG", "DG", "B-", "E-") for a in truth if steps[0].start_ns <= a.start_ns < steps[-1].stop_ns)


def test_work_never_becomes_a_gesture_sample(shift):
    blocks = gesture_blocks(shift)
    work_end = max(a.stop_ns for a in shift.annotations if a.kind == "work")
    assert sorted(b.label for b in blocks) == ["DG1", "SG7"]
    assert all(b.start_ns >= work_end for b in blocks)


def _work_motion(rec: Recording) -> dict[str, tuple[float, np.ndarray]]:
    """Per activity: the share of frames m(i) calls motion (thresholds fitted on the calibration), and
    the mean |feature| relative to the whole session's."""
    table = motion_features(rec)
    params = MotionParams(population=20, generations=8)
    ga, _ = fit_thresholds(*calibration_blocks(rec, table, params.trim_s), params)
    m = OfflineMotion(ga.thresholds_, params.w, params.k_s).transform(table.values)
    scale = np.abs(table.values).mean(axis=0)
    out = {}
    for a in (a for a in rec.annotations if a.kind == "work"):
        inside = (table.stamp_ns >= a.start_ns) & (table.stamp_ns < a.stop_ns)
        out[a.label] = (float(m[inside].mean()), np.abs(table.values[inside]).mean(axis=0) / scale)
    return out


def test_work_moves_most_of_the_time_and_each_activity_differently(shift):
    motion = _work_motion(shift)
    shares = [share for share, _ in motion.values()]
    assert min(shares) > 0.4 and np.median(shares) > 0.7, motion  # scratching is mostly standing about
    profiles = {label: profile for label, (_, profile) in motion.items()}
    for a in WORK_ACTIVITIES:
        for b in WORK_ACTIVITIES[WORK_ACTIVITIES.index(a) + 1:]:
            assert np.abs(profiles[a] - profiles[b]).mean() > 0.15, (a, b)


def _frames(sections: list, seed: int = 0, subject: str = "A") -> tuple[list, np.ndarray, np.ndarray]:
    """Drive a source through ``sections`` as the recorder does: step spans, stamps and (n, 5, 10) IMU values."""
    proto = expand({"name": "t", "sections": sections})
    src = SimSource(subject, seed)
    src.connect()
    spans, batches = [], []
    for step in proto.steps:
        start = src.now_ns()
        src.cue(step)
        batches.append(src.read(until_ns=start + step.duration_ns))
        spans.append((step.kind, start, src.now_ns()))
    by_site = {s: [i for b in batches for i in b.imu if i.site == s] for s in SITES}
    stamps = np.concatenate([i.stamp_ns for i in by_site[SITES[0]]])
    values = np.stack([np.concatenate([np.hstack([i.quat, i.gyr, i.acc]) for i in by_site[s]]) for s in SITES], axis=1)
    return spans, stamps, values


SHORT_WORK = {"work": {"seconds": 20, "activities": ["bins", "carry", "talk", "screw"]}}


def test_the_same_seed_gives_identical_work_and_another_seed_other_work():
    spans, stamps, values = _frames([SHORT_WORK], seed=4)
    again = _frames([SHORT_WORK], seed=4)
    assert spans == again[0] and np.array_equal(stamps, again[1]) and np.array_equal(values, again[2])
    other = _frames([SHORT_WORK], seed=5)[2]
    n = min(len(values), len(other))
    assert not np.allclose(values[:n], other[:n], atol=1e-3)


def test_work_after_other_sections_leaves_their_frames_untouched():
    base = [CALIBRATION, {"gestures": {"labels": ["SG2", "DG3"], "repetitions": 1}}]
    spans, stamps, values = _frames(base, subject="D")
    longer = _frames([*base, SHORT_WORK], subject="D")
    assert longer[0][: len(spans)] == spans
    n = len(stamps)
    assert np.array_equal(longer[1][:n], stamps) and np.array_equal(longer[2][:n], values)
    assert len(longer[1]) > n + 20 * 24  # and the work was recorded after them


def test_work_steps_draw_nothing_from_the_generator_of_the_other_steps():
    proto = expand({"name": "t", "sections": [CALIBRATION, SHORT_WORK]})
    src = SimSource("E", 0)
    src.connect()
    for step in proto.steps:
        before = src.worker.rng.bit_generator.state
        src.cue(step)
        assert (src.worker.rng.bit_generator.state == before) == (step.kind == "work")
        src.read(until_ns=src.now_ns() + step.duration_ns)


def test_the_shift_protocol_records_from_the_command_line(tmp_path):
    code, out, err = invoke_hri("record", "--subject", "B", "--protocol", "shift", "--out", tmp_path / "s.mcap", cwd=tmp_path)
    assert code == 0, err
    rec = read_recording(Path(tmp_path / "s.mcap"))
    assert rec.session["protocol"] == "shift"
    assert sum(a.kind == "work" for a in rec.annotations) == sum(s.kind == "work" for s in load_protocol("shift").steps)
