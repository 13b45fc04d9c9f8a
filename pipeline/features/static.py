"""A static gesture as one feature vector (eq. 10-11).

A held block spans many frames; the paper classifies one vector per block. The rule:

* keep the middle 80 % of the block's frames (10 % off each end): the edges are where the
  transition into and out of the pose settles;
* each scalar channel (acc, gyr, mag axis) is the median of those frames: robust to the
  spikes of a shaking hand, where a mean would follow them;
* an orientation is the sign-aligned mean quaternion of those frames, converted to Euler
  angles once: averaging Euler angles breaks at the ±π wrap (yaw π - ε and -π + ε average
  to 0, the opposite heading).

Frames a site lacks (dropped packets) or holds as non-finite are skipped for that site.
"""

from __future__ import annotations

import numpy as np

from pipeline.errors import UserError
from pipeline.features.arm import block_frames, site_data
from pipeline.features.spec import ORIENTATION, FeatureSpec
from pipeline.frames import QUANTITY_AXES
from pipeline.recording.reader import Recording
from pipeline.rotations import mean_quat, quat_to_euler


def sg_vector(rec: Recording, start_ns: int, stop_ns: int, spec: FeatureSpec) -> np.ndarray:
    """The static feature vector ``(d,)`` of the block ``[start_ns, stop_ns)``, in ``spec.sg_names`` order (eq. 11)."""
    groups = spec.sg_groups(rec.layout)
    sites = tuple(dict.fromkeys(site for site, _q, _a in groups))
    index = block_frames(rec, sites, start_ns, stop_ns)
    if not index.shape[1]:
        raise UserError(f"{rec.path}: the static block [{start_ns}, {stop_ns}) ns has no frames")
    cut = index.shape[1] // 10
    index = index[:, cut:index.shape[1] - cut]
    parts: dict[str, list[np.ndarray]] = {}  # each quantity's values, site by site
    for site, quantity, axes in groups:
        rows = index[sites.index(site)]
        source = "quat" if quantity in ORIENTATION else quantity
        values = site_data(rec, site, source)[rows[rows >= 0]]
        if source != "quat":
            values = values[:, [QUANTITY_AXES[quantity].index(a) for a in axes]]
        values = values[np.isfinite(values).all(axis=1)]
        if not len(values):
            raise UserError(f"{rec.path}: site {site!r} has no {quantity} frames in the static block [{start_ns}, {stop_ns}) ns")
        parts.setdefault(quantity, []).append(values)
    return np.concatenate([v for quantity, values in parts.items() for v in _summaries(values, quantity)])


def _summaries(values: list[np.ndarray], quantity: str) -> list[np.ndarray]:
    """Each site's frames of ``quantity`` as one vector: the median, or the mean
    orientation (as Euler angles for ``euler``). Sites with the same frames (the usual block:
    no packet lost) are summarised in one call, as a few numpy calls per site were the cost."""
    if len({v.shape for v in values}) > 1:
        return [s for v in values for s in _summaries([v], quantity)]
    stacked = np.stack(values)
    if quantity not in ORIENTATION:
        return list(np.median(stacked, axis=1))
    mean = mean_quat(stacked)
    return list(mean if quantity == "quat" else quat_to_euler(mean))
