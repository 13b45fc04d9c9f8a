"""The protocol every frame source follows, from the simulator to the vendor SDKs.

A recorder drives a source like this::

    source.connect()
    for step in steps:
        start = source.now_ns()
        source.cue(step)                      # a person hears the prompt; the simulator acts it
        while source.now_ns() < start + step.duration_ns:
            writer.write(source.read(until_ns=start + step.duration_ns))
    source.close()

``now_ns`` is the source's clock (host clock for live devices, simulated clock for the
simulator, recorded clock for a replay), so annotations and frames share one time base.
``monotonic_ns`` is the clock the live runtime's timers run on (``pipeline.runtime.deploy``):
the host's monotonic clock for live devices, never their own; the simulator's and a replay's
virtual clock for those, so a simulated session stays deterministic.
"""

from __future__ import annotations

from typing import Protocol, runtime_checkable

from pipeline.frames import Batch
from pipeline.layout import Layout
from pipeline.protocol import Step


@runtime_checkable
class Source(Protocol):
    #: What the source delivers.
    layout: Layout
    #: Short description for the session metadata, e.g. ``sim:C`` or ``replay:path``.
    name: str
    #: Whether UWB fixes come with the frames (the zone gate needs them; see ``live_config``).
    has_uwb: bool

    def connect(self) -> None:
        """Open the device or file; raise ``UserError`` with one clear line if it can't."""

    def now_ns(self) -> int:
        """The source's current time in ns since the epoch."""

    def monotonic_ns(self) -> int:
        """The host's monotonic clock (ns, any origin), or the simulated one: what real time is here."""

    def cue(self, step: Step) -> None:
        """The protocol prompts ``step`` now. Live sources ignore it; the simulator performs it."""

    def read(self, until_ns: int | None = None) -> Batch:
        """Frames that arrived since the last call, none stamped after ``until_ns``.

        Live sources block for at most a short poll interval; a simulator produces exactly
        the frames up to ``until_ns`` (paced at real time if asked to). An exhausted source
        (end of a replay) returns an empty batch and ``now_ns`` jumps to ``until_ns``.
        """

    def close(self) -> None:
        """Release the device; safe to call twice."""
