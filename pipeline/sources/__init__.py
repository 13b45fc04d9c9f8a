"""Frame sources behind one protocol: connect, read frames, close (see ``base.Source``).

``parse_source`` checks a ``--source`` spec (with ``--driver`` and ``--uwb``) without opening
anything; :meth:`SourceSpec.open` makes the source: ``sim`` (the built-in simulated worker),
``replay:PATH`` (a recording), ``techmcs:PORT`` (the Tech-MCS hub through a vendor driver
adapter, see ``techmcs``), with a live KIO UWB tag (``uwb``, see ``kio``) merged into a live
IMU source. ``open_source`` does both.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

from pipeline.errors import UserError
from pipeline.sources.base import Source


@dataclass(frozen=True)
class SourceSpec:
    """A checked source: ``kind`` sim, replay or techmcs, its ``arg`` (path or port), the built
    Tech-MCS ``driver`` and the ``uwb`` address."""

    kind: str
    arg: str = ""
    driver: Any = None
    uwb: str | None = None

    def open(self, subject: str, seed: int = 0, realtime: bool = False) -> Source:
        """The source, not yet connected (``connect`` opens the file, the hub or the tag)."""
        if self.kind == "sim":
            from pipeline.sim.source import SimSource

            return SimSource(subject, seed=seed, realtime=realtime)
        if self.kind == "replay":
            from pipeline.sources.replay import ReplaySource

            return ReplaySource(self.arg, realtime=realtime)
        from pipeline.sources.techmcs import TechMcsSource

        hub = TechMcsSource(self.driver, self.arg)
        if self.uwb is None:
            return hub
        from pipeline.sources.kio import KioReader, WithUwb

        return WithUwb(hub, KioReader(self.uwb))


def parse_source(spec: str, driver: str | None = None, uwb: str | None = None) -> SourceSpec:
    """Check ``spec`` (sim, replay:PATH of an existing file, techmcs:PORT with ``driver``, the
    adapter built with no arguments) and ``uwb`` (an address, with a live IMU source only)."""
    kind, _, arg = spec.partition(":")
    if spec == "cell":
        raise UserError("--source cell: name the IMU hub's port, --source techmcs:PORT --driver package.module:Class, "
                        "and the UWB tag with --uwb")
    if uwb:
        if kind in ("sim", "replay"):
            raise UserError(f"--uwb merges a live tag into a live IMU source; {kind} brings its own positions")
        from pipeline.sources.kio import parse_address

        parse_address(uwb)
    if kind == "sim" and not arg:
        return SourceSpec("sim")
    if kind == "replay" and arg:
        if not Path(arg).is_file():
            raise UserError(f"--source replay:{arg}: no recording {arg}")
        return SourceSpec("replay", arg)
    if kind == "techmcs" and arg:
        from pipeline.sources.techmcs import load_driver

        if not driver:
            raise UserError("--source techmcs:PORT needs --driver package.module:Class (the vendor SDK adapter)")
        return SourceSpec("techmcs", arg, load_driver(driver), uwb or None)
    raise UserError(f"unknown source {spec!r}: use sim, replay:PATH or techmcs:PORT")


def open_source(spec: str, subject: str, seed: int = 0, realtime: bool = False, driver: str | None = None,
                uwb: str | None = None) -> Source:
    """The source ``spec`` names (:func:`parse_source`), not yet connected."""
    return parse_source(spec, driver, uwb).open(subject, seed, realtime)
