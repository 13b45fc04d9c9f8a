"""What is wrong with the data of a table to import: each finding names its kind, channel, rows and times.

``hri recordings import`` prints :func:`check_table`'s findings before it imports: one line
each for one table (:func:`report`), one line of counts per table for several (:func:`summary`); the import still refuses what a recording cannot hold (NaN, Inf or text cells,
duplicate or backward times, missing columns: tables.py), so those findings come with its
one-line error, the others (saturated, frozen, gaps) with an imported recording. Rules, with
the layout's rate and period = 1 / rate:

- ``converted``: a column of durations (Parquet timedelta), read as seconds.
- ``nan``, ``inf``, ``text``: a cell that is NaN or empty, +-Inf, or not a number.
- ``saturated``: an acc or gyr channel (SI, after scale and offset) at or beyond 16 g
  (156.9 m/s²) or 2000 °/s (34.91 rad/s), the largest full-scale ranges of MEMS IMUs; or
  pinned at its own maximum or minimum over the table, exactly, for at least 3 rows and
  40 ms, at 2 g (19.6 m/s²) or 250 °/s (4.363 rad/s) or more, the smallest ranges: a sensor
  clipped at its configured range repeats its rail value, a real signal that strong does not.
- ``frozen``: every channel of one site exactly equal to the row before for at least 1 s
  (a stale packet repeated; a still sensor still has noise).
- ``out-of-order``: a time earlier than the row before (as ``hri recordings info`` counts).
- ``duplicate``: a time already seen in an earlier row (to the nanosecond, as import rounds).
- ``gap``: more than 3 periods between consecutive distinct times, in time order.
- ``missing-site``: a layout site none of whose columns the table has; ``missing-channel``:
  some of them.

Consecutive rows of one kind and channel are one finding. Positions count as the import's
errors do: file lines for CSV (the header is line 1), rows from 0 for Parquet.
"""

from __future__ import annotations

import math
from collections import Counter
from collections.abc import Mapping
from dataclasses import dataclass
from functools import partial
from typing import Any

import numpy as np

from pipeline.layout import Layout
from pipeline.recording.tables import MAX_TIME_S, is_duration, numbers

G = 9.80665
#: Full-scale limits (SI): at or beyond the largest ranges, any sample is saturated; a
#: channel pinned at its extreme counts only at or beyond the smallest.
LIMITS = {"acc": (16 * G, 2 * G, "m/s²"), "gyr": (math.radians(2000), math.radians(250), "rad/s")}
PINNED_ROWS, PINNED_S = 3, 0.04
FROZEN_S = 1.0
GAP_PERIODS = 3.0
KINDS = ("converted", "missing-site", "missing-channel", "text", "nan", "inf", "saturated", "frozen",
         "out-of-order", "duplicate", "gap")
_MAX_LISTED = 5  # lines per kind in a report
#: How a summary counts each kind: (singular, plural, whether it counts rows rather than findings).
#: Cells and times count rows (a finding is a run of them); the others count findings.
_NOUNS = {"converted": ("converted column", "converted columns", False),
          "missing-site": ("missing site", "missing sites", False),
          "missing-channel": ("missing channel", "missing channels", False),
          "text": ("text cell", "text cells", True), "nan": ("NaN cell", "NaN cells", True),
          "inf": ("Inf cell", "Inf cells", True),
          "saturated": ("saturated stretch", "saturated stretches", False),
          "frozen": ("frozen stretch", "frozen stretches", False),
          "out-of-order": ("time out of order", "times out of order", True),
          "duplicate": ("duplicate time", "duplicate times", True), "gap": ("gap", "gaps", False)}


@dataclass(frozen=True)
class Finding:
    """One problem: ``kind`` (see KINDS) at ``where`` (a channel, a site, or ``time``), from
    ``row`` to ``last_row`` (as the table counts rows; None for the whole table)."""

    kind: str
    where: str
    row: int | None = None
    time_s: float | None = None
    last_row: int | None = None
    last_time_s: float | None = None
    detail: str = ""
    unit: str = "line"

    @property
    def rows(self) -> int:
        return 0 if self.row is None else (self.last_row if self.last_row is not None else self.row) - self.row + 1

    def __str__(self) -> str:
        if self.row is None:
            at = ""
        elif self.rows == 1:
            at = f" at {self.unit} {self.row} (t={_t(self.time_s)} s)"
        else:
            at = f" at {self.unit}s {self.row}-{self.last_row} (t={_t(self.time_s)} to {_t(self.last_time_s)} s, {self.rows} rows)"
        return f"{self.kind} {self.where}{at}" + (f": {self.detail}" if self.detail else "")


def _t(seconds: float | None) -> str:
    return f"{seconds:.3f}" if seconds is not None and math.isfinite(seconds) else "?"


def _runs(mask: np.ndarray) -> list[tuple[int, int]]:
    """(first, last) indices of each run of True."""
    edges = np.diff(np.r_[0, np.asarray(mask, dtype=np.int8), 0])
    return list(zip(np.flatnonzero(edges == 1).tolist(), (np.flatnonzero(edges == -1) - 1).tolist()))


def check_table(df: Any, first: int, unit: str, layout: Layout) -> list[Finding]:
    """The findings for a table as ``tables.read_table`` returns it, in ``KINDS`` order."""
    n = len(df)
    out: list[Finding] = []
    column = partial(numbers, df)
    time, time_text = column("time") if "time" in df.columns else (np.full(n, np.nan), np.zeros(n, bool))

    def finding(kind: str, where: str, a: int, b: int | None = None, detail: str = "") -> Finding:
        b = a if b is None else b
        return Finding(kind, where, a + first, float(time[a]), b + first, float(time[b]), detail, unit)

    def cells(name: str, values: np.ndarray, text: np.ndarray) -> None:
        for kind, mask in (("text", text), ("nan", np.isnan(values) & ~text), ("inf", np.isinf(values))):
            out.extend(finding(kind, name, a, b) for a, b in _runs(mask))

    out.extend(Finding("converted", str(name), detail=f"durations ({df[name].dtype}) read as seconds", unit=unit)
               for name in df.columns if is_duration(df, name))
    cells("time", time, time_text)
    for site in layout.sites:
        present = [c for c in site.channels if c.name in df.columns]
        if not present:
            names = [c.name for c in site.channels]
            out.append(Finding("missing-site", site.name, detail=f"the table has none of its {len(names)} columns "
                               f"({', '.join(names[:3])}{', ...' if len(names) > 3 else ''})", unit=unit))
            continue
        out.extend(Finding("missing-channel", c.name, detail="the table lacks this column", unit=unit)
                   for c in site.channels if c not in present)
        read = [column(c.name) for c in present]
        raw = np.column_stack([values for values, _ in read])
        for j, c in enumerate(present):
            cells(c.name, raw[:, j], read[j][1])
            if c.quantity in LIMITS:
                _saturated(raw[:, j] * c.scale + c.offset, c.name, LIMITS[c.quantity], layout.rate_hz, finding, out)
        same = np.r_[False, (raw[1:] == raw[:-1]).all(axis=1)]  # NaN never equals: it ends a run
        for a, b in _runs(same):
            held = time[b] - time[a - 1]
            if held >= FROZEN_S or not math.isfinite(held) and (b - a + 1) / layout.rate_hz >= FROZEN_S:
                out.append(finding("frozen", site.name, a - 1, b, f"all {len(present)} channels constant for {_t(held)} s"))
    if "time" in df.columns:
        _times(time, layout.rate_hz, first, unit, finding, out)
    return sorted(out, key=lambda f: KINDS.index(f.kind))


def _saturated(si: np.ndarray, name: str, limits: tuple[float, float, str], rate_hz: float, finding, out: list) -> None:
    full, smallest, si_unit = limits
    with np.errstate(invalid="ignore"):
        beyond = np.isfinite(si) & (np.abs(si) >= full)  # Inf is reported as inf
    pinned = np.zeros(len(si), bool)
    finite = si[np.isfinite(si)]
    need = max(PINNED_ROWS, math.ceil(PINNED_S * rate_hz))
    for rail in {float(finite.max()), float(finite.min())} if len(finite) else ():
        if abs(rail) >= smallest:
            for a, b in _runs(si == rail):
                if b - a + 1 >= need:
                    pinned[a:b + 1] = True
    for a, b in _runs(beyond | pinned):
        v = si[a:b + 1][np.abs(si[a:b + 1]) >= full]
        why = (f"{v[0]:.4g} {si_unit}, at or beyond the {full:.4g} {si_unit} full-scale limit" if len(v)
               else f"pinned at {si[a]:.6g} {si_unit}, the channel's {'maximum' if si[a] > 0 else 'minimum'}")
        out.append(finding("saturated", name, a, b, why))


def _times(time: np.ndarray, rate_hz: float, first: int, unit: str, finding, out: list) -> None:
    rows = np.flatnonzero(np.abs(time) < MAX_TIME_S)  # finite, and a nanosecond stamp (else import refuses it)
    if len(rows) < 2:
        return
    stamp = np.round(time[rows] * 1e9).astype(np.int64)
    step = np.diff(stamp)
    back = np.zeros(len(time), bool)
    back[rows[1:][step < 0]] = True
    for a, b in _runs(back):
        prev = rows[np.searchsorted(rows, a) - 1]
        out.append(finding("out-of-order", "time", a, b, f"{(time[prev] - time[a]):.3f} s before {unit} {prev + first}"))
    _, seen, inverse = np.unique(stamp, return_index=True, return_inverse=True)
    earlier = rows[seen[inverse]]  # the first row with each row's time
    dup = np.zeros(len(time), bool)
    dup[rows[earlier != rows]] = True
    for a, b in _runs(dup):
        out.append(finding("duplicate", "time", a, b, f"the time of {unit} {earlier[np.searchsorted(rows, a)] + first}"))
    period_ns = 1e9 / rate_hz
    distinct = np.unique(stamp)
    forward = np.diff(distinct)
    for k in np.flatnonzero(forward > GAP_PERIODS * period_ns).tolist():
        before, after = (int(rows[seen[k + i]]) for i in (0, 1))
        out.append(finding("gap", "time", after, None,
                           f"{forward[k] / 1e9:.3f} s after {unit} {before + first} (t={_t(time[before])} s), "
                           f"about {round(forward[k] / period_ns) - 1} frames missing"))


def report(findings: list[Finding]) -> list[str]:
    """One line per finding, at most ``_MAX_LISTED`` per kind and then how many more."""
    lines: list[str] = []
    for kind in KINDS:
        of_kind = [f for f in findings if f.kind == kind]
        lines += [str(f) for f in of_kind[:_MAX_LISTED]]
        if len(of_kind) > _MAX_LISTED:
            lines.append(f"{kind}: and {len(of_kind) - _MAX_LISTED} more")
    return lines


def counts(findings: list[Finding]) -> Counter[str]:
    """How many of each kind: rows for cells and times, findings for the others (see ``_NOUNS``)."""
    return Counter({kind: n for kind in KINDS
                    if (n := sum(f.rows if _NOUNS[kind][2] else 1 for f in findings if f.kind == kind))})


def summary(counted: Mapping[str, int]) -> str:
    """``counts`` in words, in ``KINDS`` order: "2 gaps, 1 frozen stretch"; "" for none."""
    return ", ".join(f"{counted[k]} {_NOUNS[k][counted[k] != 1]}" for k in KINDS if counted.get(k))
