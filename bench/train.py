"""Training and inference time of every head on the experts (Table 2's training set).

Usage: .venv/bin/python bench/train.py WORKSPACE   (a workspace with artifacts/datasets/, e.g.
after `make demo` or seven `hri record --protocol full` sessions and `hri dataset build`).
Prints fit seconds and per-sample inference time (p50/p99 over single-sample calls).
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

import numpy as np

from pipeline import datasets
from pipeline.artifacts import dataset_path
from pipeline.training import BASELINES, METHODS, TrainParams, fit_head, labels, select
from pipeline.workspace import Workspace


def main() -> None:
    ws = Path(sys.argv[1] if len(sys.argv) > 1 else ".")
    for kind in ("sg", "dg"):
        ds = datasets.load(dataset_path(Workspace(ws), kind))
        train = select(ds, ["A", "B"], "odd")
        test = ~select(ds, ["A", "B"])
        for method in METHODS + BASELINES[kind]:
            head = fit_head(kind, method, ds.x[train], labels(ds)[train], TrainParams(), ds.meta["eta"])
            t = time.perf_counter()
            head.predict(ds.x[test])
            batch_ms = (time.perf_counter() - t) / max(test.sum(), 1) * 1e3
            single = []
            for row in ds.x[test][:200]:
                t = time.perf_counter_ns()
                head.predict_proba(row[None, :])
                single.append((time.perf_counter_ns() - t) / 1e3)
            p50, p99 = np.percentile(single, [50, 99])
            print(f"{kind.upper()} {method:<10} fit {head.fit_seconds:6.2f} s on {train.sum()} samples; "
                  f"batch {batch_ms:.3f} ms/sample; one sample p50 {p50:.0f} µs, p99 {p99:.0f} µs")


if __name__ == "__main__":
    main()
