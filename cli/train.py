"""``hri train`` and ``hri eval``: the SG and DG classifiers (paper section 4.4, Table 2)."""

from __future__ import annotations

import numpy as np
import typer

from cli.common import console, params, progress, subject_list, workspace
from pipeline.errors import UserError
from pipeline.workspace import Workspace


def train_params(optimizer: str | None, seed: int | None):
    """The classifiers' knobs: these options, else params.yaml's train section."""
    from pipeline.params import hidden
    from pipeline.training import TrainParams

    p = params()
    return TrainParams(sg_hidden=hidden(p.get("train.sg.hidden")), dg_hidden=hidden(p.get("train.dg.hidden")),
                       optimizer=p.pick(optimizer, "train.optimizer"), patience=p.get("train.patience"),
                       validation=p.get("train.validation"), max_iter=p.get("train.max_iter"), seed=p.pick(seed, "train.seed"))


def _calibration_names(ds) -> dict[str, str]:
    """Whose calibration segmented each subject's rows (the dataset's ``calibration`` column)."""
    return dict(zip(ds.columns.get("subject", []), ds.columns.get("calibration", [])))


def _dataset_calibrations(ws: Workspace, ds) -> dict:
    """Each subject's calibration the dataset was segmented with."""
    from cli.segmentation import calibration_path, load_calibration

    return {s: load_calibration(calibration_path(ws, name)) for s, name in _calibration_names(ds).items()}


def dataset_calibration_path(ws: Workspace, ds):
    """The calibration the dataset was segmented with (the first name, if several), else
    params.yaml's dataset.calibration; None if that file does not exist."""
    from cli.segmentation import calibration_path

    names = sorted(set(_calibration_names(ds).values())) or [params().get("dataset.calibration")]
    path = calibration_path(ws, names[0])
    return path if path.is_file() else None


def _datasets(ws: Workspace) -> dict:
    """The workspace's datasets by kind: sg and dg, or the one there is (imported or order-labelled data)."""
    from pipeline import datasets

    folder = ws.artifacts / "datasets"
    found = {kind: datasets.load(folder / f"{kind}.parquet") for kind in ("sg", "dg") if (folder / f"{kind}.parquet").is_file()}
    if not found:
        raise UserError(f"no datasets in {folder} (run hri dataset build or hri dataset import)")
    return found


def train_cmd(
    subjects: str | None = typer.Option(None, "--subjects", help="Whose samples to train on (default: params.yaml subjects.train; the paper: A,B)."),
    model: str = typer.Option("all", "--model", help="mlp, svm, all (both), or cnn (DG datasets only)."),
    optimizer: str | None = typer.Option(None, "--optimizer", help="scg (Moller's scaled conjugate gradient, as the paper) or adam (train.optimizer)."),
    seed: int | None = typer.Option(None, "--seed", help="Seed of the initial weights, the validation split and the SVM (train.seed)."),
) -> None:
    """Train the SG (30-50-8) and DG (504-20-4) classifiers and store them in artifacts/models/.

    MLPs are stored as torch state dicts, SVMs as ONNX, scalers and the training record
    (curves, timings, dataset sha256) as JSON.

    Example: hri train --subjects A,B --model all --seed 0
    """
    from pipeline.fileio import sha256_file
    from pipeline.models import store
    from pipeline.training import METHODS, STORABLE, fit_head, labels, select

    ws = workspace()
    methods = METHODS if model == "all" else (model,)
    if any(m not in STORABLE for m in methods):
        raise UserError(f"--model must be {', '.join(STORABLE)} or all, got {model!r}")
    names = subject_list(subjects, "subjects.train")
    found = _datasets(ws)
    params_ = train_params(optimizer, seed)
    heads = []
    with progress() as bar:
        task = bar.add_task("train", total=len(found) * len(methods))
        for kind, ds in found.items():
            rows = select(ds, names)
            if not rows.any():
                raise UserError(f"the {kind.upper()} dataset has no samples of {', '.join(names)}")
            for method in methods:
                bar.update(task, description=f"{kind.upper()} {method}")
                heads.append(fit_head(kind, method, ds.x[rows], labels(ds)[rows], params_, ds.meta["eta"]))
                bar.advance(task)
    folder = ws.artifacts / "models"
    first = next(iter(found.values()))
    record = {"subjects": names, "params": vars(params_), "feature_spec": first.meta.get("spec"),
              "eta": found["dg"].meta["eta"] if "dg" in found else None,
              "datasets": {k: sha256_file(ws.artifacts / "datasets" / f"{k}.parquet") for k in found}}
    out = store.save(heads, folder, record)
    for h in heads:
        extra = f", {h.model.n_iter_} iterations" if h.method == "mlp" else ""
        console.print(f"{h.kind.upper()} {h.method}: {len(h.classes)} classes in {h.fit_seconds:.2f} s{extra}")
    print(out)


def eval_cmd(
    ctx: typer.Context,
    train: str | None = typer.Option(None, "--train", help="Training subjects for the Table 2 layout (default: params.yaml subjects.train)."),
    subjects: str | None = typer.Option(None, "--subjects", help="Subjects to test (default: all in the datasets)."),
    leave_subject_out: bool = typer.Option(False, "--leave-subject-out", help="For each subject, train on all others and test on it."),
    baselines: bool | None = typer.Option(None, "--baselines/--no-baselines", help="Also run RF (SG), 1-NN DTW and MiniRocket (DG) (eval.baselines)."),
    seed: int | None = typer.Option(None, "--seed", help="Seed of every model (eval.seed)."),
    methods: str = typer.Option("mlp,svm", "--methods", help="Heads to evaluate besides the baselines, comma-separated: "
                                "mlp, svm (the paper's), cnn (DG only: a small 1-D convolutional net)."),
) -> None:
    """Table 2: SG and DG accuracy per subject for MLP and SVM, with the baselines.

    Every cell has accuracy with a 95 % Wilson interval, per-class precision/recall/F1,
    a confusion matrix, training time and per-sample inference time; composed gestures
    are scored from the subjects' composed sequences. Writes artifacts/reports/eval.md,
    eval.json, metrics.json and confusion/ (DVC confusion data and PNGs).

    Example: hri eval --leave-subject-out
    """
    if ctx.invoked_subcommand is not None:
        return
    from pipeline.datasets import composed_vectors
    from pipeline.evaluation import classification, report
    from pipeline.features.spec import FeatureSpec
    from pipeline.fileio import write_atomic, write_json
    from pipeline.plots import save_figure
    from pipeline.recording.reader import read_recording
    from pipeline.training import STORABLE

    ws = workspace()
    found = _datasets(ws)
    chosen = [m for m in methods.split(",") if m]
    if not chosen or any(m not in STORABLE for m in chosen):
        raise UserError(f"--methods takes some of {', '.join(STORABLE)}, got {methods!r}")
    tested = subject_list(subjects) if subjects else sorted({s for ds in found.values() for s in ds.columns["subject"]})
    composed = {}
    if "sg" in found and "dg" in found:
        sg, dg = found["sg"], found["dg"]
        spec = FeatureSpec.from_dict(dg.meta["spec"], "dataset metadata")
        calibrations = _dataset_calibrations(ws, sg) if sg.meta.get("mode") == "motion" else {}
        for s in tested:
            for path in reversed(ws.subject_recordings(s)):
                rec = read_recording(path)
                if any(a.kind == "composed" for a in rec.annotations):
                    composed[s] = composed_vectors(rec, spec, dg.meta["eta"], calibrations.get(s))
                    break
    p = params()
    params_ = train_params(None, p.pick(seed, "eval.seed"))
    baselines = p.pick(baselines, "eval.baselines")
    train_subjects = subject_list(train, "subjects.train")
    with progress(transient=True) as bar:
        task = bar.add_task("eval", total=None)
        tick = lambda what: bar.update(task, description=what, advance=1)  # noqa: E731
        if leave_subject_out:
            result = classification.leave_subject_out(found, tested, params=params_, baselines=baselines,
                                                      composed=composed, on_progress=tick, methods=chosen)
        else:
            result = classification.table2(found, train_subjects, tested, params=params_, baselines=baselines,
                                           composed=composed, on_progress=tick, methods=chosen)
    reports = ws.artifacts / "reports"
    name = "eval-loso" if leave_subject_out else "eval"
    text = report.markdown(result)
    write_atomic(reports / f"{name}.md", lambda tmp: tmp.write_text(text))
    write_json(reports / f"{name}.json", result)
    write_json(reports / ("metrics-loso.json" if leave_subject_out else "metrics.json"), report.metrics_json(result))
    for kind, by_method in result["cells"].items():
        for method, per_subject in by_method.items():
            if not per_subject:
                continue
            cells = list(per_subject.values())
            panels = {s: c["confusion"] for s, c in per_subject.items()}
            panels["all"] = np.sum(list(panels.values()), axis=0)  # every cell uses the dataset's sorted labels
            stem = reports / "confusion" / f"{name}-{kind}-{method}"
            write_json(f"{stem}.json", [r for c in cells for r in report.confusion_records_from_matrix(c["confusion"], c["labels"])])
            save_figure(report.confusion_figure(panels, cells[0]["labels"], f"{report.row_name(kind, method)} per tested subject"), f"{stem}.png")
    print(text)
    print(reports / f"{name}.md")
