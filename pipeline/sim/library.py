"""The simulated worker's gesture library, read from YAML (built in: ``sim/data/gestures.yaml``).

Poses are joint angles in degrees (meanings in ``pipeline.sim.body``); they are returned as
pose vectors in radians, ordered as ``body.POSE``. See the built-in file for the format; a
``description`` is for the reader only.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np

from pipeline.errors import UserError, quote
from pipeline.yamlfiles import finite, parse, read_file
from pipeline.sim.body import ARM_JOINTS, POSE, SIDES, TORSO_JOINTS

_PARTS = {"torso": TORSO_JOINTS, **{side: ARM_JOINTS for side in SIDES}}
#: Plausible joint ranges (degrees): a value outside is a typo, not a pose.
_RANGES = {
    "twist": (-90, 90), "lean": (-30, 80), "roll": (-45, 45),
    "plane": (-90, 150), "elevation": (-60, 180), "axial": (-90, 110), "elbow": (0, 150), "pronation": (-100, 100),
}


@dataclass(frozen=True, eq=False)
class DynamicGesture:
    """Keyframe poses ``(k, 13)`` (rad) at ``times`` (s at nominal speed, the first 0)."""

    label: str
    times: np.ndarray
    poses: np.ndarray

    @property
    def begin(self) -> np.ndarray:
        """The start pose (B-DG)."""
        return self.poses[0]

    @property
    def end(self) -> np.ndarray:
        """The end pose (E-DG)."""
        return self.poses[-1]

    @property
    def duration(self) -> float:
        return float(self.times[-1])


@dataclass(frozen=True, eq=False)
class Library:
    neutral: np.ndarray
    static: dict[str, np.ndarray]
    dynamic: dict[str, DynamicGesture]

    def pose(self, label: str) -> np.ndarray:
        """The pose of a static gesture, or of ``neutral``."""
        if label == "neutral":
            return self.neutral
        if label not in self.static:
            raise UserError(f"gesture library has no static gesture {label!r} (has {', '.join(self.static)})")
        return self.static[label]

    def gesture(self, label: str) -> DynamicGesture:
        if label not in self.dynamic:
            raise UserError(f"gesture library has no dynamic gesture {label!r} (has {', '.join(self.dynamic)})")
        return self.dynamic[label]


def _fail(source: str, field: str, why: str) -> UserError:
    return UserError(f"{source}: field '{field}': {why}")


def _pose(spec: Any, base: np.ndarray, source: str, field: str, extra: frozenset[str] = frozenset({"description"})) -> np.ndarray:
    """``base`` with the joints ``spec`` gives, in radians."""
    if not isinstance(spec, dict):
        raise _fail(source, field, "a pose is a mapping of torso/right/left to joint angles in degrees")
    unknown = set(spec) - set(_PARTS) - extra
    if unknown:
        raise _fail(source, f"{field}.{min(unknown)}", f"unknown field (expected {', '.join(sorted(set(_PARTS) | extra))})")
    pose = base.copy()
    for part, joints in _PARTS.items():
        angles = spec.get(part, {})
        if not isinstance(angles, dict):
            raise _fail(source, f"{field}.{part}", f"a mapping of {', '.join(joints)} to degrees")
        for joint, value in angles.items():
            where = f"{field}.{part}.{joint}"
            if joint not in joints:
                raise _fail(source, where, f"unknown joint (expected {', '.join(joints)})")
            if finite(value) is None:
                raise _fail(source, where, f"{quote(value)} is not a finite number of degrees")
            lo, hi = _RANGES[joint]
            if not lo <= value <= hi:
                raise _fail(source, where, f"{value} degrees is outside the plausible range [{lo}, {hi}]")
            pose[POSE.index(f"{part}.{joint}")] = math.radians(value)
    return pose


def _section(data: dict, key: str, pattern: str, source: str) -> dict:
    section = data.get(key)
    if not isinstance(section, dict) or not section:
        raise _fail(source, key, "missing or empty (a mapping of labels to gestures)")
    for label in section:
        if not isinstance(label, str) or not re.fullmatch(pattern, label):
            raise _fail(source, f"{key}.{label}", f"labels here look like {pattern.replace(r'[0-9]+', '1')}")
    return section


def parse_library(data: Any, source: str = "gesture library") -> Library:
    """A library from its YAML mapping; errors name the offending field."""
    if not isinstance(data, dict):
        raise UserError(f"{source}: a gesture library is a mapping with neutral, static and dynamic")
    unknown = set(data) - {"neutral", "static", "dynamic"}
    if unknown:
        raise _fail(source, min(unknown), "unknown field (expected neutral, static, dynamic)")
    if "neutral" not in data:
        raise _fail(source, "neutral", "missing (the relaxed pose, arms down)")
    neutral = _pose(data["neutral"], np.zeros(len(POSE)), source, "neutral")
    static = {}
    for label, spec in _section(data, "static", r"SG[0-9]+", source).items():
        static[label] = _pose(spec, neutral, source, f"static.{label}")
    dynamic = {}
    for label, spec in _section(data, "dynamic", r"DG[0-9]+", source).items():
        field = f"dynamic.{label}"
        if not isinstance(spec, dict) or set(spec) - {"description", "keyframes"}:
            raise _fail(source, field, "a mapping with description and keyframes")
        frames = spec.get("keyframes")
        if not isinstance(frames, list) or len(frames) < 2:
            raise _fail(source, f"{field}.keyframes", "a list of at least 2 keyframes, each {t: seconds, <pose>}")
        times, poses, pose = [], [], neutral
        for i, frame in enumerate(frames):
            where = f"{field}.keyframes[{i}]"
            t = frame.get("t") if isinstance(frame, dict) else None
            if finite(t) is None:
                raise _fail(source, f"{where}.t", "each keyframe needs a time t in seconds")
            if (i == 0 and t != 0) or (i > 0 and t <= times[-1]):
                raise _fail(source, f"{where}.t", "times start at 0 and increase strictly")
            pose = _pose(frame, pose, source, where, extra=frozenset({"t"}))
            times.append(float(t))
            poses.append(pose)
        dynamic[label] = DynamicGesture(label, np.array(times), np.array(poses))
    return Library(neutral, static, dynamic)


def load_library(path: str | Path | None = None) -> Library:
    """The library in a YAML file, or the built-in one."""
    if path is None:
        source = "built-in gesture library"
        return parse_library(parse((resources.files("pipeline") / "sim" / "data" / "gestures.yaml").read_text(), source), source)
    return parse_library(*read_file(path, "gesture library"))
