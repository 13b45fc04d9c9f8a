"""Every knob of the pipeline in one place: ``params.yaml``, read by the CLI and by DVC alike.

``DEFAULTS`` holds the paper's values (section 2 and 4.4) and hri's other knobs; the repository's
``params.yaml`` is the same document (a test keeps them equal). A command takes a value from,
in order: its command-line option, the workspace's ``params.yaml``, ``DEFAULTS``. So ``hri train``
by hand and ``dvc repro`` (which runs the same commands) agree, and ``dvc exp run -S
train.dg.hidden=40`` changes what the train stage does.
"""

from __future__ import annotations

import copy
from pathlib import Path
from typing import Any

from pipeline.errors import UserError, clip, quote
from pipeline.yamlfiles import read_file

FILE = "params.yaml"
MAX_MAGNITUDE = 1e12  # no parameter comes near it; beyond, a value is a typo (or 400 digits of one)
MAX_HIDDEN = 100_000  # units in one layer: the paper's are 20 and 50

DEFAULTS: dict[str, Any] = {
    "subjects": {"all": ["A", "B", "C", "D", "E", "F", "G"], "train": ["A", "B"], "experts": ["A", "B"]},
    "record": {"seed": 0},
    "segmentation": {"w": 20, "k_s": 3.0, "tolerance": 5,
                     "ga": {"population": 100, "mutation": 0.075, "generations": 40, "seed": 0}},
    "dataset": {"segmentation": "motion", "calibration": "experts", "sg": ["acc", "euler"], "dg": "arm_vectors",
                "eta": 42, "none": True},
    "train": {"optimizer": "scg", "patience": 6, "validation": 0.15, "max_iter": 1000, "seed": 0,
              "sg": {"hidden": 50}, "dg": {"hidden": 20}},
    "eval": {"baselines": True, "seed": 0},
    "export": {"model": "mlp"},
}


def _check(value: Any, default: Any, key: str, source: str) -> Any:
    if isinstance(default, dict):
        if not isinstance(value, dict):
            raise UserError(f"{source}: '{key}' is a mapping")
        unknown = sorted(map(str, set(value) - set(default)))
        if unknown:
            raise UserError(f"{source}: unknown parameter '{key + '.' if key else ''}{clip(unknown[0], 100)}' "
                            f"(known: {', '.join(default)})")
        return {k: _check(value[k], d, f"{key}.{k}" if key else k, source) if k in value else copy.deepcopy(d)
                for k, d in default.items()}
    if key.endswith(".hidden"):  # one layer's size, or a list of layer sizes
        sizes = value if isinstance(value, list) else [value]
        if not sizes or any(isinstance(s, bool) or not isinstance(s, int) or not 1 <= s <= MAX_HIDDEN for s in sizes):
            raise UserError(f"{source}: '{key}' is a positive whole number (at most {MAX_HIDDEN}) or a list of them, got {quote(value)}")
        return value
    if isinstance(default, bool) != isinstance(value, bool) or (
            not isinstance(default, bool) and isinstance(default, (int, float)) and not isinstance(value, (int, float))):
        raise UserError(f"{source}: '{key}' must be like {quote(default)}, got {quote(value)}")
    if isinstance(value, (int, float)) and not isinstance(value, bool) and not abs(value) <= MAX_MAGNITUDE:  # NaN too
        raise UserError(f"{source}: '{key}' must be a finite number of magnitude at most {MAX_MAGNITUDE:g}, got {quote(value)}")
    if isinstance(default, int) and not isinstance(default, bool) and isinstance(value, float) and value != int(value):
        raise UserError(f"{source}: '{key}' must be a whole number, got {quote(value)}")
    if isinstance(default, (str, list)) and not isinstance(value, type(default)):
        raise UserError(f"{source}: '{key}' must be like {quote(default)}, got {quote(value)}")
    return type(default)(value) if isinstance(default, (int, float)) and not isinstance(default, bool) else value


class Params:
    """The parameters in effect: ``DEFAULTS`` overlaid with a ``params.yaml``."""

    def __init__(self, values: dict[str, Any], source: str = "defaults"):
        self.values, self.source = values, source

    @classmethod
    def load(cls, root: str | Path) -> Params:
        """``root/params.yaml`` if there is one, else the defaults; errors name the key."""
        path = Path(root) / FILE
        if not path.is_file():
            return cls(copy.deepcopy(DEFAULTS))
        data, source = read_file(path, "parameters")
        return cls(_check(data or {}, DEFAULTS, "", source), source)

    def get(self, key: str) -> Any:
        """A value by dotted key, e.g. ``train.dg.hidden``."""
        value: Any = self.values
        for part in key.split("."):
            value = value[part]
        return copy.deepcopy(value)

    def pick(self, option: Any, key: str) -> Any:
        """The command-line ``option`` if given, else this parameter."""
        return self.get(key) if option is None else option


def hidden(value: int | list[int]) -> tuple[int, ...]:
    """Layer sizes as a tuple, from one size or a list."""
    return tuple(value) if isinstance(value, list) else (int(value),)
