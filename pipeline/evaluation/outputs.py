"""Where ``hri eval`` puts a classification result: the report, its JSON, DVC metrics, confusion data.

``artifacts/reports/eval.{md,json}`` and ``metrics.json`` (``eval-loso``, ``metrics-loso``
for leave-subject-out), and per head and method ``confusion/<name>-<head>-<method>.json``
(DVC confusion records) and ``.png`` (one panel per tested subject, then all summed).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from pipeline.errors import UserError
from pipeline.evaluation import report
from pipeline.fileio import write_atomic, write_json


def _report_files(folder: Path, leave_subject_out: bool) -> tuple[str, list[Path]]:
    """The run's name and its report, JSON and metrics files."""
    name = "eval-loso" if leave_subject_out else "eval"
    return name, [folder / f"{name}.md", folder / f"{name}.json", folder / ("metrics-loso.json" if leave_subject_out else "metrics.json")]


def report_outputs(folder: Path, leave_subject_out: bool) -> list[Path]:
    """What a run of ``write_reports`` replaces: its files and the confusion data of the same name."""
    name, files = _report_files(folder, leave_subject_out)
    return files + sorted(p for kind in ("sg", "dg") for p in (folder / "confusion").glob(f"{name}-{kind}-*"))


def write_reports(result: dict[str, Any], folder: Path, leave_subject_out: bool) -> tuple[str, Path]:
    """Write every output of ``result`` under ``folder``; the Markdown report's text and path.
    A result without a single cell (no tested subject has test samples) is an error, before any write."""
    from pipeline.plots import save_figure

    if not any(result["cells"].values()):
        raise UserError(f"nothing to report: no test samples of {', '.join(result['subjects']) or 'any subject'} "
                        f"in the {' or '.join(k.upper() for k in result['cells'])} dataset (the previous reports are left as they are)")
    name, (md_path, json_path, metrics_path) = _report_files(folder, leave_subject_out)
    text = report.markdown(result)
    md = write_atomic(md_path, lambda tmp: tmp.write_text(text))
    write_json(json_path, result)
    write_json(metrics_path, report.metrics_json(result))
    for kind, by_method in result["cells"].items():
        for method, per_subject in by_method.items():
            if not per_subject:
                continue
            cells = list(per_subject.values())
            panels = {s: c["confusion"] for s, c in per_subject.items()}
            panels["all"] = np.sum(list(panels.values()), axis=0)  # every cell uses the dataset's sorted labels
            stem = folder / "confusion" / f"{name}-{kind}-{method}"
            write_json(f"{stem}.json", [r for c in cells for r in report.confusion_records_from_matrix(c["confusion"], c["labels"])])
            save_figure(report.confusion_figure(panels, cells[0]["labels"], f"{report.row_name(kind, method)} per tested subject"), f"{stem}.png")
    return text, md


def stream_metrics(summary: dict[str, Any]) -> dict[str, float]:
    """The DVC metrics of a stream evaluation: the pooled figures, flat."""
    pooled = summary["pooled"]
    return {key: value for key, value in _flat(pooled, "stream").items() if isinstance(value, (int, float))}


def _flat(data: dict[str, Any], prefix: str) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for key, value in data.items():
        if isinstance(value, dict):
            out |= _flat(value, f"{prefix}.{key}")
        elif not isinstance(value, (list, tuple)):
            out[f"{prefix}.{key}"] = value
    return out


def _stream_files(folder: Path, leave_subject_out: bool) -> tuple[str, list[Path]]:
    """The run's name, its report, JSON and metrics files, and its folder of timelines."""
    name = "stream-loso" if leave_subject_out else "stream"
    return name, [folder / f"{name}.md", folder / f"{name}.json",
                  folder / ("stream-metrics-loso.json" if leave_subject_out else "stream-metrics.json"), folder / name]


def stream_outputs(folder: Path, leave_subject_out: bool) -> list[Path]:
    """What a run of ``write_stream_reports`` replaces: its files and its timelines."""
    return _stream_files(folder, leave_subject_out)[1]


def write_stream_reports(result: dict[str, Any], scored: list[Any], folder: Path, leave_subject_out: bool,
                         timelines: bool = True, shots: int = 0) -> tuple[str, Path]:
    """``stream[-loso].{md,json}``, ``stream-metrics[-loso].json`` and, with ``timelines``, one
    PNG per recording in ``stream[-loso]/``; the Markdown report's text and path. ``shots``: the
    held-out bundles were adapted with that many of each gesture (``result["shots"]`` names the recordings)."""
    from pipeline.evaluation import stream
    from pipeline.plots.stream import plot_timeline

    name, (md_path, json_path, metrics_path, plots) = _stream_files(folder, leave_subject_out)
    mode = ("each subject on a bundle and calibration made without that subject" if leave_subject_out
            else f"bundle {result['recordings'][0]['bundle']}" if result["recordings"] else "")
    notes = [f"{len(result['recordings'])} recordings replayed through the live recognizer in 40 ms batches; {mode}.",
             f"A hit is the right label emitted with its block within ±{result['tolerance_s']:g} s of the truth block."]
    if shots:
        used = "; ".join(f"{s} {', '.join(Path(p).name for p in paths)}" for s, paths in result["shots"].items())
        notes.append(f"Each bundle's heads refit (weighted refit) with {shots} shots of each gesture of its subject from their "
                     f"earliest recordings, not replayed: {used}.")
    text = stream.markdown(result["summary"], "Gestures from the stream", notes)
    md = write_atomic(md_path, lambda tmp: tmp.write_text(text))
    write_json(json_path, result)
    write_json(metrics_path, stream_metrics(result["summary"]))
    if timelines:
        for s in scored:
            rec = s.replayed.recording
            plot_timeline(s.truth, s.events, s.score, s.work, plots / f"{rec.subject}-{rec.path.stem}.png",
                          f"{rec.subject} {rec.path.name}", rec.start_ns)
    return text, md
