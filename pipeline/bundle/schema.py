"""The manifest's schema, checked when a bundle is read: every field the runtime, ``bundle
inspect`` and ``bundle verify`` use, with its type, range and size.

A bundle comes from elsewhere, so its manifest is input like any file: a field of the wrong
type, a missing one, or a huge string is one line naming the field, never a traceback later.
Values are echoed at most :data:`ECHO` characters long. The layout and the feature spec are
checked by their own parsers (:meth:`pipeline.layout.Layout.from_dict`,
:meth:`pipeline.features.spec.FeatureSpec.from_dict`).
"""

from __future__ import annotations

import math
import re
from collections.abc import Callable, Mapping
from typing import Any

from pipeline.errors import UserError

#: Longest echo of a manifest value in an error.
ECHO = 60
#: Longest text field (a label, a name, a version, a note).
MAX_TEXT = 200
#: Most labels a head may have, features it may take and reference samples it may keep.
MAX_LABELS, MAX_FEATURES, MAX_REFERENCES = 1000, 100_000, 10_000
METHODS = ("mlp", "svm", "cnn", "rf", "rocket")
_SHA256 = re.compile(r"^[0-9a-f]{64}$")


class Bad(Exception):
    """A field that does not fit: where (a dotted path) and why."""

    def __init__(self, where: str, why: str):
        super().__init__(where, why)
        self.where, self.why = where, why


def show(value: Any) -> str:
    """``repr(value)``, cut to :data:`ECHO` characters."""
    text = repr(value)
    return text if len(text) <= ECHO else text[:ECHO - 1] + "…"


Check = Callable[[Any, str], None]


def text(max_len: int = MAX_TEXT, allowed: tuple[str, ...] = ()) -> Check:
    def check(value: Any, where: str) -> None:
        if not isinstance(value, str) or not 0 < len(value) <= max_len or not value.isprintable():
            raise Bad(where, f"a printable string of 1 to {max_len} characters, got {show(value)}")
        if allowed and value not in allowed:
            raise Bad(where, f"one of {', '.join(allowed)}, got {show(value)}")
    return check


def integer(lo: int, hi: int) -> Check:
    def check(value: Any, where: str) -> None:
        if isinstance(value, bool) or not isinstance(value, int) or not lo <= value <= hi:
            raise Bad(where, f"a whole number from {lo} to {hi}, got {show(value)}")
    return check


def number(positive: bool = False) -> Check:
    def check(value: Any, where: str) -> None:
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value) or (positive and value <= 0):
            raise Bad(where, f"a finite {'positive ' if positive else ''}number, got {show(value)}")
    return check


def boolean(value: Any, where: str) -> None:
    if not isinstance(value, bool):
        raise Bad(where, f"true or false, got {show(value)}")


def nullable(inner: Check) -> Check:
    def check(value: Any, where: str) -> None:
        if value is not None:
            inner(value, where)
    return check


def items(inner: Check, min_len: int = 0, max_len: int = MAX_REFERENCES) -> Check:
    """A list of ``min_len`` to ``max_len`` values, each passing ``inner``."""
    def check(value: Any, where: str) -> None:
        if not isinstance(value, list) or not min_len <= len(value) <= max_len:
            raise Bad(where, f"a list of {min_len} to {max_len} values, got {show(value)}")
        for i, item in enumerate(value):
            inner(item, f"{where}[{i}]")
    return check


def mapping(inner: Check, max_len: int = MAX_FEATURES) -> Check:
    """A mapping of text keys to values passing ``inner``."""
    key = text()

    def check(value: Any, where: str) -> None:
        if not isinstance(value, dict) or len(value) > max_len:
            raise Bad(where, f"a mapping of at most {max_len} entries, got {show(value)}")
        for k, v in value.items():
            key(k, f"{where}.{show(k)}")
            inner(v, f"{where}.{k}")
    return check


def record(required: Mapping[str, Check], optional: Mapping[str, Check] | None = None) -> Check:
    """A mapping with the ``required`` fields and maybe the ``optional`` ones (others pass unchecked)."""
    def check(value: Any, where: str) -> None:
        if not isinstance(value, dict):
            raise Bad(where, f"a mapping with {', '.join(required)}, got {show(value)}")
        for name, inner in required.items():
            if name not in value:
                raise Bad(f"{where}.{name}", "missing")
            inner(value[name], f"{where}.{name}")
        for name, inner in (optional or {}).items():
            if name in value:
                inner(value[name], f"{where}.{name}")
    return check


def anything(value: Any, where: str) -> None:
    """Free-form descriptive data (training parameters): its size is bounded by the manifest's."""


def sha256(value: Any, where: str) -> None:
    if not isinstance(value, str) or not _SHA256.match(value):
        raise Bad(where, f"64 lowercase hex digits, got {show(value)}")


def _head(kind: str) -> Check:
    labels = items(text(64), 2, MAX_LABELS)

    def unique(value: Any, where: str) -> None:
        labels(value, where)
        if len(set(value)) != len(value):
            raise Bad(where, "a label is listed twice")
    return record({"method": text(allowed=METHODS), "labels": unique, "n_features": integer(1, MAX_FEATURES),
                   "input": text(allowed=(f"{kind}_features",)), "output": text(allowed=(f"{kind}_probabilities",))})


_REFERENCE = record({"inputs": items(items(number(), 1, MAX_FEATURES), 1),
                     "probabilities": items(items(number(), 2, MAX_LABELS), 1), "labels": items(text(64), 1)})
_SEGMENTATION = record({"w": integer(1, 100_000), "k_s": number(positive=True), "thresholds": nullable(mapping(number(positive=True)))},
                       {"calibration": nullable(text()), "calibration_error": nullable(number()), "calibration_sha256": nullable(sha256)})
_GATE = number(positive=True)
_BLOCKS = record({"n": integer(1, 2**53)}, {"p1_s": _GATE, "p99_s": _GATE})
_GATES = record({"blocks": mapping(_BLOCKS, 2)}, {"sg_min_s": _GATE, "dg_min_s": _GATE, "dg_max_s": _GATE})


def _gates(value: Any, where: str) -> None:
    """The live recognizer's length gates (:mod:`pipeline.bundle.gates`): positive, a DG's at most its longest."""
    _GATES(value, where)
    if value.get("dg_min_s", 0) > value.get("dg_max_s", math.inf):
        raise Bad(f"{where}.dg_min_s", f"at most dg_max_s ({show(value['dg_max_s'])}), got {show(value['dg_min_s'])}")


_FIGURES = record({"accuracy": number(), "wilson": items(number(), 2, 2), "n": integer(0, 2**53), "subjects": items(text())},
                  {"correct": integer(0, 2**53)})


_CHOICE = record({"winner": text(allowed=METHODS), "scores": mapping(number(), len(METHODS))},
                 {"per_subject": mapping(mapping(number()), len(METHODS)), "subjects": items(text()), "seconds": number()})


#: ``hri adapt``'s record of whom a bundle was adapted to, from which base, recording and shots (pipeline.bundle.adapt).
_ADAPTATION = record({"subject": text(64), "method": text(), "shots": integer(1, 10_000),
                      "base": record({"version": text(32), "content_sha256": sha256}),
                      "recording": record({"path": text(1000), "sha256": sha256})},
                     {"weight": integer(1, 10_000), "thresholds": text(allowed=("own", "base")), "samples": mapping(mapping(integer(0, 10_000), MAX_LABELS), 2)})


_TOP = record(
    {"format": text(), "format_version": integer(0, 2**31), "version": text(32), "heads": anything, "layout": anything,
     "feature_spec": record({"eta": integer(2, MAX_FEATURES)}), "reference": anything, "content_sha256": sha256},
    {"segmentation": _SEGMENTATION, "gates": _gates,
     "parity": mapping(record({"samples": integer(0, 2**53), "max_abs_diff": number(), "argmax_equal": boolean})),
     "training": record({}, {"subjects": items(text()), "datasets": mapping(sha256), "notes": items(text(1000)),
                             "dataset_mode": text(), "params": anything, "choice": mapping(_CHOICE, 2)}),
     "evaluation": anything, "producer": mapping(text()), "adaptation": _ADAPTATION})
#: ``evaluation`` by format version: 3 the heads' own figures with their method, 2 hri eval's flat metrics.
_EVALUATION = {2: mapping(number()), 3: record({"method": text(1000), "heads": mapping(_FIGURES, 2)})}


def _heads(manifest: dict[str, Any], kinds: tuple[str, ...]) -> None:
    heads, reference = manifest["heads"], manifest["reference"]
    if not isinstance(heads, dict) or not heads or not set(heads) <= set(kinds):
        raise Bad("heads", f"a mapping with heads among {', '.join(kinds)}, got {show(heads)}")
    if not isinstance(reference, dict) or set(reference) != set(heads):
        raise Bad("reference", f"a mapping with the heads' kinds ({', '.join(heads)}), got {show(reference)}")
    for kind, head in heads.items():
        _head(kind)(head, f"heads.{kind}")
        ref, where = reference[kind], f"reference.{kind}"
        _REFERENCE(ref, where)
        if not len(ref["inputs"]) == len(ref["probabilities"]) == len(ref["labels"]):
            raise Bad(where, "inputs, probabilities and labels differ in length")
        for field, width in (("inputs", head["n_features"]), ("probabilities", len(head["labels"]))):
            for i, row in enumerate(ref[field]):
                if len(row) != width:
                    raise Bad(f"{where}.{field}[{i}]", f"{len(row)} values for a head of {width}")
        for i, label in enumerate(ref["labels"]):
            if label not in head["labels"]:
                raise Bad(f"{where}.labels[{i}]", f"{show(label)} is not among the head's labels")


def check(manifest: dict[str, Any], source: str, kinds: tuple[str, ...]) -> None:
    """Refuse (one-line UserError naming ``source`` and the field) a manifest that does not fit
    the schema; ``format`` and ``format_version`` are already known to be right."""
    from pipeline.features.spec import FeatureSpec
    from pipeline.layout import Layout

    try:
        _TOP(manifest, "manifest")
        if "evaluation" in manifest:
            _EVALUATION[manifest["format_version"]](manifest["evaluation"], "manifest.evaluation")
        _heads(manifest, kinds)
    except Bad as bad:
        raise UserError(f"{source}: manifest field '{bad.where.removeprefix('manifest.')}': {bad.why}") from None
    for name, parse in (("layout", Layout.from_dict), ("feature_spec", FeatureSpec.from_dict)):
        try:
            parse(manifest[name], f"{source}: manifest {name}")
        except UserError as exc:
            raise UserError(clip(str(exc))) from None


def clip(message: str, limit: int = 300) -> str:
    """One line of at most ``limit`` characters (a parser's error may echo a long value)."""
    line = " ".join(message.split())
    return line if len(line) <= limit else line[:limit - 1] + "…"
