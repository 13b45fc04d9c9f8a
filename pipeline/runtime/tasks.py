"""The PRTM's configuration: the task tree with its taught poses, and the user's gesture mapping.

Task tree (section 3, Fig. 4): a menu of layers. A node with children is a layer offered to
the worker option by option; a leaf is a pose name (the robot brings that item there) or
``hand-guiding`` (the kinesthetic mode). ``sequence`` lists leaves for sequence mode.

Gesture mapping: which library gesture means which PRTM command, chosen per user (section
4.5): a label of either of the bundle's heads (``SG4``, ``DG1``, or ``G7`` of a bundle trained
on other data) or a composed gesture (``DG3+SG6``: a DG label, then an SG label). Which head a
label belongs to is the bundle's to say (:meth:`Mapping.check`), not its spelling.
"""

from __future__ import annotations

import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from pipeline.errors import UserError, quote
from pipeline.runtime.robots.base import Pose
from pipeline.yamlfiles import finite, load

HAND_GUIDING = "hand-guiding"
COMMANDS = ("attention", "select", "validation", "stop", "abort", "initialize", "next")
REQUIRED = ("attention", "select", "validation", "stop")
_GESTURE = re.compile(r"^[^\s+]+(\+[^\s+]+)?$")
#: Longest gesture the PRTM link carries (:func:`pipeline.runtime.link.parse_message`).
MAX_GESTURE = 32
#: Most labels a one-line error lists.
SHOWN_LABELS = 12


@dataclass(frozen=True)
class Option:
    """A menu node: a layer (``children``), or a leaf with a ``pose`` or the hand-guiding action."""

    name: str
    children: tuple[Option, ...] = ()
    pose: str | None = None

    @property
    def leaf(self) -> bool:
        return not self.children


@dataclass(frozen=True)
class Tasks:
    name: str
    menu: tuple[Option, ...]
    poses: dict[str, Pose]
    home: str
    dwell_s: float = 3.0
    passes: int = 3
    validation_s: float = 8.0
    sequence: tuple[str, ...] = ()
    rel_vel: float = 0.1  # robot joint speed, fraction of the maximum (slow near a person)

    def leaf(self, name: str) -> Option:
        """The leaf option called ``name`` (sequence entries name leaves)."""
        stack = list(self.menu)
        while stack:
            o = stack.pop()
            if o.leaf and o.name == name:
                return o
            stack += o.children
        raise UserError(f"tasks {self.name}: no item called {name!r}")


def _number(data: dict, key: str, default: float, source: str, integer: bool = False) -> Any:
    value = data.get(key, default)
    if not (finite(value) or 0) > 0:
        raise UserError(f"{source}: field '{key}': a positive number, got {quote(value)}")
    if integer and value != int(value):
        raise UserError(f"{source}: field '{key}': a whole number, got {quote(value)}")
    return int(value) if integer else float(value)


def _options(data: Any, poses: dict[str, Pose], source: str, where: str) -> tuple[Option, ...]:
    if not isinstance(data, dict) or not data:
        raise UserError(f"{source}: field '{where}': a non-empty mapping of options")
    out = []
    for name, value in data.items():
        here = f"{where}.{name}"
        if isinstance(value, dict):
            out.append(Option(str(name), _options(value, poses, source, here)))
        elif value == HAND_GUIDING:
            out.append(Option(str(name), pose=None))
        elif isinstance(value, str) and value in poses:
            out.append(Option(str(name), pose=value))
        else:
            raise UserError(f"{source}: field '{here}': a layer, a pose name ({', '.join(poses)}) or {HAND_GUIDING}, got {quote(value)}")
    return tuple(out)


def parse_tasks(data: Any, source: str) -> Tasks:
    if not isinstance(data, dict):
        raise UserError(f"{source}: a task file is a mapping with poses and menu")
    raw = data.get("poses")
    if not isinstance(raw, dict) or not raw:
        raise UserError(f"{source}: field 'poses': a mapping of taught poses")
    poses = {str(k): Pose.from_dict(str(k), v, source) for k, v in raw.items()}
    home = data.get("home", "home")
    if home not in poses:
        raise UserError(f"{source}: field 'home': {quote(home)} is not one of the poses")
    tasks = Tasks(str(data.get("name", Path(source).stem)), _options(data.get("menu"), poses, source, "menu"), poses, home,
                  _number(data, "dwell_s", 3.0, source), _number(data, "passes", 3, source, integer=True),
                  _number(data, "validation_s", 8.0, source), tuple(str(s) for s in data.get("sequence") or ()),
                  _number(data, "rel_vel", 0.1, source))
    if tasks.rel_vel > 1:
        raise UserError(f"{source}: field 'rel_vel': a fraction of the robot's maximum speed, at most 1")
    for name in tasks.sequence:
        if tasks.leaf(name).pose is None:
            raise UserError(f"{source}: field 'sequence': {quote(name)} is not an item the robot brings")
    return tasks


def load_tasks(spec: str | Path = "cell") -> Tasks:
    """A task file by path, or a built-in (``cell``)."""
    return parse_tasks(*load(spec, "tasks", "tasks"))


@dataclass(frozen=True)
class Mapping:
    """Command -> gesture label, and its inverse."""

    commands: dict[str, str]
    source: str = "mapping"
    gestures: dict[str, str] = field(init=False)

    def __post_init__(self) -> None:
        object.__setattr__(self, "gestures", {g: c for c, g in self.commands.items()})

    def check(self, labels: dict[str, Any], bundle: str) -> None:
        """Every gesture must be one the bundle ``bundle`` can recognise (``labels`` by head): a
        label of either head, a composed one a DG label then an SG label; else one line saying
        what is missing."""
        heads = {kind: [str(x) for x in v] for kind, v in labels.items()}
        for command, gesture in self.commands.items():
            parts = gesture.split("+")
            wanted = list(zip(("dg", "sg"), parts)) if len(parts) == 2 else [(None, gesture)]
            for kind, label in wanted:
                known = heads.get(kind, []) if kind else [x for v in heads.values() for x in v]
                if label not in known:
                    what = " (a DG label, then an SG label)" if kind else ""
                    raise UserError(f"bundle {Path(bundle).name} cannot serve the gesture mapping "
                                    f"{self.source.removeprefix('gesture mapping ')}: {command} is {gesture}{what}, but "
                                    f"{_missing(heads, kind, label)}; give --gestures with its labels")

    @property
    def composed_dgs(self) -> set[str]:
        return {g.split("+")[0] for g in self.commands.values() if "+" in g}


def _labels(labels: list[str]) -> str:
    """A head's labels for an error: ``G1..G9`` when they count up, else listed (the first few)."""
    numbered = [re.fullmatch(r"(.*?)(\d+)", x) for x in labels]
    if len(labels) > 2 and all(numbered) and len({m.group(1) for m in numbered}) == 1:
        first = int(numbered[0].group(2))
        if [int(m.group(2)) for m in numbered] == list(range(first, first + len(labels))):
            return f"{labels[0]}..{labels[-1]}"
    more = f", … ({len(labels)} in all)" if len(labels) > SHOWN_LABELS else ""
    return ", ".join(labels[:SHOWN_LABELS]) + more


def _missing(heads: dict[str, list[str]], kind: str | None, label: str) -> str:
    """What the bundle lacks for ``label`` (of head ``kind``; None: of either head)."""
    if len(heads) == 1:
        (only, names), = heads.items()
        return f"the bundle has only {'an SG' if only == 'sg' else 'a DG'} head ({_labels(names)})"
    listed = "; ".join(f"{k.upper()}: {_labels(v)}" for k, v in heads.items())
    return f"the bundle's {kind.upper()} head has no {label} ({listed})" if kind else f"neither of the bundle's heads has {label} ({listed})"


def parse_mapping(data: Any, source: str) -> Mapping:
    if not isinstance(data, dict):
        raise UserError(f"{source}: a gesture mapping is command: gesture, e.g. 'stop: SG4'")
    unknown = set(data) - set(COMMANDS)
    if unknown:
        raise UserError(f"{source}: unknown command(s) {', '.join(sorted(map(str, unknown)))}; commands are {', '.join(COMMANDS)}")
    missing = [c for c in REQUIRED if c not in data]
    if missing:
        raise UserError(f"{source}: no gesture for {', '.join(missing)}")
    commands = {}
    for command, gesture in data.items():
        if not isinstance(gesture, str) or not _GESTURE.match(gesture) or len(gesture) > MAX_GESTURE:
            raise UserError(f"{source}: {command}: a gesture is a label of the bundle (SG4, DG1, G7) or a DG label "
                            f"and an SG label joined by + (DG3+SG6), at most {MAX_GESTURE} characters, got {quote(gesture)}")
        commands[command] = gesture
    seen: dict[str, str] = {}
    for command, gesture in commands.items():
        if gesture in seen:
            raise UserError(f"{source}: {gesture} is mapped to both {seen[gesture]} and {command}")
        seen[gesture] = command
    mapping = Mapping(commands, source)
    clash = {g for g in commands.values() if "+" not in g} & mapping.composed_dgs
    if clash:
        raise UserError(f"{source}: {', '.join(sorted(clash))} is a command alone and the start of a composed gesture")
    return mapping


def load_mapping(spec: str | Path = "default") -> Mapping:
    """A gesture mapping by path, or a built-in (``default``)."""
    return parse_mapping(*load(spec, "gestures", "gesture mapping"))
