"""The bundle manifest: what a bundle holds, its semantic version and its content hash.

The manifest is canonical JSON (sorted keys, no spaces) in the model's
``metadata_props["hri.manifest"]``, schema-checked when read (:mod:`pipeline.bundle.schema`).
Its ``content_sha256`` is the SHA-256 of the serialised model with that one field empty and
without the signature (``metadata_props["hri.signature"]``, :mod:`pipeline.bundle.signing`),
so it covers the graph, the weights, the other metadata and the rest of the manifest: a
changed byte anywhere shows. It is unkeyed, so it guards against accidents (a damaged or
half-copied file), not against someone who edits the file and hashes it again: that is the
signature's job.
"""

from __future__ import annotations

import hashlib
import json
import re
from pathlib import Path
from typing import Any

from pipeline.errors import UserError

KEY = "hri.manifest"
SIGNATURE_KEY = "hri.signature"
FORMAT = "hri-bundle"
#: 2: reference outputs name their labels, the manifest is schema-checked, signatures.
#: 3: ``evaluation`` holds the heads' own figures with their method (2: hri eval's flat metrics).
FORMAT_VERSION = 3
#: The versions this hri reads: a version 2 bundle differs only in its ``evaluation``.
READABLE = (2, 3)
#: Longest manifest read (an export's is tens of KiB).
MAX_MANIFEST_CHARS = 4 * 2**20
HASH_FIELD = "content_sha256"
KINDS = ("sg", "dg")
_SEMVER = re.compile(r"^(0|[1-9]\d*)\.(0|[1-9]\d*)\.(0|[1-9]\d*)$")


def canonical(manifest: dict[str, Any]) -> str:
    return json.dumps(manifest, sort_keys=True, separators=(",", ":"), allow_nan=False)


def parse_version(text: str) -> tuple[int, int, int]:
    match = _SEMVER.match(text or "")
    if not match:
        raise UserError(f"a bundle version is MAJOR.MINOR.PATCH like 1.2.0, got {text!r}")
    return tuple(int(g) for g in match.groups())  # type: ignore[return-value]


def model_version(version: str) -> int:
    """ONNX's integer ``model_version`` for a semantic version: MAJOR*10^6 + MINOR*10^3 + PATCH."""
    major, minor, patch = parse_version(version)
    if minor >= 1000 or patch >= 1000:
        raise UserError(f"bundle version {version}: minor and patch must stay below 1000")
    return major * 1_000_000 + minor * 1000 + patch


def interface(manifest: dict[str, Any]) -> dict[str, Any]:
    """What a consumer depends on: labels and inputs per head, layout and feature spec."""
    return {"heads": {k: {f: h[f] for f in ("labels", "n_features")} for k, h in manifest["heads"].items()},
            "layout": manifest["layout"], "feature_spec": manifest["feature_spec"]}


def bundle_files(folder: Path) -> list[tuple[tuple[int, int, int], Path]]:
    """The ``hri-<version>.onnx`` files in ``folder`` with their versions, oldest version first."""
    found = []
    for path in Path(folder).glob("hri-*.onnx"):
        try:
            found.append((parse_version(path.stem[4:]), path))
        except UserError:
            continue
    return sorted(found)


def next_version(folder: Path, manifest: dict[str, Any], read: Any) -> str:
    """The version after the newest bundle in ``folder``: a minor bump when the interface
    changed (labels, inputs, layout or feature spec), a patch bump otherwise; 1.0.0 first.
    ``read(path)`` gives a bundle file's manifest."""
    found = bundle_files(folder)
    if not found:
        return "1.0.0"
    (major, minor, patch), newest = found[-1]
    try:
        same = interface(read(newest)) == interface(manifest)
    except (UserError, KeyError, TypeError):
        same = False
    return f"{major}.{minor}.{patch + 1}" if same else f"{major}.{minor + 1}.0"


def content_hash(model: Any) -> str:
    """SHA-256 of ``model`` (an onnx ModelProto) serialised with the manifest's hash emptied."""
    import onnx

    if KEY not in {p.key for p in model.metadata_props}:
        raise UserError("no hri manifest in the model (not an hri bundle)")
    hashed = onnx.ModelProto()
    hashed.CopyFrom(model)
    kept = [p for p in hashed.metadata_props if p.key != SIGNATURE_KEY]
    for p in kept:
        if p.key == KEY:
            p.value = canonical({**json.loads(p.value), HASH_FIELD: ""})
    del hashed.metadata_props[:]
    hashed.metadata_props.extend(kept)
    return hashlib.sha256(hashed.SerializeToString()).hexdigest()


def read(model: Any, source: str) -> dict[str, Any]:
    """The manifest of ``model``, checked for format, version and schema; errors name ``source``."""
    from pipeline.bundle import schema

    props = [p.value for p in model.metadata_props if p.key == KEY]
    if not props:
        raise UserError(f"{source}: an ONNX model but not an hri bundle (no {KEY} metadata)")
    if len(props) > 1:
        raise UserError(f"{source}: {len(props)} {KEY} entries; a bundle has one manifest")
    if len(props[0]) > MAX_MANIFEST_CHARS:
        raise UserError(f"{source}: the manifest is {len(props[0]) / 2**20:.1f} MiB (at most {MAX_MANIFEST_CHARS // 2**20} MiB)")
    try:
        manifest = json.loads(props[0])
    except json.JSONDecodeError as exc:
        raise UserError(f"{source}: the manifest is not valid JSON ({exc.msg} at offset {exc.pos}); the file is damaged") from None
    except RecursionError:
        raise UserError(f"{source}: the manifest is nested too deeply to be an {FORMAT} manifest") from None
    if not isinstance(manifest, dict) or manifest.get("format") != FORMAT:
        raise UserError(f"{source}: the manifest is not an {FORMAT} manifest")
    if manifest.get("format_version") not in READABLE:
        raise UserError(f"{source}: bundle format version {schema.show(manifest.get('format_version'))} is not supported "
                        f"(this hri reads versions {', '.join(map(str, READABLE))}; update hri or re-export the bundle)")
    if _recanonical(manifest) != props[0]:  # repeated keys, NaN, other spellings: not what export writes
        raise UserError(f"{source}: the manifest is not in canonical form (sorted keys, no spaces, no repeated keys); "
                        "it was not written by hri export")
    schema.check(manifest, source, KINDS)
    parse_version(manifest["version"])
    return manifest


def _recanonical(manifest: dict[str, Any]) -> str | None:
    """``canonical(manifest)``, or None for what canonical JSON cannot hold (NaN, infinities)."""
    try:
        return canonical(manifest)
    except ValueError:
        return None


def kinds(heads: Any) -> tuple[str, ...]:
    """The head kinds present, in ``KINDS`` order."""
    return tuple(k for k in KINDS if k in heads)
