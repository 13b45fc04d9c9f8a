"""The pybullet LBR iiwa 7 R800: geometry by FK, IK within limits, PTP timing, stop, snapshot.

Time is the runtime clock, simulated here: ``update`` is called at 25 Hz ticks.
"""

from __future__ import annotations

import math

import numpy as np
import pybullet as p
import pytest
from matplotlib.image import imread

from pipeline.runtime.robots.base import Pose, RobotError
from pipeline.runtime.robots.sim import LIMITS, REST, SimRobot
from pipeline.runtime.robots.trajectory import MAX_SPEED, PEAK_SPEED

TICK_S = 1 / 25
DOWN = (math.pi, 0.0, math.pi)  # flange pointing down, joint 7 near 0


@pytest.fixture
def make_robot():
    """Connected SimRobots, disconnected after the test."""
    made: list[SimRobot] = []

    def make(**kwargs) -> SimRobot:
        made.append(SimRobot(**kwargs))
        made[-1].connect()
        return made[-1]

    yield make
    for r in made:
        r.disconnect()


@pytest.fixture
def robot(make_robot):
    return make_robot()


def run(robot: SimRobot, t0: float = 0.0, until_s: float = 30.0) -> float:
    """Tick ``update`` from ``t0`` until the motion ends; the time of the last tick."""
    t = t0
    robot.update(t)
    while robot.state().motion == "moving" and t < until_s:
        t += TICK_S
        robot.update(t)
    return t


def angle_between(rpy_a, rpy_b) -> float:
    qa, qb = p.getQuaternionFromEuler(rpy_a), p.getQuaternionFromEuler(rpy_b)
    return 2 * math.acos(min(1.0, abs(float(np.dot(qa, qb)))))


def test_r800_link_lengths_by_forward_kinematics(robot):
    # All joints 0: the arm stands straight up; no base offset, so the floor is z = 0.
    position, rpy = robot.forward(np.zeros(7))
    assert position == pytest.approx((0, 0, 0.34 + 0.40 + 0.40 + 0.126), abs=1e-6)
    assert rpy == pytest.approx((0, 0, 0), abs=1e-6)
    # Bending one of the pitch joints by 90 deg swings the rest of the arm horizontal about it.
    bend = np.radians(90)
    assert robot.forward([0, bend, 0, 0, 0, 0, 0])[0] == pytest.approx((0.926, 0, 0.34), abs=1e-6)
    assert robot.forward([0, 0, 0, bend, 0, 0, 0])[0] == pytest.approx((-0.526, 0, 0.74), abs=1e-6)
    assert robot.forward([0, 0, 0, 0, 0, bend, 0])[0] == pytest.approx((0.126, 0, 1.14), abs=1e-6)
    # Joint 1 turns the whole arm about the vertical axis.
    assert robot.forward([bend, bend, 0, 0, 0, 0, 0])[0] == pytest.approx((0, 0.926, 0.34), abs=1e-6)
    # forward() leaves the robot where it was.
    assert robot.state().joints == pytest.approx(tuple(REST))


@pytest.mark.parametrize(
    ("position", "rpy"),
    [
        ((0.5, 0.0, 0.6), DOWN),
        ((0.6, 0.2, 0.3), DOWN),
        ((0.7, -0.1, 0.2), DOWN),
        ((0.55, -0.25, 0.45), (math.pi, 0.0, math.pi / 2)),
        ((0.5, 0.0, 0.8), (0.0, math.pi / 2, 0.0)),  # flange pointing forward
        ((0.6, 0.1, 0.5), None),  # position only
    ],
)
def test_ik_reaches_poses_in_front_within_limits(robot, position, rpy):
    robot.move_to(Pose("target", position=position, rpy=rpy))
    run(robot)
    state = robot.state()
    assert state.motion == "arrived" and state.pose == "target"
    assert np.all(np.abs(state.joints) <= LIMITS)
    assert np.linalg.norm(np.subtract(state.extra["flange_position"], position)) < 0.005
    if rpy is not None:
        assert angle_between(state.extra["flange_rpy"], rpy) < math.radians(3)
    reached, _ = robot.forward(state.joints)
    assert reached == pytest.approx(state.extra["flange_position"], abs=1e-9)


@pytest.mark.parametrize(
    ("position", "rpy"),
    [
        ((2.0, 0.0, 0.5), None),  # far beyond the 0.926 m reach from the shoulder
        ((0.936, 0.0, 0.34), None),  # 10 mm beyond it
        ((2.0, 0.0, 0.5), DOWN),
        ((0.5, 0.0, 0.8), DOWN),  # within reach, but joint 6 would have to bend past 120 deg
    ],
)
def test_unreachable_pose_is_refused(robot, position, rpy):
    before = robot.state().joints
    with pytest.raises(RobotError, match="'far' is unreachable"):
        robot.move_to(Pose("far", position=position, rpy=rpy))
    run(robot)
    state = robot.state()
    assert state.motion == "failed" and "unreachable" in state.error
    assert state.joints == before


def test_joint_targets_outside_the_limits_are_refused_not_clipped(robot):
    inside = np.radians([0, 0, 0, 120, 0, 0, 0])  # exactly at the limit
    robot.move_to(Pose("edge", joints=tuple(inside)))
    assert robot.state().motion == "moving"
    robot.stop()
    with pytest.raises(RobotError, match="joint 4 at 121.0 deg is outside"):
        robot.move_to(Pose("over", joints=tuple(np.radians([0, 0, 0, 121, 0, 0, 0]))))
    with pytest.raises(RobotError, match="joint 7 at -176.0 deg"):
        robot.move_to(Pose("over7", joints=tuple(np.radians([0, 0, 0, 0, 0, 0, -176]))))
    assert robot.state().motion == "failed"


def test_ptp_duration_is_set_by_the_slowest_joint_and_arrives_exactly(make_robot):
    robot = make_robot(rel_vel=0.2)
    start = np.array(robot.state().joints)
    # Joint 7 moves most, but joint 1 (98 deg/s against 180) is the slowest to get there
    # (its speed, not the acceleration limit, sets the time: 3.8 s against joint 7's 1.7 s).
    delta = np.radians([40, -10, 0, 20, 0, 0, 60])
    target = tuple(start + delta)
    expected = PEAK_SPEED * math.radians(40) / (0.2 * MAX_SPEED[0])
    robot.move_to(Pose("goal", joints=target))
    assert robot.state().motion == "moving"

    t, trace = 10.0, []  # the motion's clock starts at the first update
    while robot.state().motion == "moving":
        robot.update(t)
        trace.append((t, np.array(robot.state().joints)))
        t += TICK_S
    end = trace[-1][0] - 10.0
    assert expected <= end < expected + TICK_S
    assert trace[-2][0] - 10.0 < expected
    assert robot.state().joints == target  # exactly, not approximately
    assert robot.state().motion == "arrived" and robot.state().pose == "goal"

    times = np.array([t for t, _ in trace])
    joints = np.array([q for _, q in trace])
    speeds = np.abs(np.diff(joints, axis=0)) / np.diff(times)[:, None]
    assert np.all(speeds <= 0.2 * MAX_SPEED + 1e-9)  # rel_vel is honoured on every joint...
    assert speeds[:, 0].max() > 0.97 * 0.2 * MAX_SPEED[0]  # ...and the slowest joint uses it all
    progress = (joints - start)[:, [0, 1, 3, 6]] / delta[[0, 1, 3, 6]]
    assert np.allclose(progress, progress[:, :1])  # synchronized: all joints at the same fraction
    assert np.all(np.diff(progress[:, 0]) >= 0) and progress[1, 0] < 0.01  # smooth start


def test_stop_freezes_the_joints_between_start_and_target(robot):
    start = np.array(robot.state().joints)
    target = start + np.radians([30, 20, 0, -30, 0, 40, 0])
    robot.move_to(Pose("goal", joints=tuple(target)))
    robot.update(0.0)
    robot.update(0.8)
    robot.stop()
    frozen = np.array(robot.state().joints)
    assert robot.state().motion == "idle"
    moved = target != start
    fraction = (frozen - start)[moved] / (target - start)[moved]
    assert np.all((fraction > 0.05) & (fraction < 0.95))
    robot.update(5.0)
    assert robot.state().joints == tuple(frozen)
    position, _ = robot.forward(frozen)
    assert robot.state().extra["flange_position"] == pytest.approx(position, abs=1e-9)


def test_hand_guiding_and_lifecycle():
    robot = SimRobot(name="cell")
    assert robot.state().connected is False and robot.state().extra == {}
    robot.stop()
    robot.disconnect()
    with pytest.raises(RobotError, match="'cell' is not connected"):
        robot.move_to(Pose("a", joints=(0.0,) * 7))
    with pytest.raises(RobotError, match="not connected"):
        robot.forward((0.0,) * 7)
    robot.connect()
    robot.hand_guiding(True)
    assert robot.state().hand_guiding is True and robot.state().connected is True
    robot.hand_guiding(False)
    assert robot.state().hand_guiding is False
    robot.disconnect()
    robot.disconnect()
    assert robot.state().connected is False
    with pytest.raises(RobotError, match="rel_vel"):
        SimRobot(rel_vel=1.5)


def test_snapshot_writes_a_real_png(robot, tmp_path):
    robot.move_to(Pose("down", position=(0.6, 0.0, 0.4), rpy=DOWN))
    run(robot)
    out = robot.snapshot(tmp_path / "robot.png", width=320, height=240)
    assert out == tmp_path / "robot.png"
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert out.stat().st_size > 5000
    assert list(tmp_path.iterdir()) == [out]  # no temporary left behind
    image = imread(out)
    assert image.shape[:2] == (240, 320)
    colours = np.unique((image[:, :, :3] * 255).astype(np.uint8).reshape(-1, 3), axis=0)
    assert len(colours) > 50
    # The links are orange and blue-grey: some strongly orange pixels show the robot is in view.
    r, g, b = (image[:, :, i] for i in range(3))
    assert ((r > 0.6) & (g < 0.5) & (b < 0.3)).sum() > 200


def test_two_instances_do_not_interfere(make_robot):
    bystander = p.connect(p.DIRECT)  # any other client must stay untouched
    a, b = make_robot(name="a"), make_robot(name="b")
    try:
        b_before = b.state()
        a.move_to(Pose("goal", joints=tuple(np.radians([45, 30, 0, -60, 0, 30, 90]))))
        run(a)
        assert a.state().motion == "arrived"
        assert b.state().joints == b_before.joints and b.state().motion == "idle"
        assert b.state().extra == b_before.extra
        assert b.forward(a.state().joints)[0] == pytest.approx(a.state().extra["flange_position"], abs=1e-9)
        assert b.state().joints == b_before.joints
        a.disconnect()
        b.move_to(Pose("down", position=(0.6, 0.0, 0.4), rpy=DOWN))
        run(b)
        assert b.state().motion == "arrived"
        assert p.getNumBodies(physicsClientId=bystander) == 0
    finally:
        p.disconnect(bystander)
