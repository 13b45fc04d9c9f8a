"""``hri recordings``: list, inspect, import, export and recover sessions."""

from __future__ import annotations

import json
from collections import Counter
from collections.abc import Callable
from pathlib import Path

import typer
from rich.table import Table

from cli.common import console, echo, progress, workspace
from pipeline.errors import UserError

app = typer.Typer(help="List, inspect, import, export and recover recordings.", no_args_is_help=True)


@app.command("ls")
def ls() -> None:
    """List the workspace's recordings: path, subject, protocol, duration, frames, state.

    Reads each file's summary, not its frames, so it is fast on any workspace; duration
    (mm:ss) and frames are what `recordings info` measures. Paths are relative to the current
    directory and never shortened, one recording a line, so they can be copied or piped.

    Example: hri recordings ls
    """
    from pipeline.recording.listing import describe, parts

    ws = workspace()
    paths = ws.all_recordings()
    if not paths:
        console.print(f"no recordings under {ws.recordings}")
        return
    rows = [describe(p) for p in paths]
    part = parts(rows)
    lines = [("recording", "subject", "protocol", "duration", "frames", "state")]
    lines += [(_copyable(r.path), _cell(r.subject), _cell(r.protocol), "-" if r.duration_s is None else _clock(r.duration_s),
               "-" if r.frames is None else str(r.frames), _state(r.state, r.problem, part.get(r.path))) for r in rows]
    widths = [max(len(line[i]) for line in lines) for i in range(5)]
    for line in lines:
        echo("  ".join(cell.ljust(w) for cell, w in zip(line, widths)) + "  " + line[5])
    for r in rows:  # on stderr: the listing itself stays one recording a line for pipes
        if r.state == "unclosed":
            echo(f"{_copyable(r.path)} was never closed (recorder killed, file cut short); to copy what is intact "
                 f"into a closed file: hri recordings recover {_copyable(r.path)} --out NEW.mcap", err=True)


def _copyable(path: Path) -> str:
    """``path`` relative to the current directory, or absolute when it is outside it."""
    real = path.resolve()
    return str(real.relative_to(Path.cwd())) if real.is_relative_to(Path.cwd()) else str(real)


def _cell(text: str) -> str:
    """Text from a file as one column: its whitespace runs (tabs, newlines) one space; '-' if empty."""
    return " ".join(text.split()) or "-"


def _clock(seconds: float) -> str:
    """mm:ss, or h:mm:ss from an hour on, to the nearest second."""
    minutes, s = divmod(round(seconds), 60)
    h, m = divmod(minutes, 60)
    return f"{h}:{m:02d}:{s:02d}" if h else f"{m:02d}:{s:02d}"


def _state(state: str, problem: str, part: int | None) -> str:
    """What the listing says of a file: ok or damaged, and which part of a resumed session it is."""
    from pipeline.errors import clip

    said = {"ok": "ok", "unclosed": "damaged: never closed (hri recordings recover)"}.get(state, f"damaged: {clip(problem, 120)}")
    return said + (f", part {part} (resumed)" if part else "")


@app.command("info")
def info(
    path: Path = typer.Argument(..., help="Recording (.mcap)."),
    as_json: bool = typer.Option(False, "--json", help="Print the summary as JSON."),
) -> None:
    """Summarise a recording: subject, source, layout, rates, faults, annotations.

    Reports duration, frames and measured rate per site, dropped, out-of-order and
    duplicate frames, and annotation counts by kind and label.

    Example: hri recordings info recordings/C/20261216T090000Z.mcap --json
    """
    from pipeline.recording.reader import read_recording
    from pipeline.recording.stats import summarize

    s = summarize(read_recording(path))
    if as_json:
        echo(json.dumps(s, indent=2))
        return
    console.print(s["path"], style="bold")
    console.print(f"subject {s['subject']}  protocol {s['protocol']}  source {s['source']}  "
                  f"layout {s['layout']}  duration {s['duration_s']:.1f} s  uwb fixes {s['uwb_fixes']}")
    table = Table("site", "frames", "rate Hz", "dropped", "out of order", "duplicates")
    for site, q in s["sites"].items():
        table.add_row(site, str(q["frames"]), str(q["rate_hz"]), str(q["dropped"]), str(q["out_of_order"]), str(q["duplicates"]))
    console.print(table)
    ann = Table("kind", "count", "labels")
    for kind, n in s["annotations"]["by_kind"].items():
        labels = s["annotations"]["by_label"][kind]
        ann.add_row(kind, str(n), ", ".join(f"{k}x{v}" for k, v in list(labels.items())[:12]) + (" ..." if len(labels) > 12 else ""))
    console.print(ann)


@app.command("import")
def import_(
    data: list[Path] = typer.Argument(..., help="Tables: .csv or .parquet with 'time' (s) and <site>.<quantity>.<axis> columns, "
                                      "or a device's own CSV that the layout's table section describes. Several: one recording each."),
    layout: str = typer.Option(..., "--layout", "-l", help="Layout YAML path or built-in name (technaid-5)."),
    subject: str = typer.Option(..., "--subject", "-s", help="Subject id (letters, digits, '_' and '-'), or a template filled "
                                "from the table's name, e.g. 'S{s:0>2}' (fields as for --annotations)."),
    match: str | None = typer.Option(None, "--match", help="Regular expression searched in each table's file name; its named "
                                     "groups are template fields, e.g. 'subject(?P<s>\\d+)_' gives {s}."),
    annotations: str | None = typer.Option(None, "--annotations", "-a", help="Table start,stop,label[,kind,repetition] in seconds. "
                                           "A plain path is for one table; with several, a template pairs each table with its own: "
                                           "{stem} (the table's file name without suffix), {name} (its file name) and --match's "
                                           "groups, e.g. 'labels/{stem}.csv'. Every pair is checked first: if a table's file is "
                                           "missing, nothing is imported."),
    out: Path | None = typer.Option(None, "--out", "-o", help="New recording (one table only; default: recordings/<subject>/<time>.mcap)."),
) -> None:
    """Import tables recorded by another system into hri recordings.

    One table: prints one line per data finding first (NaN/Inf, saturated, frozen, out-of-order,
    duplicate, gap, missing site: pipeline/recording/quality.py) with its rows and times.
    Several tables, all in one process, become recordings/<subject>/<table name>.mcap each: one
    line per table counts its findings by kind, a last line totals them (import a table alone to
    list them). A table whose recording exists is skipped (recordings are never overwritten), so
    a batch can be rerun. Subjects, annotations and recording names of all tables are checked
    before anything is written.

    Example: hri recordings import wrist.csv --layout my-wrist.yaml --subject S01 --annotations labels.csv
    Example: hri recordings import ../shared/datasets/eaai-inertial-gestures/*.csv --layout layouts/eaai.yaml --match 'subject(?P<s>\\d+)_' --subject 'S{s:0>2}'
    Example: hri recordings import raw/*.csv --layout my-wrist.yaml --match '^(?P<s>S\\d+)_' --subject '{s}' --annotations 'labels/{stem}.csv'
    """
    from pipeline.layout import load_layout
    from pipeline.recording.batch import plan
    from pipeline.recording.importer import import_recording

    lay = load_layout(layout)
    ws = workspace()
    batch = plan(data, ws, subject, match, annotations, out)
    if len(data) == 1:
        one = batch.todo[0]
        frames, notes = import_recording(one.table, lay, one.subject, one.target, one.annotations, _listed(one.table, console))
        console.print(f"imported {frames} frames x {len(lay.sites)} sites, {notes} annotations")
        echo(one.target)
        return
    found: list[Counter[str]] = []
    frames = notes = 0
    with progress(transient=True) as bar:
        task = bar.add_task("import", total=len(batch.todo))
        for item in batch.todo:
            bar.update(task, description=item.table.name)
            n, k = import_recording(item.table, lay, item.subject, item.target, item.annotations, _counted(item.table, bar.console, found))
            frames, notes = frames + n, notes + k
            echo(item.target)
            bar.advance(task)
    console.print(_batch_line(len(batch.todo), frames, notes, len(batch.skipped), found, ws.recordings), soft_wrap=True)


def _listed(table: Path, out) -> Callable[[list], None]:
    """One warning line per finding (``quality.report``): what one table's import prints."""
    from pipeline.recording.quality import report

    def tell(findings: list) -> None:
        for line in report(findings):
            out.print(f"warning: {table.name}: {line}", markup=False, highlight=False, soft_wrap=True)
    return tell


def _counted(table: Path, out, found: list[Counter[str]]) -> Callable[[list], None]:
    """One warning line of counts by kind for a table with findings, the counts kept in ``found``."""
    from pipeline.recording.quality import counts, summary

    def tell(findings: list) -> None:
        found.append(counts(findings))
        if found[-1]:
            out.print(f"warning: {table.name}: {summary(found[-1])}", markup=False, highlight=False, soft_wrap=True)
    return tell


def _batch_line(done: int, frames: int, notes: int, skipped: int, found: list[Counter[str]], where: Path) -> str:
    """The batch's last line: what was imported and skipped, and its findings in total."""
    from pipeline.recording.quality import summary

    line = f"imported {done} tables" + (f" ({frames} frames, {notes} annotations)" if done else "") + f" into {where}"
    if skipped:
        line += f"; {skipped} were imported before (skipped)"
    flagged = [c for c in found if c]
    if flagged:
        line += f"; findings in {len(flagged)} of them: {summary(sum(flagged, Counter()))} (import one alone to list their rows)"
    return line


@app.command("export")
def export(
    recording: Path = typer.Argument(..., help="Recording (.mcap)."),
    out: Path = typer.Option(..., "--out", "-o", help="Table to write: .csv or .parquet (must not exist)."),
    annotations: Path | None = typer.Option(None, "--annotations", "-a", help="Also write the annotations to this .csv/.parquet."),
) -> None:
    """Export a recording to the table format of `import`, in the layout's units.

    Example: hri recordings export recordings/C/20261216T090000Z.mcap --out C.parquet --annotations C-labels.csv
    """
    from pipeline.recording import tables
    from pipeline.recording.reader import read_recording

    for target, option in ((out, "--out"), (annotations, "--annotations")):  # before writing anything
        if target is not None and target.exists():
            raise UserError(f"{target} exists; choose another {option}")
    if annotations is not None and annotations.resolve() == out.resolve():
        raise UserError(f"--annotations {annotations} is the file of --out; choose another --annotations")
    rec = read_recording(recording)
    tables.write_table(tables.recording_table(rec), out)
    if annotations:
        tables.write_table(tables.annotation_table(rec), annotations, "--annotations")
    echo(out)


@app.command("recover")
def recover_(
    broken: Path = typer.Argument(..., help="Truncated or damaged recording; it is only read."),
    out: Path = typer.Option(..., "--out", "-o", help="New file for what is intact."),
) -> None:
    """Salvage every intact chunk of a truncated or damaged recording into a new file.

    Example: hri recordings recover recordings/C/20261216T090000Z.mcap --out C-recovered.mcap
    """
    from pipeline.recording.recover import recover

    r = recover(broken, out)
    state = "closed cleanly" if r.was_complete and not r.problems else "damaged"
    console.print(f"{broken}: {state}; kept {r.chunks} chunks, {r.messages} messages")
    for offset, why in r.problems:
        console.print(f"  skipped damage at byte {offset}: {why}")
    echo(out)
