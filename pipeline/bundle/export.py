"""Build a bundle from trained heads: one ONNX graph with both heads, scaling inside.

Each head becomes a graph from float32 ``<kind>_features`` (n, d) to float32
``<kind>_probabilities`` (n, k): the [-1, 1] scaling (eq. 14-15) as Mul and Add, then the
network written node by node (:mod:`pipeline.bundle.networks`, softmax included) or the stored skl2onnx SVM or
random forest graph (the forest's computes the DG window statistics from the raw vector first) or MiniRocket's
(:mod:`pipeline.models.rocket`), the probability tensor only (libsvm's vote and the trees' label outputs are dropped:
the decision rule is the argmax of the probabilities, offline and live). Before the bundle is written, ONNX Runtime's outputs, run
as the runtime runs them, are compared with the heads' own (torch, or the SVM as converted
right after fitting, see :func:`pipeline.models.svm.GestureSVM.to_onnx`, :mod:`pipeline.models.forest`) on held-out samples,
and the graph is scored on the subjects its heads were not trained on: the manifest's
``evaluation`` (:func:`pipeline.evaluation.bundled.score`, as ``hri eval --bundle`` scores it).
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np
import onnx
from onnx import compose, helper, numpy_helper

from pipeline.bundle import manifest as mf
from pipeline.errors import UserError
from pipeline.evaluation import bundled
from pipeline.evaluation.bundled import Samples
from pipeline.models.onnxgraph import only_probabilities
from pipeline.models.store import ONNX, TORCH
from pipeline.training import Head

#: The ai.onnx opset of every head graph (skl2onnx produces it; the torch heads are written in it).
OPSET = 21
#: Largest allowed difference between a bundle's probabilities and its heads' own.
PARITY_TOLERANCE = 1e-5
#: Reference samples per class kept in the manifest for ``hri bundle verify``.
REFERENCES_PER_CLASS = 1


def _scaling(head: Head, dtype: type = np.float32) -> tuple[np.ndarray, np.ndarray]:
    """eq. 14 as x * scale + shift; a feature constant in training maps to 0."""
    lo, hi = head.scaler.min_, head.scaler.max_
    span = hi - lo
    ok = span > 0
    scale = np.where(ok, 2.0 / np.where(ok, span, 1.0), 0.0)
    shift = np.where(ok, -(hi + lo) / np.where(ok, span, 1.0), 0.0)
    return scale.astype(dtype), shift.astype(dtype)


def _torch_graph(head: Head) -> onnx.ModelProto:
    """A torch head (its ``model.network_``: scaled features to logits) with the scaling and a softmax,
    float64 inside as trained (float32 logits alone drift by ~1e-5 in probability)."""
    from pipeline.bundle.networks import probabilities_graph

    scale, shift = _scaling(head, np.float64)
    return probabilities_graph(head.model.network_, scale, shift, OPSET)


def _onnx_graph(head: Head) -> onnx.ModelProto:
    """A head stored as ONNX (the SVM's float32 graph, the forest's and MiniRocket's float64 ones) behind the scaling,
    computed in the graph's own input type, from float32 ``features``."""
    from onnx import TensorProto

    stored = getattr(head.model, "model_bytes", None)  # a stored head is ONNX already; a fresh one converts
    model = onnx.load_from_string(stored if stored is not None else head.model.to_onnx())
    graph = model.graph
    (given,) = graph.input
    double = given.type.tensor_type.elem_type == TensorProto.DOUBLE
    for node in graph.node:
        node.input[:] = ["scaled" if name == "features" else name for name in node.input]
    scale, shift = _scaling(head, np.float64 if double else np.float32)
    graph.initializer.extend([numpy_helper.from_array(scale, "scale"), numpy_helper.from_array(shift, "shift")])
    graph.node.insert(0, helper.make_node("Add", ["multiplied", "shift"], ["scaled"], name="scale_shift"))
    graph.node.insert(0, helper.make_node("Mul", ["inputs" if double else "features", "scale"], ["multiplied"], name="scale_mul"))
    if double:
        graph.node.insert(0, helper.make_node("Cast", ["features"], ["inputs"], to=TensorProto.DOUBLE, name="inputs"))
        given.type.tensor_type.elem_type = TensorProto.FLOAT
    only_probabilities(graph)
    return model


def head_graph(head: Head) -> onnx.ModelProto:
    """One head as ONNX: float32 ``features`` (n, d) -> float32 ``probabilities`` (n, k)."""
    if head.method in TORCH:
        return _torch_graph(head)
    if head.method in ONNX:
        return _onnx_graph(head)
    raise UserError(f"{head.method} heads cannot go into a bundle (only {', '.join(TORCH + ONNX)})")


def combine(graphs: Mapping[str, onnx.ModelProto]) -> onnx.ModelProto:
    """The heads side by side in one graph, every name prefixed with ``<kind>_``."""
    nodes, inputs, outputs, inits, opsets = [], [], [], [], {}
    for kind, model in graphs.items():
        model = compose.add_prefix(model, f"{kind}_")
        nodes += model.graph.node
        inputs += model.graph.input
        outputs += model.graph.output
        inits += model.graph.initializer
        for o in model.opset_import:
            opsets[o.domain] = max(opsets.get(o.domain, 0), o.version)
    graph = helper.make_graph(nodes, "hri", inputs, outputs, inits)
    model = helper.make_model(graph, opset_imports=[helper.make_opsetid(d, v) for d, v in sorted(opsets.items())],
                              ir_version=max(m.ir_version for m in graphs.values()))
    onnx.checker.check_model(model, full_check=True)
    return model


def _references(y: np.ndarray, decided: np.ndarray) -> np.ndarray:
    """Indices of ``REFERENCES_PER_CLASS`` samples of each class, those the head decides right
    first: then every label the head decides is some reference's, and a renamed label shows."""
    picks = [np.concatenate([np.flatnonzero((y == c) & (decided == c)), np.flatnonzero((y == c) & (decided != c))])[:REFERENCES_PER_CLASS]
             for c in np.unique(y)]
    return np.sort(np.concatenate(picks))


def _head_info(kind: str, head: Head) -> dict[str, Any]:
    """A head as the manifest describes it (its labels and inputs are the bundle's interface)."""
    return {"method": head.method, "labels": [str(c) for c in head.classes], "n_features": int(len(head.scaler.min_)),
            "input": f"{kind}_features", "output": f"{kind}_probabilities"}


def build(heads: Mapping[str, Head], held_out: Mapping[str, tuple[np.ndarray, np.ndarray]],
          info: dict[str, Any], version: str, key: Any = None, evaluate: Samples | None = None) -> tuple[bytes, dict[str, Any]]:
    """The bundle's bytes and manifest, signed with ``key`` (an Ed25519 private key) if given.

    ``heads`` and ``held_out`` (samples, labels) are keyed by ``sg`` and/or ``dg``; ``info`` holds
    the manifest's descriptive fields (layout, feature_spec, segmentation, training, producer).
    With ``evaluate`` (the subjects not trained on, :func:`evaluation_samples`) the graph's figures
    on them are the manifest's ``evaluation``. Refuses (UserError) when ONNX Runtime and the heads
    disagree on a held-out sample.
    """
    from pipeline.bundle.load import Bundle

    kinds = mf.kinds(heads)
    if not kinds or len(kinds) != len(heads):
        raise UserError(f"a bundle needs an SG or a DG head or both, got {', '.join(heads) or 'none'}")
    model = combine({kind: head_graph(heads[kind]) for kind in kinds})
    head_info = {kind: _head_info(kind, heads[kind]) for kind in kinds}
    graph = Bundle(model, {"heads": head_info}, "the new bundle")  # exactly what the runtime will run
    sessions = graph.sessions
    parity, reference = {}, {}
    if evaluate is not None:
        info = {**info, "evaluation": bundled.manifest_figures(bundled.score(graph, evaluate), evaluate,
                                                               info.get("training", {}).get("subjects", []))}
    for kind in kinds:
        head, (x, y) = heads[kind], held_out[kind]
        x32 = np.asarray(x, dtype=np.float32)
        got = sessions[kind].run(None, {f"{kind}_features": x32})[0]
        want = head.predict_proba(x32.astype(np.float64))
        diff = float(np.abs(got - want).max()) if len(x) else 0.0
        flips = int((got.argmax(axis=1) != want.argmax(axis=1)).sum())
        if diff > PARITY_TOLERANCE or flips:
            raise UserError(f"export refused: the {kind.upper()} {head.method} head differs in ONNX Runtime by up to "
                            f"{diff:.2e} (limit {PARITY_TOLERANCE:g}) with {flips} different decisions on {len(x)} held-out samples")
        parity[kind] = {"samples": int(len(x)), "max_abs_diff": diff, "argmax_equal": True}
        classes = np.asarray(head.classes)
        decided = classes[got.argmax(axis=1)]
        idx = _references(np.asarray(y), decided)
        reference[kind] = {"inputs": x32[idx].tolist(), "probabilities": got[idx].tolist(),
                           "labels": [str(c) for c in decided[idx]]}
    manifest = {"format": mf.FORMAT, "format_version": mf.FORMAT_VERSION, "version": version, "heads": head_info,
                **info, "parity": parity, "reference": reference, mf.HASH_FIELD: ""}
    model.model_version = mf.model_version(version)
    model.producer_name = "hri"
    model.producer_version = str(info.get("producer", {}).get("hri", ""))
    model.doc_string = (f"hri gesture bundle {version}: " + " and ".join(
        f"{k.upper()} ({h['method']}, {len(h['labels'])} classes)" for k, h in head_info.items())
                        + f" heads; raw feature vectors in, class probabilities out. Manifest in metadata_props['{mf.KEY}'].")
    helper.set_model_props(model, {mf.KEY: mf.canonical(manifest)})
    manifest[mf.HASH_FIELD] = mf.content_hash(model)
    helper.set_model_props(model, {mf.KEY: mf.canonical(manifest)})
    if key is not None:
        from pipeline.bundle.signing import sign

        sign(model, key)
    return model.SerializeToString(), manifest



def producer_versions() -> dict[str, str]:
    """Versions of what built the bundle (hri, Python and the numeric and ONNX stack)."""
    import platform
    from importlib import metadata

    import pipeline

    out = {"hri": pipeline.__version__, "python": platform.python_version()}
    for dist in ("numpy", "torch", "scikit-learn", "skl2onnx", "onnx", "onnxruntime"):
        try:
            out[dist] = metadata.version(dist)
        except metadata.PackageNotFoundError:
            continue
    return out


def segmentation_info(calibration: Any | None, sha256: str | None) -> dict[str, Any]:
    """The runtime's segmentation defaults: w, k_s and, when known, the thresholds and whose they are."""
    from pipeline.segmentation.session import MotionParams

    if calibration is None:
        params = MotionParams()
        return {"w": params.w, "k_s": params.k_s, "thresholds": None, "calibration": None}
    return {"w": calibration.params.w, "k_s": calibration.params.k_s,
            "thresholds": dict(zip(calibration.features, calibration.thresholds)),
            "calibration": calibration.subject, "calibration_error": calibration.error, "calibration_sha256": sha256}


def pick_heads(datasets: Mapping[str, Any], heads: str | None) -> dict[str, Any]:
    """The datasets of the heads asked for (``sg``, ``dg`` or ``sg,dg``; None: every kind there is)."""
    if heads is None:
        return dict(datasets)
    asked = [h.strip().lower() for h in heads.split(",") if h.strip()]
    if not asked or set(asked) - set(mf.KINDS):
        raise UserError(f"--heads is sg, dg or sg,dg, got {heads!r}")
    missing = [k for k in asked if k not in datasets]
    if missing:
        raise UserError(f"--heads {heads}: the workspace has no {missing[0].upper()} dataset (it has {', '.join(k.upper() for k in datasets)})")
    return {k: datasets[k] for k in mf.kinds(asked)}


def held_out(datasets: Mapping[str, Any], training_subjects: list[str]) -> tuple[dict, list[str]]:
    """Per kind the samples (x, labels) of the subjects not trained on, for the parity check;
    the training samples when there are no others (said in the returned notes)."""
    from pipeline.training import labels, select

    out, notes = {}, []
    for kind, ds in datasets.items():
        rows = ~select(ds, training_subjects)
        if not rows.any():
            rows = ~rows
            notes.append(f"{kind}: no subject besides the training subjects; parity checked on the training samples")
        out[kind] = (ds.x[rows], labels(ds)[rows])
    return out, notes


def evaluation_samples(datasets: Mapping[str, Any], training_subjects: list[str]) -> Samples:
    """Per kind and subject the samples of the datasets' subjects the heads were not trained on."""
    everyone = sorted({s for ds in datasets.values() for s in ds.columns.get("subject", [])})
    return bundled.by_subject(datasets, [s for s in everyone if s not in training_subjects])


def head_methods(record: Mapping[str, Any], heads: Mapping[tuple[str, str], Head], kinds: list[str], model: str) -> dict[str, str]:
    """Each kind's method in the bundle: ``model``, or with ``auto`` the winner of the training
    record's choice (``hri train --model auto``), which may differ between kinds; refuses a
    method without a trained head (``heads`` by kind and method, :func:`pipeline.models.store.load`)."""
    from pipeline.training import STORABLE

    if model not in STORABLE + ("auto",):
        raise UserError(f"--model must be one of {', '.join(STORABLE)} or auto, got {model!r}")
    choice = record.get("choice", {}) if model == "auto" else {kind: {"winner": model} for kind in kinds}
    if any(kind not in choice for kind in kinds):
        raise UserError(f"--model auto ships the heads hri train --model auto chose, and the trained models hold no choice for "
                        f"{', '.join(k.upper() for k in kinds if k not in choice)}: run hri train --model auto, or export --model {' or '.join(STORABLE)}")
    methods = {kind: choice[kind]["winner"] for kind in kinds}
    missing = {m: [k.upper() for k in kinds if methods[k] == m and (k, m) not in heads] for m in dict.fromkeys(methods.values())}
    if any(missing.values()):
        raise UserError("no trained " + "; ".join(f"{m} head for {', '.join(ks)}" for m, ks in missing.items() if ks)
                        + f" (run hri train --model {next(m for m, ks in missing.items() if ks)})")
    return methods


def manifest_info(datasets: Mapping[str, Any], record: Mapping[str, Any], calibration: Any | None, calibration_sha256: str | None,
                  notes: list[str]) -> dict[str, Any]:
    """The manifest's descriptive fields: what the datasets (by kind), the training record and
    the segmentation calibration say about the heads, and the live recognizer's length gates
    fitted to the datasets' blocks (:mod:`pipeline.bundle.gates`)."""
    from pipeline.bundle import gates

    first = datasets[mf.kinds(datasets)[0]]
    if "layout" not in first.meta:
        raise UserError(f"the {first.kind.upper()} dataset was imported as feature vectors ({first.meta.get('source', {}).get('dataset', 'no recordings')}): "
                        "it has no sensor layout for the live runtime, so it is for hri eval, not for bundles")
    eta = datasets["dg"].meta["eta"] if "dg" in datasets else first.meta["spec"]["eta"]
    return {
        "layout": first.meta["layout"], "feature_spec": {**first.meta["spec"], "eta": eta},
        "segmentation": segmentation_info(calibration, calibration_sha256), "gates": gates.fit(datasets, record["subjects"]),
        "training": {"subjects": record["subjects"], "params": record["params"], "datasets": record["datasets"],
                     "dataset_mode": first.meta["mode"], "notes": notes,
                     **({"choice": record["choice"]} if "choice" in record else {})},
        "producer": producer_versions(),
    }


def write(folder: Any, heads: Mapping[str, Head], held_out: Mapping[str, tuple[np.ndarray, np.ndarray]],
          info: dict[str, Any], version: str | None = None, key: Any = None,
          evaluate: Samples | None = None) -> tuple[Any, dict[str, Any]]:
    """Build the bundle (signed with ``key`` if given; ``evaluate`` as :func:`build` takes it) and
    write ``folder/hri-<version>.onnx``, never over an existing one.

    Without ``version`` the newest bundle's version is bumped (see :func:`manifest.next_version`).
    """
    from pathlib import Path

    from pipeline.bundle.load import read_manifest
    from pipeline.fileio import write_new

    folder = Path(folder)
    if version is None:
        draft = {"heads": {k: _head_info(k, h) for k, h in heads.items()}, "layout": info["layout"],
                 "feature_spec": info["feature_spec"]}
        version = mf.next_version(folder, draft, read_manifest)
    free_version(folder, version)
    data, manifest = build(heads, held_out, info, version, key, evaluate)
    path = write_new(folder / f"hri-{version}.onnx", lambda tmp: tmp.write_bytes(data), "--version")
    return path, manifest


def free_version(folder: Any, version: str) -> str:
    """``version`` if it is MAJOR.MINOR.PATCH and no bundle in ``folder`` has it yet (checked before
    the work that precedes the write; the write itself never replaces a file either)."""
    from pathlib import Path

    mf.parse_version(version)
    path = Path(folder) / f"hri-{version}.onnx"
    if path.exists():
        raise UserError(f"{path} exists; choose another --version")
    return version
