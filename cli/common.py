"""What every command shares: the workspace option, the console, option parsing, progress bars."""

from __future__ import annotations

from pathlib import Path

import typer
from rich.console import Console
from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn, TimeRemainingColumn

from pipeline.errors import UserError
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


def frame_range(text: str, option: str) -> tuple[int, int]:
    """An option's ``LOW:HIGH`` in whole frames."""
    try:
        low, high = (int(v) for v in text.split(":"))
    except ValueError:
        raise UserError(f"{option} takes LOW:HIGH in whole frames, e.g. 20:100; got {text!r}") from None
    return low, high


def whole_or_auto(text: str, option: str) -> int | str:
    """An option's whole number, or ``auto``."""
    if text == "auto":
        return text
    try:
        return int(text)
    except ValueError:
        raise UserError(f"{option} must be a whole number or auto, got {text!r}") from None


def progress(transient: bool = False) -> Progress:
    return Progress(TextColumn("{task.description}"), BarColumn(), MofNCompleteColumn(),
                    TimeElapsedColumn(), TimeRemainingColumn(), console=err_console, transient=transient)
