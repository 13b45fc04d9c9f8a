"""Guided recording protocols: YAML sections expanded into a fixed list of prompted steps.

A protocol is data. Sections run in order; each begins with a ``ready`` step (walk to the
robot, stand relaxed) so that what follows starts from a known pose inside the zone::

    name: full
    seed: 0                       # order of gestures within each round
    sections:
      - calibration: {static_s: 10, motion_s: 10}
      - gestures: {labels: [SG1, ..., DG4], repetitions: 60, sg_s: 2.5, dg_s: 3.5, rest_s: 1.0}
      - composed: {sequences: [[DG1, SG2], ...], repetitions: 10, step_s: 12}
      - walk: {seconds: 8}
      - work: {seconds: 60, activities: [bins, screw, carry, walk, talk, scratch]}

Calibration blocks are the paper's (section 2): a static pose and slow motion of equal
length. Gestures are performed in rounds, each round every label once in a seeded random
order, so fatigue and drift spread over all classes. A composed step is the paper's
Fig. 9: B-DG pose, DG, E-DG pose, inter-gesture transition, SG. A work section is ordinary
assembly work between commands (no gesture meant): its ``seconds`` are shared equally by one
``work`` step per listed activity, in the order listed (repeat a name to interleave).
"""

from __future__ import annotations

import difflib
import random
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from pipeline.errors import UserError, clip, quote
from pipeline.yamlfiles import builtin_names, finite, load

MAX_STEP_S = 3600.0  # one prompted step; the paper's longest is 12 s
MAX_REPETITIONS = 10_000  # the paper's protocol repeats each gesture 60 times
STEP_KINDS = ("ready", "walk", "rest", "calibration-static", "calibration-motion", "sg", "dg", "composed", "work")
GESTURE_KINDS = ("sg", "dg", "composed")  # the steps that prompt a gesture
#: What a ``work`` step's worker does (its label): pick parts from bins, drive screws, carry a
#: box, walk about and turn, talk with the hands, scratch the head now and then.
WORK_ACTIVITIES = ("bins", "screw", "carry", "walk", "talk", "scratch")
_SECTIONS = "calibration, gestures, composed, walk, work"


@dataclass(frozen=True)
class Step:
    """One prompted step. ``parts`` lists a composed gesture's DG and SG labels."""

    index: int
    kind: str
    label: str
    repetition: int
    duration_s: float
    prompt: str
    parts: tuple[str, ...] = ()

    @property
    def duration_ns(self) -> int:
        return round(self.duration_s * 1e9)


@dataclass(frozen=True)
class Protocol:
    name: str
    steps: tuple[Step, ...]

    @property
    def duration_s(self) -> float:
        return sum(s.duration_s for s in self.steps)


_DEFAULT_PROMPTS = {
    "ready": "Walk to the robot and stand relaxed, arms down.",
    "walk": "Walk to the bench and back to the robot.",
    "rest": "Rest, arms down.",
    "calibration-static": "Hold still in a relaxed pose.",
    "calibration-motion": "Move both arms slowly and continuously.",
    "work": "Carry on with your work.",
}


def builtin_protocols() -> list[str]:
    return builtin_names("protocols")


def load_protocol(spec: str | Path) -> Protocol:
    """A protocol from a YAML path or a built-in name (full, calibration, gestures, composed, segmentation, shift)."""
    return expand(*load(spec, "protocols", "protocol"))


def _positive(section: dict, key: str, default: float, source: str, where: str) -> float:
    value = section.get(key, default)
    if not 0 < (finite(value) or 0) <= MAX_STEP_S:
        raise UserError(f"{source}: field '{where}.{key}': must be a number of seconds above 0 and at most "
                        f"{MAX_STEP_S:g}, got {quote(value)}")
    return float(value)


def _count(section: dict, key: str, default: int, source: str, where: str) -> int:
    value = section.get(key, default)
    if isinstance(value, bool) or not isinstance(value, int) or not 1 <= value <= MAX_REPETITIONS:
        raise UserError(f"{source}: field '{where}.{key}': must be a whole number from 1 to {MAX_REPETITIONS}, "
                        f"got {quote(value)}")
    return value


#: The fields a protocol and each kind of section take; any other is refused (a typo such as
#: ``repetition: 5`` would otherwise record the default 60).
_FIELDS = {"protocol": ("name", "seed", "sections", "prompts"),
           "calibration": ("ready_s", "static_s", "rest_s", "motion_s"),
           "gestures": ("ready_s", "labels", "repetitions", "sg_s", "dg_s", "rest_s"),
           "composed": ("ready_s", "sequences", "repetitions", "step_s", "rest_s"),
           "walk": ("seconds",), "work": ("seconds", "activities")}


def _known_fields(mapping: dict, kind: str, source: str, where: str) -> None:
    """Refuse a field ``kind`` does not take, with the nearest one it does as a suggestion."""
    for key in mapping:
        if key not in _FIELDS[kind]:
            near = difflib.get_close_matches(str(key), _FIELDS[kind], n=1)
            raise UserError(f"{source}: field '{where}{clip(str(key), 100)}': unknown"
                            + (f"; did you mean {near[0]}?" if near else f" (known: {', '.join(_FIELDS[kind])})"))


def expand(data: Any, source: str = "protocol") -> Protocol:
    """Expand a protocol mapping into its steps; errors name the offending field."""
    if not isinstance(data, dict) or not isinstance(data.get("name"), str):
        raise UserError(f"{source}: a protocol is a mapping with a name and sections")
    _known_fields(data, "protocol", source, "")
    sections = data.get("sections")
    if not isinstance(sections, list) or not sections:
        raise UserError(f"{source}: field 'sections': missing or empty")
    given = data.get("prompts") or {}
    if not isinstance(given, dict) or not all(isinstance(v, str) for v in given.values()):
        raise UserError(f"{source}: field 'prompts': a mapping of step kind or label to the text shown")
    prompts = {**_DEFAULT_PROMPTS, **given}
    seed = data.get("seed", 0)
    if isinstance(seed, bool) or not isinstance(seed, int):
        raise UserError(f"{source}: field 'seed': a whole number, got {quote(seed)}")
    rng = random.Random(seed)
    steps: list[Step] = []

    def add(kind: str, label: str, repetition: int, seconds: float, parts: tuple[str, ...] = ()) -> None:
        prompt = prompts.get(label) or prompts.get(kind) or f"Perform {label}."
        steps.append(Step(len(steps), kind, label, repetition, seconds, prompt, parts))

    for i, entry in enumerate(sections):
        if not isinstance(entry, dict) or len(entry) != 1:
            raise UserError(f"{source}: field 'sections[{i}]': one of {_SECTIONS}")
        (kind, section), = entry.items()
        section = section or {}
        where = f"sections[{i}].{clip(str(kind), 100)}"
        if not isinstance(section, dict):
            raise UserError(f"{source}: field '{where}': must be a mapping")
        if kind in _FIELDS and kind != "protocol":
            _known_fields(section, kind, source, f"{where}.")
        if kind not in ("walk", "work"):
            add("ready", "ready", 0, _positive(section, "ready_s", 5.0, source, where))
        if kind == "calibration":
            add("calibration-static", "calibration-static", 1, _positive(section, "static_s", 10.0, source, where))
            add("rest", "rest", 0, _positive(section, "rest_s", 2.0, source, where))
            add("calibration-motion", "calibration-motion", 1, _positive(section, "motion_s", 10.0, source, where))
        elif kind == "gestures":
            labels = section.get("labels")
            if not isinstance(labels, list) or not labels or not all(isinstance(x, str) and x[:2] in ("SG", "DG") for x in labels):
                raise UserError(f"{source}: field '{where}.labels': a list of gesture labels like SG1 or DG2")
            reps = _count(section, "repetitions", 60, source, where)
            sg_s = _positive(section, "sg_s", 2.5, source, where)
            dg_s = _positive(section, "dg_s", 3.5, source, where)
            rest_s = _positive(section, "rest_s", 1.0, source, where)
            for r in range(1, reps + 1):
                order = list(labels)
                rng.shuffle(order)
                for label in order:
                    add("sg" if label.startswith("SG") else "dg", label, r, sg_s if label.startswith("SG") else dg_s)
                    add("rest", "rest", 0, rest_s)
        elif kind == "composed":
            seqs = section.get("sequences")
            if not isinstance(seqs, list) or not seqs or not all(
                isinstance(s, list) and len(s) == 2 and str(s[0]).startswith("DG") and str(s[1]).startswith("SG") for s in seqs
            ):
                raise UserError(f"{source}: field '{where}.sequences': a list of [DG, SG] pairs, e.g. [[DG1, SG2]]")
            reps = _count(section, "repetitions", 10, source, where)
            step_s = _positive(section, "step_s", 12.0, source, where)
            rest_s = _positive(section, "rest_s", 2.0, source, where)
            for r in range(1, reps + 1):
                dg, sg = seqs[(r - 1) % len(seqs)]
                label = f"{dg}+{sg}"
                steps.append(Step(len(steps), "composed", label, r, step_s,
                                  prompts.get(label, f"Composed gesture: hold the start of {dg}, perform {dg}, hold its end, then show {sg}."),
                                  (dg, sg)))
                add("rest", "rest", 0, rest_s)
        elif kind == "walk":
            add("walk", "walk", 0, _positive(section, "seconds", 8.0, source, where))
        elif kind == "work":
            seconds = _positive(section, "seconds", 60.0, source, where)
            activities = section.get("activities", list(WORK_ACTIVITIES))
            if not isinstance(activities, list) or not activities or not all(a in WORK_ACTIVITIES for a in activities):
                raise UserError(f"{source}: field '{where}.activities': a list of work activities out of "
                                f"{', '.join(WORK_ACTIVITIES)}, got {quote(activities)}")
            for activity in activities:
                add("work", activity, 0, seconds / len(activities))
        else:
            raise UserError(f"{source}: field '{where}': unknown section ({_SECTIONS})")
    return Protocol(name=data["name"], steps=tuple(steps))
