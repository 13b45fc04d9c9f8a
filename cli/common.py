"""What every command shares: the workspace option, the consoles, option parsing, progress bars.

Text that hri prints may come from a file, a bundle or the network (labels, protocol names,
topics, robot replies). So nothing printed is read as markup or emoji codes, and control
characters (ESC, BEL, CR...) are removed on the way out: :class:`_Console` does both for every
string it prints, :func:`echo` for plain lines. Styles come from ``style=`` and
:class:`~rich.text.Text` of hri's own words, never from the text.
"""

from __future__ import annotations

import re
import sys
from collections.abc import Iterable
from pathlib import Path

import typer
from rich.console import Console
from rich.progress import BarColumn, MofNCompleteColumn, Progress, ProgressColumn, Task, TimeElapsedColumn, TimeRemainingColumn
from rich.text import Text

from pipeline.errors import UserError
from pipeline.params import Params
from pipeline.workspace import Workspace, check_subject, known_subjects

#: C0 controls but tab and newline, DEL, C1 controls: what a terminal would act on.
_CONTROL = re.compile("[\x00-\x08\x0b-\x1f\x7f-\x9f]")


def shown(text: object) -> str:
    """``text`` with its control characters removed (tab and newline kept): safe on a terminal."""
    return _CONTROL.sub("", str(text))


class _Console(Console):
    """A rich console that prints strings literally: no markup, no emoji codes, no control characters."""

    def render_str(self, text: str, **kwargs) -> Text:
        return super().render_str(shown(text), **{**kwargs, "markup": False, "emoji": False})


def echo(text: object, err: bool = False) -> None:
    """One plain line to stdout (or stderr): a path, JSON, a report for pipes and files; ``shown``."""
    print(shown(text), file=sys.stderr if err else sys.stdout)


def report(markdown: str) -> None:
    """A Markdown report on stdout: on a terminal rendered by rich (headings, lists, pipe tables;
    the reports' ``<sub>`` intervals dim), to a pipe or file the Markdown as it is."""
    if not console.is_terminal:
        echo(markdown)
        return
    from rich.markdown import Markdown  # markdown-it: imported only when a report is shown
    from rich.theme import Theme

    # rich's Markdown styles <kbd> and drops other inline HTML, so the intervals go as <kbd>, shown dim
    text = shown(markdown).replace("<sub>", "<kbd>").replace("</sub>", "</kbd>")
    with console.use_theme(Theme({"markdown.kbd": "dim"})):
        console.print(Markdown(text, hyperlinks=False))


console = _Console()
err_console = _Console(stderr=True)

WorkspaceOption = typer.Option(None, "--workspace", "-w", envvar="HRI_WORKSPACE",
                               help="Root holding recordings/ and artifacts/ (default: current directory).")


class State:
    workspace: Path | None = None


def workspace() -> Workspace:
    return Workspace.resolve(State.workspace)


def params() -> Params:
    """The workspace's params.yaml over the defaults (pipeline/params.py)."""
    return Params.load(workspace().root)


#: The lists that, in a workspace without params.yaml that holds none of their default subjects
#: (the paper's A..G), stand for every subject there is: ``hri record --subject H`` then ``hri train``.
EVERYONE_BY_DEFAULT = ("subjects.train", "subjects.all")


def known_subject_list(option: str | None, flag: str, key: str | None, present: Iterable[str], holding: str) -> list[str]:
    """The subject ids of a comma-separated option, else of params.yaml's list ``key``, each checked
    against the subjects the workspace holds (:func:`~pipeline.workspace.known_subjects`): a
    mistyped or empty one is one line, before anything runs."""
    present = sorted(set(present))
    if option is None and key is not None:
        p = params()
        if p.source == "defaults" and key in EVERYONE_BY_DEFAULT and present and not set(p.get(key)) & set(present):
            console.print(f"{flag}: {', '.join(present)}, every subject {holding} (no params.yaml names {key})", soft_wrap=True)
            return present
        return known_subjects(p.get(key), present, f"params.yaml {key}", holding)
    return known_subjects([check_subject(s) for s in (option or "").split(",") if s], present, flag, holding)


def say_kept(line: str | None) -> None:
    """What a command replaced and where the previous run is kept (:meth:`~pipeline.history.Kept.line`), if anything was."""
    if line:
        console.print(line, soft_wrap=True)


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


class _Description(ProgressColumn):
    """A task's description, printed literally: it may hold a protocol's name or step labels."""

    def render(self, task: Task) -> Text:
        return Text(shown(task.description))


def progress(transient: bool = False) -> Progress:
    return Progress(_Description(), BarColumn(), MofNCompleteColumn(),
                    TimeElapsedColumn(), TimeRemainingColumn(), console=err_console, transient=transient)
