"""A recording at a glance: each site's channels over a window of time, protocol steps shaded.

An hour-long session drawn whole is a wall of ink with its step labels printed over each other,
so the figure shows a window (the caller's default: a minute) and labels what fits: each step's
label goes in the first of :data:`LABEL_ROWS` rows above the plot where it does not overlap the
one before, and a label with no room in any row is left out (the title says how many were).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from pipeline.plots import pyplot, save_figure
from pipeline.recording.reader import Recording
from pipeline.rotations import quat_to_euler

_KIND_COLOURS = {
    "sg": "tab:blue", "dg": "tab:orange", "composed": "tab:purple", "calibration-static": "tab:green",
    "calibration-motion": "tab:red", "walk": "tab:brown", "ready": "tab:gray", "work": "tab:olive",
}
_LABELLED = ("sg", "dg", "composed", "work")  # steps whose label says more than their kind's colour
_LINE_COLOURS = ("tab:red", "tab:green", "tab:blue", "black")
_COMPONENTS = ("x / roll", "y / pitch", "z / yaw")
LABEL_ROWS = 3
_WIDTH_IN, _PLOT_SHARE = 14.0, 0.84  # figure width, and the share of it the axes take (the rest: row names)
_LABEL_PT = 6.5
_ROW_PT = 9.0  # from one label row to the next
_CHAR_EM = 0.62  # a label character's width in ems (DejaVu Sans, the default font), with room to spare


def label_rows(spans: Sequence[tuple[float, str]], seconds_per_inch: float, rows: int = LABEL_ROWS) -> list[int | None]:
    """The row (0 nearest the plot) of each ``(start s, text)`` label, None for one left out.

    Labels are taken in the order given (by time) and each starts at its step's start; one needs
    its text's width plus a gap, at ``seconds_per_inch`` on the time axis."""
    ends = [-math.inf] * rows
    out: list[int | None] = []
    for start, text in spans:
        width = (len(text) + 1) * _CHAR_EM * _LABEL_PT / 72 * seconds_per_inch
        row = next((r for r in range(rows) if ends[r] <= start), None)
        if row is not None:
            ends[row] = start + width
        out.append(row)
    return out


def plot_recording(rec: Recording, out: str | Path, start_s: float = 0.0, seconds: float = math.inf) -> Path:
    """Write a PNG with one row per site and quantity over ``[start_s, start_s + seconds]``."""
    plt = pyplot()
    from matplotlib.transforms import offset_copy

    t0 = rec.start_ns
    lo = t0 + int(start_s * 1e9)
    hi = rec.stop_ns if not math.isfinite(seconds) else min(rec.stop_ns, lo + int(seconds * 1e9))
    rows = []
    for site in rec.layout.sites:
        b = rec.imu[site.name]
        keep = (b.stamp_ns >= lo) & (b.stamp_ns <= hi)
        t = (b.stamp_ns[keep] - t0) / 1e9
        for quantity, data, unit in (("acc", b.acc, "m/s²"), ("gyr", b.gyr, "rad/s"),
                                     ("euler", None if b.quat is None else quat_to_euler(b.quat), "rad"), ("mag", b.mag, "T")):
            if data is not None:
                rows.append((f"{site.name}\n{quantity} [{unit}]", t, data[keep]))
    if len(rec.uwb):
        keep = (rec.uwb.stamp_ns >= lo) & (rec.uwb.stamp_ns <= hi)
        rows.append(("uwb distance\nto robot [m]", (rec.uwb.stamp_ns[keep] - t0) / 1e9,
                     np.linalg.norm(rec.uwb.pos[keep, :2], axis=1)[:, None]))
    fig, axes = plt.subplots(len(rows), 1, sharex=True, figsize=(_WIDTH_IN, 1.3 * len(rows) + 1.6), squeeze=False)
    steps = [a for a in rec.annotations if a.kind in _KIND_COLOURS and a.stop_ns >= lo and a.start_ns <= hi]
    for ax, (label, t, data) in zip(axes[:, 0], rows):
        for j in range(data.shape[1]):
            ax.plot(t, data[:, j], lw=0.6, color=_LINE_COLOURS[j % 4])
        for a in steps:
            ax.axvspan((a.start_ns - t0) / 1e9, (a.stop_ns - t0) / 1e9, color=_KIND_COLOURS[a.kind], alpha=0.12, lw=0)
        ax.set_ylabel(label, fontsize=7, rotation=0, ha="right", va="center")
        ax.tick_params(labelsize=7)
    window = ((lo - t0) / 1e9, (hi - t0) / 1e9)
    axes[0, 0].set_xlim(*window)
    labelled = [a for a in steps if a.kind in _LABELLED]
    placed = label_rows([(max((a.start_ns - t0) / 1e9, window[0]), a.label) for a in labelled],
                        (window[1] - window[0]) / (_WIDTH_IN * _PLOT_SHARE))
    ax0 = axes[0, 0]
    for a, row in zip(labelled, placed):
        if row is not None:
            above = offset_copy(ax0.get_xaxis_transform(), fig, y=2 + _ROW_PT * row, units="points")
            ax0.text(max((a.start_ns - t0) / 1e9, window[0]), 1.0, a.label, transform=above, fontsize=_LABEL_PT, va="bottom")
    axes[-1, 0].set_xlabel("time since start [s]")
    left_out = placed.count(None)
    thinned = f"; {left_out} of {len(placed)} step labels left out for room (a shorter window shows them)" if left_out else ""
    height = fig.get_figheight()
    fig.suptitle(f"{rec.path.name}  subject {rec.subject}  ({rec.layout.name}): {window[0]:.0f}–{window[1]:.0f} s of "
                 f"{(rec.stop_ns - t0) / 1e9:.0f} s{thinned}", fontsize=9, y=1 - 0.15 / height, va="top")
    _legend(fig, plt, [a.kind for a in steps], max(data.shape[1] for _, _, data in rows), 1 - 0.4 / height)
    top_in = 0.65 + (LABEL_ROWS * _ROW_PT + 4) / 72  # title, legend, label rows
    fig.tight_layout(rect=(0, 0, 1, 1 - top_in / height))
    return save_figure(fig, out)


def _legend(fig, plt, kinds: list[str], components: int, top: float) -> None:
    """One legend for every row, under the title (its top at figure fraction ``top``): the line
    colours' components, the shaded kinds."""
    from matplotlib.patches import Patch

    handles = [plt.Line2D([], [], color=_LINE_COLOURS[j], lw=1.2, label=_COMPONENTS[j]) for j in range(min(components, 3))]
    handles += [Patch(color=_KIND_COLOURS[k], alpha=0.3, label=k) for k in _KIND_COLOURS if k in kinds]
    fig.legend(handles=handles, loc="upper center", ncol=len(handles), fontsize=7, frameon=False,
               bbox_to_anchor=(0.5, top))
