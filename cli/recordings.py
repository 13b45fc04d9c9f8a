"""``hri recordings``: list, inspect, import, export and recover sessions."""

from __future__ import annotations

import json
from pathlib import Path

import typer
from rich.table import Table

from cli.common import console, workspace
from pipeline.errors import UserError
from pipeline.layout import load_layout
from pipeline.recording import quality, tables
from pipeline.recording.reader import read_recording
from pipeline.recording.recover import recover
from pipeline.recording.stats import summarize
from pipeline.recording.writer import RecordingWriter
from pipeline.workspace import check_subject

app = typer.Typer(help="List, inspect, import, export and recover recordings.", no_args_is_help=True)


@app.command("ls")
def ls() -> None:
    """List the workspace's recordings with subject, protocol and duration.

    Example: hri recordings ls
    """
    ws = workspace()
    paths = ws.all_recordings()
    if not paths:
        console.print(f"no recordings under {ws.recordings}")
        return
    table = Table("recording", "subject", "protocol", "duration", "frames", "status")
    for path in paths:
        try:
            info = summarize(read_recording(path))
            frames = max((s["frames"] for s in info["sites"].values()), default=0)
            table.add_row(str(path.relative_to(ws.root)), info["subject"], info["protocol"],
                          f"{info['duration_s']:.0f} s", str(frames), "ok")
        except UserError as exc:
            table.add_row(str(path.relative_to(ws.root)), "", "", "", "", f"[red]damaged[/red]: {str(exc).split(';')[0].split(': ', 1)[-1]}")
    console.print(table)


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
    s = summarize(read_recording(path))
    if as_json:
        print(json.dumps(s, indent=2))
        return
    console.print(f"[bold]{s['path']}[/bold]\nsubject {s['subject']}  protocol {s['protocol']}  source {s['source']}  "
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
    data: Path = typer.Argument(..., help="Table: .csv or .parquet with 'time' (s) and <site>.<quantity>.<axis> columns."),
    layout: str = typer.Option(..., "--layout", "-l", help="Layout YAML path or built-in name (technaid-5)."),
    subject: str = typer.Option(..., "--subject", "-s", help="Subject id (letters, digits, '_' and '-')."),
    annotations: Path | None = typer.Option(None, "--annotations", "-a", help="Table start,stop,label[,kind,repetition] in seconds."),
    out: Path | None = typer.Option(None, "--out", "-o", help="New recording (default: recordings/<subject>/<time>.mcap)."),
) -> None:
    """Import a table recorded by another system into an hri recording.

    Prints one line per data finding first (NaN/Inf, saturated, frozen, out-of-order,
    duplicate, gap, missing site: pipeline/recording/quality.py) with its rows and times.

    Example: hri recordings import wrist.csv --layout layouts/eaai.yaml --subject S01 --annotations labels.csv
    """
    check_subject(subject)
    lay = load_layout(layout)
    table = tables.read_table(data)
    for line in quality.report(quality.check_table(*table, lay)):
        console.print(f"warning: {data.name}: {line}", markup=False, highlight=False, soft_wrap=True)
    batch = tables.import_table(data, lay, table)
    stamps = [b.stamp_ns for b in batch.imu]
    ann = tables.import_annotations(annotations, int(stamps[0][0]), int(stamps[0][-1])) if annotations else ()
    target = out or workspace().new_recording(subject)
    with RecordingWriter(target, lay, {"subject": subject, "protocol": "import", "source": f"table:{data.name}"}) as w:
        w.write(batch)
        for a in ann:
            w.annotate(a)
    console.print(f"imported {len(stamps[0])} frames x {len(lay.sites)} sites, {len(ann)} annotations")
    print(target)


@app.command("export")
def export(
    recording: Path = typer.Argument(..., help="Recording (.mcap)."),
    out: Path = typer.Option(..., "--out", "-o", help="Table to write: .csv or .parquet (must not exist)."),
    annotations: Path | None = typer.Option(None, "--annotations", "-a", help="Also write the annotations to this .csv/.parquet."),
) -> None:
    """Export a recording to the table format of `import`, in the layout's units.

    Example: hri recordings export recordings/C/20261216T090000Z.mcap --out C.parquet --annotations C-labels.csv
    """
    for target, option in ((out, "--out"), (annotations, "--annotations")):  # before writing anything
        if target is not None and target.exists():
            raise UserError(f"{target} exists; choose another {option}")
    rec = read_recording(recording)
    tables.write_table(tables.recording_table(rec), out)
    if annotations:
        tables.write_table(tables.annotation_table(rec), annotations)
    print(out)


@app.command("recover")
def recover_(
    broken: Path = typer.Argument(..., help="Truncated or damaged recording; it is only read."),
    out: Path = typer.Option(..., "--out", "-o", help="New file for what is intact."),
) -> None:
    """Salvage every intact chunk of a truncated or damaged recording into a new file.

    Example: hri recordings recover recordings/C/20261216T090000Z.mcap --out C-recovered.mcap
    """
    r = recover(broken, out)
    state = "closed cleanly" if r.was_complete and not r.problems else "damaged"
    console.print(f"{broken}: {state}; kept {r.chunks} chunks, {r.messages} messages")
    for offset, why in r.problems:
        console.print(f"  skipped damage at byte {offset}: {why}")
    print(out)
