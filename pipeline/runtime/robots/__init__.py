"""Robots behind one small protocol (:class:`~pipeline.runtime.robots.base.Robot`): the
pybullet simulation (``sim``), the KUKA Sunrise Toolbox client (``kst://HOST[:PORT]``) and a
command logger (``dry``). :func:`parse_robot` checks a spec without opening anything (the
simulation's packages included: they come with ``hri[sim]``, not ``hri[runtime]``);
:meth:`RobotSpec.open` builds the robot, :func:`open_robot` does both.

The factory lives here, not in ``base``: the concrete robots import ``base``, so ``base``
imports none of them.
"""

from __future__ import annotations

import importlib.util
from dataclasses import dataclass

from pipeline.errors import UserError
from pipeline.runtime.robots.base import Robot

#: What the simulated robot imports beyond ``hri[runtime]``: all in ``hri[sim]``.
SIM_MODULES = ("pybullet", "matplotlib")


@dataclass(frozen=True)
class RobotSpec:
    """A checked robot spec: ``kind`` sim, dry or kst; a KST server's ``host``, ``port`` and ``mode``."""

    kind: str
    host: str = ""
    port: int = 30001
    mode: str = "auto"

    @property
    def real(self) -> bool:
        """Whether it moves a real arm (what a bundle's signature is checked for)."""
        return self.kind == "kst"

    def open(self, rel_vel: float = 0.1) -> Robot:
        """The robot, motions at ``rel_vel`` of the maximum joint speeds (a KST client connects later, in ``connect``)."""
        if self.kind == "sim":
            from pipeline.runtime.robots.sim import SimRobot

            return SimRobot(rel_vel)
        if self.kind == "dry":
            from pipeline.runtime.robots.dry import DryRobot

            return DryRobot()
        from pipeline.runtime.robots.kst import KstRobot

        return KstRobot(self.host, self.port, rel_vel, mode=self.mode)


def parse_robot(spec: str) -> RobotSpec:
    """``sim`` (pybullet iiwa 7 R800), ``kst://HOST[:PORT][?mode=servo|ptp]`` (Sunrise toolbox
    server; the mode is found at connect unless given) or ``dry``; a UserError for anything
    else, and for ``sim`` without its packages."""
    if spec == "sim":
        if any(importlib.util.find_spec(name) is None for name in SIM_MODULES):
            raise UserError('--robot sim (the default) needs the simulator: pip install "hri[sim]", '
                            "or use --robot dry or kst://HOST")
        return RobotSpec("sim")
    if spec == "dry":
        return RobotSpec("dry")
    if spec.startswith("kst://"):
        address, _, query = spec[len("kst://"):].partition("?")
        host, _, port = address.partition(":")
        mode = query.removeprefix("mode=") if query.startswith("mode=") else None
        if not host or (port and not (port.isdigit() and 0 < int(port) < 65536)) or (query and mode not in ("servo", "ptp")):
            raise UserError(f"a KST robot is kst://HOST[:PORT][?mode=servo|ptp], got {spec!r}")
        return RobotSpec("kst", host, int(port) if port else 30001, mode or "auto")
    raise UserError(f"unknown robot {spec!r}: use sim, dry or kst://HOST[:PORT][?mode=servo|ptp]")


def open_robot(spec: str, rel_vel: float = 0.1) -> Robot:
    """The robot ``spec`` names (:func:`parse_robot`), motions at ``rel_vel`` of the maximum joint speeds."""
    return parse_robot(spec).open(rel_vel)
