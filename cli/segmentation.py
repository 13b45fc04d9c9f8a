"""``hri calibrate``, ``hri segment`` and ``hri eval segmentation``: segmentation by motion."""

from __future__ import annotations

from pathlib import Path

import typer

from cli.common import console, echo, frame_range, known_subject_list, params, progress, report, say_kept, workspace
from pipeline.errors import UserError
from pipeline.workspace import check_subject


def calibrate_cmd(
    subject: str = typer.Option(..., "--subject", "-s", help="Whose thresholds (also the output name)."),
    recording: list[Path] = typer.Option(None, "--recording", "-r", help="Recording(s) with calibration blocks (default: the subject's newest)."),
    pooled: str | None = typer.Option(None, "--from", help="Pool the newest calibration blocks of these subjects, e.g. A,B "
                                      "(the paper's shared calibration; --subject names the result). Default: the subject's own, "
                                      "and for params.yaml's dataset.calibration name (experts) its subjects.experts."),
    blocks: int | None = typer.Option(None, "--blocks", min=1, help="Recordings without calibration blocks: find the thresholds that "
                                      "segment each into this many dynamic blocks (block-count fitness; --from then takes every "
                                      "recording of those subjects)."),
    w_range: str | None = typer.Option(None, "--w-range", help="With --blocks: calibrate the window too, within LOW:HIGH frames."),
    min_dynamic_s: float = typer.Option(0.0, "--min-dynamic-s", min=0.0, help="With --blocks: dynamic blocks shorter than this are not counted."),
    plot: bool = typer.Option(False, "--plot", help="Also write the GA convergence curve (PNG)."),
    w: int | None = typer.Option(None, "--w", min=1, help="Sliding window, frames (eq. 1; default: params.yaml segmentation.w)."),
    k_s: float | None = typer.Option(None, "--k-s", min=0.0, help="Threshold sensitivity (eq. 3; segmentation.k_s)."),
    population: int | None = typer.Option(None, "--population", min=2, help="GA population (segmentation.ga.population)."),
    mutation: float | None = typer.Option(None, "--mutation", min=0.0, max=1.0, help="GA per-gene mutation probability (segmentation.ga.mutation)."),
    generations: int | None = typer.Option(None, "--generations", min=1, help="GA generations (segmentation.ga.generations)."),
    seed: int | None = typer.Option(None, "--seed", help="GA seed (segmentation.ga.seed)."),
) -> None:
    """Find the subject's motion thresholds t0 with the GA on the calibration blocks.

    Writes artifacts/calibration/<subject>.json (thresholds, w, k_s, GA parameters, best
    fitness per generation, the recordings and their sha256). The paper's fitness is the
    error on a static and a slow-motion calibration block; for recordings that have none
    but a known number of gestures each, --blocks N scores how many are cut into N.

    Example: hri calibrate --subject C --plot
    Example: hri calibrate --subject experts --from A,B
    Example: hri calibrate --subject eaai --from S01,S02,S03,S04,S05 --blocks 9 --w-range 20:100
    """
    from pipeline.prepare import calibration_owners, make_calibration, motion_params

    ws = workspace()
    check_subject(subject)
    if recording and pooled:
        raise UserError("give either --recording or --from, not both")
    if blocks is None and (w_range or min_dynamic_s):
        raise UserError("--w-range and --min-dynamic-s go with --blocks (the block-count fitness)")
    p = params()
    if pooled:
        owners = known_subject_list(pooled, "--from", None, ws.subjects(), "under recordings/")
    else:
        owners = [subject] if recording else calibration_owners(p, subject)
    motion = motion_params(p, w, k_s, population, mutation, generations, seed, min_dynamic_s)
    cal, out, kept = make_calibration(ws, subject, motion, owners, recording or (), blocks,
                                      frame_range(w_range, "--w-range") if w_range else None, plot)
    what = "calibration error" if blocks is None else f"recordings not cut into {blocks} blocks"
    console.print(f"subject {subject}: {len(cal.features)} features, {what} {100 * cal.error:.1f} % after "
                  f"{motion.generations} generations (best fitness at first {100 * cal.history[0]:.1f} %), w = {cal.params.w}")
    for name, value in zip(cal.features, cal.thresholds):
        console.print(f"  {name:<24} t0 = {value:.4f}")
    if plot:
        console.print(out.with_suffix(".png"))
    say_kept(kept)
    echo(out)


def segment_cmd(
    recordings: list[Path] = typer.Argument(None, help="Recordings (default: every recording in the workspace)."),
    calibration: Path | None = typer.Option(None, "--calibration", "-c", help="Calibration JSON (default: the recording subject's, "
                                            "else the shared artifacts/calibration/<dataset.calibration>.json, the experts')."),
) -> None:
    """Segment recordings into static and dynamic blocks; one Parquet table per recording.

    Writes artifacts/segments/<subject>/<recording>.parquet with recording, start/stop in
    frames and seconds, the live detection time of each block's end, and its kind. Each
    line names the calibration used.

    Example: hri segment recordings/C/20261216T090000Z.mcap --calibration artifacts/calibration/A.json
    """
    from pipeline.history import keeping
    from pipeline.segmentation.store import segment_recordings

    ws = workspace()
    paths = recordings or ws.all_recordings()
    if not paths:
        raise UserError(f"no recordings under {ws.recordings}")
    with progress(transient=True) as bar, keeping(ws.root, "segment") as kept:  # each recording's line stays; an error is then the last line
        task = bar.add_task("segment", total=len(paths))
        for done in segment_recordings(ws, paths, calibration, params().get("dataset.calibration"), kept):
            why = "" if done.own else f", as {done.subject} has no calibration of their own"
            bar.console.print(f"{done.path}: {done.dynamic} dynamic, {done.static} static blocks with {done.calibration}{why} -> {done.out}")
            bar.advance(task)
    say_kept(kept.line())


def eval_segmentation(
    subjects: str | None = typer.Option(None, "--subjects", help="Subjects to judge, comma-separated (default: params.yaml subjects.all)."),
    experts: str | None = typer.Option(None, "--experts", help="Whose calibration data the shared models use (subjects.experts; the paper: A,B)."),
    w: int | None = typer.Option(None, "--w", min=1, help="Sliding window, frames (segmentation.w)."),
    k_s: float | None = typer.Option(None, "--k-s", help="Threshold sensitivity (segmentation.k_s)."),
    tolerance: int | None = typer.Option(None, "--tolerance", help="Overlaps shorter than this many frames are boundary jitter (segmentation.tolerance)."),
    seed: int | None = typer.Option(None, "--seed", help="Seed of the GA and the baselines (segmentation.ga.seed)."),
) -> None:
    """Reproduce Table 1: unsupervised vs ANN vs LSTM segmentation error per subject.

    Each subject needs a recording with calibration and composed steps (protocol
    segmentation or full). Writes artifacts/reports/segmentation.{md,json} and the
    window-size sweep as segmentation-sweep.png.

    Example: hri eval segmentation --subjects A,B,C,D,E,F,G --experts A,B
    """
    from pipeline.history import keeping
    from pipeline.prepare import motion_params
    from pipeline.recording.select import newest_with
    from pipeline.segmentation.evaluation import report_outputs, steps, table1, write_reports

    ws, p = workspace(), params()
    recorded = ws.subjects()
    names = known_subject_list(subjects, "--subjects", "subjects.all", recorded, "under recordings/")
    experts_list = known_subject_list(experts, "--experts", "subjects.experts", recorded, "under recordings/")
    sessions = {s: newest_with(ws, s, {"calibration-static", "calibration-motion", "composed"}) for s in names}
    motion = motion_params(p, w=w, k_s=k_s, seed=seed)
    with progress(transient=True) as bar:
        task = bar.add_task("Table 1", total=steps(len(names)))
        result = table1(sessions, experts_list, motion, tolerance=p.pick(tolerance, "segmentation.tolerance"),
                        on_progress=lambda: bar.advance(task))
    result["recordings"] = {s: str(r.path) for s, r in sessions.items()}
    folder = ws.artifacts / "reports"
    with keeping(ws.root, "eval-segmentation", report_outputs(folder)) as kept:
        text, md = write_reports(result, folder)
    report(text)
    say_kept(kept.line())
    echo(md)
