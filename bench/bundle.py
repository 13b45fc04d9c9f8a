"""Batch-1 inference of each head: the bundle in ONNX Runtime against torch / scikit-learn.

Usage: .venv/bin/python bench/bundle.py WORKSPACE [--calls N]   (a workspace with
artifacts/datasets/, e.g. after `make demo`). Fits the MLP and SVM heads on A and B, builds
an MLP and an SVM bundle in memory, and times single held-out samples through each path in
the same run: ``Bundle.predict_proba`` (what the live recognizer calls), the bare ONNX Runtime
session, and the head in torch (MLP) or scikit-learn (SVM) with its numpy scaling.
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

import numpy as np

from pipeline import datasets
from pipeline.artifacts import dataset_path
from pipeline.bundle import export
from pipeline.bundle.load import load
from pipeline.training import TrainParams, fit_head, labels, select
from pipeline.workspace import Workspace


def _times_us(call, rows: np.ndarray, calls: int) -> np.ndarray:
    for row in rows[:20]:  # warm up
        call(row[None, :])
    out = np.empty(calls)
    for i in range(calls):
        row = rows[i % len(rows)][None, :]
        t = time.perf_counter_ns()
        call(row)
        out[i] = (time.perf_counter_ns() - t) / 1e3
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("workspace", type=Path, nargs="?", default=Path("."))
    parser.add_argument("--calls", type=int, default=3000, help="single-sample calls per path")
    args = parser.parse_args()
    ds = {k: datasets.load(dataset_path(Workspace(args.workspace), k)) for k in ("sg", "dg")}
    info = {"layout": ds["sg"].meta["layout"], "feature_spec": ds["sg"].meta["spec"]}
    test = {k: ds[k].x[~select(ds[k], ["A", "B"])] for k in ds}
    print(f"batch-1 latency over {args.calls} calls per path, µs (p50 / p99)")
    for method in ("mlp", "svm"):
        heads = {}
        for kind, d in ds.items():
            rows = select(d, ["A", "B"])
            heads[kind] = fit_head(kind, method, d.x[rows], labels(d)[rows], TrainParams())
        data, _ = export.build(heads, {k: (test[k][:200], labels(ds[k])[~select(ds[k], ["A", "B"])][:200]) for k in ds},
                               info, "0.0.1")
        with tempfile.TemporaryDirectory() as tmp:
            path = Path(tmp) / "bench.onnx"
            path.write_bytes(data)
            bundle = load(path)
        reference = "torch" if method == "mlp" else "scikit-learn"
        for kind in ("sg", "dg"):
            x32 = test[kind].astype(np.float32)
            session, name = bundle.sessions[kind], f"{kind}_features"
            paths = {
                "bundle": _times_us(lambda r: bundle.predict_proba(kind, r), x32, args.calls),
                "onnxruntime": _times_us(lambda r: session.run(None, {name: r}), x32, args.calls),
                reference: _times_us(heads[kind].predict_proba, test[kind], args.calls),
            }
            p = {k: np.percentile(v, [50, 99]) for k, v in paths.items()}
            line = ", ".join(f"{k} {v[0]:.0f} / {v[1]:.0f}" for k, v in p.items())
            print(f"{kind.upper()} {method}: {line}; bundle is {p[reference][0] / p['bundle'][0]:.1f}x faster than "
                  f"{reference} at p50, {p[reference][1] / p['bundle'][1]:.1f}x at p99")


if __name__ == "__main__":
    main()
