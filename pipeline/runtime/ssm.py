"""Speed and separation monitoring after ISO/TS 15066:2016, clause 5.5.4.

The protective separation distance is the distance the worker must keep from the robot so
that the robot can stop before they meet, given how fast both move and how late and how
roughly hri sees them (the clause's S_p, with constant speeds over reaction and stop)::

    S_p(v_r) = S_h + S_r + S_s + C + Z_d + Z_r
    S_h = v_h (T_r + T_s)     the worker walks on while the robot reacts and stops
    S_r = v_r T_r             the robot goes on at v_r until it reacts
    S_s = v_r T_s / 2         the robot's stopping distance at constant deceleration a,
                              T_s = v_r / a, so S_s = v_r^2 / (2 a)

The distance hri compares with S_p is from the worker's nearest UWB fix of the window to the
surface of the arm's links (:func:`distance_to_arm`), and ``v_r`` is the fastest Cartesian speed of the
arm's link ends (:func:`link_speed`): faster than the arm moves towards the worker, so the
margin errs on the safe side. hri's monitor is an extra layer on top of the robot's own
safety configuration (Sunrise safety, collision detection), which stays the primary one.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields

import numpy as np

from pipeline.runtime import kinematics

# An arm held to the limit meets the next pass exactly at S_p; rounding must not trip it there.
_ROUNDING_M = 1e-9


@dataclass(frozen=True)
class SsmConfig:
    """The terms of S_p that are not speeds of the moment; distances m, times s, speeds m/s."""

    human_speed: float = 1.6  # v_h: ISO 13855's walking speed (it takes 2.0 within 0.5 m)
    uwb_latency_s: float = 0.10  # part of T_r: the age of a UWB fix when it reaches hri
    # The monitor judges the nearest of the fixes of this long (3 at 10 Hz), so no near fix is
    # averaged away. Half the window stays in T_r: it was the lag of the mean this replaced;
    # the nearest fix of an approaching worker is their newest, so it is margin now.
    uwb_window_s: float = 0.3
    pass_s: float = 0.04  # part of T_r: one runtime pass (25 Hz sensor frames)
    stream_s: float = 0.02  # part of T_r: one setpoint of the streamed trajectory
    deceleration: float = 1.0  # a: the arm's stopping deceleration, conservative (m/s^2)
    # C, intrusion distance: how far the worker's body reaches towards the arm beyond the tag.
    # 0 keeps the body where the tag is worn clear of the arm; an outstretched hand is not
    # covered (ISO 13855 would take 0.85 m for a reaching arm), which is left to the robot's
    # own collision detection and to the task design (handovers are intended contact).
    intrusion: float = 0.0
    uwb_uncertainty: float = 0.15  # Z_d: the UWB position error
    robot_uncertainty: float = 0.02  # Z_r: the robot's position error (joint readings, model)
    link_radius: float = 0.08  # the arm's links as capsules of this radius (m)
    hysteresis: float = 0.10  # a trip clears only this far beyond S_p(0) (m)
    # The speed limit keeps this much more distance than S_p: what the nearest fix may move from
    # one fix to the next beyond the worker's own walking (its noise), so noise alone does not trip.
    jitter: float = 0.05

    def __post_init__(self) -> None:
        for f in fields(self):
            value = getattr(self, f.name)
            if not (math.isfinite(value) and value >= 0):
                raise ValueError(f"ssm {f.name} must be a finite number >= 0, got {value}")
        if self.deceleration <= 0:
            raise ValueError(f"ssm deceleration must be > 0, got {self.deceleration}")

    @property
    def reaction_s(self) -> float:
        """T_r: from the worker being where they are to the robot starting to stop."""
        return self.uwb_latency_s + self.uwb_window_s / 2 + self.pass_s + self.stream_s

    @property
    def standstill(self) -> float:
        """S_p(0) = v_h T_r + C + Z_d + Z_r: the distance a robot at rest needs before it may move."""
        return self.human_speed * self.reaction_s + self.intrusion + self.uwb_uncertainty + self.robot_uncertainty


def protective_distance(robot_speed: float, config: SsmConfig) -> float:
    """S_p (m) for a robot moving at ``robot_speed`` (m/s); infinite for a non-finite speed."""
    if not math.isfinite(robot_speed):
        return math.inf
    if robot_speed < 0:
        raise ValueError(f"robot speed must be >= 0, got {robot_speed}")
    stop_s = robot_speed / config.deceleration  # T_s
    s_h = config.human_speed * (config.reaction_s + stop_s)
    s_r = robot_speed * config.reaction_s
    s_s = robot_speed * stop_s / 2
    return s_h + s_r + s_s + config.intrusion + config.uwb_uncertainty + config.robot_uncertainty


def allowed_speed(distance: float, config: SsmConfig, ahead_s: float = 0.0) -> float:
    """The largest v_r >= 0 with S_p(v_r) + (v_h + v_r) ahead_s <= ``distance``; 0 if none.

    S_p is the quadratic v^2 / (2a) + (v_h / a + T_r) v + S_p(0) in v; ``ahead_s`` adds the
    ground the worker and the arm can close before the next check, so a speed set now still
    passes that check. The root is taken in the form that does not cancel for small speeds.
    """
    spare = distance - config.standstill - config.human_speed * ahead_s
    if not spare > 0:  # also NaN
        return 0.0
    if math.isinf(spare):
        return math.inf
    linear = config.human_speed / config.deceleration + config.reaction_s + ahead_s
    return 2 * spare / (linear + math.sqrt(linear**2 + 2 * spare / config.deceleration))


def distance_to_arm(worker_xy: tuple[float, float] | np.ndarray, joints: tuple[float, ...] | np.ndarray,
                    config: SsmConfig) -> float:
    """The worker's horizontal distance to the arm's surface (m, <= 0 inside); 0.0 for non-finite input
    or a result that overflows (a fix too far to compute is no fix, never a worker far away).

    The tag gives no height, so the worker is a vertical line at ``worker_xy`` (taken as
    unbounded, which can only make the distance smaller); the arm is capsules of radius
    ``config.link_radius`` around its four link segments (:func:`kinematics.points`). The
    distance between a vertical line and a segment is the plan-view distance from the point
    to the segment's shadow.
    """
    xy = np.asarray(worker_xy, dtype=float)
    if xy.shape != (2,):
        raise ValueError(f"worker position must be (x, y), got shape {xy.shape}")
    return float(distances_to_arm(xy[None], joints, config)[0])


def distances_to_arm(fixes: np.ndarray, joints: tuple[float, ...] | np.ndarray, config: SsmConfig) -> np.ndarray:
    """:func:`distance_to_arm` of each fix ``(n, 2)`` at once, ``(n,)``: the arm's pose is computed
    once for all of a pass's fixes (the monitor's per-pass cost was that pose, once per fix)."""
    xy = np.asarray(fixes, dtype=float)
    q = np.asarray(joints, dtype=float)
    if xy.ndim != 2 or xy.shape[1] != 2:
        raise ValueError(f"worker positions must be (n, 2), got shape {xy.shape}")
    if not len(xy) or not np.all(np.isfinite(q)):
        return np.zeros(len(xy))
    ends = kinematics.points(q)[:, :2]
    start, span = ends[:-1], np.diff(ends, axis=0)
    length2 = np.einsum("ij,ij->i", span, span)
    with np.errstate(over="ignore", invalid="ignore"):
        along = np.einsum("nij,ij->ni", xy[:, None, :] - start, span) / np.where(length2 > 0, length2, 1.0)
        nearest = start + np.clip(along, 0.0, 1.0)[..., None] * span
        distance = np.min(np.linalg.norm(xy[:, None, :] - nearest, axis=2), axis=1) - config.link_radius
    return np.where(np.isfinite(distance) & np.isfinite(xy).all(axis=1), distance, 0.0)


def link_speed(joints_before: tuple[float, ...] | np.ndarray, joints_after: tuple[float, ...] | np.ndarray,
               dt: float) -> float:
    """The fastest Cartesian speed (m/s) of the arm's link ends between two joint states ``dt`` s apart.

    A rigid link's points move at speeds between those of its ends, so the ends bound the
    link's axis; infinite for non-finite joints (fail safe).
    """
    if not dt > 0:
        raise ValueError(f"dt must be > 0, got {dt}")
    before, after = kinematics.points(joints_before), kinematics.points(joints_after)  # each pose's once
    speed = float(np.max(np.linalg.norm(after - before, axis=-1))) / dt
    return speed if math.isfinite(speed) else math.inf


@dataclass(frozen=True)
class Check:
    """One pass of the monitor: the distance and S_p (m), the speed limit (m/s), and a state change."""

    distance: float
    protective: float
    limit: float
    change: str | None  # "trip", "clear" or None
    fault: str = ""  # why the fixes gave no distance: "no fix", "a fix not finite" ("" when they did)


class SpeedSeparation:
    """The monitor: per pass, the worker's distance to the arm against S_p, and the speed limit.

    It judges the *nearest* of the worker's fixes of the window (``uwb_window_s``), every fix
    counting, so one near fix is never averaged away by later or farther ones: a worker who
    comes close is close until the window has passed, and the monitor errs towards them.

    It trips when that distance is below S_p(robot_speed) while the arm moves; an arm at rest
    with the worker inside S_p(0) gets a limit of 0, so a motion under way waits there, held,
    until the worker is clear. It also trips on no fix while a motion is under way or the arm
    moves (the runtime passes none once the newest is ``uwb_timeout_s`` old), and on a fix
    that is not finite in any case: a positioning that has failed is never a worker far away
    (nor is a fix too far to compute, which :func:`distance_to_arm` takes as 0). It clears only once every fix of the window is finite and
    beyond S_p(0) + hysteresis, so a worker standing at the edge does not toggle it. While
    tripped the limit is 0.
    """

    def __init__(self, config: SsmConfig | None = None) -> None:
        self.config = config or SsmConfig()
        self.tripped = False

    def update(self, fixes: np.ndarray | list, joints: tuple[float, ...] | np.ndarray, robot_speed: float,
               under_way: bool = False) -> Check:
        """Check the worker's fixes ``(n, 2)`` (x, y; none: no fix) against the arm at ``joints`` (rad).

        ``robot_speed`` is the arm's speed now (m/s, :func:`link_speed` of its joints over the
        last pass; NaN counts as moving); ``under_way``: the robot is on a motion (held or not).
        The limit is the speed the next setpoints may have so the next pass still passes with
        ``jitter`` to spare.
        """
        cfg = self.config
        xy = np.asarray(fixes, dtype=float).reshape(-1, 2)
        broken = not np.isfinite(xy).all()
        fault = "a fix not finite" if broken else "" if len(xy) else "no fix"
        distance = 0.0 if fault else float(distances_to_arm(xy, joints, cfg).min())
        protective = protective_distance(robot_speed, cfg)
        moving = not robot_speed <= 0  # a NaN speed counts as moving
        change = None
        if not self.tripped and (broken or (fault and (moving or under_way)) or (moving and distance < protective - _ROUNDING_M)):
            self.tripped, change = True, "trip"
        elif self.tripped and not fault and distance > cfg.standstill + cfg.hysteresis:
            self.tripped, change = False, "clear"
        limit = 0.0 if self.tripped else allowed_speed(distance - cfg.jitter, cfg, ahead_s=cfg.pass_s)
        return Check(distance, protective, limit, change, fault)
