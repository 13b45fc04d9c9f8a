"""JSON from a file or a recording (calibrations, training records, a recording's layout), parsed safely.

``json.loads`` recurses once per level of nesting, so a few kilobytes of ``[[[[...`` end in
a ``RecursionError``, and it refuses integers of more than 4300 digits with a bare
``ValueError``. :func:`parse` bounds the nesting before parsing, refuses a key given twice
in one object (``json.loads`` keeps the last one silently) and turns every problem into one
``UserError`` line.
"""

from __future__ import annotations

import json
import re
from typing import Any

import numpy as np

from pipeline.errors import UserError, clip, quote

MAX_DEPTH = 64  # what hri writes nests a few levels; Python's recursion limit allows about 1000
#: A string, or an unterminated one to the end of the text: every quote outside a string starts a
#: match, so the scan is linear (a pattern that can fail would retry at each escaped quote).
_STRING = re.compile(r'"(?:[^"\\]|\\.|\\\Z)*(?:"|\Z)', re.DOTALL)


def depth(text: str) -> int:
    """How deep the arrays and objects of ``text`` nest (0 for a bare value)."""
    bare = np.frombuffer(_STRING.sub("", text).encode(), np.uint8)
    step = np.isin(bare, (ord("["), ord("{"))).astype(np.int64) - np.isin(bare, (ord("]"), ord("}")))
    return int(np.cumsum(step).max(initial=0))


def _unique(pairs: list[tuple[str, Any]]) -> dict[str, Any]:
    """One JSON object, refusing a key it gives twice."""
    out: dict[str, Any] = {}
    for key, value in pairs:
        if key in out:
            raise ValueError(f"the key {quote(key)} is given twice")
        out[key] = value
    return out


def parse(text: str | bytes, source: str) -> Any:
    """The JSON value in ``text``; a problem is one ``UserError`` line naming ``source``."""
    if isinstance(text, bytes):
        try:
            text = text.decode()
        except UnicodeDecodeError:
            raise UserError(f"{source}: not valid JSON (not UTF-8 text)") from None
    if depth(text) > MAX_DEPTH:
        raise UserError(f"{source}: not valid JSON for hri (nested more than {MAX_DEPTH} levels deep)")
    try:
        return json.loads(text, object_pairs_hook=_unique)
    except ValueError as exc:  # JSONDecodeError, a key given twice, and integers too long to convert
        raise UserError(f"{source}: not valid JSON ({clip(str(exc))})") from None
