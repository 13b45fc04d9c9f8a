"""The code's layering: commands stay thin and separate, the robots' imports form no circle."""

from __future__ import annotations

import ast
from pathlib import Path

from conftest import ROOT


def _imports(path: Path) -> set[str]:
    """Every module a file imports, at the top or inside a function (``from a import b`` gives ``a.b`` and ``a``)."""
    out = set()
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.Import):
            out |= {a.name for a in node.names}
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            out |= {node.module} | {f"{node.module}.{a.name}" for a in node.names}
    return out


def test_a_command_module_imports_from_no_other_command_module_but_cli_common():
    for path in sorted((ROOT / "cli").glob("*.py")):
        if path.name == "app.py":  # it puts the commands together
            continue
        wrong = {m for m in _imports(path) if (m == "cli" or m.startswith("cli.")) and m != "cli.common"
                 and not m.startswith("cli.common.")}
        assert not wrong, f"{path.name} imports {sorted(wrong)}"


def test_the_pipeline_imports_nothing_from_the_commands():
    for path in sorted((ROOT / "pipeline").rglob("*.py")):
        assert not {m for m in _imports(path) if m == "cli" or m.startswith("cli.")}, path


def test_the_robots_imports_form_no_circle():
    folder = ROOT / "pipeline/runtime/robots"
    package = "pipeline.runtime.robots"
    names = {p.stem: (package if p.stem == "__init__" else f"{package}.{p.stem}") for p in folder.glob("*.py")}
    edges = {module: {m for m in _imports(folder / f"{stem}.py") if m in names.values() and m != module}
             for stem, module in names.items()}
    assert edges[f"{package}.base"] == set(), "base.py imports a sibling or the package"
    done: set[str] = set()

    def visit(module: str, path: tuple[str, ...]) -> None:
        assert module not in path, " -> ".join(path + (module,))
        if module not in done:
            for target in edges[module]:
                visit(target, path + (module,))
            done.add(module)

    for module in edges:
        visit(module, ())


def test_the_benchmarks_import_nothing_from_the_tests():
    test_modules = {p.stem for p in (ROOT / "tests").rglob("*.py")} | {"tests"}
    for path in sorted((ROOT / "bench").glob("*.py")):
        wrong = {m for m in _imports(path) if m.split(".")[0] in test_modules}
        assert not wrong, f"{path.name} imports {sorted(wrong)}"
