"""JSON from a file or a recording (calibrations, training records, a recording's layout), parsed safely.

``json.loads`` recurses once per level of nesting, so a few kilobytes of ``[[[[...`` end in
a ``RecursionError``, and it refuses integers of more than 4300 digits with a bare
``ValueError``. :func:`parse` bounds the nesting before parsing and turns every problem
into one ``UserError`` line.
"""

from __future__ import annotations

import json
import re
from typing import Any

import numpy as np

from pipeline.errors import UserError, clip

MAX_DEPTH = 64  # what hri writes nests a few levels; Python's recursion limit allows about 1000
_STRING = re.compile(r'"(?:[^"\\]|\\.)*"')  # brackets inside strings do not nest


def depth(text: str) -> int:
    """How deep the arrays and objects of ``text`` nest (0 for a bare value)."""
    bare = np.frombuffer(_STRING.sub("", text).encode(), np.uint8)
    step = np.isin(bare, (ord("["), ord("{"))).astype(np.int64) - np.isin(bare, (ord("]"), ord("}")))
    return int(np.cumsum(step).max(initial=0))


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
        return json.loads(text)
    except ValueError as exc:  # JSONDecodeError, and integers too long to convert
        raise UserError(f"{source}: not valid JSON ({clip(str(exc))})") from None
