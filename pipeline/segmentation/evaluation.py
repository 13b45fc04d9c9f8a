"""Table 1: segmentation error of the unsupervised method and two supervised baselines.

Each method is fitted on calibration blocks, either pooled from the expert subjects (the
paper calibrated on A and B) or from each user's own, and judged on the user's composed
gestures (``metrics`` defines the error). A window-size sweep shows where the
unsupervised error is lowest (the paper found w = 20).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np

from pipeline.fileio import write_atomic, write_json
from pipeline.recording.reader import Recording
from pipeline.segmentation import metrics as M
from pipeline.segmentation.blocks import blocks_from_motion
from pipeline.segmentation.features import FeatureTable, motion_features
from pipeline.segmentation.motion import OfflineMotion
from pipeline.segmentation.session import MotionParams, calibration_blocks, composed_truth, fit_thresholds, truth_blocks

METHODS = ("unsupervised", "ann", "lstm")


class _Prepared:
    """One subject's recording with its features, calibration blocks and truth, computed once."""

    def __init__(self, rec: Recording, params: MotionParams):
        self.rec = rec
        self.table: FeatureTable = motion_features(rec)
        self.static, self.motion = calibration_blocks(rec, self.table, params.trim_s)
        self.truth = truth_blocks(rec, self.table)
        picked = composed_truth(rec, self.truth, self.table)
        idx = np.concatenate(picked) if picked else np.empty(0, int)
        t = self.truth
        self.composed = M.TruthBlocks(t.start[idx], t.stop[idx], t.dynamic[idx], tuple(t.label[i] for i in idx))
        self.n_composed = len(picked)


def _detector(method: str, static: np.ndarray, motion: np.ndarray, params: MotionParams):
    """A fitted motion detector: features (n, p) -> m (n,) bool."""
    if method == "unsupervised":
        ga, _ = fit_thresholds(static, motion, params)
        return OfflineMotion(ga.thresholds_, params.w, params.k_s).transform
    from pipeline.segmentation.baselines import WindowLSTM, WindowMLP

    model = (WindowMLP if method == "ann" else WindowLSTM)(w=params.w, seed=params.seed)
    return model.fit(static, motion).transform


def _score(p: _Prepared, m: np.ndarray, delay: int, tolerance: int, margin: int) -> dict[str, Any]:
    """Scores of a detection ``m`` whose motion ends come ``delay`` frames late."""
    blocks = blocks_from_motion(m, delay + 1)
    correct = M.block_correct(p.composed, blocks, tolerance)
    period_ms = 1e3 / p.rec.layout.rate_hz
    return {"error": float(1 - correct.mean()) if len(correct) else float("nan"), "composed": p.n_composed,
            "wrong_blocks": int((~correct).sum()), **M.boundary_scores(p.truth, blocks, margin),
            **M.timing_errors(p.truth, blocks, period_ms), **M.segmentation_counts(p.truth, blocks, tolerance)}


def table1(sessions: dict[str, Recording], experts: Sequence[str] = ("A", "B"), params: MotionParams = MotionParams(),
           methods: Sequence[str] = METHODS, tolerance: int = 5, margin: int = 5,
           windows: Sequence[int] = (5, 10, 15, 20, 25, 30, 40), on_progress=None) -> dict[str, Any]:
    """Per calibration mode, method and subject: the composed-gesture error and its companions."""
    prepared = {s: _Prepared(r, params) for s, r in sessions.items()}
    pooled = (np.vstack([prepared[s].static for s in experts if s in prepared]),
              np.vstack([prepared[s].motion for s in experts if s in prepared]))
    result: dict[str, Any] = {"params": vars(params) | {"tolerance": tolerance, "margin": margin},
                              "experts": list(experts), "modes": {}}
    for mode in ("experts", "per_user"):
        result["modes"][mode] = {}
        for method in methods:
            rows = {}
            shared = _detector(method, *pooled, params) if mode == "experts" else None
            for subject, p in prepared.items():
                detect = shared or _detector(method, p.static, p.motion, params)
                # m(i) reports a motion's end w - 1 frames late by construction (eq. 1);
                # the networks have no such fixed delay to take back.
                delay = params.w - 1 if method == "unsupervised" else 0
                rows[subject] = _score(p, detect(p.table.values), delay, tolerance, margin)
                if on_progress:
                    on_progress()
            result["modes"][mode][method] = rows
    sweep = {}
    for w in windows:
        pw = replace(params, w=w)
        detect = _detector("unsupervised", *pooled, pw)
        sweep[w] = {s: _score(p, detect(p.table.values), w - 1, tolerance, margin)["error"] for s, p in prepared.items()}
        if on_progress:
            on_progress()
    result["sweep"] = {str(w): {"mean": float(np.mean(list(v.values()))), "subjects": v} for w, v in sweep.items()}
    result["best_w"] = int(min(sweep, key=lambda w: np.mean(list(sweep[w].values()))))
    return result


def steps(n_subjects: int, methods: Sequence[str] = METHODS, windows: Sequence[int] = (5, 10, 15, 20, 25, 30, 40)) -> int:
    """How many progress ticks ``table1`` makes."""
    return 2 * len(methods) * n_subjects + len(windows)


def markdown(result: dict[str, Any]) -> str:
    """The report: Table 1 per calibration mode, the paper's row for reference, the sweep."""
    paper = {"unsupervised": [0, 0, 8, 4, 10, 7, 9], "ann": [0, 0, 6, 4, 6, 2, 8], "lstm": [0, 2, 8, 4, 10, 4, 8]}
    names = {"unsupervised": "Proposed solution (unsupervised)", "ann": "ANN (supervised)", "lstm": "LSTM (supervised)"}
    lines = ["# Segmentation error (Table 1)", "",
             "Error = share of the composed gestures' truth blocks (3 static + 2 dynamic each) not segmented into",
             f"exactly one block of their kind (overlaps under {result['params']['tolerance']} frames ignored); "
             f"w = {result['params']['w']}, k_s = {result['params']['k_s']}.", ""]
    for mode, title in (("experts", f"calibrated on {'+'.join(result['experts'])} (as the paper)"), ("per_user", "calibrated per user")):
        table = result["modes"][mode]
        subjects = list(next(iter(table.values())))
        lines += [f"## {title}", "", "| method | " + " | ".join(subjects) + " | mean |", "|---" * (len(subjects) + 2) + "|"]
        for method, rows in table.items():
            errs = [rows[s]["error"] for s in subjects]
            lines.append(f"| {names[method]} | " + " | ".join(f"{100 * e:.0f}%" for e in errs) + f" | {100 * np.mean(errs):.1f}% |")
        lines.append("")
    lines += ["Paper (Table 1, real subjects A-G): " + "; ".join(f"{names[k]} {'/'.join(map(str, v))} %" for k, v in paper.items()), "",
              "## Window sweep (unsupervised, calibrated on the experts)", "", "| w | mean error |", "|---|---|"]
    lines += [f"| {w} | {100 * v['mean']:.1f}% |" for w, v in result["sweep"].items()]
    lines += ["", f"Lowest error at w = {result['best_w']} (paper: 20).", ""]
    return "\n".join(lines)


def sweep_figure(result: dict[str, Any]):
    from pipeline.plots import pyplot

    plt = pyplot()
    fig, ax = plt.subplots(figsize=(6, 3.5))
    ws = [int(w) for w in result["sweep"]]
    subjects = list(next(iter(result["sweep"].values()))["subjects"])
    for s in subjects:
        ax.plot(ws, [100 * result["sweep"][str(w)]["subjects"][s] for w in ws], lw=0.8, alpha=0.6, label=s)
    ax.plot(ws, [100 * result["sweep"][str(w)]["mean"] for w in ws], "k-o", lw=2, label="mean")
    ax.set_xlabel("window w [frames]")
    ax.set_ylabel("segmentation error [%]")
    ax.set_title("Window-size sweep (unsupervised, expert calibration)")
    ax.legend(fontsize=7, ncol=4)
    fig.tight_layout()
    return fig


def report_outputs(folder: Path) -> list[Path]:
    """What ``write_reports`` writes under ``folder``, in its order."""
    return [folder / f"segmentation{end}" for end in (".md", ".json", "-metrics.json", "-sweep.json", "-sweep.png")]


def write_reports(result: dict[str, Any], folder: Path) -> tuple[str, Path]:
    """``segmentation.{md,json}``, flat ``segmentation-metrics.json`` (DVC metrics) and the sweep
    as ``segmentation-sweep.{json,png}`` under ``folder``; the Markdown's text and path."""
    from pipeline.plots import save_figure

    md_path, json_path, metrics_path, sweep_path, png_path = report_outputs(folder)
    text = markdown(result)
    md = write_atomic(md_path, lambda tmp: tmp.write_text(text))
    write_json(json_path, result)
    write_json(metrics_path, {
        f"{mode}.{method}.{subject}": cell["error"]
        for mode, methods in result["modes"].items() for method, cells in methods.items() for subject, cell in cells.items()
    } | {f"sweep.w{w}": s["mean"] for w, s in result["sweep"].items()} | {"best_w": int(result["best_w"])})
    write_json(sweep_path, [{"w": int(w), "error": s["mean"]} for w, s in result["sweep"].items()])
    save_figure(sweep_figure(result), png_path)
    return text, md
