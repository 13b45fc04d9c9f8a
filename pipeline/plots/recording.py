"""A recording at a glance: each site's channels over time, annotations shaded."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from pipeline.plots import pyplot, save_figure
from pipeline.recording.reader import Recording
from pipeline.rotations import quat_to_euler

_KIND_COLOURS = {
    "sg": "tab:blue", "dg": "tab:orange", "composed": "tab:purple", "calibration-static": "tab:green",
    "calibration-motion": "tab:red", "walk": "tab:brown", "ready": "tab:gray", "work": "tab:olive",
}


def plot_recording(rec: Recording, out: str | Path, start_s: float = 0.0, seconds: float | None = None) -> Path:
    """Write a PNG with one row per site and quantity, over ``[start_s, start_s + seconds]``."""
    plt = pyplot()
    t0 = rec.start_ns
    lo = t0 + int(start_s * 1e9)
    hi = rec.stop_ns if seconds is None else lo + int(seconds * 1e9)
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
    fig, axes = plt.subplots(len(rows), 1, sharex=True, figsize=(14, 1.3 * len(rows) + 1), squeeze=False)
    steps = [a for a in rec.annotations if a.kind in _KIND_COLOURS and a.stop_ns >= lo and a.start_ns <= hi]
    for ax, (label, t, data) in zip(axes[:, 0], rows):
        for j in range(data.shape[1]):
            ax.plot(t, data[:, j], lw=0.6, color=("tab:red", "tab:green", "tab:blue", "black")[j % 4])
        for a in steps:
            ax.axvspan((a.start_ns - t0) / 1e9, (a.stop_ns - t0) / 1e9, color=_KIND_COLOURS[a.kind], alpha=0.12, lw=0)
        ax.set_ylabel(label, fontsize=7, rotation=0, ha="right", va="center")
        ax.tick_params(labelsize=7)
    ax0 = axes[0, 0]
    for a in steps:
        if a.kind in ("sg", "dg", "composed"):
            ax0.text((a.start_ns - t0) / 1e9, 1.02, a.label, transform=ax0.get_xaxis_transform(), fontsize=6, rotation=60)
    axes[-1, 0].set_xlabel("time since start [s]")
    fig.suptitle(f"{rec.path.name}  subject {rec.subject}  ({rec.layout.name}); shaded: protocol steps", fontsize=9)
    fig.tight_layout()
    return save_figure(fig, out)
