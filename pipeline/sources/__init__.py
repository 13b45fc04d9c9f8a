"""Frame sources behind one protocol: connect, read frames, close (see ``base.Source``).

``open_source`` turns a ``--source`` spec into a source: ``sim`` (the built-in simulated
worker), ``replay:PATH`` (a recording), ``techmcs:PORT`` (the Tech-MCS hub through a
vendor driver adapter, see ``techmcs``), with a live KIO UWB tag (``uwb``, see ``kio``)
merged into a live IMU source.
"""

from __future__ import annotations

from pipeline.errors import UserError
from pipeline.sources.base import Source


def open_source(spec: str, subject: str, seed: int = 0, realtime: bool = False, driver: str | None = None,
                uwb: str | None = None) -> Source:
    if uwb:
        if spec.startswith(("sim", "replay")):
            raise UserError(f"--uwb merges a live tag into a live IMU source; {spec.split(':')[0]} brings its own positions")
        from pipeline.sources.kio import KioReader, WithUwb

        return WithUwb(open_source(spec, subject, seed, realtime, driver), KioReader(uwb))
    kind, _, arg = spec.partition(":")
    if kind == "sim" and not arg:
        from pipeline.sim.source import SimSource

        return SimSource(subject, seed=seed, realtime=realtime)
    if kind == "replay" and arg:
        from pipeline.sources.replay import ReplaySource

        return ReplaySource(arg, realtime=realtime)
    if kind == "techmcs" and arg:
        from pipeline.sources.techmcs import TechMcsSource, load_driver

        if not driver:
            raise UserError("--source techmcs:PORT needs --driver package.module:Class (the vendor SDK adapter)")
        return TechMcsSource(load_driver(driver), arg)
    raise UserError(f"unknown source {spec!r}: use sim, replay:PATH or techmcs:PORT")
