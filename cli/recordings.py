"""``hri recordings``: list, inspect, import, export and recover sessions."""

from __future__ import annotations

import json
import re
from pathlib import Path

import typer
from rich.table import Table

from cli.common import console, echo, progress, workspace
from pipeline.errors import UserError
from pipeline.workspace import check_subject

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
                                "from --match, e.g. 'S{s:0>2}'."),
    match: str | None = typer.Option(None, "--match", help="Regular expression searched in each table's file name; its named "
                                     "groups fill the --subject template, e.g. 'subject(?P<s>\\d+)_'."),
    annotations: Path | None = typer.Option(None, "--annotations", "-a", help="Table start,stop,label[,kind,repetition] in seconds (one table only)."),
    out: Path | None = typer.Option(None, "--out", "-o", help="New recording (one table only; default: recordings/<subject>/<time>.mcap)."),
) -> None:
    """Import tables recorded by another system into hri recordings.

    Prints one line per data finding first (NaN/Inf, saturated, frozen, out-of-order,
    duplicate, gap, missing site: pipeline/recording/quality.py) with its rows and times.
    Several tables become recordings/<subject>/<table name>.mcap each; a table whose
    recording exists is skipped (recordings are never overwritten), so a batch can be rerun.

    Example: hri recordings import wrist.csv --layout my-wrist.yaml --subject S01 --annotations labels.csv
    Example: hri recordings import ../shared/datasets/eaai-inertial-gestures/*.csv --layout layouts/eaai.yaml --match 'subject(?P<s>\\d+)_' --subject 'S{s:0>2}'
    """
    from pipeline.layout import load_layout

    lay = load_layout(layout)
    if len(data) > 1 and (out or annotations):
        raise UserError("--out and --annotations take one table; several tables are named after themselves")
    pattern = _pattern(match)
    ws = workspace()
    if len(data) == 1:
        who = check_subject(_subject(subject, pattern, data[0]))
        _import_one(data[0], lay, who, annotations, out or ws.new_recording(who), console)
        return
    done = skipped = 0
    with progress(transient=True) as bar:
        task = bar.add_task("import", total=len(data))
        for table_path in data:
            who = check_subject(_subject(subject, pattern, table_path))
            target = ws.subject_folder(who) / f"{table_path.stem}.mcap"
            if target.exists():
                skipped += 1
            else:
                _import_one(table_path, lay, who, None, target, bar.console)
                done += 1
            bar.advance(task)
    console.print(f"imported {done} tables into {ws.recordings}" + (f"; {skipped} were imported before (skipped)" if skipped else ""))


def _pattern(match: str | None) -> re.Pattern | None:
    try:
        return re.compile(match) if match else None
    except re.error as exc:
        raise UserError(f"--match: not a regular expression ({exc})") from None


def _subject(template: str, pattern: re.Pattern | None, path: Path) -> str:
    """The subject id for one table: the template, filled from the named groups of ``pattern`` in its name."""
    if pattern is None:
        return template
    found = pattern.search(path.name)
    if found is None:
        raise UserError(f"{path.name}: --match {pattern.pattern!r} does not match the file name")
    try:
        return template.format(**found.groupdict())
    except (KeyError, IndexError, ValueError) as exc:
        raise UserError(f"--subject {template!r}: cannot fill it from --match's groups {sorted(found.groupdict())} ({exc})") from None


def _import_one(data: Path, lay, subject: str, annotations: Path | None, target: Path, out) -> None:
    from pipeline.recording.importer import import_recording

    frames, notes = import_recording(data, lay, subject, target, annotations, lambda line: out.print(
        f"warning: {data.name}: {line}", markup=False, highlight=False, soft_wrap=True))
    out.print(f"imported {frames} frames x {len(lay.sites)} sites, {notes} annotations")
    echo(target)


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
