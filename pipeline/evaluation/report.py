"""Table 2-style report, DVC metrics and confusion plots from a classification result.

``result`` layout::

    {"mode": "table2" | "leave-subject-out", "train_subjects": [...] | "all others", "subjects": [...],
     "cells": {head: {method: {subject: metrics.cell(...)}}},        # head: "sg" | "dg"
     "composed": {method: {subject: metrics.composed_accuracy(...)}}, # optional
     "paired": {head: {subject | "unseen": metrics.mcnemar(mlp, svm)}}, # optional
     "pooled": {head: {method: metrics.cell(...)}},                  # optional: every tested subject's samples
     "notes": [...]}

Means over subjects are unweighted (every subject counts once, as in the paper's table);
"unseen" means leave out the training subjects.
"""

from __future__ import annotations

from collections.abc import Hashable, Sequence
from typing import Any

import numpy as np

#: The paper's Table 2 (accuracy %, trained on subjects A and B).
PAPER_TABLE2: dict[str, dict[str, float]] = {
    row: dict(zip("ABCDEFG", values))
    for row, values in {
        "SG MLP": (99.0, 98.5, 94.2, 93.5, 89.6, 95.0, 90.1),
        "DG MLP": (99.5, 99.0, 95.8, 92.5, 94.6, 96.9, 95.4),
        "SG SVM": (98.6, 97.6, 92.4, 88.3, 84.3, 89.5, 87.5),
        "DG SVM": (98.2, 97.4, 92.1, 88.7, 91.1, 92.1, 88.1),
    }.items()
}

_NAMES = {"mlp": "MLP", "svm": "SVM", "rf": "RF", "dtw": "DTW", "minirocket": "MiniRocket", "rocket": "MiniRocket head"}
RF_NOTE = ("RF: a random forest on the SG vector as it is (one value per channel already) and on the DG vector's "
           "window statistics (per channel over the frames and their first difference: mean, sd, min, percentiles, max)")
_MODES = {"table2": "trained on {train}, tested on every subject (the paper's protocol)",
          "leave-subject-out": "each subject tested by a model trained on the others",
          "bundle": "a bundle's own heads, trained on {train}, tested on each subject"}


def _train(result: dict[str, Any]) -> list[str]:
    """The training subjects; a free-text value (e.g. "all others") names none."""
    train = result["train_subjects"]
    return [] if isinstance(train, str) else list(train)


def row_name(head: str, method: str) -> str:
    """A head and method as the report's rows name them, e.g. ``SG MLP``."""
    return f"{head.upper()} {_NAMES.get(method, method.upper())}"


def _means(by_subject: dict[str, float], train: Sequence[str]) -> dict[str, float]:
    """Mean over all subjects and, when some but not all are training subjects, over the others."""
    out = {"mean": float(np.mean(list(by_subject.values())))}
    unseen = [v for s, v in by_subject.items() if s not in train]
    if 0 < len(unseen) < len(by_subject):
        out["unseen_mean"] = float(np.mean(unseen))
    return out


def timing(cells: dict[str, dict[str, Any]]) -> tuple[float, float]:
    """Mean fit seconds over subjects and per-sample milliseconds weighted by test-set size."""
    n = sum(c["n"] for c in cells.values())
    ms = sum(c["per_sample_ms"] * c["n"] for c in cells.values()) / n if n else 0.0
    return float(np.mean([c["fit_s"] for c in cells.values()])), float(ms)


def _table(title: str, subjects: Sequence[str], rows: list[tuple[str, dict[str, str], dict[str, float]]]) -> list[str]:
    """A markdown table: one column per subject, then the means."""
    extra = ["mean"] + (["mean unseen"] if any("unseen_mean" in m for _, _, m in rows) else [])
    lines = [f"## {title}", "", "| | " + " | ".join(subjects + extra) + " |", "|---" * (len(subjects) + len(extra) + 1) + "|"]
    for name, cols, means in rows:
        tail = [f"{means[k]:.1f}" if k in means else "–" for k in ("mean", "unseen_mean")[:len(extra)]]
        lines.append(f"| {name} | " + " | ".join([cols.get(s, "–") for s in subjects] + tail) + " |")
    return lines + [""]


def _accuracy(c: dict[str, Any]) -> str:
    low, high = c["wilson"]
    return f"{100 * c['accuracy']:.1f} <sub>{100 * low:.1f}–{100 * high:.1f}</sub>"


def _paper_row(name: str, subjects: Sequence[str], train: Sequence[str],
               label: str = "paper") -> tuple[str, dict[str, str], dict[str, float]]:
    """A table row with the paper's Table 2 row ``name``, for the subjects it has."""
    values = {s: v for s, v in PAPER_TABLE2[name].items() if s in subjects}
    return label, {s: f"{v:.1f}" for s, v in values.items()}, _means(values, train) if values else {}


def confused_pairs(matrix: Sequence[Sequence[int]], labels: Sequence[str], top: int = 5) -> list[tuple[str, str, int]]:
    """The ``top`` largest off-diagonal counts as (true, predicted, count), largest first."""
    cm = np.array(matrix, dtype=int)
    np.fill_diagonal(cm, 0)
    order = np.argsort(-cm, axis=None, kind="stable")[:top]
    return [(labels[i], labels[j], int(cm[i, j])) for i, j in zip(*np.unravel_index(order, cm.shape)) if cm[i, j] > 0]


def markdown(result: dict[str, Any]) -> str:
    """The report: accuracy (with the paper's Table 2), timings, composed gestures, confusions."""
    subjects, train, table2 = list(result["subjects"]), _train(result), result["mode"] == "table2"
    title = "the bundle's own heads" if result["mode"] == "bundle" else "Table 2"
    lines = [f"# Gesture classification ({title})", "",
             f"Mode `{result['mode']}`: " + _MODES[result["mode"]].format(train="+".join(train)) + ".",
             "Accuracy in %, 95 % Wilson interval in small text.", ""]
    notes = result.get("notes", []) + ([RF_NOTE] if any("rf" in methods for methods in result["cells"].values()) else [])
    lines += [f"- {note}" for note in notes] + ([""] if notes else [])

    rows, pooled = [], result.get("pooled", {})
    for head, methods in result["cells"].items():
        for method, cells in methods.items():
            acc = {s: 100 * c["accuracy"] for s, c in cells.items()}
            shown = {s: _accuracy(c) for s, c in cells.items()} | ({"pooled": _accuracy(pooled[head][method])} if pooled else {})
            rows.append((row_name(head, method), shown, _means(acc, train)))
            if table2 and rows[-1][0] in PAPER_TABLE2:
                rows.append(_paper_row(rows[-1][0], subjects, train))
    lines += _table("Accuracy", subjects + (["pooled"] if pooled else []), rows)
    if not table2:
        lines += _table("Paper's Table 2 (trained on A+B, for reference)", subjects,
                        [_paper_row(name, subjects, ["A", "B"], name) for name in PAPER_TABLE2])

    lines += _paired(result.get("paired", {}))
    lines += ["## Timing", "", "| | fit [s] (mean over models) | inference [ms / sample] | test samples |", "|---|---|---|---|"]
    for head, methods in result["cells"].items():
        for method, cells in methods.items():
            fit, ms = timing(cells)
            lines.append(f"| {row_name(head, method)} | {fit:.2f} | {ms:.3f} | {sum(c['n'] for c in cells.values())} |")
    lines.append("")

    if result.get("composed"):
        lines += _table("Composed gestures (DG + SG both right)", subjects, [
            (_NAMES.get(method, method.upper()),
             {s: f"{100 * c['accuracy']:.1f} <sub>DG {100 * c['dg_accuracy']:.1f}, SG {100 * c['sg_accuracy']:.1f}</sub>"
              for s, c in cells.items()},
             _means({s: 100 * c["accuracy"] for s, c in cells.items()}, train))
            for method, cells in result["composed"].items()])

    lines += ["## Most confused pairs (true → predicted, summed over subjects)", ""]
    for head, methods in result["cells"].items():
        for method, cells in methods.items():
            labels = next(iter(cells.values()))["labels"]
            pairs = confused_pairs(np.sum([c["confusion"] for c in cells.values()], axis=0), labels)
            lines.append(f"- {row_name(head, method)}: " + (", ".join(f"{t} → {p}: {k}" for t, p, k in pairs) or "none"))
    return "\n".join(lines + [""])


def _paired(paired: dict[str, dict[str, dict[str, Any]]]) -> list[str]:
    """MLP against SVM on the same samples: who alone got how many right, and McNemar's p."""
    columns = list(dict.fromkeys(k for by_subject in paired.values() for k in by_subject))
    if not columns:
        return []
    show = lambda c: f"{c['a_only']} / {c['b_only']} <sub>p {c['p']:.2g}</sub>" if c else ""  # noqa: E731
    lines = ["## MLP against SVM, sample by sample", "",
             "Samples only the MLP / only the SVM classified right, and the exact McNemar p-value "
             "(small p: the difference is not chance); `unseen` pools the subjects not trained on.", "",
             "| | " + " | ".join(columns) + " |", "|---|" + "---|" * len(columns)]
    for head, by_subject in paired.items():
        if by_subject:
            lines.append(f"| {head.upper()} | " + " | ".join(show(by_subject.get(k)) for k in columns) + " |")
    return lines + [""]


def metrics_json(result: dict[str, Any]) -> dict[str, float]:
    """Flat DVC metrics: ``{head}.{method}.{subject}.accuracy``, means, timings, ``composed.*``."""
    out: dict[str, float] = {}
    groups = [(f"{head}.{method}", cells) for head, methods in result["cells"].items() for method, cells in methods.items()]
    groups += [(f"composed.{method}", cells) for method, cells in result.get("composed", {}).items()]
    for key, cells in groups:
        out |= {f"{key}.{s}.accuracy": c["accuracy"] for s, c in cells.items()}
        out |= {f"{key}.{k}_accuracy": v for k, v in _means({s: c["accuracy"] for s, c in cells.items()},
                                                             _train(result)).items()}
        if not key.startswith("composed."):
            out[f"{key}.fit_s"], out[f"{key}.per_sample_ms"] = timing(cells)
    for head, by_subject in result.get("paired", {}).items():
        if "unseen" in by_subject:
            c = by_subject["unseen"]
            out |= {f"{head}.mlp_vs_svm.mlp_only": c["a_only"], f"{head}.mlp_vs_svm.svm_only": c["b_only"],
                    f"{head}.mlp_vs_svm.p": c["p"]}
    return out


def confusion_records(y_true: Sequence[Hashable], y_pred: Sequence[Hashable]) -> list[dict[str, str]]:
    """DVC confusion-template plot data: one ``{"actual", "predicted"}`` record per sample."""
    return [{"actual": str(t), "predicted": str(p)} for t, p in zip(y_true, y_pred, strict=True)]


def confusion_records_from_matrix(matrix: Sequence[Sequence[int]], labels: Sequence[str]) -> list[dict[str, str]]:
    """The same records rebuilt from a confusion matrix (rows = true, in ``labels`` order)."""
    return [{"actual": str(labels[i]), "predicted": str(labels[j])}
            for (i, j), count in np.ndenumerate(np.asarray(matrix, dtype=int)) for _ in range(count)]


def confusion_figure(matrices: dict[str, Sequence[Sequence[int]]], labels: Sequence[str], title: str):
    """One confusion matrix per panel (e.g. per tested subject, then all of them summed).

    Colour = share of the true class (row), text = count.
    """
    from pipeline.plots import pyplot

    n = len(matrices)
    cols = min(n, 4)
    rows = -(-n // cols)
    size = 1.2 + 0.45 * len(labels)
    fig, axes = pyplot().subplots(rows, cols, figsize=(size * cols + 1.2, size * rows + 0.8), squeeze=False,
                                  layout="constrained")
    for ax, (name, matrix) in zip(axes.flat, matrices.items()):
        cm = np.asarray(matrix, dtype=int)
        totals = cm.sum(axis=1, keepdims=True)
        share = np.divide(cm, totals, out=np.zeros(cm.shape), where=totals > 0)
        image = ax.imshow(share, cmap="Blues", vmin=0, vmax=1)
        for (i, j), count in np.ndenumerate(cm):
            if count:
                ax.text(j, i, str(count), ha="center", va="center", fontsize=7,
                        color="white" if share[i, j] > 0.5 else "black")
        ax.set_xticks(range(len(labels)), labels, rotation=45, ha="right", fontsize=7)
        ax.set_yticks(range(len(labels)), labels, fontsize=7)
        accuracy = np.trace(cm) / cm.sum() if cm.sum() else 0.0
        ax.set_title(f"{name}: {100 * accuracy:.1f} %", fontsize=9)
    for ax in axes.flat[n:]:
        ax.axis("off")
    fig.supxlabel("predicted")
    fig.supylabel("true")
    fig.suptitle(title)
    fig.colorbar(image, ax=axes, label="share of true class", shrink=0.8)
    return fig
