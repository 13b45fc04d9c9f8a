"""``hri plot``: figures a person can look at."""

from __future__ import annotations

from pathlib import Path

import typer

from cli.common import echo, workspace

app = typer.Typer(help="Plots a person can look at.", no_args_is_help=True)


@app.command("recording")
def recording(
    path: Path = typer.Argument(..., help="Recording (.mcap)."),
    out: Path | None = typer.Option(None, "--out", "-o", help="PNG to write (default: artifacts/plots/<name>.png)."),
    start: float = typer.Option(0.0, "--start", min=0.0, help="Seconds from the beginning."),
    seconds: float = typer.Option(60.0, "--seconds", min=0.0, help="Length of the window (inf: to the end; "
                                  "step labels that find no room are left out)."),
) -> None:
    """Each site's channels over a window of time, with the protocol steps shaded and labelled.

    Example: hri plot recording recordings/C/20261216T090000Z.mcap --start 30 --seconds 60
    """
    from pipeline.plots.recording import plot_recording
    from pipeline.recording.reader import read_recording

    target = out or workspace().artifacts / "plots" / f"{path.stem}.png"
    echo(plot_recording(read_recording(path), target, start, seconds))


@app.command("segments")
def segments(
    path: Path = typer.Argument(..., help="Recording (.mcap)."),
    calibration: Path | None = typer.Option(None, "--calibration", "-c", help="Calibration JSON (default: the subject's)."),
    out: Path | None = typer.Option(None, "--out", "-o", help="PNG to write (default: artifacts/plots/<name>-segments.png)."),
    start: float = typer.Option(0.0, "--start", help="Seconds from the beginning."),
    seconds: float = typer.Option(60.0, "--seconds", help="Length of the window."),
) -> None:
    """Motion features with thresholds, detected blocks, and the ground truth below.

    Example: hri plot segments recordings/C/20261216T090000Z.mcap --start 20 --seconds 60
    """
    from pipeline.plots import save_figure
    from pipeline.plots.segments import segments_figure
    from pipeline.recording.reader import read_recording
    from pipeline.segmentation.session import segment
    from pipeline.segmentation.store import calibration_path, load_calibration

    ws = workspace()
    rec = read_recording(path)
    cal = load_calibration(calibration or calibration_path(ws, rec.subject))
    table, blocks = segment(rec, cal)
    target = out or ws.artifacts / "plots" / f"{path.stem}-segments.png"
    echo(save_figure(segments_figure(rec, table, blocks, cal, start, seconds), target))


@app.command("dg")
def dg(
    label: str = typer.Option("DG2", "--label", help="Dynamic gesture to draw."),
    subject: str | None = typer.Option(None, "--subject", help="Whose sample (default: the first in the dataset)."),
    dataset: Path | None = typer.Option(None, "--dataset", help="DG dataset (default: artifacts/datasets/dg.parquet)."),
    out: Path | None = typer.Option(None, "--out", "-o", help="PNG to write (default: artifacts/plots/<label>.png)."),
) -> None:
    """A dynamic gesture's arm vectors before and after resampling (the paper's Fig. 11).

    Example: hri plot dg --label DG2 --subject A
    """
    from pipeline import datasets
    from pipeline.artifacts import dataset_path
    from pipeline.errors import UserError
    from pipeline.features.arm import arm_vectors
    from pipeline.features.resample import resample
    from pipeline.features.spec import FeatureSpec
    from pipeline.plots import save_figure
    from pipeline.plots.gestures import dg_figure
    from pipeline.recording.reader import read_recording

    ws = workspace()
    ds = datasets.load(dataset or dataset_path(ws, "dg"))
    rows = [i for i, (lb, s) in enumerate(zip(ds.columns["label"], ds.columns["subject"]))
            if lb == label and (subject is None or s == subject)]
    if not rows:
        raise UserError(f"no {label} sample{' of subject ' + subject if subject else ''} in the dataset")
    i = rows[0]
    rec = read_recording(ds.columns["recording"][i])
    spec = FeatureSpec.from_dict(ds.meta["spec"], "dataset metadata")
    frames = arm_vectors(rec, ds.columns["start_ns"][i], ds.columns["stop_ns"][i], spec)
    names = tuple(spec.dg_names(rec.layout))
    title = f"{label}, subject {ds.columns['subject'][i]}, repetition {ds.columns['repetition'][i]}"
    target = out or ws.artifacts / "plots" / f"{label}.png"
    echo(save_figure(dg_figure(frames, resample(frames, ds.meta["eta"]), names, title), target))
