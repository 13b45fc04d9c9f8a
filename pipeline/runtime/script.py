"""A scripted simulated worker: what to do, and when, so a scenario runs unattended.

A script is YAML: the subject and a list of steps. A step does one thing (``do``): ``ready``
(walk from the bench, or from aside, to the station, into the zone), ``aside`` (step to the spot
beside the robot where a worker waits while the arm moves: clear of its paths, still in the
zone), ``walk`` (to the bench and back), ``rest`` (arms down), or a library gesture (``SG7``, ``DG1``, ``DG3+SG6`` composed). It may wait for the
runtime to say something first (``when``, e.g. ``offer TOOLS``, ``validate screwdriver``,
``robot moving``, ``robot arrived``, ``state idle``), as a worker waits for the prompt before
acting. An offer is a passing prompt: only one made after the step before began counts (one
made while the worker was busy has passed; the worker waits for the next round). Anything
else is a standing condition: it holds when the runtime's latest word of that kind (the
first word: ``validate``, ``robot``, ``state``) matches and came after the last match. A
step lasts ``hold_s`` from its cue before the next may start (defaults by kind, long enough
to react, get there and hold the pose beyond the segmentation window), or ``wait`` seconds
for a step that does nothing. The script ends after its last step.
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from pipeline.errors import UserError, quote
from pipeline.protocol import Step
from pipeline.yamlfiles import finite, load

_HOLD = {"ready": 6.0, "aside": 5.5, "walk": 14.0, "rest": 2.5, "sg": 3.0, "dg": 5.5, "composed": 9.0, "wait": 0.0}
_GESTURE = re.compile(r"^(SG\d+|DG\d+|DG\d+\+SG\d+)$")


@dataclass(frozen=True)
class ScriptStep:
    kind: str  # ready, aside, walk, rest, sg, dg, composed, wait
    label: str
    hold_s: float
    when: str | None = None
    timeout_s: float = 60.0


@dataclass(frozen=True)
class Script:
    name: str
    subject: str
    steps: tuple[ScriptStep, ...]


def _kind(do: str) -> str:
    if do in ("ready", "aside", "walk", "rest"):
        return do
    if not _GESTURE.match(do):
        raise ValueError(do)
    return "composed" if "+" in do else do[:2].lower()


def parse_script(data: Any, source: str) -> Script:
    if not isinstance(data, dict) or not isinstance(data.get("steps"), list) or not data["steps"]:
        raise UserError(f"{source}: a worker script is a mapping with subject and a list of steps")
    steps = []
    for i, raw in enumerate(data["steps"]):
        where = f"{source}: steps[{i}]"
        raw = {"do": raw} if isinstance(raw, str) else raw
        if not isinstance(raw, dict) or not set(raw) <= {"do", "when", "hold_s", "wait", "timeout_s"}:
            raise UserError(f"{where}: a step is a gesture name or a mapping of do, when, hold_s, wait, timeout_s")
        do = raw.get("do")
        try:
            kind = "wait" if do is None else _kind(str(do))
        except ValueError:
            raise UserError(f"{where}: do must be ready, aside, walk, rest, SGn, DGn or DGn+SGm, got {quote(do)}") from None
        hold = raw.get("wait", raw.get("hold_s", _HOLD[kind]))
        timeout = raw.get("timeout_s", 60.0)
        for key, value in (("hold_s", hold), ("timeout_s", timeout)):
            seconds = finite(value)
            if seconds is None or seconds < 0:
                raise UserError(f"{where}: {key} must be a finite number of seconds >= 0, got {quote(value)}")
        when = raw.get("when")
        if when is not None and not isinstance(when, str):
            raise UserError(f"{where}: when must be text, e.g. 'offer TOOLS'")
        steps.append(ScriptStep(kind, "" if do is None else str(do), float(hold), when, float(timeout)))
    return Script(str(data.get("name", Path(source).stem)), str(data.get("subject", "A")), tuple(steps))


def load_script(spec: str | Path) -> Script:
    """A worker script from a YAML path or a built-in name (bring-tool, stop-during-motion, soak:
    ``pipeline/data/scenarios/``)."""
    return parse_script(*load(spec, "scenarios", "worker script"))


def event_text(effect: dict[str, Any]) -> str:
    """An event effect as the text a ``when`` matches: ``offer TOOLS``, ``robot arrived wrench``."""
    words = [effect["event"]] + [str(v) for k, v in effect.items() if k not in ("event", "cause", "source")]
    return " ".join(words)


class ScriptRunner:
    """Cues the simulated worker (``cue(Step)``) as the script and the runtime's events allow."""

    def __init__(self, script: Script, cue: Any):
        self.script = script
        self.cue = cue
        self.index = 0
        self.ready_at = 0.0  # when the current step's hold ends
        self.waiting_since: float | None = None
        self.events: list[tuple[float, str]] = []
        self.cursor = 0  # events before this index cannot match any more
        self.began = 0.0  # when the previous step began
        self.log: list[dict[str, Any]] = []

    @property
    def done(self) -> bool:
        return self.index >= len(self.script.steps)

    def event(self, text: str, now: float) -> None:
        self.events.append((now, text))

    def _match(self, when: str) -> int | None:
        """Index of the event that satisfies ``when`` (see the module docstring), or None."""
        if when.startswith("offer"):
            return next((i for i in range(self.cursor, len(self.events))
                         if self.events[i][0] >= self.began and self.events[i][1].startswith(when)), None)
        kind = when.split()[0]
        latest = next((i for i in range(len(self.events) - 1, self.cursor - 1, -1)
                       if self.events[i][1].split()[0] == kind), None)
        return latest if latest is not None and self.events[latest][1].startswith(when) else None

    def tick(self, now: float) -> None:
        while not self.done and now >= self.ready_at:
            step = self.script.steps[self.index]
            if step.when is not None:
                found = self._match(step.when)
                if found is None:
                    self.waiting_since = self.waiting_since if self.waiting_since is not None else now
                    if now - self.waiting_since > step.timeout_s:
                        raise UserError(f"worker script {self.script.name}: step {self.index + 1} waited "
                                        f"{step.timeout_s:g} s for {step.when!r}; the runtime said: "
                                        + ("; ".join(t for _, t in self.events[self.cursor:][-5:]) or "nothing"))
                    return
                self.cursor = found + 1
            self.waiting_since = None
            if step.kind != "wait":
                parts = tuple(step.label.split("+")) if step.kind == "composed" else ()
                self.cue(Step(self.index, step.kind, step.label, 1, step.hold_s, f"script: {step.label}", parts))
                self.log.append({"t": now, "script": step.label, "kind": step.kind})
            self.began, self.ready_at = now, now + step.hold_s
            self.index += 1
