"""``hri dataset``: build and inspect the SG and DG classifier datasets."""

from __future__ import annotations

from pathlib import Path

import typer
from rich.table import Table

from cli.common import console, known_subject_list, params, progress, say_kept, whole_or_auto, workspace
from pipeline.errors import UserError

app = typer.Typer(help="Build and inspect the classifier datasets.", no_args_is_help=True)


@app.command("build")
def build_cmd(
    subjects: str | None = typer.Option(None, "--subjects", help="Subjects whose recordings to use, comma-separated (default: every subject under recordings/; params.yaml subjects.all is not consulted)."),
    segmentation: str | None = typer.Option(None, "--segmentation", help="oracle (annotated blocks), motion (calibrated segmentation; "
                                            "dataset.segmentation) or order (dynamic blocks labelled by --order, for unannotated recordings)."),
    order: str | None = typer.Option(None, "--order", help="With --segmentation order: the DG labels in the order every recording "
                                     "performs them, e.g. G1,G2,G3; recordings cut into another number of blocks are left out."),
    calibration: Path | None = typer.Option(None, "--calibration", "-c", help="With motion: one calibration JSON for every subject "
                                            "(default: artifacts/calibration/<dataset.calibration>.json; 'own' in params.yaml: each subject's)."),
    sg: str | None = typer.Option(None, "--sg", help="Quantities of the SG vector, in order (eq. 10-11; default: dataset.sg, or acc,gyr when the layout lacks what dataset.sg needs, e.g. an orientation)."),
    dg: str | None = typer.Option(None, "--dg", help="arm_vectors (eq. 12) or channels (raw acc/gyr; default: dataset.dg, or channels when the layout lacks the arm sites and orientations arm_vectors needs)."),
    eta: str | None = typer.Option(None, "--eta", help="DG frames after resampling (eq. 13), or auto (the shortest DG; dataset.eta)."),
    none: bool | None = typer.Option(None, "--none/--no-none", help="Blocks inside the work stretches of recordings with work steps "
                                     "(--protocol shift) as 'none' (not a gesture) samples (dataset.none; motion segmentation only)."),
) -> None:
    """Turn recordings into artifacts/datasets/sg.parquet and dg.parquet.

    Each row is one gesture: its feature vector, label, subject, repetition, source
    recording and sha256, and the block's start and stop. Recordings with work steps
    (hri record --protocol shift) add the blocks of their work as samples labelled none
    (not a gesture), which the live runtime then drops.

    Example: hri dataset build --subjects A,B,C --segmentation oracle --eta 42
    Example: hri dataset build --segmentation motion --calibration artifacts/calibration/experts.json
    Example: hri dataset build --subjects S01,S02 --segmentation order --order G1,G2,G3,G4,G5,G6,G7,G8,G9 --calibration artifacts/calibration/eaai.json
    """
    from pipeline import datasets
    from pipeline.prepare import DatasetOptions, build_datasets, plan_datasets

    ws = workspace()
    names = known_subject_list(subjects, "--subjects", None, ws.subjects(), "under recordings/") if subjects is not None else None
    options = DatasetOptions(names, segmentation, [lb for lb in order.split(",") if lb] if order is not None else None, calibration,
                             sg=[q for q in sg.split(",") if q] if sg else None, dg=dg,
                             eta=None if eta is None else whole_or_auto(eta, "--eta"), none=none)
    plan = plan_datasets(ws, params(), options)
    with progress(transient=True) as bar:
        task = bar.add_task("features", total=len(plan.recordings))
        built = build_datasets(ws, plan, lambda: bar.advance(task))
    for kind, why in built.empty:
        console.print(f"{kind}: no samples ({why}); not written")
    for ds, path in built.written:
        rejects = ds.columns.get("label", []).count(datasets.NONE)
        console.print(f"{ds.kind}: {len(ds.x)} samples x {ds.x.shape[1]} features -> {path}"
                      + (f" ({rejects} of them {datasets.NONE}: blocks of work and transitions)" if rejects else ""))
    if plan.segmentation == "order":
        used = len(set(built.written[0][0].columns["recording"]))
        console.print(f"{used} of {len(plan.recordings)} recordings were cut into exactly {len(plan.order)} dynamic blocks and give samples")
    say_kept(built.kept)


@app.command("import")
def import_cmd(
    path: Path = typer.Argument(..., help="A published feature dataset, e.g. ../shared/datasets/uc2017-static/dataset/SG24_dataset.h5."),
    format: str = typer.Option("uc2017", "--format", help="Its format: uc2017 (Simão et al.'s SG24 HDF5: Predictors, Target, User)."),
    variant: str = typer.Option("all", "--variant", help="Which of its features to keep (uc2017: all, no-position, glove, glove+sincos)."),
) -> None:
    """Import a dataset published as feature vectors (not recordings) as artifacts/datasets/sg.parquet.

    Rows keep their subject (the dataset's user), label and source file with its sha256;
    hri train and hri eval then work on it as on a built dataset.

    Example: hri dataset import ../shared/datasets/uc2017-static/dataset/SG24_dataset.h5 --variant glove
    """
    from pipeline import datasets, uc2017
    from pipeline.artifacts import KINDS, dataset_path
    from pipeline.history import keeping

    if format != "uc2017":
        raise UserError(f"unknown dataset format {format!r} (known: uc2017)")
    if variant not in uc2017.VARIANTS:
        raise UserError(f"--variant must be one of {', '.join(uc2017.VARIANTS)}, got {variant!r}")
    ws = workspace()
    ds = uc2017.features(uc2017.read_uc2017(path), variant)
    with keeping(ws.root, "dataset-import", [dataset_path(ws, k) for k in KINDS]) as kept:
        out = datasets.write(ds, dataset_path(ws, ds.kind))
    console.print(f"{ds.kind}: {len(ds.x)} samples x {ds.x.shape[1]} features of {len(set(ds.columns['subject']))} subjects -> {out}")
    say_kept(kept.line())


@app.command("info")
def info_cmd(path: list[Path] = typer.Argument(None, help="Dataset files (default: artifacts/datasets/sg.parquet and dg.parquet, those there are).")) -> None:
    """Counts per subject and label, feature size and provenance of datasets.

    Example: hri dataset info artifacts/datasets/sg.parquet
    """
    from pipeline import datasets
    from pipeline.artifacts import KINDS, dataset_path

    ws = workspace()
    default = [p for p in (dataset_path(ws, k) for k in KINDS) if p.is_file()]
    for p in path or default or [dataset_path(ws, "sg")]:
        ds = datasets.load(p)
        counts = ds.counts()
        labels = sorted({lb for v in counts.values() for lb in v})
        table = Table("subject", *labels, "total", title=f"{p}: {ds.kind}, {ds.x.shape[1]} features, "
                      f"segmentation {ds.meta['mode']}, eta {ds.meta['eta']}")
        for s, v in counts.items():
            table.add_row(s, *(str(v.get(lb, 0)) for lb in labels), str(sum(v.values())))
        console.print(table)
        console.print(f"recordings: {len(set(ds.columns.get('recording', [])))}")
