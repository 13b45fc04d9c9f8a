"""Fixed-size dynamic gestures: resampling to eta' frames (eq. 8) and flattening (eq. 13)."""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from functools import lru_cache

import numpy as np
from scipy.interpolate import make_interp_spline

from pipeline.errors import UserError


def resample(x: np.ndarray, eta_out: int) -> np.ndarray:
    """Frames ``(eta, d)`` -> ``(eta_out, d)`` by cubic interpolation along time (eq. 8, the paper's "bicubic").

    Each column is a not-a-knot cubic spline through the frames placed uniformly on [0, 1],
    sampled at ``eta_out`` uniform points; both ends are kept, so up- and down-sampling are
    one operation, and a cubic in time is reproduced exactly. Fewer than 4 frames use the
    highest degree they allow (one frame repeats).
    """
    x = np.asarray(x, dtype=float)
    if x.ndim != 2 or not len(x):
        raise UserError(f"cannot resample a dynamic gesture of {x.shape[0] if x.ndim else 0} frames")
    if isinstance(eta_out, bool) or not isinstance(eta_out, (int, np.integer)) or eta_out < 1:
        raise UserError(f"cannot resample to {eta_out!r} frames (a whole number >= 1)")
    return resample_matrix(len(x), int(eta_out)) @ x


@lru_cache(maxsize=512)
def resample_matrix(n: int, eta_out: int) -> np.ndarray:
    """``resample``'s map of ``n`` frames onto ``eta_out`` as a fixed ``(eta_out, n)`` matrix (read-only).

    Spline interpolation is linear in the values, so the spline of each unit frame, sampled,
    is one column; a block is then one product instead of a spline fit (equal to it to
    rounding, ~1e-16 relative). Cached per (n, eta_out); the live recognizer builds the lengths it
    can meet when it starts, so that no classification pass pays for one.
    """
    basis = make_interp_spline(np.linspace(0.0, 1.0, n), np.eye(n), k=min(3, n - 1), axis=0)
    matrix = basis(np.linspace(0.0, 1.0, eta_out))
    matrix.flags.writeable = False
    return matrix


def flatten(z: np.ndarray) -> np.ndarray:
    """``(eta', d)`` -> ``(eta' * d,)`` frame by frame (eq. 13: frame 1's d values, then frame 2's, ...)."""
    return np.asarray(z).reshape(-1)


def flat_names(names: Sequence[str], eta: int) -> tuple[str, ...]:
    """Names of ``flatten``'s output: ``<name>@<frame>``, frames numbered from 1."""
    return tuple(f"{name}@{frame}" for frame in range(1, eta + 1) for name in names)


def auto_eta(lengths: Iterable[int]) -> int:
    """eta' for ``eta: auto``: the shortest training gesture (section 4.3: 42, the lowest of 42-68 frames).

    Section 2.2 says the maximum; section 4.3 argues for the minimum (more frames lowered
    accuracy) and uses it, so the minimum it is: every gesture is down-sampled or kept.
    """
    lengths = [int(n) for n in lengths]
    if not lengths:
        raise UserError("eta 'auto' needs at least one dynamic gesture to take the shortest length from")
    return min(lengths)
