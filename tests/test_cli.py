"""The ``hri`` command line: help everywhere, with examples; the workspace convention."""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from conftest import invoke_hri, run_hri
from pipeline.recording.synthetic import write_recording

from cli.app import app


def command_tree(typer_app, path=()) -> tuple[list[tuple[str, ...]], list[tuple[str, ...]]]:
    """(leaf commands, groups) of a Typer app, as argument paths."""
    leaves, groups = [], []
    for c in typer_app.registered_commands:
        leaves.append((*path, c.name or c.callback.__name__.replace("_", "-")))
    for g in typer_app.registered_groups:
        groups.append((*path, g.name))
        sub_leaves, sub_groups = command_tree(g.typer_instance, (*path, g.name))
        leaves += sub_leaves
        groups += sub_groups
    return leaves, groups


LEAVES, GROUPS = command_tree(app)


@pytest.fixture(scope="module")
def helps() -> dict[tuple[str, ...], tuple[int, str, str]]:
    """``--help`` of the root, every group and every command (in process: the parsing is the same)."""
    return {p: invoke_hri(*p, "--help") for p in [(), *GROUPS, *LEAVES]}


def test_the_tree_is_what_the_docs_promise() -> None:
    assert {"record", "recordings", "plot"} <= {p[0] for p in LEAVES + GROUPS}
    assert {("recordings", c) for c in ("ls", "info", "import", "export", "recover")} <= set(LEAVES)


def test_root_help_lists_every_command(helps) -> None:
    code, out, err = helps[()]
    assert code == 0, err
    assert "Usage:" in out and "--workspace" in out and "HRI_WORKSPACE" in out
    for name in {p[0] for p in LEAVES + GROUPS}:
        assert re.search(rf"^\W*{re.escape(name)}\s+\S", out, re.MULTILINE), f"`hri --help` does not list {name}"


@pytest.mark.parametrize("group", GROUPS, ids=" ".join)
def test_group_help_lists_its_commands(helps, group) -> None:
    code, out, err = helps[group]
    assert code == 0, err
    for leaf in (p for p in LEAVES if p[:-1] == group):
        assert re.search(rf"^\W*{re.escape(leaf[-1])}\s+\S", out, re.MULTILINE), f"`hri {' '.join(group)} --help` lacks {leaf[-1]}"


@pytest.mark.parametrize("command", LEAVES, ids=" ".join)
def test_command_help_has_an_example(helps, command) -> None:
    code, out, err = helps[command]
    assert code == 0, err
    assert "Example:" in out, f"`hri {' '.join(command)} --help` has no Example:"
    example = out[out.index("Example:"):].split("\n")[0]
    assert f"hri {' '.join(command)}" in example, example


def test_no_arguments_shows_help() -> None:
    code, out, err = run_hri()
    assert code in (0, 2)  # click: 2 for "no command given"
    assert "Usage:" in out + err and "Traceback" not in err


# -- workspace -------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def workspaces(tmp_path_factory) -> dict[str, Path]:
    """Two workspaces with one recording each (and a damaged one in A), and an empty cwd."""
    root = tmp_path_factory.mktemp("ws")
    out = {}
    for name, subject in (("A", "alice"), ("B", "bob")):
        ws = root / name
        write_recording(ws / "recordings" / subject / "20251216T090000Z.mcap", "technaid-5", seconds=2, seed=ord(name),
                        session={"subject": subject, "protocol": f"proto-{name}", "source": "test"})
        out[name] = ws
    data = (out["A"] / "recordings" / "alice" / "20251216T090000Z.mcap").read_bytes()
    (out["A"] / "recordings" / "alice" / "20251216T100000Z.mcap").write_bytes(data[: len(data) // 2])
    out["cwd"] = root / "elsewhere"
    out["cwd"].mkdir()
    return out


def _listed(stdout: str) -> list[str]:
    return re.findall(r"recordings/\S+\.mcap", stdout)


def test_ls_with_workspace_option(workspaces) -> None:
    code, out, err = invoke_hri("--workspace", workspaces["A"], "recordings", "ls", cwd=workspaces["cwd"])
    assert code == 0, err
    assert _listed(out) == ["recordings/alice/20251216T090000Z.mcap", "recordings/alice/20251216T100000Z.mcap"]
    assert "proto-A" in out and "damaged" in out and "bob" not in out


def test_ls_with_environment_variable(workspaces) -> None:
    code, out, err = invoke_hri("recordings", "ls", cwd=workspaces["cwd"], env={"HRI_WORKSPACE": str(workspaces["B"])})
    assert code == 0, err
    assert _listed(out) == ["recordings/bob/20251216T090000Z.mcap"] and "proto-B" in out


def test_option_beats_environment_and_default_is_cwd(workspaces) -> None:
    code, out, err = invoke_hri("-w", workspaces["A"], "recordings", "ls", cwd=workspaces["cwd"],
                             env={"HRI_WORKSPACE": str(workspaces["B"])})
    assert code == 0, err
    assert "alice" in out and "bob" not in out
    code, out, err = invoke_hri("recordings", "ls", cwd=workspaces["B"])
    assert code == 0, err
    assert _listed(out) == ["recordings/bob/20251216T090000Z.mcap"]
    code, out, err = invoke_hri("recordings", "ls", cwd=workspaces["cwd"])
    assert code == 0 and "no recordings under recordings" in out


def test_workspace_that_is_a_file(tmp_path: Path) -> None:
    (tmp_path / "f").write_text("")
    code, _out, err = run_hri("--workspace", tmp_path / "f", "recordings", "ls")
    assert code == 1 and err.strip() == f"hri: error: workspace {tmp_path / 'f'} is not a directory"


@pytest.mark.parametrize("how", ["option", "env"])
def test_import_without_out_writes_into_the_workspace(tmp_path: Path, how: str) -> None:
    ws = tmp_path / "ws"
    n = 30
    rng = np.random.default_rng(1)
    pd.DataFrame({"time": np.arange(n) * 0.04, **{f"torso.acc.{a}": rng.normal(size=n) for a in "xyz"}}).to_csv(tmp_path / "t.csv", index=False)
    (tmp_path / "torso.yaml").write_text("name: torso\nrate_hz: 25\nsites:\n  torso: {acc: xyz}\n")
    args = ["recordings", "import", "t.csv", "--layout", "torso.yaml", "--subject", "S07"]
    if how == "option":
        code, out, err = run_hri("--workspace", ws, *args, cwd=tmp_path)
    else:
        code, out, err = run_hri(*args, cwd=tmp_path, env={"HRI_WORKSPACE": str(ws)})
    assert code == 0, err
    written = Path(out.strip().splitlines()[-1])
    assert written.parent == ws / "recordings" / "S07"
    assert re.fullmatch(r"\d{8}T\d{6}Z(-\d+)?\.mcap", written.name)
    assert written.is_file() and list(tmp_path.glob("*.mcap")) == [] and not (tmp_path / "recordings").exists()
    code, out, err = run_hri("recordings", "ls", cwd=tmp_path, env={"HRI_WORKSPACE": str(ws)})
    assert code == 0 and _listed(out) == [f"recordings/S07/{written.name}"] and "import" in out


def test_every_commands_help_is_paragraphs_for_the_terminal_to_wrap():
    """Docstrings are wrapped at 100 columns in the source; --help gets each paragraph on one line
    (typer keeps line breaks, which broke each line again at the terminal's width)."""
    from cli.app import app

    def callbacks(typer_app):
        yield from (c.callback for c in typer_app.registered_commands)
        for group in typer_app.registered_groups:
            yield from callbacks(group.typer_instance)

    docs = [fn.__doc__ for fn in callbacks(app)]
    assert len(docs) > 20 and all(docs)
    for doc in docs:
        for paragraph in doc.split("\n\n"):
            lines = paragraph.splitlines()
            assert len(lines) == 1 or all(line.startswith("Example:") for line in lines), paragraph
