"""A recording's gesture events at a glance: the truth against what the recogniser emitted."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

from pipeline.evaluation.stream import Emitted, RecordingScore, TruthEvent
from pipeline.plots import pyplot, save_figure

_HIT, _FP, _SUBSTITUTION, _MISSED = "tab:green", "tab:red", "tab:orange", "tab:gray"


def _lanes(spans: Sequence[tuple[float, float]]) -> list[int]:
    """A lane per span such that spans in one lane do not overlap (the first free lane, by start)."""
    ends: list[float] = []
    lanes = [0] * len(spans)
    for i in sorted(range(len(spans)), key=lambda i: spans[i]):
        lane = next((k for k, end in enumerate(ends) if end < spans[i][0]), len(ends))
        ends[lane:lane + 1] = [spans[i][1]]
        lanes[i] = lane
    return lanes


def plot_timeline(truth: Sequence[TruthEvent], emitted: Sequence[Emitted], score: RecordingScore,
                  work: Sequence[tuple[int, int]], out_png: str | Path, title: str,
                  start_ns: int | None = None) -> Path:
    """Write a PNG: truth events on the upper row, emitted gestures on the lower, work shaded.

    Truth is blue when hit, grey when missed; an emission green when a hit, orange when a
    substitution, red when another false positive, labelled with its confidence, its detection
    time marked by a tick. Time in s from ``start_ns`` (default: the earliest thing drawn).
    """
    plt = pyplot()
    starts = [e.start_ns for e in (*truth, *emitted)] + [a for a, _ in work]
    t0 = start_ns if start_ns is not None else min(starts, default=0)
    s = lambda ns: (ns - t0) / 1e9  # noqa: E731
    end = max([s(e.stop_ns) for e in truth] + [s(e.detected_ns) for e in emitted] + [s(b) for _, b in work], default=1.0)
    hit_truth, hits, substituted = {ti for _, ti in score.matches}, {ei for ei, _ in score.matches}, set(score.substituted)
    truth_lanes = _lanes([(s(e.start_ns), s(e.stop_ns)) for e in truth])
    lanes = _lanes([(s(e.start_ns), s(e.stop_ns)) for e in emitted])
    n_truth, n_emitted = max(truth_lanes, default=0) + 1, max(lanes, default=0) + 1
    # one unit of height per lane: a bar, then its label hanging below it
    fig, ax = plt.subplots(figsize=(min(36.0, max(8.0, end / 12)), 1.6 + 0.7 * (n_truth + n_emitted)))
    for a, b in work:
        ax.axvspan(s(a), s(b), color="tab:olive", alpha=0.12, lw=0)
    for ti, (e, lane) in enumerate(zip(truth, truth_lanes)):
        y = 1.0 + lane
        ax.broken_barh([(s(e.start_ns), s(e.stop_ns) - s(e.start_ns))], (y, 0.25),
                       color="tab:blue" if ti in hit_truth else _MISSED)
        ax.text(s(e.start_ns), y - 0.05, e.label, fontsize=6, rotation=90, va="top")
    for ei, (e, lane) in enumerate(zip(emitted, lanes)):
        y = -1.0 * lane
        colour = _HIT if ei in hits else _SUBSTITUTION if ei in substituted else _FP
        ax.broken_barh([(s(e.start_ns), s(e.stop_ns) - s(e.start_ns))], (y, 0.25), color=colour)
        ax.plot([s(e.detected_ns)] * 2, [y, y + 0.25], color="black", lw=0.8)
        ax.text(s(e.start_ns), y - 0.05, f"{e.label} {e.confidence:.2f}", fontsize=6, rotation=90, va="top", color=colour)

    ax.set_yticks([0.125, 1.125], ["emitted", "truth"])
    ax.set_ylim(-n_emitted + 0.1, n_truth + 0.4)
    ax.set_xlim(min([0.0] + [s(ns) for ns in starts]), end * 1.01)
    ax.set_xlabel("time since start [s]")
    ax.tick_params(labelsize=7)
    ax.set_title(f"{title}: hits {score.hits}, false positives {score.fps} (substitutions {score.substitutions}), "
                 f"misses {score.misses}, false activations {score.false_activations}\nemitted: green hit, orange "
                 "substitution, red false positive, | detected; truth: blue hit, grey missed; work shaded", fontsize=8)
    fig.tight_layout()
    return save_figure(fig, out_png)
