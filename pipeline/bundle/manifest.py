"""The bundle manifest: what a bundle holds, its semantic version and its content hash.

The manifest is canonical JSON (sorted keys, no spaces) in the model's
``metadata_props["hri.manifest"]``. Its ``content_sha256`` is the SHA-256 of the serialised
model with that one field empty, so it covers the graph, the weights, the other metadata and
the rest of the manifest: a changed byte anywhere shows.
"""

from __future__ import annotations

import hashlib
import json
import re
from pathlib import Path
from typing import Any

from pipeline.errors import UserError

KEY = "hri.manifest"
FORMAT = "hri-bundle"
FORMAT_VERSION = 1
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
    props = {p.key: p for p in model.metadata_props}
    if KEY not in props:
        raise UserError("no hri manifest in the model (not an hri bundle)")
    manifest = json.loads(props[KEY].value)
    stored = props[KEY].value
    props[KEY].value = canonical({**manifest, HASH_FIELD: ""})
    try:
        return hashlib.sha256(model.SerializeToString()).hexdigest()
    finally:
        props[KEY].value = stored


def read(model: Any, source: str) -> dict[str, Any]:
    """The manifest of ``model``, checked for format, version and shape; errors name ``source``."""
    props = {p.key: p.value for p in model.metadata_props}
    if KEY not in props:
        raise UserError(f"{source}: an ONNX model but not an hri bundle (no {KEY} metadata)")
    try:
        manifest = json.loads(props[KEY])
    except json.JSONDecodeError as exc:
        raise UserError(f"{source}: the manifest is not valid JSON ({exc.msg} at offset {exc.pos}); the file is damaged") from None
    if not isinstance(manifest, dict) or manifest.get("format") != FORMAT:
        raise UserError(f"{source}: the manifest is not an {FORMAT} manifest")
    if manifest.get("format_version") != FORMAT_VERSION:
        raise UserError(f"{source}: bundle format version {manifest.get('format_version')!r} is not supported "
                        f"(this hri reads version {FORMAT_VERSION}; update hri or re-export the bundle)")
    for field in ("version", "heads", "layout", "feature_spec", "reference", HASH_FIELD):
        if field not in manifest:
            raise UserError(f"{source}: the manifest has no {field!r}")
    parse_version(manifest["version"])
    if not manifest["heads"] or not set(manifest["heads"]) <= set(KINDS):
        raise UserError(f"{source}: a bundle has heads among {', '.join(KINDS)}, this one {', '.join(manifest['heads']) or 'none'}")
    return manifest


def kinds(heads: Any) -> tuple[str, ...]:
    """The head kinds present, in ``KINDS`` order."""
    return tuple(k for k in KINDS if k in heads)
