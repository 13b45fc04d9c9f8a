"""The live recognizer's length gates, fitted at export to the bundle's training blocks.

A gesture's block is what the segmentation cut for it in the training subjects' data (the
datasets' ``start_ns``/``stop_ns``; the parts of composed gestures count too, since the
recognizer must admit those as well). With ``p1`` and ``p99`` the 1st and 99th percentiles of
a kind's block lengths:

- ``dg_min_s`` = 0.9 x p1(DG), ``dg_max_s`` = 1.25 x p99(DG). The simulated experts' blocks
  (A, B: p1 1.88 s, p99 4.92 s; their composed DGs last 1.5-2.4 s) give 1.69-6.15 s; the
  EAAI development subjects 1-10 (p1 0.27 s, p99 1.47 s) 0.25-1.84 s. Replayed live on
  simulated sessions of C-G (a bundle of A and B; 60 DGs, 40 composed gestures; sg_min_s
  0.6), 0.9 x p1 finds 29 composed gestures where the old 2 s found 21, with 4 more stray
  DGs; 0.75 x p1 (1.41 s) finds 30 but reads 17 more transitions as DGs. On EAAI subjects
  6-10 (50 recordings) the live replay finds 448 of the 450 gestures in order with 2 extra
  (0.75 x p1: 449 and 3; the old 2-6 s: none, every EAAI gesture is shorter).
- ``sg_min_s`` = p1(SG) / 3: the experts' SG blocks last at least 1.1 s (p1 1.72 s), so
  0.57 s, under the shortest pose a simulated expert holds (0.6 s), which is about how soon a
  held Stop counts.

The manifest keeps each gate with the percentiles and the number of blocks it came from.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np

#: The gates of a bundle without ``gates`` in its manifest (fitted to the simulator by hand).
DEFAULT_GATES = {"sg_min_s": 0.6, "dg_min_s": 2.0, "dg_max_s": 6.0}
#: Gate = factor x percentile of the kind's block lengths: (gate, kind, percentile, factor).
RULES = (("sg_min_s", "sg", 1, 1 / 3), ("dg_min_s", "dg", 1, 0.9), ("dg_max_s", "dg", 99, 1.25))


def block_seconds(ds: Any) -> np.ndarray:
    """Each sample's block length (s), from the dataset's ``start_ns``/``stop_ns`` columns."""
    return (np.asarray(ds.columns["stop_ns"], np.int64) - np.asarray(ds.columns["start_ns"], np.int64)) / 1e9


def fit(datasets: Mapping[str, Any], subjects: list[str] | None = None) -> dict[str, Any]:
    """The manifest's ``gates`` for the kinds in ``datasets``, from the blocks of ``subjects``
    (the heads' training subjects; None: all): each gate (s, to the ms) and, per kind, the
    number of blocks and the percentiles they came from."""
    from pipeline.datasets import NONE
    from pipeline.training import select

    gates: dict[str, Any] = {"blocks": {}}
    for gate, kind, q, factor in RULES:
        if kind not in datasets:
            continue
        ds = datasets[kind]
        gestures = np.asarray(ds.columns["label"]) != NONE  # work blocks are no gesture's length
        seconds = block_seconds(ds)[select(ds, subjects) & gestures]
        value = float(np.percentile(seconds, q))
        gates["blocks"].setdefault(kind, {"n": int(len(seconds))})[f"p{q}_s"] = round(value, 3)
        gates[gate] = round(factor * value, 3)
    return gates


def describe(gates: Mapping[str, Any] | None) -> str:
    """One line for ``hri bundle inspect``: the gates and what they came from."""
    if gates is None:
        return "none in the manifest: hri deploy uses " + ", ".join(f"{k} {v:g}" for k, v in DEFAULT_GATES.items())
    shown = [f"{gate} {gates[gate]:g}" for gate, *_ in RULES if gate in gates]
    basis = [f"{kind.upper()} n {b['n']}, " + ", ".join(f"{k.removesuffix('_s')} {v:g} s" for k, v in b.items() if k != "n")
             for kind, b in gates.get("blocks", {}).items()]
    return ", ".join(shown) + f" (from the training blocks: {'; '.join(basis)})"
