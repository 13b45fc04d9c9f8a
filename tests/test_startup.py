"""Issue 20, point 6: ``hri``'s start-up imports no heavy library.

Every command took 1.8–2.1 s to start (``hri --help`` included), because scipy (through the
rotations, the filters and the resampling), the datasets and the segmentation were imported by
the CLI modules. They are imported where a command uses them; what ``hri --help`` costs against a
bare ``import typer`` is bench/startup.py's figure (bench/README.md), not a test's."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
HEAVY = ("numpy", "scipy", "pandas", "pyarrow", "torch", "sklearn", "deap", "onnx", "onnxruntime", "matplotlib",
         "mcap", "pybullet", "numba")


def test_the_cli_imports_no_heavy_library_until_a_command_needs_it():
    code = ("import json, sys; import cli.app; "
            f"print(json.dumps(sorted(m for m in {HEAVY!r} if m in sys.modules)))")
    out = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True, check=True).stdout
    assert json.loads(out) == []

