"""Where ``hri eval`` puts a classification result: the report, its JSON, DVC metrics, confusion data.

``artifacts/reports/eval.{md,json}`` and ``metrics.json`` (``eval-loso``, ``metrics-loso``
for leave-subject-out), and per head and method ``confusion/<name>-<head>-<method>.json``
(DVC confusion records) and ``.png`` (one panel per tested subject, then all summed).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from pipeline.evaluation import report
from pipeline.fileio import write_atomic, write_json


def write_reports(result: dict[str, Any], folder: Path, leave_subject_out: bool) -> tuple[str, Path]:
    """Write every output of ``result`` under ``folder``; the Markdown report's text and path."""
    from pipeline.plots import save_figure

    name = "eval-loso" if leave_subject_out else "eval"
    text = report.markdown(result)
    md = write_atomic(folder / f"{name}.md", lambda tmp: tmp.write_text(text))
    write_json(folder / f"{name}.json", result)
    write_json(folder / ("metrics-loso.json" if leave_subject_out else "metrics.json"), report.metrics_json(result))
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
