"""Robots behind one small protocol (:class:`~pipeline.runtime.robots.base.Robot`): the
pybullet simulation (``sim``), the KUKA Sunrise Toolbox client (``kst://HOST[:PORT]``) and a
command logger (``dry``). :func:`open_robot` builds one from a spec.

The factory lives here, not in ``base``: the concrete robots import ``base``, so ``base``
imports none of them.
"""

from __future__ import annotations

from pipeline.errors import UserError
from pipeline.runtime.robots.base import Robot


def open_robot(spec: str, rel_vel: float = 0.1) -> Robot:
    """``sim`` (pybullet iiwa 7 R800), ``kst://HOST[:PORT][?mode=servo|ptp]`` (Sunrise toolbox
    server; the mode is found at connect unless given) or ``dry``; motions at ``rel_vel`` of the
    maximum joint speeds."""
    if spec == "sim":
        from pipeline.runtime.robots.sim import SimRobot

        return SimRobot(rel_vel)
    if spec == "dry":
        from pipeline.runtime.robots.dry import DryRobot

        return DryRobot()
    if spec.startswith("kst://"):
        from pipeline.runtime.robots.kst import KstRobot

        address, _, query = spec[len("kst://"):].partition("?")
        host, _, port = address.partition(":")
        mode = query.removeprefix("mode=") if query.startswith("mode=") else None
        if not host or (port and not port.isdigit()) or (query and mode not in ("servo", "ptp")):
            raise UserError(f"a KST robot is kst://HOST[:PORT][?mode=servo|ptp], got {spec!r}")
        return KstRobot(host, int(port) if port else 30001, rel_vel, mode=mode or "auto")
    raise UserError(f"unknown robot {spec!r}: use sim, dry or kst://HOST[:PORT][?mode=servo|ptp]")
