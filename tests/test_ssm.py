"""Speed and separation monitoring (ISO/TS 15066 5.5.4): S_p, the speed limit, the distance to the arm, the monitor."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from pipeline.runtime.kinematics import points
from pipeline.runtime.robots.sim import LIMITS
from pipeline.runtime.ssm import (
    SpeedSeparation,
    SsmConfig,
    allowed_speed,
    distance_to_arm,
    link_speed,
    protective_distance,
)

DEFAULT = SsmConfig()
UPRIGHT = np.zeros(7)  # the arm straight up: every link's shadow is the base's centre
STRETCHED = np.radians([0, 90, 0, 0, 0, 0, 0])  # the arm horizontal along +x, flange at x = 0.926
R = DEFAULT.link_radius

configs = st.builds(
    SsmConfig,
    human_speed=st.floats(0.0, 3.0),
    uwb_latency_s=st.floats(0.0, 0.5),
    uwb_window_s=st.floats(0.0, 0.6),
    jitter=st.floats(0.0, 0.2),
    pass_s=st.floats(0.0, 0.1),
    stream_s=st.floats(0.0, 0.05),
    deceleration=st.floats(0.1, 10.0),
    intrusion=st.floats(0.0, 1.0),
    uwb_uncertainty=st.floats(0.0, 0.5),
)
distances = st.floats(0.0, 50.0)
steady = settings(derandomize=True, deadline=None)  # the same examples every run; no timing under load


@pytest.mark.parametrize(
    ("speed", "expected"),
    [
        # T_r = 0.10 + 0.3 / 2 + 0.04 + 0.02 = 0.31 s; C + Z_d + Z_r = 0 + 0.15 + 0.02 = 0.17 m
        (0.0, 1.6 * 0.31 + 0.17),  # S_h only: 0.666
        (0.5, 1.6 * (0.31 + 0.5) + 0.5 * 0.31 + 0.5 * 0.5 / 2 + 0.17),  # T_s = 0.5 s: 1.746
        (1.0, 1.6 * (0.31 + 1.0) + 1.0 * 0.31 + 1.0 * 1.0 / 2 + 0.17),  # T_s = 1 s: 3.076
    ],
)
def test_protective_distance_by_hand_with_the_defaults(speed, expected):
    assert protective_distance(speed, DEFAULT) == pytest.approx(expected, abs=1e-12)
    assert DEFAULT.reaction_s == pytest.approx(0.31)


def test_protective_distance_by_hand_with_other_terms():
    cfg = SsmConfig(human_speed=2.0, uwb_latency_s=0.03, uwb_window_s=0.04, pass_s=0.04, stream_s=0.01,
                    deceleration=2.0, intrusion=0.2, uwb_uncertainty=0.15, robot_uncertainty=0.02)
    # T_r = 0.03 + 0.02 + 0.04 + 0.01 = 0.1, T_s = 0.4 / 2 = 0.2: S_h = 2 * 0.3, S_r = 0.4 * 0.1, S_s = 0.4 * 0.2 / 2, + 0.37
    assert protective_distance(0.4, cfg) == pytest.approx(0.6 + 0.04 + 0.04 + 0.37, abs=1e-12)
    assert cfg.standstill == pytest.approx(2.0 * 0.1 + 0.37)


def test_a_non_finite_speed_needs_infinite_room_and_a_negative_one_is_refused():
    assert protective_distance(math.nan, DEFAULT) == math.inf
    with pytest.raises(ValueError, match="robot speed"):
        protective_distance(-0.1, DEFAULT)


def test_a_config_with_a_negative_or_zero_term_is_refused():
    with pytest.raises(ValueError, match="uwb_uncertainty"):
        SsmConfig(uwb_uncertainty=-0.1)
    with pytest.raises(ValueError, match="deceleration"):
        SsmConfig(deceleration=0.0)


@settings(steady, max_examples=300)
@given(configs, distances, st.floats(0.0, 0.2))
def test_the_allowed_speed_is_the_largest_that_keeps_s_p_within_the_distance(cfg, d, ahead):
    v = allowed_speed(d, cfg, ahead_s=ahead)
    need = protective_distance(v, cfg) + (cfg.human_speed + v) * ahead
    if v > 0:  # safe, and the root, not just any safe speed
        assert need <= d + 1e-9
        assert need == pytest.approx(d, abs=1e-9)
    else:  # no speed is safe: even at rest the worker is too close
        assert need >= d


@steady
@given(configs, distances, distances)
def test_the_allowed_speed_grows_with_the_distance(cfg, d1, d2):
    low, high = sorted((d1, d2))
    assert allowed_speed(low, cfg) <= allowed_speed(high, cfg)


@steady
@given(configs, st.floats(0.0, 1.0))
def test_the_allowed_speed_is_zero_within_s_p_at_rest(cfg, fraction):
    assert allowed_speed(fraction * cfg.standstill, cfg) == 0.0
    assert allowed_speed(math.nan, cfg) == 0.0


def test_the_allowed_speed_by_hand():
    # 1 m with the defaults: v^2 / 2 + 1.91 v + 0.666 = 1, v = -1.91 + sqrt(1.91^2 + 2 * 0.334)
    assert allowed_speed(1.0, DEFAULT) == pytest.approx(-1.91 + math.sqrt(1.91**2 + 0.668), abs=1e-12)


@pytest.mark.parametrize(
    ("worker", "joints", "expected"),
    [
        ((1.0, 0.0), UPRIGHT, 1.0 - R),  # beside the base of the upright arm
        ((-0.3, -0.4), UPRIGHT, 0.5 - R),
        ((0.926, 0.5), STRETCHED, 0.5 - R),  # beside the flange of the stretched arm
        ((1.226, 0.4), STRETCHED, 0.5 - R),  # beyond the flange: to its end, a 0.3-0.4-0.5 triangle
        ((0.5, -0.3), STRETCHED, 0.3 - R),  # beside the forearm
        ((0.6, 0.05), STRETCHED, 0.05 - R),  # inside the forearm's capsule
        ((0.0, 1.2), np.radians([90, 90, 0, 0, 0, 0, 0]), 1.2 - 0.926 - R),  # joint 1 swings it to +y
    ],
)
def test_distance_to_the_arm_for_hand_placed_workers(worker, joints, expected):
    assert distance_to_arm(worker, joints, DEFAULT) == pytest.approx(expected, abs=1e-9)


def test_distance_to_the_arm_is_zero_for_a_non_finite_input():
    assert distance_to_arm((math.nan, 1.0), UPRIGHT, DEFAULT) == 0.0
    assert distance_to_arm((5.0, 5.0), np.full(7, math.inf), DEFAULT) == 0.0


@settings(steady, max_examples=100)
@given(st.lists(st.floats(-1.0, 1.0), min_size=7, max_size=7), st.floats(-2.0, 2.0), st.floats(-2.0, 2.0))
def test_distance_to_the_arm_is_at_most_that_to_any_link_end(fractions, x, y):
    joints = np.asarray(fractions) * LIMITS
    ends = points(joints)[:, :2]
    nearest_end = float(np.min(np.linalg.norm(ends - (x, y), axis=1))) - R
    assert distance_to_arm((x, y), joints, DEFAULT) <= nearest_end + 1e-12


def test_link_speed_is_the_fastest_end():
    # Joint 2 by 0.01 rad in 0.1 s: the flange, 0.926 m out, moves fastest.
    turned = UPRIGHT.copy()
    turned[1] = 0.01
    assert link_speed(UPRIGHT, turned, 0.1) == pytest.approx(2 * 0.926 * math.sin(0.005) / 0.1, rel=1e-9)
    assert link_speed(UPRIGHT, UPRIGHT, 0.04) == 0.0
    assert link_speed(UPRIGHT, np.full(7, math.nan), 0.04) == math.inf
    with pytest.raises(ValueError, match="dt"):
        link_speed(UPRIGHT, turned, 0.0)


def at(distance: float) -> tuple[float, float]:
    """Where the worker stands to be ``distance`` from the upright arm's surface."""
    return (distance + R, 0.0)


def test_the_monitor_trips_below_s_p_while_the_arm_moves_and_clears_past_the_hysteresis():
    monitor = SpeedSeparation()
    s_p = protective_distance(0.5, DEFAULT)  # 1.746
    clear_beyond = DEFAULT.standstill + DEFAULT.hysteresis  # 0.766
    approach = [monitor.update(at(d), UPRIGHT, 0.5) for d in (3.0, 2.0, s_p + 0.01)]
    assert [c.change for c in approach] == [None, None, None]
    assert all(c.limit > 0 for c in approach)
    trip = monitor.update(at(s_p - 0.01), UPRIGHT, 0.5)
    assert (trip.change, trip.limit) == ("trip", 0.0)
    assert trip.distance == pytest.approx(s_p - 0.01) and trip.protective == pytest.approx(s_p)
    # Stopped, the arm waits for the worker to step back beyond S_p(0) + hysteresis, not S_p(0.5).
    stays = [monitor.update(at(d), UPRIGHT, 0.0) for d in (0.3, DEFAULT.standstill + 0.05, clear_beyond - 0.005)]
    assert [(c.change, c.limit) for c in stays] == [(None, 0.0)] * 3
    cleared = monitor.update(at(clear_beyond + 0.005), UPRIGHT, 0.0)
    assert cleared.change == "clear"
    assert cleared.limit == allowed_speed(clear_beyond + 0.005 - DEFAULT.jitter, DEFAULT, ahead_s=DEFAULT.pass_s)
    assert monitor.update(at(clear_beyond + 0.2), UPRIGHT, 0.0).limit > 0  # with the jitter to spare


def test_the_monitor_lets_a_worker_near_an_arm_at_rest_and_holds_it_there():
    monitor = SpeedSeparation()
    idle = monitor.update(at(0.3), UPRIGHT, 0.0)
    assert (idle.change, idle.limit) == (None, 0.0)  # a motion under way waits, held by the limit
    assert monitor.update(at(0.3), UPRIGHT, 0.01).change == "trip"  # and moving there at all is a trip


def test_no_fix_trips_while_the_arm_moves_and_a_nan_fix_trips_always():
    assert SpeedSeparation().update([], UPRIGHT, 0.0).change is None  # at rest: nothing to stop
    check = SpeedSeparation().update([], UPRIGHT, 0.2)
    assert (check.change, check.distance, check.limit, check.fault) == ("trip", 0.0, 0.0, "no fix")
    for speed in (0.0, 0.2):  # a failed positioning, even with the arm at rest
        check = SpeedSeparation().update([(math.nan, 0.0)], UPRIGHT, speed)
        assert (check.change, check.distance, check.limit, check.fault) == ("trip", 0.0, 0.0, "a fix not finite")


@settings(steady, max_examples=25)
@given(configs.filter(lambda c: c.human_speed >= 0.5 and c.pass_s >= 0.02), st.floats(0.5, 5.0), st.floats(0.0, 3.0))
def test_an_arm_held_to_the_limit_never_trips_while_the_worker_walks_into_it(cfg, start, wanted):
    """The worst case in one dimension: the worker walks at v_h straight at the arm, the arm comes
    at them at its speed, and it slows to each pass's limit no faster than its deceleration a."""
    monitor = SpeedSeparation(cfg)
    dt = cfg.pass_s
    speed = fastest = 0.0
    check = monitor.update(at(start), UPRIGHT, speed)
    distance = start
    for _ in range(500):  # closing at >= 0.5 m/s, 5 m take <= 500 passes of 0.02 s
        speed = max(min(wanted, check.limit, speed + cfg.deceleration * dt), speed - cfg.deceleration * dt, 0.0)
        fastest = max(fastest, speed)
        distance -= (cfg.human_speed + speed) * dt
        check = monitor.update(at(distance), UPRIGHT, speed)
        assert check.change is None, f"tripped at {speed} m/s"
    if wanted > 0 and start > cfg.standstill + cfg.human_speed * dt + 0.01:
        assert fastest > 0  # the arm did move on the way
