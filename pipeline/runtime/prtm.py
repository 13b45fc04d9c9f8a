"""The parameterization robotic task manager (PRTM, section 3, Figs. 4-5) as a state machine.

States: ``idle`` (waiting for Attention), ``offering`` (a layer's options, one per dwell
time, at most ``passes`` rounds), ``validating`` (the selected option, asked to be validated),
``moving`` (the robot on its way to an item's pose), ``hand_guiding`` (kinesthetic mode),
``sequence`` (sequence mode: the next task announced, NEXT starts it without validation) and
``safe`` (stopped by the safety monitor or a robot fault; ``clear`` leaves it when the condition
is gone, and a Stop gesture acknowledges a fault of a robot that is still connected).

Rules: nothing moves without a validation (sequence mode excepted); Stop, in any state, stops
the robot at once and returns to the first layer (idle); a validation not given in time means
"not validated" and the offer goes on in the same layer. The machine is pure: inputs are
``command``/``gesture``, ``tick``, ``robot`` and ``safe_stop``/``clear``, each with the runtime
clock; outputs are effects in ``outbox`` (``say``, ``robot``, ``event``) that the runtime
executes, and one ``log`` entry per transition with its cause.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from pipeline.runtime.robots.base import RobotState
from pipeline.runtime.tasks import Mapping, Option, Tasks

STATES = ("idle", "offering", "validating", "moving", "hand_guiding", "sequence", "safe")
ACCEPTS = {
    "idle": ("attention", "initialize", "stop"),
    "offering": ("select", "abort", "stop"),
    "validating": ("validation", "abort", "stop"),
    "moving": ("stop",),
    "hand_guiding": ("abort", "stop"),
    "sequence": ("next", "abort", "stop"),
    "safe": ("stop",),
}
_HOME = Option("home", pose=None)  # the initialize target; its pose is tasks.home


@dataclass(frozen=True)
class Transition:
    t: float
    source: str
    target: str
    cause: str


class Prtm:
    """The task manager for one worker. ``sequence_mode`` runs ``tasks.sequence`` with NEXT."""

    def __init__(self, tasks: Tasks, mapping: Mapping, sequence_mode: bool = False):
        self.tasks = tasks
        self.mapping = mapping
        self.sequence_mode = sequence_mode and bool(tasks.sequence)
        self.state = "idle"
        self.layer: tuple[Option, ...] = tasks.menu
        self.path: list[str] = []  # names of the options chosen so far
        self.index = 0
        self.passes = 0
        self.since = 0.0  # when the current offer or question began
        self.selected: Option | None = None
        self.target: str | None = None  # the pose being moved to
        self.step = 0  # sequence mode: next entry of tasks.sequence
        self.offers: list[tuple[float, int]] = []  # (since, index) of the latest offers in this layer
        self.outbox: list[dict[str, Any]] = []
        self.log: list[Transition] = []
        self.rejected = 0  # gestures that are no command here
        self.robot_connected = True
        self.robot_motion = "idle"  # the robot's motion state at the last ``robot`` call
        self.safe_by_robot = False  # in safe because of a robot fault (a Stop acknowledges it), not a safety trip
        self._announce_idle(0.0)

    # -- what the recognizer and screen ask -------------------------------------------------

    def accepts(self) -> tuple[str, ...]:
        """Commands that do something now."""
        return ACCEPTS[self.state]

    def accepted_gestures(self) -> list[str]:
        return [self.mapping.commands[c] for c in self.accepts() if c in self.mapping.commands]

    def view(self) -> dict[str, Any]:
        """The screen's state: layer, options with the highlighted one, mode, next task."""
        layer = " > ".join(self.path) or "menu"
        options = [o.name for o in self.layer] if self.state in ("offering", "validating") else []
        view = {"mode": self.state, "layer": layer, "options": options,
                "highlighted": self.index if self.state in ("offering", "validating") else None}
        if self.sequence_mode and self.step < len(self.tasks.sequence):
            view["next_task"] = f"bring the {self.tasks.sequence[self.step]}"
        return view

    # -- inputs -----------------------------------------------------------------------------

    def gesture(self, label: str, now: float, started: float | None = None) -> str | None:
        """A recognised gesture: its command, if it is mapped and accepted now (else None).

        ``started`` is when the gesture began: Select picks the option offered then, since the
        worker reacted to that offer even if the dwell ran out while the pose was held."""
        command = self.mapping.gestures.get(label)
        if command is None or command not in self.accepts():
            self.rejected += 1
            return None
        self.command(command, now, f"gesture {label}", started)
        return command

    def command(self, command: str, now: float, cause: str = "", started: float | None = None) -> None:
        cause = cause or command
        if command == "stop":
            self._stop(now, cause)
            return
        if command not in self.accepts():
            self.rejected += 1
            return
        if command == "select":
            self._select(now, cause, started)
        else:
            getattr(self, f"_{command}")(now, cause)

    def tick(self, now: float) -> None:
        """Advance the dwell and validation timers."""
        if self.state == "offering" and now - self.since >= self.tasks.dwell_s:
            self.index += 1
            if self.index >= len(self.layer):
                self.index, self.passes = 0, self.passes + 1
                if self.passes >= self.tasks.passes:
                    self._go("idle", now, f"no option chosen in {self.tasks.passes} passes")
                    self._say("No option selected.")
                    self._announce_idle(now)
                    return
            self.since = now
            self._offer()
        elif self.state == "validating" and now - self.since >= self.tasks.validation_s:
            self._go("offering", now, "not validated in time")
            self._say("Not validated.")
            self._next_offer(now)

    def robot(self, state: RobotState, now: float) -> None:
        """The robot's state after its update: arrival ends a motion; a lost link, or a robot that
        has just failed (a motion, a mode, or a stop its joint readings did not confirm), is a safe
        stop in any state (a failure that lingers in the robot's state afterwards does not stop
        again; ``clear`` after a reconnect leaves ``safe``)."""
        lost = self.robot_connected and not state.connected  # the link just went down
        failed = state.motion == "failed" and self.robot_motion != "failed"  # it has just failed
        self.robot_connected, self.robot_motion = state.connected, state.motion
        if lost or failed:
            self.safe_stop(state.error or "robot link lost", now)
            self.safe_by_robot = True
        elif self.state == "moving" and state.motion == "arrived" and state.pose == self.target:
            item = self.target
            self.target = None
            self._event("robot arrived", pose=item)
            if self.sequence_mode:
                self.step += 1
                self._go("sequence", now, f"robot arrived at {item}")
                self._say(f"Here is the {self._item_name(item)}.")
                self._announce_sequence(now)
            else:
                self._go("idle", now, f"robot arrived at {item}")
                self._say(f"Here is the {self._item_name(item)}.")
                self._announce_idle(now)

    def safe_stop(self, reason: str, now: float) -> None:
        """Stop the robot and hold in ``safe`` until ``clear``; a new validation is needed after."""
        self.outbox.append({"robot": "stop"})
        self.target = None
        self.safe_by_robot = False
        if self.state != "safe":
            self._go("safe", now, reason)
            self._say(f"Safety stop: {reason}.")

    def clear(self, now: float, cause: str = "safety cleared") -> None:
        if self.state == "safe":
            self._go("idle", now, cause)
            self._say("Ready.")
            self._announce_idle(now)

    # -- commands ---------------------------------------------------------------------------

    def _attention(self, now: float, cause: str) -> None:
        self.layer, self.path, self.index, self.passes, self.since = self.tasks.menu, [], 0, 0, now
        self.offers = []
        self._go("offering", now, cause)
        self._say("Options: " + ", ".join(o.name for o in self.layer) + ".")
        self._offer()

    def _select(self, now: float, cause: str, started: float | None = None) -> None:
        earlier = [i for t, i in self.offers if started is not None and t <= started]
        self.index = earlier[-1] if earlier else self.index
        self.selected = self.layer[self.index]
        self.since = now
        self._go("validating", now, cause)
        self._say(f"{self.selected.name}. Validate?")
        self._event("validate", option=self.selected.name)

    def _validation(self, now: float, cause: str) -> None:
        option = self.selected
        assert option is not None
        if option is _HOME:
            self._move(self.tasks.home, now, cause)
        elif not option.leaf:
            self.path.append(option.name)
            self.layer, self.index, self.passes, self.since = option.children, 0, 0, now
            self.offers = []
            self._go("offering", now, cause)
            self._say(", ".join(o.name for o in self.layer) + ".")
            self._offer()
        elif option.pose is None:  # hand guiding
            self.outbox.append({"robot": "hand_guiding", "on": True})
            self._go("hand_guiding", now, cause)
            self._say("Hand guiding on. Abort or stop to end it.")
        else:
            self._move(option.pose, now, cause)

    def _abort(self, now: float, cause: str) -> None:
        if self.state == "hand_guiding":
            self.outbox.append({"robot": "hand_guiding", "on": False})
            self._say("Hand guiding off.")
        else:
            self._say("Aborted.")
        self._go("idle", now, cause)
        self._announce_idle(now)

    def _initialize(self, now: float, cause: str) -> None:
        self.selected, self.since = _HOME, now
        self._go("validating", now, cause)
        self._say("Robot to its home position. Validate?")
        self._event("validate", option="home")

    def _next(self, now: float, cause: str) -> None:
        self._move(self.tasks.leaf(self.tasks.sequence[self.step]).pose or self.tasks.home, now, cause)

    def _stop(self, now: float, cause: str) -> None:
        self.outbox.append({"robot": "stop"})
        if self.state == "hand_guiding":
            self.outbox.append({"robot": "hand_guiding", "on": False})
        self.target = None
        self._say("Stopped.")
        if self.state != "safe":
            self._go("idle", now, cause)
            self._announce_idle(now)
        elif self.safe_by_robot and self.robot_connected:  # the worker acknowledges a robot fault
            self._go("idle", now, f"{cause}: robot fault acknowledged")
            self._announce_idle(now)

    # -- helpers ----------------------------------------------------------------------------

    def _move(self, pose: str, now: float, cause: str) -> None:
        self.target = pose
        self.outbox.append({"robot": "move", "pose": pose})
        self._go("moving", now, cause)
        self._say(f"Bringing the {self._item_name(pose)}." if pose != self.tasks.home else "Going home.")
        self._event("robot moving", pose=pose)

    def _item_name(self, pose: str) -> str:
        names = [o.name for o in _leaves(self.tasks.menu) if o.pose == pose]
        return names[0] if names else pose

    def _offer(self) -> None:
        self.offers = [*self.offers[-len(self.layer):], (self.since, self.index)]
        option = self.layer[self.index]
        self._say(f"{option.name}?")
        self._event("offer", option=option.name)

    def _next_offer(self, now: float) -> None:
        self.index = (self.index + 1) % len(self.layer)
        self.since = now
        self._offer()

    def _announce_idle(self, now: float) -> None:
        if self.sequence_mode and self.step < len(self.tasks.sequence):
            self._go("sequence", now, "sequence mode")
            self._announce_sequence(now)

    def _announce_sequence(self, now: float) -> None:
        if self.step >= len(self.tasks.sequence):
            self.sequence_mode = False
            self._go("idle", now, "sequence done")
            self._say("Sequence done.")
            return
        self._say(f"Next: the {self.tasks.sequence[self.step]}. Show next when ready.")
        self._event("next task", item=self.tasks.sequence[self.step])

    def _go(self, target: str, now: float, cause: str) -> None:
        if target != self.state or target == "offering":
            self.log.append(Transition(now, self.state, target, cause))
            self._event("state", state=target, source=self.state, cause=cause)
        self.state = target

    def _say(self, text: str) -> None:
        self.outbox.append({"say": text})

    def _event(self, name: str, **fields: Any) -> None:
        self.outbox.append({"event": name, **fields})


def _leaves(options: tuple[Option, ...]) -> list[Option]:
    out = []
    for o in options:
        out += [o] if o.leaf else _leaves(o.children)
    return out


__all__ = ["Prtm", "STATES", "Transition"]
