"""The live runtime's per-frame fast paths compute what the plain per-site, per-fix code does.

Each fast path (all sites' motion features as one array, every fix against one pose of the arm,
a static block's sites summarised per quantity at once) is checked bit for bit against a
straightforward reference on seeded streams with dropouts, NaN frames and mixed kinds of sites.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from pipeline.features.spec import FeatureSpec
from pipeline.features.static import sg_vector
from pipeline.frames import ImuBatch, UwbBatch
from pipeline.layout import Layout, load_layout
from pipeline.recording.reader import Recording
from pipeline.recording.synthetic import make_frames
from pipeline.rotations import mean_quat, quat_to_euler
from pipeline.runtime import kinematics
from pipeline.runtime.ssm import SsmConfig, distance_to_arm, distances_to_arm
from pipeline.segmentation.features import LayoutFeatures, SiteFeatures

# Exact sites (orientation, 3 acc axes) of two kinds of axes, a raw site (filters), a site whose
# partial acc needs the gravity filter even with an orientation.
MIXED = Layout.from_dict({"name": "mixed", "rate_hz": 25, "sites": {
    "a": {"acc": "xyz", "gyr": "xyz", "quat": "wxyz"},
    "b": {"acc": "xyz", "gyr": "xyz", "quat": "wxyz"},
    "c": {"acc": "xyz", "gyr": "xz", "quat": "wxyz"},
    "raw": {"acc": "xyz", "gyr": "xyz"},
    "flat": {"acc": "xy", "gyr": "xyz", "quat": "wxyz"},
}}, "mixed.yaml")


def _cut(b: ImuBatch, keep: np.ndarray) -> ImuBatch:
    part = lambda a: None if a is None else a[keep]  # noqa: E731
    return ImuBatch(b.site, b.stamp_ns[keep], b.log_ns[keep], part(b.quat), part(b.gyr), part(b.acc), part(b.mag))


@settings(max_examples=30, deadline=None)
@given(st.integers(0, 2**31 - 1), st.lists(st.integers(1, 3), min_size=5, max_size=30), st.booleans())
def test_layout_features_equal_each_sites_own(seed: int, passes: list[int], dropouts: bool) -> None:
    """Pass after pass (1-3 frames each, some sites missing frames, a NaN sample), the stacked
    features are each site's SiteFeatures fed the same frames, to the bit (filter state included)."""
    rng = np.random.default_rng(seed)
    n = sum(passes)
    imu, _ = make_frames(MIXED, n, seed)
    imu["b"].acc[rng.integers(n)] = np.nan
    live, reference = LayoutFeatures(MIXED), {s.name: SiteFeatures(MIXED, s.name) for s in MIXED.sites}
    at = 0
    for k in passes:
        frames = np.arange(at, at + k)
        batch = {}
        for site, b in imu.items():
            keep = frames[rng.random(k) > 0.3] if dropouts else frames
            if len(keep):
                batch[site] = _cut(b, keep)
        got = live(batch)
        assert got.keys() == batch.keys()
        for site, b in batch.items():
            want = reference[site](b)
            assert got[site].keys() == want.keys()
            for name, column in want.items():
                np.testing.assert_array_equal(got[site][name], column)
        at += k


def _plain_distance(xy: np.ndarray, joints: np.ndarray, radius: float) -> float:
    """The plan-view distance from a point to the nearest of the arm's four link segments, minus
    the links' radius, segment by segment in plain Python."""
    ends = kinematics.points(joints)[:, :2]
    best = math.inf
    for a, b in zip(ends[:-1], ends[1:]):
        d = b - a
        t = 0.0 if not d @ d else min(1.0, max(0.0, float((xy - a) @ d / (d @ d))))
        best = min(best, math.hypot(*(xy - (a + t * d))))
    return best - radius


@settings(max_examples=60, deadline=None)
@given(st.integers(0, 2**31 - 1), st.integers(1, 12), st.booleans())
def test_distances_to_arm_are_each_fixes_distance(seed: int, n: int, broken: bool) -> None:
    """All of a pass's fixes at once: each is distance_to_arm of that fix alone, exactly (the
    monitor takes their minimum), and the plain per-segment distance; a non-finite fix is 0."""
    rng = np.random.default_rng(seed)
    cfg = SsmConfig()
    joints = rng.uniform(-2.5, 2.5, 7)
    fixes = rng.normal(0.0, 1.5, (n, 2))
    if broken:
        fixes[rng.integers(n)] = (math.nan, 1.0)
    got = distances_to_arm(fixes, joints, cfg)
    assert got.tolist() == [distance_to_arm(f, joints, cfg) for f in fixes]
    for f, d in zip(fixes, got):
        assert d == (pytest.approx(_plain_distance(f, joints, cfg.link_radius), abs=1e-12) if np.isfinite(f).all() else 0.0)
    assert (distances_to_arm(fixes, np.full(7, math.inf), cfg) == 0.0).all()


def _plain_sg_vector(rec: Recording, start_ns: int, stop_ns: int, spec: FeatureSpec) -> np.ndarray:
    """eq. 10-11 site by site: the middle 80 % of the block's frames on the union of stamps, each
    site's median (scalars) or mean quaternion (orientations, as Euler angles for ``euler``)."""
    groups = spec.sg_groups(rec.layout)
    sites = tuple(dict.fromkeys(site for site, _q, _a in groups))
    stamps = np.unique(np.concatenate([b.stamp_ns[(b.stamp_ns >= start_ns) & (b.stamp_ns < stop_ns)]
                                       for b in (rec.imu[s] for s in sites)]))
    cut = len(stamps) // 10
    kept = stamps[cut:len(stamps) - cut]
    out = []
    for site, quantity, axes in groups:
        b = rec.imu[site]
        inside = np.isin(b.stamp_ns, kept)
        if quantity in ("quat", "euler"):
            q = b.quat[inside]
            mean = mean_quat(q[np.isfinite(q).all(axis=1)])
            out.append(mean if quantity == "quat" else quat_to_euler(mean)[0])
        else:
            v = getattr(b, quantity)[inside][:, ["xyz".index(a) for a in axes]]
            out.append(np.median(v[np.isfinite(v).all(axis=1)], axis=0))
    return np.concatenate(out)


@settings(max_examples=30, deadline=None)
@given(st.integers(0, 2**31 - 1), st.integers(8, 80), st.booleans(), st.sampled_from([("acc", "euler"), ("quat", "gyr", "euler")]))
def test_sg_vector_equals_site_by_site(seed: int, frames: int, dropouts: bool, sg: tuple[str, ...]) -> None:
    """A static block's vector with its sites summarised together (same frames) or apart (a site
    lost packets) is the site-by-site computation, to the bit."""
    rng = np.random.default_rng(seed)
    layout = load_layout("technaid-5")
    imu, _ = make_frames(layout, frames + 10, seed)
    if dropouts:
        imu = {s: _cut(b, np.flatnonzero(rng.random(len(b)) > 0.2)) if rng.random() < 0.5 else b for s, b in imu.items()}
        site = rng.choice(list(imu))
        imu[site].acc[rng.integers(len(imu[site]))] = np.nan
    rec = Recording(Path("seeded"), {}, layout, imu, UwbBatch(np.empty(0, np.int64), np.empty(0, np.int64), np.empty((0, 3))), ())
    stamps = imu["torso"].stamp_ns
    start, stop = int(stamps[0]) + int(rng.integers(0, 5)) * 40_000_000, int(stamps[-1])
    spec = FeatureSpec(sg=sg)
    np.testing.assert_array_equal(sg_vector(rec, start, stop, spec), _plain_sg_vector(rec, start, stop, spec))


def test_mean_quat_of_several_sets_is_each_sets_mean() -> None:
    rng = np.random.default_rng(3)
    sets = rng.normal(size=(5, 30, 4))
    sets /= np.linalg.norm(sets, axis=2, keepdims=True)
    np.testing.assert_array_equal(mean_quat(sets), [mean_quat(q) for q in sets])
    assert mean_quat(sets[0]).shape == (4,)


def test_bundle_sessions_run_on_one_thread_without_spinning(tmp_path: Path) -> None:
    """A live head runs one vector per call: no thread pool, no threads spinning between calls."""
    from onnx import TensorProto, helper

    from pipeline.bundle.load import head_sessions

    graph = helper.make_graph([helper.make_node("Identity", ["sg_features"], ["sg_probabilities"])], "g",
                              [helper.make_tensor_value_info("sg_features", TensorProto.FLOAT, [None, 2])],
                              [helper.make_tensor_value_info("sg_probabilities", TensorProto.FLOAT, [None, 2])])
    session = head_sessions(helper.make_model(graph), "test", ("sg",))["sg"]
    options = session.get_session_options()
    assert (options.intra_op_num_threads, options.inter_op_num_threads) == (1, 1)
    assert options.get_session_config_entry("session.intra_op.allow_spinning") == "0"
