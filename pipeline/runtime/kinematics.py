"""Forward kinematics of the KUKA LBR iiwa 7 R800 in numpy: where the arm's links are.

The geometry is exactly the simulated robot's (:func:`pipeline.runtime.robots.sim.r800_urdf`),
written out here so the cell PC needs no pybullet: floor to joint 2 0.340 m, joint 2 to
joint 4 0.400, joint 4 to joint 6 0.400, joint 6 to the flange face 0.126, so with all joints
at 0 the arm stands straight up and the flange is at (0, 0, 1.266). The base frame is the
simulation's world frame: origin on the floor at the centre of the base, z up, x forward.
Every joint turns about the z axis of its own frame, as in the URDF.
"""

from __future__ import annotations

import functools

import numpy as np

_HALF_PI = np.pi / 2

# Each joint's origin in its parent link's frame, (xyz m, rpy rad), as r800_urdf() writes them,
# then the fixed flange (link 7's frame moved 0.045 m along its z axis to the flange face).
_JOINTS = (
    ((0, 0, 0.1575), (0, 0, 0)),
    ((0, 0, 0.1825), (_HALF_PI, 0, np.pi)),
    ((0, 0.1845, 0), (_HALF_PI, 0, np.pi)),
    ((0, 0, 0.2155), (_HALF_PI, 0, 0)),
    ((0, 0.1845, 0), (-_HALF_PI, np.pi, 0)),
    ((0, 0, 0.2155), (_HALF_PI, 0, 0)),
    ((0, 0.081, 0), (-_HALF_PI, np.pi, 0)),
)
_FLANGE = np.array([0, 0, 0.045])
# The joints (indices into _JOINTS) whose origins end link segments: 2 shoulder, 4 elbow, 6 wrist.
_SEGMENT_FRAMES = (1, 3, 5)


def _rpy(roll: float, pitch: float, yaw: float) -> np.ndarray:
    """URDF's fixed-axis roll-pitch-yaw as a rotation matrix: Rz(yaw) Ry(pitch) Rx(roll)."""
    cr, sr, cp, sp, cy, sy = np.cos(roll), np.sin(roll), np.cos(pitch), np.sin(pitch), np.cos(yaw), np.sin(yaw)
    return np.array([
        [cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
        [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
        [-sp, cp * sr, cp * cr],
    ])


_OFFSETS = np.array([xyz for xyz, _ in _JOINTS], dtype=float)
_ROTATIONS = np.stack([_rpy(*rpy) for _, rpy in _JOINTS])


def _rot_z(angles: np.ndarray) -> np.ndarray:
    """Rotations about z by ``angles`` (any shape) as matrices of shape ``angles.shape + (3, 3)``."""
    c, s = np.cos(angles), np.sin(angles)
    zero, one = np.zeros_like(angles), np.ones_like(angles)
    return np.stack([np.stack([c, -s, zero], -1), np.stack([s, c, zero], -1), np.stack([zero, zero, one], -1)], -2)


def points(joints: np.ndarray | tuple[float, ...]) -> np.ndarray:
    """Base (floor), shoulder, elbow, wrist and flange positions (m, base frame) for ``joints`` (rad).

    ``joints`` has shape (7,) or (..., 7); the result has shape (5, 3) or (..., 5, 3). These
    five points end the arm's four link segments (base-shoulder, upper arm, forearm, wrist).
    One pose's points are remembered (read-only): the live loop asks for the same joints several
    times a pass (the arm's speed, its distance to the worker, the next setpoint's speed).
    """
    q = np.asarray(joints, dtype=float)
    if q.shape[-1:] != (7,):
        raise ValueError(f"joints must end in an axis of 7, got shape {q.shape}")
    if q.ndim == 1:
        return _pose_points(tuple(q.tolist()))
    return _points(q)


@functools.lru_cache(maxsize=16)
def _pose_points(q: tuple[float, ...]) -> np.ndarray:
    out = _points(np.array(q))
    out.flags.writeable = False
    return out


def _points(q: np.ndarray) -> np.ndarray:
    """:func:`points` for joints of shape (..., 7), computed."""
    batch = q.shape[:-1]
    position = np.zeros(batch + (3,))
    rotation = np.broadcast_to(np.eye(3), batch + (3, 3))
    out = [position]
    turns = _rot_z(q)
    for i in range(7):
        position = position + rotation @ _OFFSETS[i]
        rotation = rotation @ _ROTATIONS[i] @ turns[..., i, :, :]
        if i in _SEGMENT_FRAMES:
            out.append(position)
    out.append(position + rotation @ _FLANGE)
    return np.stack(out, axis=-2)
