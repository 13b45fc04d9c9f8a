"""Fidelity of the built-in simulator: signal physics, ground truth, subjects, determinism, speed.

Sessions are short protocols driven as the recorder drives a source, cached per subject.
"""

from __future__ import annotations

import functools
import os
import subprocess
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from pipeline.errors import UserError
from pipeline.frames import Annotation
from pipeline.protocol import Step, expand, load_protocol
from pipeline.sim import SimSource
from pipeline.sim.body import ARM_AXIS, SITES, arm_directions
from pipeline.sim.cell import ZONE_RADIUS_M
from pipeline.sim.library import load_library, parse_library
from pipeline.sim.subjects import subject

LABELS = [f"SG{i}" for i in range(1, 9)] + [f"DG{i}" for i in range(1, 5)]
GESTURES = [{"gestures": {"labels": LABELS, "repetitions": 5}}]
COMPOSED = [{"composed": {"sequences": [["DG1", "SG2"], ["DG3", "SG7"]], "repetitions": 2}}]
WITH_WALK = [{"calibration": {"static_s": 5, "motion_s": 6}}, {"walk": {"seconds": 8}}, {"gestures": {"labels": ["SG1", "DG2"], "repetitions": 1}}]
G = 9.81
FRAME_NS = 40_000_000


@dataclass
class Session:
    source: SimSource
    steps: list  # (Step, start_ns, stop_ns) as prompted
    reads: list  # (until_ns, Batch)
    stamps: np.ndarray
    log: np.ndarray
    quat: dict[str, np.ndarray]
    gyr: dict[str, np.ndarray]
    acc: dict[str, np.ndarray]
    truth: list[Annotation]
    uwb_stamps: np.ndarray
    uwb_pos: np.ndarray

    def frames(self, a: Annotation, trim_s: float = 0.0) -> np.ndarray:
        """Indices of the frames inside an annotation, ``trim_s`` away from its edges."""
        trim = round(trim_s * 1e9)
        return np.nonzero((self.stamps >= a.start_ns + trim) & (self.stamps <= a.stop_ns - trim))[0]

    def labelled(self, label: str) -> list[Annotation]:
        return [a for a in self.truth if a.label == label]

    def static_frames(self, min_s: float = 1.0, trim_s: float = 0.3) -> np.ndarray:
        blocks = [self.frames(a, trim_s) for a in self.truth if a.kind == "static" and a.stop_ns - a.start_ns >= min_s * 1e9]
        return np.concatenate(blocks)


def record(subject_id: str, sections: list, seed: int = 0, reads_per_step: int = 1) -> Session:
    """Drive a source through a protocol like the recorder does, splitting each step into reads."""
    protocol = expand({"name": "test", "seed": 3, "sections": sections})
    source = SimSource(subject_id, seed)
    source.connect()
    reads, steps = [], []
    for step in protocol.steps:
        start = source.now_ns()
        steps.append((step, start, start + step.duration_ns))
        source.cue(step)
        for k in range(1, reads_per_step + 1):
            until = start + step.duration_ns * k // reads_per_step
            reads.append((until, source.read(until_ns=until)))
    batches = [b for _, b in reads]

    def cat(site: str, field: str) -> np.ndarray:
        return np.concatenate([getattr(i, field) for b in batches for i in b.imu if i.site == site])

    return Session(
        source, steps, reads, cat("torso", "stamp_ns"), cat("torso", "log_ns"),
        {s: cat(s, "quat") for s in SITES}, {s: cat(s, "gyr") for s in SITES}, {s: cat(s, "acc") for s in SITES},
        [a for b in batches for a in b.annotations],
        np.concatenate([b.uwb.stamp_ns for b in batches if b.uwb]), np.concatenate([b.uwb.pos for b in batches if b.uwb]),
    )


@functools.cache
def gestures(subject_id: str) -> Session:
    return record(subject_id, GESTURES)


def rotations(q: np.ndarray) -> Rotation:
    return Rotation.from_quat(q, scalar_first=True)


def torso_frame_directions(s: Session, idx: np.ndarray) -> np.ndarray:
    """Arm segment directions ``(4, n, 3)`` in the torso frame from the reported orientations."""
    torso = rotations(s.quat["torso"][idx]).inv()
    return np.stack([(torso * rotations(s.quat[site][idx])).apply(ARM_AXIS) for site in SITES[1:]])


def angle_deg(u: np.ndarray, v: np.ndarray) -> np.ndarray:
    cos = np.sum(u * v, axis=-1) / (np.linalg.norm(u, axis=-1) * np.linalg.norm(v, axis=-1))
    return np.degrees(np.arccos(np.clip(cos, -1.0, 1.0)))


# -- signal physics ----------------------------------------------------------------------------


@pytest.mark.parametrize("subject_id, gyr_p95", [("A", 0.05), ("C", 0.15)])
def test_static_frames_feel_gravity_and_little_rotation(subject_id, gyr_p95):
    """Held poses: |acc| within 0.3 m/s² of g and |gyr| at noise + shaking level (95th percentile).

    Gyro noise is 0.004 rad/s per axis plus a bias of sd 0.003; an expert's shaking adds about
    0.02 rad/s, a first-timer's two to three times that. Motion is two orders of magnitude above.
    """
    s = gestures(subject_id)
    idx = s.static_frames()
    dg = np.concatenate([s.frames(a) for a in s.truth if a.label.startswith("DG")])
    assert len(idx) > 500
    for site in SITES:
        assert np.percentile(np.abs(np.linalg.norm(s.acc[site][idx], axis=1) - G), 95) < 0.3, site
        assert np.percentile(np.linalg.norm(s.gyr[site][idx], axis=1), 95) < gyr_p95, site
    moving = np.max([np.linalg.norm(s.gyr[site][dg], axis=1) for site in SITES], axis=0)
    assert np.median(moving) > 0.5  # an order of magnitude above an expert's held pose


def test_static_acc_points_along_gravity_of_reported_orientation():
    s = gestures("B")
    idx = s.static_frames()
    for site in SITES:
        up = rotations(s.quat[site][idx]).inv().apply([0.0, 0.0, 1.0])  # world up in the sensor frame
        assert np.percentile(angle_deg(s.acc[site][idx], up), 95) < 2.0, site


@pytest.mark.parametrize("subject_id", ["A", "C"])
def test_gyro_integrates_to_the_reported_orientation_change(subject_id):
    """Over each dynamic gesture (without dropped frames) the gyro reproduces the change within 5 degrees."""
    s = gestures(subject_id)
    checked = 0
    for a in (a for a in s.truth if a.label.startswith("DG")):
        idx = s.frames(a)
        i0, i1 = idx[0] - 1, idx[-1]
        if np.any(np.diff(s.stamps[i0 : i1 + 1]) != FRAME_NS):
            continue
        for site in SITES:
            q = rotations(s.quat[site][i0])
            for w in s.gyr[site][i0 + 1 : i1 + 1]:
                q = q * Rotation.from_rotvec(w * FRAME_NS / 1e9)
            assert np.degrees((q.inv() * rotations(s.quat[site][i1])).magnitude()) < 5.0, (a, site)
        checked += 1
    assert checked >= 15


def test_the_librarys_dynamic_gestures_last_47_to_62_frames_at_nominal_speed():
    frames = [g.duration * 25 for g in load_library().dynamic.values()]
    assert (min(frames), max(frames)) == pytest.approx((47, 62), abs=1e-9), frames


def test_expert_dynamic_gestures_last_42_to_68_frames():
    for subject_id in ("A", "B"):
        lengths = [len(gestures(subject_id).frames(a)) for a in gestures(subject_id).truth if a.label.startswith("DG")]
        assert len(lengths) == 20
        assert 42 <= min(lengths) and max(lengths) <= 68, lengths


@pytest.mark.parametrize("subject_id", ["A", "C"])
def test_arm_directions_from_reported_orientations_match_the_posed_skeleton(subject_id):
    """R_torso^T R_segment (0, 0, -1) is within 10 degrees of the true skeleton's arm directions.

    The error left is the sensors': mounting (1–3 degrees each) and EKF heading drift and noise.
    """
    s = gestures(subject_id)
    idx = np.arange(0, len(s.stamps), 5)
    truth = np.moveaxis(arm_directions(s.source.truth_pose(s.stamps[idx])), 1, 0)
    error = angle_deg(torso_frame_directions(s, idx), truth)
    assert error.max() < 10.0 and np.median(error) < 5.0


def test_expert_poses_match_the_library():
    s, library = gestures("A"), load_library()
    for a in (a for a in s.truth if a.kind == "static" and a.label.startswith("SG")):
        measured = torso_frame_directions(s, s.frames(a, 0.2)).mean(axis=1)
        assert np.all(angle_deg(measured, arm_directions(library.pose(a.label))) < 10.0), a


def test_calibration_motion_moves_every_sensor_and_static_is_steady():
    s = record("E", [{"calibration": {"static_s": 8, "motion_s": 8}}, {"walk": {"seconds": 8}}])
    ((_, start, stop),) = [x for x in s.steps if x[0].kind == "calibration-static"]
    calm = np.nonzero((s.stamps > start + 2e9) & (s.stamps <= stop))[0]
    busy = s.frames(s.labelled("calibration-motion")[0], 1.5)
    assert all(a.kind == "static" for a in s.truth if a.start_ns < stop and a.stop_ns > start)
    for site in SITES:
        calm_p95 = np.percentile(np.linalg.norm(s.gyr[site][calm], axis=1), 95)
        assert calm_p95 < 0.05, site  # a first-timer manages expert steadiness when asked to hold still
        assert np.percentile(np.linalg.norm(s.gyr[site][busy], axis=1), 20) > 3 * calm_p95, site


# -- ground truth and the source contract ------------------------------------------------------------


def test_reads_return_each_frame_and_annotation_once_and_never_early():
    s = record("D", [{"gestures": {"labels": ["SG3", "DG4"], "repetitions": 2}}], reads_per_step=3)
    previous = s.source.start_ns
    for until, batch in s.reads:
        stamps = [i.stamp_ns for i in batch.imu]
        assert all(np.array_equal(stamps[0], x) for x in stamps) and [i.site for i in batch.imu] in ([], list(SITES))
        for t in [*stamps, batch.uwb.stamp_ns if batch.uwb else np.array([], int)]:
            assert np.all((t > previous) & (t <= until))
        assert all(previous < a.stop_ns <= until for a in batch.annotations)
        previous = until
    assert np.all(np.diff(s.stamps) > 0) and np.all(np.diff(s.uwb_stamps) > 0)
    assert np.all(s.log >= s.stamps) and np.all(np.diff(s.log) >= 0)
    assert all(a.start_ns < a.stop_ns for a in s.truth)
    assert all(a.stop_ns == b.start_ns for a, b in zip(s.truth, s.truth[1:]))  # truth tiles the session
    assert s.source.now_ns() == s.reads[-1][0]


def test_composed_gestures_have_three_static_and_two_dynamic_blocks():
    """Fig. 9: B-DG pose, DG, E-DG pose, IGT, SG, after the transition from the neutral pose."""
    s = record("C", COMPOSED)
    for repetition, (dg, sg) in enumerate((("DG1", "SG2"), ("DG3", "SG7")), start=1):
        assert [(a.label, a.kind) for a in s.truth if a.repetition == repetition] == [
            ("transition", "dynamic"), (f"B-{dg}", "static"), (dg, "dynamic"), (f"E-{dg}", "static"), ("IGT", "dynamic"), (sg, "static"),
        ]


def test_same_subject_and_seed_give_identical_arrays_however_read():
    sections = [{"gestures": {"labels": ["SG1", "DG1"], "repetitions": 1}}]
    a, b = record("C", sections, seed=4), record("C", sections, seed=4, reads_per_step=4)
    for field in ("stamps", "log", "uwb_stamps", "uwb_pos"):
        assert np.array_equal(getattr(a, field), getattr(b, field))
    for site in SITES:
        for field in ("quat", "gyr", "acc"):
            assert np.array_equal(getattr(a, field)[site], getattr(b, field)[site])
    assert a.truth == b.truth
    for other in (record("D", sections, seed=4), record("C", sections, seed=5)):
        assert not np.array_equal(a.acc["right_forearm"][:100], other.acc["right_forearm"][:100])


def test_bad_cues_and_use_before_connect_are_user_errors():
    source = SimSource("A")
    with pytest.raises(UserError, match="connect"):
        source.read(until_ns=source.start_ns + 10**9)
    source.connect()
    with pytest.raises(UserError, match="SG9"):
        source.cue(Step(0, "sg", "SG9", 1, 2.5, "Perform SG9."))
    source.cue(Step(1, "sg", "SG1", 1, 2.5, "Perform SG1."))  # still usable
    assert len(source.read(until_ns=source.start_ns + 10**9).imu[0]) >= 24
    with pytest.raises(UserError):
        SimSource("")
    with pytest.raises(UserError):
        SimSource("A", seed=-1)


def test_realtime_reads_are_paced_by_the_wall_clock():
    source = SimSource("A", realtime=True)
    source.connect()
    start = source.now_ns()
    source.cue(Step(0, "rest", "rest", 0, 0.3, "Rest."))
    wall, frames = time.monotonic(), 0
    while source.now_ns() < start + 300_000_000:
        batch = source.read(until_ns=start + 300_000_000)
        frames += len(batch.imu[0]) if batch.imu else 0
    assert time.monotonic() - wall >= 0.28
    assert 6 <= frames <= 8


# -- subjects ----------------------------------------------------------------------------------------


def test_first_timers_vary_more_than_experts():
    def sg1_spread(subject_id: str) -> float:
        s = gestures(subject_id)
        means = np.stack([torso_frame_directions(s, s.frames(a, 0.2))[:2].mean(axis=1) for a in s.labelled("SG1")])
        centre = means.mean(axis=0)
        return float(np.mean(angle_deg(means, centre)))

    def dg_spread(subject_id: str) -> float:
        s = gestures(subject_id)
        relative = []
        for label in LABELS[8:]:
            n = np.array([len(s.frames(a)) for a in s.labelled(label)])
            relative += list(n / n.mean())
        return float(np.std(relative))

    experts, first = ("A", "B"), ("C", "D", "E", "F", "G")
    assert max(map(sg1_spread, experts)) < min(map(sg1_spread, first))
    assert max(map(dg_spread, experts)) < min(map(dg_spread, first))
    assert all(subject(i).expert for i in experts) and not any(subject(i).expert for i in first + ("someone",))


def test_subjects_are_stable_across_processes():
    code = "from pipeline.sim.subjects import subject; s = subject('Zed'); print(s.height, s.speed, s.style('SG1').sum())"
    root = Path(__file__).resolve().parents[1]
    outputs = {
        subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True, cwd=root,
                       env={**os.environ, "PYTHONHASHSEED": seed, "PYTHONPATH": str(root)}).stdout
        for seed in ("1", "2")
    }
    assert len(outputs) == 1
    assert subject("Zed") == subject("Zed") and subject("Zed") != subject("Zoe")


# -- UWB and the cell --------------------------------------------------------------------------------


def test_uwb_error_is_about_15_cm_and_the_zone_is_entered_and_left():
    s = record("F", WITH_WALK)
    error = s.uwb_pos - s.source.truth_tag_position(s.uwb_stamps)
    assert 0.10 <= np.sqrt(np.mean(np.sum(error**2, axis=1))) <= 0.20
    inside = np.hypot(s.uwb_pos[:, 0], s.uwb_pos[:, 1]) < ZONE_RADIUS_M
    steps = np.diff(inside.astype(int))
    assert not inside[0] and (steps == 1).any() and (steps == -1).any() and inside[-1]
    (walk,) = [a for a in s.truth if a.label == "walk" and a.stop_ns - a.start_ns > 6e9]
    far = s.source.truth_tag_position(s.uwb_stamps[(s.uwb_stamps > walk.start_ns) & (s.uwb_stamps < walk.stop_ns)])
    assert np.hypot(far[:, 0], far[:, 1]).max() > 2.5  # went to the bench


# -- the gesture library -----------------------------------------------------------------------------


def test_builtin_library_sg1_and_sg3_differ_only_by_a_small_right_arm_raise():
    library = load_library()
    sg1, sg3 = arm_directions(library.pose("SG1")), arm_directions(library.pose("SG3"))
    gap = angle_deg(sg1, sg3)
    assert 20 <= gap[0] <= 25 and np.all(gap[2:] < 1e-6)
    assert np.all(arm_directions(library.neutral)[:, 2] < -0.95)  # neutral: arms down
    assert sorted(library.static) == LABELS[:8] and sorted(library.dynamic) == LABELS[8:]


@pytest.mark.parametrize("data, field", [
    ({"static": {"SG1": {}}, "dynamic": {"DG1": {"keyframes": [{"t": 0}, {"t": 1}]}}}, "neutral"),
    ({"neutral": {}, "static": {"XX1": {}}, "dynamic": {"DG1": {"keyframes": [{"t": 0}, {"t": 1}]}}}, "static.XX1"),
    ({"neutral": {"right": {"elbow": 200}}, "static": {"SG1": {}}, "dynamic": {}}, "neutral.right.elbow"),
    ({"neutral": {"right": {"wrist": 3}}, "static": {"SG1": {}}, "dynamic": {}}, "neutral.right.wrist"),
    ({"neutral": {}, "static": {"SG1": {}}, "dynamic": {"DG1": {"keyframes": [{"t": 0}, {"t": 0}]}}}, "dynamic.DG1.keyframes[1].t"),
    ({"neutral": {}, "static": {"SG1": {}}, "dynamic": {"DG1": {"keyframes": [{"t": 0}]}}}, "dynamic.DG1.keyframes"),
    ({"neutral": {}, "static": {"SG1": {"legs": {}}}, "dynamic": {"DG1": {"keyframes": [{"t": 0}, {"t": 1}]}}}, "static.SG1.legs"),
])
def test_bad_libraries_are_user_errors_naming_the_field(data, field):
    with pytest.raises(UserError, match=field.replace("[", r"\[").replace("]", r"\]")):
        parse_library(data, "test")


def test_bad_library_file_is_a_user_error(tmp_path):
    (tmp_path / "bad.yaml").write_text("neutral: [unclosed\n")
    with pytest.raises(UserError, match="not valid YAML"):
        load_library(tmp_path / "bad.yaml")
    with pytest.raises(UserError, match="not found"):
        load_library(tmp_path / "missing.yaml")


# -- a whole session ---------------------------------------------------------------------------------


def test_full_protocol_drops_about_two_frames_in_a_thousand():
    """Over a whole session the simulated Bluetooth link loses frames at its spec'd rate.
    How fast the session is generated is bench/record.py's to measure."""
    protocol = load_protocol("full")
    source = SimSource("E")
    source.connect()
    frames = 0
    for step in protocol.steps:
        start = source.now_ns()
        source.cue(step)
        batch = source.read(until_ns=start + step.duration_ns)
        frames += len(batch.imu[0]) if batch.imu else 0
    expected = protocol.duration_s * 25
    assert 0.0005 < 1 - frames / expected < 0.005  # about 0.2 % of the frames dropped
