"""The planned joint paths both robots follow: within the joint speed and acceleration limits,
exactly on target at the end, and slowed or held by the speed limit."""

from __future__ import annotations

import numpy as np
from hypothesis import example, given, settings
from hypothesis import strategies as st

from pipeline.runtime.robots.sim import LIMITS
from pipeline.runtime.robots.trajectory import MAX_ACCEL, MAX_SPEED, Follower, JointPath
from pipeline.runtime.ssm import link_speed

joints = st.lists(st.floats(-1.0, 1.0), min_size=7, max_size=7).map(lambda v: np.array(v) * LIMITS)


@settings(max_examples=60, deadline=None)
@given(joints, joints, st.floats(0.05, 1.0))
@example(np.zeros(7), np.array([5e-324, 0, 0, 0, 0, 0, 0]), 0.5)  # hypothesis's find: a denormal travel
def test_a_path_keeps_to_the_speed_and_acceleration_limits_and_ends_on_target(start, target, rel_vel):
    path = JointPath.plan(start, target, rel_vel)
    t = np.linspace(0.0, path.duration_s, 2001)
    q = np.array([path.at(x) for x in t])
    assert np.array_equal(q[0], start) and np.array_equal(path.at(path.duration_s), target)
    assert np.isfinite(q).all()
    if path.duration_s < 1e-6:  # a travel of a few ulps: dt² underflows, nothing to differentiate
        return
    dt = t[1] - t[0]
    speed = np.abs(np.diff(q, axis=0)) / dt
    accel = np.abs(np.diff(q, 2, axis=0)) / dt**2
    assert (speed <= rel_vel * MAX_SPEED * (1 + 1e-6) + 1e-9).all()
    assert (accel <= MAX_ACCEL * (1 + 1e-3) + 1e-6).all()
    # the binding limit is met: no slower than it has to be
    assert np.isclose(max((speed / (rel_vel * MAX_SPEED)).max(), (accel / MAX_ACCEL).max()), 1.0, atol=5e-3)


def test_a_short_fast_move_is_set_by_the_acceleration_limit():
    start = np.zeros(7)
    target = start + np.radians([10, 0, 0, 0, 0, 0, 0])
    path = JointPath.plan(start, target, 1.0)
    # at full speed joint 1 would need 0.19 s; 2 rad/s^2 makes it 0.71 s
    assert np.isclose(path.duration_s, np.sqrt(10 / np.sqrt(3) * np.radians(10) / MAX_ACCEL[0]))


def test_the_follower_keeps_the_arm_to_the_speed_limit_holds_at_zero_and_resumes():
    path = JointPath.plan(np.zeros(7), np.full(7, 0.5), 0.5)
    free, slowed = Follower(path), Follower(path)
    for _ in range(20):
        before = path.at(slowed.t_s)
        free.advance(0.05)
        after = slowed.advance(0.05, limit=0.1)
        assert link_speed(before, after, 0.05) <= 0.1 + 1e-9  # no point of the arm faster than the limit
    assert 0 < slowed.t_s < free.t_s
    t = slowed.t_s
    held = slowed.advance(0.05, limit=0.0)
    assert slowed.t_s == t and np.array_equal(held, path.at(t))
    while not slowed.done:
        last = slowed.advance(0.05)
    assert np.array_equal(last, path.target)
