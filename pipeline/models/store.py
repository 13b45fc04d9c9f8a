"""Trained heads on disk without pickle: torch state dicts, ONNX for the SVM and the forest, JSON for the rest.

``artifacts/models/`` holds, per head, ``<kind>-<method>.scaler.json`` and either
``<kind>-mlp.pt`` / ``dg-cnn.pt`` (a state dict read back with ``torch.load(weights_only=True)``) or
``<kind>-svm.onnx`` / ``<kind>-rf.onnx`` (converted by skl2onnx right after fitting) / ``dg-rocket.onnx``
(:mod:`pipeline.models.rocket`), run by onnxruntime, plus
``training.json``: subjects, parameters, dataset hashes, timings and learning curves.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from pipeline import jsonfiles
from pipeline.errors import UserError
from pipeline.features.scaling import RangeScaler
from pipeline.fileio import write_atomic, write_json
from pipeline.training import Head

TRAINING = "training.json"
TORCH = ("mlp", "cnn")  # methods stored as torch state dicts
ONNX = ("svm", "rf", "rocket")  # methods stored as ONNX graphs


def save(heads: list[Head], folder: str | Path, record: dict[str, Any]) -> Path:
    import torch

    folder = Path(folder)
    entries = []
    for h in heads:
        stem = f"{h.kind}-{h.method}"
        write_json(folder / f"{stem}.scaler.json", h.scaler.to_dict())
        if h.method in TORCH:
            write_atomic(folder / f"{stem}.pt", lambda tmp, m=h.model: torch.save(m.state_dict(), tmp))
        elif h.method in ONNX:
            onnx = h.model.to_onnx()
            write_atomic(folder / f"{stem}.onnx", lambda tmp, b=onnx: tmp.write_bytes(b))
        else:
            raise UserError(f"{h.method} heads are for evaluation only and are not stored")
        entry = {"kind": h.kind, "method": h.method, "classes": h.classes.tolist(), "fit_seconds": h.fit_seconds}
        if h.method in TORCH:
            entry.update(n_iter=h.model.n_iter_, best_iter=h.model.best_iter_, history=h.model.history_)
        else:
            entry["onnx_max_diff"] = h.model.onnx_max_diff_  # against scikit-learn (SVM: support vectors, others: training samples)
        entries.append(entry)
    return write_json(folder / TRAINING, {**record, "heads": entries})


def trained_on(folder: str | Path) -> str:
    """``on A,B``: the subjects of the models in ``folder``, as a run's record says; empty if it says nothing."""
    path = Path(folder) / TRAINING
    try:
        subjects = jsonfiles.parse(path.read_bytes(), str(path))["subjects"]
    except (OSError, UserError, KeyError, TypeError):
        return ""
    return f"on {','.join(map(str, subjects))}" if isinstance(subjects, list) else ""


def load(folder: str | Path) -> tuple[dict[tuple[str, str], Head], dict[str, Any]]:
    """Every head in ``folder`` by (kind, method), and the training record."""
    folder = Path(folder)
    path = folder / TRAINING
    if not path.is_file():
        raise UserError(f"no trained models in {folder} (run hri train)")
    try:
        record = jsonfiles.parse(path.read_bytes(), str(path))
        heads = {}
        for e in record["heads"]:
            stem = folder / f"{e['kind']}-{e['method']}"
            scaler = RangeScaler.from_dict(jsonfiles.parse(Path(f"{stem}.scaler.json").read_bytes(), f"{stem}.scaler.json"),
                                         f"{stem}.scaler.json")
            heads[(e["kind"], e["method"])] = Head(e["kind"], e["method"], scaler, _model(stem, e), e["fit_seconds"], e)
    except (KeyError, TypeError, UserError, FileNotFoundError) as exc:
        raise UserError(f"{folder}: the trained models are incomplete or damaged ({exc}); run hri train again") from None
    return heads, record


def _model(stem: Path, entry: dict[str, Any]) -> Any:
    if entry["method"] in TORCH:
        import torch

        from pipeline.models.cnn import GestureCNN
        from pipeline.models.mlp import GestureMLP

        try:
            state = torch.load(f"{stem}.pt", weights_only=True)
        except (RuntimeError, OSError, EOFError) as exc:
            raise UserError(f"{stem}.pt: not a readable torch state ({str(exc).splitlines()[0]})") from None
        return (GestureMLP() if entry["method"] == "mlp" else GestureCNN()).load_state_dict(state)
    from pipeline.models.svm import OnnxClassifier

    return OnnxClassifier(Path(f"{stem}.onnx").read_bytes(), entry["classes"])
