"""The numpy forward kinematics of the iiwa 7 R800 against pybullet loading the simulated robot's URDF."""

from __future__ import annotations

import tempfile
from pathlib import Path

import numpy as np
import pybullet as p
import pytest

from pipeline.runtime.kinematics import points
from pipeline.runtime.robots.sim import LIMITS, r800_urdf

# pybullet link indices whose frames are the shoulder (link 2), elbow (4), wrist (6) and flange.
LINKS = (1, 3, 5, 7)


@pytest.fixture(scope="module")
def bullet():
    """A DIRECT pybullet client with the R800 loaded at the origin: (client, body)."""
    client = p.connect(p.DIRECT)
    with tempfile.TemporaryDirectory() as tmp:
        urdf = Path(tmp) / "r800.urdf"
        urdf.write_text(r800_urdf())
        body = p.loadURDF(str(urdf), useFixedBase=True, physicsClientId=client)
    yield client, body
    p.disconnect(client)


def bullet_points(bullet, q: np.ndarray) -> np.ndarray:
    """The base origin and the link frames' world positions in pybullet for joints ``q``."""
    client, body = bullet
    for i, angle in enumerate(q):
        p.resetJointState(body, i, float(angle), physicsClientId=client)
    links = [p.getLinkState(body, i, computeForwardKinematics=True, physicsClientId=client)[4] for i in LINKS]
    # pybullet gives the base's centre of mass; its link frame is the inertial offset back from it.
    com, orientation = p.getBasePositionAndOrientation(body, physicsClientId=client)
    inertial = p.getDynamicsInfo(body, -1, physicsClientId=client)[3]
    base = np.asarray(com) - np.reshape(p.getMatrixFromQuaternion(orientation), (3, 3)) @ inertial
    return np.array([base, *links])


def test_points_match_pybullet_for_random_joints_within_the_limits(bullet):
    rng = np.random.default_rng(17)
    joints = rng.uniform(-LIMITS, LIMITS, size=(200, 7))
    expected = np.stack([bullet_points(bullet, q) for q in joints])
    np.testing.assert_allclose(points(joints), expected, atol=1e-6, rtol=0)  # batched
    for q, want in zip(joints[:20], expected[:20]):
        np.testing.assert_allclose(points(q), want, atol=1e-6, rtol=0)  # one pose at a time


def test_all_zero_joints_stand_the_arm_straight_up():
    np.testing.assert_allclose(
        points(np.zeros(7)),
        [(0, 0, 0), (0, 0, 0.34), (0, 0, 0.74), (0, 0, 1.14), (0, 0, 1.266)],
        atol=1e-12,
    )


def test_joints_of_the_wrong_shape_are_refused():
    with pytest.raises(ValueError, match="axis of 7"):
        points(np.zeros(6))
