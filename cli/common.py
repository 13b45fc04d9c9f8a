"""What every command shares: the workspace option, the console, progress bars."""

from __future__ import annotations

from pathlib import Path

import typer
from rich.console import Console
from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn, TimeRemainingColumn

from pipeline.params import Params
from pipeline.workspace import Workspace, check_subject

console = Console()
err_console = Console(stderr=True)

WorkspaceOption = typer.Option(None, "--workspace", "-w", envvar="HRI_WORKSPACE",
                               help="Root holding recordings/ and artifacts/ (default: current directory).")


class State:
    workspace: Path | None = None


def workspace() -> Workspace:
    return Workspace.resolve(State.workspace)


def params() -> Params:
    """The workspace's params.yaml over the defaults (pipeline/params.py)."""
    return Params.load(workspace().root)


def subject_list(option: str | None, key: str | None = None) -> list[str]:
    """Checked subject ids from a comma-separated option, else params.yaml's list ``key``."""
    if option is None and key is not None:
        return params().get(key)
    return [check_subject(s) for s in (option or "").split(",") if s]


def progress(transient: bool = False) -> Progress:
    return Progress(TextColumn("{task.description}"), BarColumn(), MofNCompleteColumn(),
                    TimeElapsedColumn(), TimeRemainingColumn(), console=err_console, transient=transient)
