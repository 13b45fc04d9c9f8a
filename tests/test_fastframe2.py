"""The classification passes' fast paths compute what the plain code does.

The resampling as a cached matrix against the spline fitted to the block itself, a block's arm
directions against the matrix chain frame by frame, and ``block_frames``' shortcut for sites on the same frames against the
merge of their stamps; seeded, with dropouts and NaN frames.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.interpolate import make_interp_spline

from pipeline.features.arm import ARM_AXIS, arm_vectors, block_frames
from pipeline.features.resample import resample, resample_matrix
from pipeline.features.spec import SEGMENTS, FeatureSpec
from pipeline.frames import UwbBatch
from pipeline.layout import load_layout
from pipeline.recording.reader import Recording
from pipeline.recording.synthetic import make_frames
from pipeline.rotations import to_matrix
from tests.test_fastframe import _cut  # a batch's frames at the given indices

LAYOUT = load_layout("technaid-5")


@settings(max_examples=40, deadline=None)
@given(st.integers(0, 2**31 - 1), st.integers(1, 160), st.integers(1, 70), st.integers(1, 12))
def test_resample_matrix_is_the_blocks_own_spline(seed: int, n: int, eta: int, d: int) -> None:
    """The cached map of n frames onto eta gives the not-a-knot spline through the block's own
    frames, to rounding (1e-12 of the block's scale), for up- and down-sampling and n < 4."""
    x = np.random.default_rng(seed).normal(size=(n, d)) * 10.0 ** np.random.default_rng(seed).integers(-3, 4)
    want = make_interp_spline(np.linspace(0.0, 1.0, n), x, k=min(3, n - 1), axis=0)(np.linspace(0.0, 1.0, eta))
    got = resample(x, eta)
    assert got.shape == (eta, d)
    np.testing.assert_allclose(got, want, rtol=0, atol=1e-12 * np.abs(x).max())


def test_resample_matrix_is_cached_and_read_only() -> None:
    m = resample_matrix(57, 42)
    assert resample_matrix(57, 42) is m and m.shape == (42, 57) and not m.flags.writeable
    np.testing.assert_allclose(m.sum(axis=1), 1.0, atol=1e-12)  # a constant block stays constant


def _recording(seed: int, frames: int, dropouts: bool) -> Recording:
    rng = np.random.default_rng(seed)
    imu, _ = make_frames(LAYOUT, frames, seed)
    if dropouts:
        imu = {s: _cut(b, np.flatnonzero(rng.random(len(b)) > 0.2)) if rng.random() < 0.6 else b for s, b in imu.items()}
        site = rng.choice(list(imu))
        if len(imu[site]):
            imu[site].quat[rng.integers(len(imu[site]))] = np.nan
    return Recording(Path("seeded"), {}, LAYOUT, imu, UwbBatch(np.empty(0, np.int64), np.empty(0, np.int64), np.empty((0, 3))), ())


def _plain_block_frames(rec: Recording, sites: tuple[str, ...], start_ns: int, stop_ns: int) -> np.ndarray:
    """Every stamp any site has in the block, in order, and each site's frame index at it (-1: none)."""
    stamps = sorted({int(t) for s in sites for t in rec.imu[s].stamp_ns if start_ns <= t < stop_ns})
    index = np.full((len(sites), len(stamps)), -1, dtype=np.int64)
    for row, s in zip(index, sites):
        for i, t in enumerate(rec.imu[s].stamp_ns.tolist()):
            if start_ns <= t < stop_ns:
                row[stamps.index(t)] = i
    return index


def _plain_arm_vectors(rec: Recording, start_ns: int, stop_ns: int) -> np.ndarray:
    """Frame by frame where all five sites have a finite orientation: R_torso^T R_segment v per segment."""
    sites = ("torso",) + SEGMENTS
    index = _plain_block_frames(rec, sites, start_ns, stop_ns)
    rows = []
    for column in index.T:
        if (column < 0).any():
            continue
        quat = [rec.imu[s].quat[i] for s, i in zip(sites, column)]
        if not np.isfinite(quat).all():
            continue
        torso = to_matrix(quat[0])
        rows.append(np.concatenate([torso.T @ to_matrix(q) @ ARM_AXIS for q in quat[1:]]))
    return np.array(rows)


@settings(max_examples=30, deadline=None)
@given(st.integers(0, 2**31 - 1), st.integers(3, 90), st.booleans())
def test_arm_vectors_and_block_frames_equal_the_plain_chain(seed: int, frames: int, dropouts: bool) -> None:
    """A block's frame indices (sites on the same frames, or some losing packets) are the merge of
    the sites' stamps, exactly; its arm directions are the matrix chain's, to rounding."""
    rec = _recording(seed, frames, dropouts)
    stamps = rec.imu["torso"].stamp_ns if len(rec.imu["torso"]) else np.array([0])
    start, stop = int(stamps[0]) + 40_000_000 * (seed % 3), int(stamps[-1])
    sites = tuple(rec.imu)
    np.testing.assert_array_equal(block_frames(rec, sites, start, stop), _plain_block_frames(rec, sites, start, stop))
    want = _plain_arm_vectors(rec, start, stop)
    if not len(want):
        return
    np.testing.assert_allclose(arm_vectors(rec, start, stop, FeatureSpec()), want, rtol=0, atol=1e-13)
