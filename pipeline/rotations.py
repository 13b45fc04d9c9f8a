"""Rotations in one place: quaternion and Euler conversions, matrices, log and exp maps.

Quaternions are (w, x, y, z). Euler angles are intrinsic ZYX (yaw about z, then pitch
about the new y, then roll about the new x), returned as (roll, pitch, yaw) so that the
axis names x, y, z of the table contract match the axis each angle turns about. This is
the aerospace convention that IMU fusion filters such as the Tech-MCS hub report.
"""

from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation


def _canonical(q: np.ndarray) -> np.ndarray:
    """The sign of each quaternion (w, x, y, z) that makes w >= 0 (q and -q are one rotation)."""
    return q * np.where(q[:, :1] < 0, -1.0, 1.0)


def _rotation(quat_wxyz: np.ndarray) -> Rotation:
    return Rotation.from_quat(np.asarray(quat_wxyz, dtype=float), scalar_first=True)


def quat_to_euler(quat_wxyz: np.ndarray) -> np.ndarray:
    """(n, 4) w x y z -> (n, 3) roll, pitch, yaw in radians; NaN rows stay NaN."""
    quat_wxyz = np.atleast_2d(quat_wxyz)
    out = np.full((len(quat_wxyz), 3), np.nan)
    ok = np.isfinite(quat_wxyz).all(axis=1) & (np.abs(quat_wxyz).sum(axis=1) > 0)
    if ok.any():
        out[ok] = _rotation(quat_wxyz[ok]).as_euler("ZYX")[:, ::-1]
    return out


def euler_to_quat(euler_rpy: np.ndarray) -> np.ndarray:
    """(n, 3) roll, pitch, yaw in radians -> (n, 4) w x y z with w >= 0; NaN rows stay NaN."""
    euler_rpy = np.atleast_2d(euler_rpy)
    out = np.full((len(euler_rpy), 4), np.nan)
    ok = np.isfinite(euler_rpy).all(axis=1)
    if ok.any():
        out[ok] = _canonical(Rotation.from_euler("ZYX", euler_rpy[ok][:, ::-1]).as_quat(scalar_first=True))
    return out


def rot(axis: int, angle: np.ndarray) -> np.ndarray:
    """Right-handed rotations by ``angle`` (rad, shape ``s``) about x, y or z (0, 1, 2): shape ``s + (3, 3)``."""
    angle = np.asarray(angle, dtype=float)
    c, s = np.cos(angle), np.sin(angle)
    i, j = ((1, 2), (2, 0), (0, 1))[axis]
    m = np.zeros(angle.shape + (3, 3))
    m[..., axis, axis] = 1.0
    m[..., i, i] = c
    m[..., j, j] = c
    m[..., i, j] = -s
    m[..., j, i] = s
    return m


def log(m: np.ndarray) -> np.ndarray:
    """Rotation vectors of rotation matrices ``(..., 3, 3)`` (exact for angles below pi)."""
    v = np.stack([m[..., 2, 1] - m[..., 1, 2], m[..., 0, 2] - m[..., 2, 0], m[..., 1, 0] - m[..., 0, 1]], axis=-1)
    norm = np.linalg.norm(v, axis=-1)  # 2 sin(angle)
    angle = np.arctan2(0.5 * norm, 0.5 * (np.trace(m, axis1=-2, axis2=-1) - 1.0))
    scale = np.where(norm > 1e-12, angle / np.maximum(norm, 1e-12), 0.5)
    return v * scale[..., None]


def exp(rotvec: np.ndarray) -> np.ndarray:
    """Rotation matrices of rotation vectors ``(..., 3)``."""
    shape = rotvec.shape[:-1]
    return Rotation.from_rotvec(rotvec.reshape(-1, 3)).as_matrix().reshape(shape + (3, 3))


def to_quat(m: np.ndarray) -> np.ndarray:
    """Unit quaternions (w, x, y, z) with w >= 0 of rotation matrices ``(..., 3, 3)``."""
    shape = m.shape[:-2]
    return _canonical(Rotation.from_matrix(m.reshape(-1, 3, 3)).as_quat(scalar_first=True)).reshape(shape + (4,))


def to_matrix(quat_wxyz: np.ndarray) -> np.ndarray:
    """Rotation matrices ``(..., 3, 3)`` of unit quaternions (w, x, y, z) ``(..., 4)``."""
    quat_wxyz = np.asarray(quat_wxyz, dtype=float)
    shape = quat_wxyz.shape[:-1]
    return _rotation(quat_wxyz.reshape(-1, 4)).as_matrix().reshape(shape + (3, 3))


def mean_quat(quat_wxyz: np.ndarray) -> np.ndarray:
    """The mean rotation (w, x, y, z), w >= 0, of unit quaternions ``(n, 4)`` spread over less than 180°;
    of each set at once for ``(s, n, 4)``, giving ``(s, 4)``.

    Each quaternion is first given the sign that puts it on the first one's side
    (q and -q are one rotation), then the normalised arithmetic mean is taken: for
    rotations about one axis spread symmetrically it is exactly the middle rotation.
    """
    quat_wxyz = np.atleast_2d(np.asarray(quat_wxyz, dtype=float))
    sets = quat_wxyz if quat_wxyz.ndim == 3 else quat_wxyz[None]
    side = np.einsum("snj,sj->sn", sets, sets[:, 0])
    mean = (sets * np.where(side < 0, -1.0, 1.0)[..., None]).mean(axis=1)
    out = _canonical(mean / np.linalg.norm(mean, axis=1, keepdims=True))
    return out if quat_wxyz.ndim == 3 else out[0]
