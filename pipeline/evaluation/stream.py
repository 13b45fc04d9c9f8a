"""Scores of the gesture events a live recogniser emits from a stream, against the truth.

Two kinds of truth:

- **Timed** (simulated sessions): each prompted step's ground-truth block (:func:`truth_events`).
  A *hit* is an emitted gesture of the right label whose block overlaps the truth event widened
  by the tolerance on each side; each truth event and each emission counts once, as many hits
  as possible (:func:`score_blocks`). Emissions lying mostly inside ordinary work are *false
  activations*, counted per hour of work.
- **Ordered** (recordings of known gestures in a known order, EAAI's G1..G9): the emitted labels
  aligned with the order by edit distance (:func:`score_order`).

Both give a :class:`RecordingScore`; :func:`summarise` pools them per subject with 95 %
intervals and :func:`markdown` prints the table.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any, Protocol

import numpy as np

from pipeline.evaluation.metrics import wilson
from pipeline.frames import Annotation
from pipeline.protocol import GESTURE_KINDS



class Emitted(Protocol):
    """What scoring reads of an emitted gesture (``pipeline.runtime.recognizer.Gesture``)."""

    @property
    def label(self) -> str: ...
    @property
    def confidence(self) -> float: ...
    @property
    def start_ns(self) -> int: ...
    @property
    def stop_ns(self) -> int: ...
    @property
    def detected_ns(self) -> int: ...


@dataclass(frozen=True)
class TruthEvent:
    """A gesture shown: its label and the span of its ground-truth block(s)."""

    label: str
    start_ns: int
    stop_ns: int


@dataclass(frozen=True)
class RecordingScore:
    """One recording's events scored against its truth.

    ``matches`` pairs (emitted index, truth index) of the hits, by emitted index; ``substituted``
    lists the emitted indices that are substitutions (a wrong label over a truth event, or an
    edit-distance substitution). Truth indices are those of ``truth`` (or ``order``).
    """

    n_truth: int
    n_emitted: int
    matches: tuple[tuple[int, int], ...]
    substituted: tuple[int, ...]
    false_activations: int
    work_s: float
    latencies_s: tuple[float, ...]

    @property
    def hits(self) -> int:
        return len(self.matches)

    @property
    def fps(self) -> int:
        return self.n_emitted - self.hits

    @property
    def misses(self) -> int:
        return self.n_truth - self.hits

    @property
    def substitutions(self) -> int:
        return len(self.substituted)

    @property
    def exact(self) -> bool:
        """Every truth event hit and nothing else emitted."""
        return self.misses == 0 and self.fps == 0


def _step_events(annotations: Sequence[Annotation]) -> list[TruthEvent | None]:
    """Per prompted gesture step, its truth event, or None when the step has no truth block."""
    blocks = [a for a in annotations if a.kind in ("static", "dynamic")]

    def block(kind: str, label: str, step: Annotation) -> Annotation | None:
        """The block of ``kind`` and ``label`` overlapping the step most (the first of equals)."""
        overlap = lambda b: min(b.stop_ns, step.stop_ns) - max(b.start_ns, step.start_ns)  # noqa: E731
        found = [b for b in blocks if b.kind == kind and b.label == label and overlap(b) > 0]
        return max(found, key=overlap, default=None)

    events: list[TruthEvent | None] = []
    for step in (a for a in annotations if a.kind in GESTURE_KINDS):
        if step.kind == "composed":
            dg_label, sg_label = step.label.split("+")
            dg, sg = block("dynamic", dg_label, step), block("static", sg_label, step)
            events.append(TruthEvent(step.label, dg.start_ns, sg.stop_ns) if dg and sg else None)
        else:
            b = block("static" if step.kind == "sg" else "dynamic", step.label, step)
            events.append(TruthEvent(step.label, b.start_ns, b.stop_ns) if b else None)
    return events


def truth_events(annotations: Sequence[Annotation]) -> list[TruthEvent]:
    """The truth event of every SG, DG and composed step that has its truth block, in step order.

    SG step: its static block of that label; DG step: its dynamic block; composed ``DGa+SGb``:
    from its DGa block's start to its SGb block's end. A block belongs to the step it overlaps.
    """
    return [e for e in _step_events(annotations) if e is not None]


def steps_without_truth(annotations: Sequence[Annotation]) -> int:
    """How many gesture steps have no truth block (a recording not simulated has none)."""
    return sum(e is None for e in _step_events(annotations))


def work_spans(annotations: Sequence[Annotation]) -> list[tuple[int, int]]:
    """The (start_ns, stop_ns) of the ``work`` steps: ordinary work, no gesture shown."""
    return [(a.start_ns, a.stop_ns) for a in annotations if a.kind == "work"]


def _merged(spans: Iterable[tuple[int, int]]) -> list[tuple[int, int]]:
    """The union of spans as sorted, disjoint spans."""
    out: list[tuple[int, int]] = []
    for start, stop in sorted(spans):
        if out and start <= out[-1][1]:
            out[-1] = (out[-1][0], max(out[-1][1], stop))
        else:
            out.append((start, stop))
    return out


def _mostly_inside(start: int, stop: int, spans: Sequence[tuple[int, int]]) -> bool:
    """More than half of [start, stop] inside the disjoint ``spans`` (an instant: inside one)."""
    if stop <= start:
        return any(a <= start <= b for a, b in spans)
    inside = sum(max(0, min(stop, b) - max(start, a)) for a, b in spans)
    return 2 * inside > stop - start


def score_blocks(truth: Sequence[TruthEvent], emitted: Sequence[Emitted], work: Sequence[tuple[int, int]],
                 tolerance_s: float = 0.5) -> RecordingScore:
    """Emitted gestures scored against timed truth events (see the module docstring).

    Matching takes the truth events by end time, each the unmatched right-label emission
    overlapping it that ends first: for overlap of intervals this greedy gives the most hits,
    and the earliest among equals. Latency of a hit: ``detected_ns`` minus the truth event's end,
    in seconds (negative: known before the motion ended). False activations are the emissions
    that are not hits and lie mostly inside work spans.
    """
    tol = round(tolerance_s * 1e9)
    near = lambda e, t: e.start_ns <= t.stop_ns + tol and e.stop_ns >= t.start_ns - tol  # noqa: E731
    free = set(range(len(emitted)))
    pairs = []
    for ti in sorted(range(len(truth)), key=lambda i: (truth[i].stop_ns, truth[i].start_ns, i)):
        t = truth[ti]
        candidates = [ei for ei in free if emitted[ei].label == t.label and near(emitted[ei], t)]
        if candidates:
            ei = min(candidates, key=lambda i: (emitted[i].stop_ns, emitted[i].start_ns, i))
            free.discard(ei)
            pairs.append((ei, ti))
    pairs.sort()
    spans = _merged(work)
    return RecordingScore(
        n_truth=len(truth), n_emitted=len(emitted), matches=tuple(pairs),
        substituted=tuple(ei for ei in sorted(free)
                          if any(t.label != emitted[ei].label and near(emitted[ei], t) for t in truth)),
        false_activations=sum(_mostly_inside(emitted[ei].start_ns, emitted[ei].stop_ns, spans) for ei in free),
        work_s=sum(b - a for a, b in spans) / 1e9,
        latencies_s=tuple((emitted[ei].detected_ns - truth[ti].stop_ns) / 1e9 for ei, ti in pairs))


def align(order: Sequence[str], labels: Sequence[str]) -> list[tuple[int | None, int | None]]:
    """Levenshtein alignment (unit costs) of ``labels`` to ``order`` as (label index, order index) pairs.

    A pair with both indices is a match or a substitution, ``(i, None)`` an insertion, ``(None, j)``
    a deletion. Of the alignments with the fewest edits it takes one with the most matches; the
    backtrace prefers the diagonal, then a deletion, then an insertion.
    """
    n, m = len(labels), len(order)
    # cost[i][j]: (edits, -matches) of aligning labels[:i] with order[:j], compared as tuples
    cost = [[(i + j, 0) if not (i and j) else (0, 0) for j in range(m + 1)] for i in range(n + 1)]
    step = lambda c, same: (c[0] + (not same), c[1] - same)  # noqa: E731
    for i in range(1, n + 1):
        for j in range(1, m + 1):
            cost[i][j] = min(step(cost[i - 1][j - 1], labels[i - 1] == order[j - 1]),
                             step(cost[i - 1][j], False), step(cost[i][j - 1], False))
    out: list[tuple[int | None, int | None]] = []
    i, j = n, m
    while i or j:
        if i and j and cost[i][j] == step(cost[i - 1][j - 1], labels[i - 1] == order[j - 1]):
            i, j = i - 1, j - 1
            out.append((i, j))
        elif j and cost[i][j] == step(cost[i][j - 1], False):
            j -= 1
            out.append((None, j))
        else:
            i -= 1
            out.append((i, None))
    return out[::-1]


def score_order(order: Sequence[str], emitted: Sequence[Emitted],
                motion_ends_ns: Sequence[int] | None = None) -> RecordingScore:
    """Emitted gestures scored against a known order of gestures without time truth.

    Aligned by edit distance (:func:`align`): matches are hits, a substitution is one FP and one
    miss, an insertion an FP, a deletion a miss. With ``motion_ends_ns`` (the end of each emitted
    gesture's motion, one per emission), a hit's latency is ``detected_ns`` minus it.
    """
    if motion_ends_ns is not None and len(motion_ends_ns) != len(emitted):
        raise ValueError(f"{len(motion_ends_ns)} motion ends for {len(emitted)} emitted gestures")
    pairs = [(i, j) for i, j in align(order, [e.label for e in emitted]) if i is not None and j is not None]
    matches = tuple((i, j) for i, j in pairs if emitted[i].label == order[j])
    return RecordingScore(
        n_truth=len(order), n_emitted=len(emitted), matches=matches,
        substituted=tuple(i for i, j in pairs if emitted[i].label != order[j]),
        false_activations=0, work_s=0.0,
        latencies_s=() if motion_ends_ns is None else
        tuple((emitted[i].detected_ns - motion_ends_ns[i]) / 1e9 for i, _ in matches))


def poisson_interval(k: int, level: float = 0.95) -> tuple[float, float]:
    """Exact (Garwood) interval of a Poisson mean from ``k`` counts, at confidence ``level``."""
    from scipy.stats import chi2

    alpha = 1 - level
    low = chi2.ppf(alpha / 2, 2 * k) / 2 if k else 0.0
    return float(low), float(chi2.ppf(1 - alpha / 2, 2 * (k + 1)) / 2)


def _proportion(k: int, n: int) -> dict[str, Any]:
    return {"value": k / n if n else 0.0, "k": k, "n": n, "wilson": list(wilson(k, n))}


def _f1(p: float, r: float) -> float:
    return 2 * p * r / (p + r) if p + r else 0.0


def _pooled(scores: Sequence[RecordingScore]) -> dict[str, Any]:
    """The figures of a set of recordings, counts summed over them."""
    hits, emitted, truth = (sum(getattr(s, f) for s in scores) for f in ("hits", "n_emitted", "n_truth"))
    precision, recall = _proportion(hits, emitted), _proportion(hits, truth)
    fa, work_h = sum(s.false_activations for s in scores), sum(s.work_s for s in scores) / 3600
    latencies = np.array([x for s in scores for x in s.latencies_s])
    return {
        "recordings": len(scores), "truth": truth, "emitted": emitted, "hits": hits,
        "fps": emitted - hits, "misses": truth - hits, "substitutions": sum(s.substitutions for s in scores),
        "precision": precision, "recall": recall,
        # F1 rises with P and R: F1 at the ends of their intervals bounds it (jointly at least 90 %).
        "f1": {"value": _f1(precision["value"], recall["value"]),
               "interval": [_f1(precision["wilson"][i], recall["wilson"][i]) for i in (0, 1)]},
        "exact": _proportion(sum(s.exact for s in scores), len(scores)),
        "false_activations": {"k": fa, "work_h": work_h, "per_h": fa / work_h if work_h else None,
                              "interval": [x / work_h for x in poisson_interval(fa)] if work_h else None},
        "latency_s": {"n": len(latencies),
                      "p50": float(np.percentile(latencies, 50)) if len(latencies) else None,
                      "p99": float(np.percentile(latencies, 99)) if len(latencies) else None},
    }


def summarise(scores: Mapping[str, Sequence[RecordingScore]]) -> dict[str, Any]:
    """Per subject and pooled over all: P, R, F1, exact recordings, false activations per hour, latency.

    Proportions carry their 95 % Wilson interval; false activations per hour of work the exact
    Poisson 95 % interval (``None`` without work); latency percentiles are ``None`` without hits.
    """
    return {"subjects": {subject: _pooled(s) for subject, s in scores.items()},
            "pooled": _pooled([s for by_subject in scores.values() for s in by_subject])}


def _pct(value: float, interval: Sequence[float]) -> str:
    return f"{100 * value:.1f} <sub>{100 * interval[0]:.1f}–{100 * interval[1]:.1f}</sub>"


def _row(name: str, f: dict[str, Any]) -> str:
    fa, lat, exact = f["false_activations"], f["latency_s"], f["exact"]
    ms = lambda x: "–" if x is None else f"{1000 * x:.0f}"  # noqa: E731
    per_h = "–" if fa["per_h"] is None else (f"{fa['per_h']:.1f} <sub>{fa['interval'][0]:.1f}–{fa['interval'][1]:.1f}</sub>"
                                             f" ({fa['k']} in {fa['work_h']:.2f} h)")
    return " | ".join([
        f"| {name}", str(f["recordings"]), _pct(f["precision"]["value"], f["precision"]["wilson"]),
        _pct(f["recall"]["value"], f["recall"]["wilson"]), _pct(f["f1"]["value"], f["f1"]["interval"]),
        f"{exact['k']}/{exact['n']} <sub>{100 * exact['wilson'][0]:.0f}–{100 * exact['wilson'][1]:.0f} %</sub>", per_h,
        f"{ms(lat['p50'])} / {ms(lat['p99'])} <sub>n {lat['n']}</sub>",
        f"{f['hits']} / {f['fps']} / {f['misses']} / {f['substitutions']} |"])


def markdown(summary: dict[str, Any], title: str, notes: Sequence[str] = ()) -> str:
    """The summary as a markdown table: one row per subject, then all pooled."""
    lines = [f"# {title}", "",
             "Event precision P, recall R and F1 in %, 95 % Wilson interval in small text (F1: at the "
             "ends of P's and R's); exact: recordings recognised exactly; FA/h: false activations per "
             "hour of work, exact Poisson 95 % interval; latency: detection minus the end of the motion.", ""]
    lines += [f"- {note}" for note in notes] + ([""] if notes else [])
    lines += ["| subject | recordings | P | R | F1 | exact | FA/h | latency p50 / p99 [ms] | hits / FP / misses / subst. |",
              "|---|---|---|---|---|---|---|---|---|"]
    lines += [_row(subject, f) for subject, f in summary["subjects"].items()]
    lines.append(_row("**all**", summary["pooled"]))
    return "\n".join(lines + [""])
