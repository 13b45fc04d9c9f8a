"""Open, verify and run a bundle with numpy, onnx, onnxruntime and cryptography only (the cell PC's stack).

``load(path)`` refuses, each with one line naming the file: a file that is not ONNX, a tensor
kept in another file, an ONNX model without an hri manifest, an unknown bundle format version,
a manifest that does not fit its schema, a content hash that does not match (a changed byte),
a signature that does not verify, and a graph that declares a huge value or that ONNX Runtime
cannot open (:mod:`pipeline.bundle.graphcheck`). Whether an unsigned bundle may run is the
caller's decision (:func:`pipeline.bundle.signing.admit`). ``Bundle.verify()`` also reproduces
the reference outputs stored at export, probabilities and the labels decided;
``Bundle.check_layout`` refuses a source whose sensor layout is not the bundle's.
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from pipeline.bundle import manifest as mf
from pipeline.bundle.graphcheck import first_line, refuse_external_data, refuse_huge_values
from pipeline.errors import UserError

#: How far reproduced reference probabilities may stray (another CPU may round differently).
REFERENCE_TOLERANCE = 1e-5


def parse(data: bytes, source: str) -> Any:
    """``data`` as an onnx ModelProto, or a UserError saying it is not ONNX."""
    import onnx
    from google.protobuf.message import DecodeError

    try:
        model = onnx.load_from_string(data)
    except (DecodeError, ValueError, RuntimeError) as exc:
        raise UserError(f"{source}: not an ONNX model ({str(exc).splitlines()[0] if str(exc) else 'undecodable'})") from None
    if not model.graph.node:
        raise UserError(f"{source}: not an ONNX model (no graph)")
    refuse_external_data(model, source)
    return model


def head_sessions(model: Any, source: str, kinds: tuple[str, ...] = mf.KINDS) -> dict[str, Any]:
    """One onnxruntime session per head, cut out of the bundle's graph (each needs only its input),
    once the graph is known to declare no huge value."""
    import onnxruntime as ort
    from onnx.utils import Extractor

    refuse_huge_values(model, source)
    options = ort.SessionOptions()
    options.log_severity_level = 4  # fatal only: a failure is the one line raised here, not ORT's own on stderr
    # One vector per call, live: a thread pool (and its threads spinning between calls) costs more
    # than it saves, and on the cell PC's shared cores it is what makes the slow frames.
    options.intra_op_num_threads = options.inter_op_num_threads = 1
    options.add_session_config_entry("session.intra_op.allow_spinning", "0")
    options.add_session_config_entry("session.inter_op.allow_spinning", "0")
    sessions = {}
    try:
        extractor = Extractor(model)
        for kind in kinds:
            sub = extractor.extract_model([f"{kind}_features"], [f"{kind}_probabilities"])
            sessions[kind] = ort.InferenceSession(sub.SerializeToString(), options, providers=["CPUExecutionProvider"])
    except Exception as exc:  # noqa: BLE001 - onnx and onnxruntime raise plain Exceptions
        raise UserError(f"{source}: the bundle's graph does not run ({first_line(exc)})") from None
    return sessions


class Bundle:
    """A loaded bundle: its manifest, a classifier per head (``sg``, ``dg``, or one of them) and
    the id of the key that signed it (None: unsigned)."""

    def __init__(self, model: Any, manifest: dict[str, Any], source: str, signer: str | None = None):
        self.manifest = manifest
        self.source = source
        self.signer = signer
        self.kinds = mf.kinds(manifest["heads"])
        self.sessions = head_sessions(model, source, self.kinds)
        self.labels = {k: np.asarray(h["labels"]) for k, h in manifest["heads"].items()}

    @property
    def version(self) -> str:
        return self.manifest["version"]

    def predict_proba(self, kind: str, x: Any) -> np.ndarray:
        """Probabilities (n, k) for raw feature vectors (n, d) or one (d,) of head ``kind``."""
        if kind not in self.kinds:
            raise UserError(f"{self.source} has no {kind.upper()} head (it has {', '.join(k.upper() for k in self.kinds)})")
        x = np.asarray(x, dtype=np.float32)
        x = x[None, :] if x.ndim == 1 else x
        head = self.manifest["heads"][kind]
        if x.ndim != 2 or x.shape[1] != head["n_features"]:
            raise UserError(f"the {kind.upper()} head takes {head['n_features']} features, got shape {x.shape}")
        try:
            return self.sessions[kind].run(None, {head["input"]: x})[0]
        except Exception as exc:  # noqa: BLE001 - onnxruntime raises its own plain Exceptions
            raise UserError(f"{self.source}: the {kind.upper()} head fails in ONNX Runtime ({first_line(exc)})") from None

    def predict(self, kind: str, x: Any) -> tuple[np.ndarray, np.ndarray]:
        """Labels and their probabilities: the argmax, the one decision rule offline and live."""
        proba = self.predict_proba(kind, x)
        best = proba.argmax(axis=1)
        return self.labels[kind][best], proba[np.arange(len(best)), best]

    def verify(self) -> dict[str, float]:
        """Reproduce the manifest's reference outputs, probabilities and the labels they decide
        (so labels renamed or swapped after export show); the largest difference per head."""
        out = {}
        for kind in self.kinds:
            ref = self.manifest["reference"][kind]
            want = np.asarray(ref["probabilities"], dtype=np.float32)
            got = self.predict_proba(kind, np.asarray(ref["inputs"], dtype=np.float32))
            diff = float(np.abs(got - want).max()) if len(want) else 0.0
            if got.shape != want.shape or diff > REFERENCE_TOLERANCE or (got.argmax(1) != want.argmax(1)).any():
                raise UserError(f"{self.source}: the {kind.upper()} head does not reproduce its reference outputs "
                                f"(max difference {diff:.2e}, limit {REFERENCE_TOLERANCE:g})")
            decided = self.labels[kind][got.argmax(1)]
            wrong = [(str(d), w) for d, w in zip(decided, ref["labels"]) if d != w]
            if wrong:
                raise UserError(f"{self.source}: the {kind.upper()} head's labels do not match its reference outputs "
                                f"(it decides {wrong[0][0]} where export decided {wrong[0][1]}): the labels were changed after export")
            out[kind] = diff
        return out

    def check_layout(self, layout: Mapping[str, Any], source: str) -> None:
        """Refuse a source whose layout (sites, quantities, rate) differs from the bundle's."""
        mine = self.manifest["layout"]
        if dict(layout) == mine:
            return
        keys = [k for k in sorted(set(mine) | set(layout)) if mine.get(k) != layout.get(k)]
        raise UserError(f"{self.source} was trained on layout {mine.get('name')!r}, but {source} has layout "
                        f"{layout.get('name')!r} (they differ in {', '.join(keys)}); export a bundle for this layout")


def load(path: str | Path) -> Bundle:
    """Read ``path``; check the format version, the manifest, the content hash and the signature
    if there is one; open the heads."""
    from pipeline.bundle.signing import signer

    path = Path(path)
    if not path.is_file():
        raise UserError(f"bundle not found: {path}")
    model = parse(path.read_bytes(), str(path))
    manifest = mf.read(model, str(path))
    actual = mf.content_hash(model)
    if actual != manifest[mf.HASH_FIELD]:
        raise UserError(f"{path}: content hash mismatch (the file was changed after export: "
                        f"sha256 {actual[:12]}… instead of {str(manifest[mf.HASH_FIELD])[:12]}…)")
    return Bundle(model, manifest, str(path), signer(model, actual, str(path)))


def newest(folder: str | Path) -> Path:
    """The bundle of the highest version in ``folder``; a UserError if there is none."""
    found = mf.bundle_files(Path(folder))
    if not found:
        raise UserError(f"no bundle in {folder} (run hri export, or name one)")
    return found[-1][1]


def read_manifest(path: str | Path) -> dict[str, Any]:
    """The manifest of a bundle file, without opening sessions or checking the hash."""
    path = Path(path)
    return mf.read(parse(path.read_bytes(), str(path)), str(path))
