"""A dynamic gesture's frames (eq. 12): the directions of both upper arms and forearms in
the torso frame, or the layout's raw acc and gyr channels.

Arm model: torso, upper arm and forearm are rigid links joined by spherical joints
(shoulder, elbow), each link carrying one IMU. The shoulder's rotation is
``R_torso^T R_upper`` and the elbow's ``R_upper^T R_fore``, so the chain's forward kinematics
give a segment's direction in the torso frame as ``R_torso^T R_segment v`` with the segment
axis ``v = (0, 0, -1)`` in its sensor's frame (sensors strapped with z along the limb, as in
``pipeline.sim.body``). A turn of the whole body cancels in ``R_torso^T R_segment``.

Frames are the union of the sites' device stamps in ``[start_ns, stop_ns)``; a row where a
needed site lacks the frame (or has a non-finite value) is dropped, not interpolated: the
hub sends all sites in one packet, so a lost frame is lost for all of them, and the
resampling of eq. 8 bridges the gap.
"""

from __future__ import annotations

import numpy as np

from pipeline.errors import UserError
from pipeline.features.resample import flatten, resample
from pipeline.features.spec import SEGMENTS, FeatureSpec, dg_channels
from pipeline.recording.reader import Recording
from pipeline.rotations import to_matrix

#: Direction of an arm segment, proximal to distal joint, in its sensor's frame.
ARM_AXIS = np.array([0.0, 0.0, -1.0])


def block_frames(rec: Recording, sites: tuple[str, ...], start_ns: int, stop_ns: int) -> np.ndarray:
    """Frame indices ``(len(sites), n)`` into each site's batch on the union of their stamps in the block; -1 where missing."""
    inside = [rec.imu[s].frames_between(start_ns, stop_ns) for s in sites]
    first = rec.imu[sites[0]].stamp_ns[inside[0]]
    if (first[1:] > first[:-1]).all() and all(np.array_equal(rec.imu[s].stamp_ns[i], first) for s, i in zip(sites[1:], inside[1:])):
        return np.stack(inside)  # the usual block: every site on the same frames, nothing to merge
    stamps = np.unique(np.concatenate([rec.imu[s].stamp_ns[i] for s, i in zip(sites, inside)]))
    index = np.full((len(sites), len(stamps)), -1, dtype=np.int64)
    for row, s, i in zip(index, sites, inside):
        row[np.searchsorted(stamps, rec.imu[s].stamp_ns[i])] = i
    return index


def _complete(index: np.ndarray) -> np.ndarray:
    """The columns of ``block_frames`` where every site has the frame."""
    return index[:, (index >= 0).all(axis=0)]


def site_data(rec: Recording, site: str, quantity: str) -> np.ndarray:
    """The site's full-width ``quantity`` array; a UserError if the recording lacks it."""
    values = getattr(rec.imu[site], quantity)
    if values is None:
        raise UserError(f"{rec.path}: site {site!r} has no {quantity} data in the recording")
    return values


def arm_vectors(rec: Recording, start_ns: int, stop_ns: int, spec: FeatureSpec) -> np.ndarray:
    """Per-frame features ``(eta, d)`` of one dynamic block: eq. 12's (o_a1, o_a2, o_f1, o_f2), d = 12, or the channels."""
    names = spec.dg_names(rec.layout)
    if spec.dg == "channels":
        channels = dg_channels(rec.layout)
        sites = tuple(dict.fromkeys(c.site for c in channels))
        index = _complete(block_frames(rec, sites, start_ns, stop_ns))
        rows = index[[sites.index(c.site) for c in channels]]
        x = np.column_stack([site_data(rec, c.site, c.quantity)[r, c.index] for c, r in zip(channels, rows)])
    else:
        sites = (spec.arms.torso,) + tuple(getattr(spec.arms, seg) for seg in SEGMENTS)
        index = _complete(block_frames(rec, sites, start_ns, stop_ns))
        quat = np.stack([site_data(rec, s, "quat")[i] for s, i in zip(sites, index)])  # (5, n, 4)
        r = to_matrix(quat[:, np.isfinite(quat).all(axis=(0, 2))])
        x = (r[0].swapaxes(1, 2) @ (r[1:] @ ARM_AXIS)[..., None])  # R_torso^T R_segment v, (4, n, 3, 1)
        x = x[..., 0].swapaxes(0, 1).reshape(-1, len(names))
    x = x[np.isfinite(x).all(axis=1)]
    if not len(x):
        raise UserError(f"{rec.path}: no frame in [{start_ns}, {stop_ns}) ns has all of {', '.join(sites)}")
    return x


def dg_vector(rec: Recording, start_ns: int, stop_ns: int, spec: FeatureSpec, eta: int) -> np.ndarray:
    """The DG head's input: the block's frames resampled to ``eta`` (eq. 13) and flattened."""
    return flatten(resample(arm_vectors(rec, start_ns, stop_ns, spec), eta))
