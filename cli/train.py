"""``hri train`` and ``hri eval``: the SG and DG classifiers (paper section 4.4, Table 2)."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import typer

from cli.common import console, echo, known_subject_list, params, progress, report, say_kept, workspace
from pipeline.errors import UserError


def train_params(optimizer: str | None, seed: int | None):
    """The classifiers' knobs: these options, else params.yaml's train section."""
    from pipeline.params import hidden
    from pipeline.training import TrainParams

    p = params()
    return TrainParams(sg_hidden=hidden(p.get("train.sg.hidden")), dg_hidden=hidden(p.get("train.dg.hidden")),
                       optimizer=p.pick(optimizer, "train.optimizer"), patience=p.get("train.patience"),
                       validation=p.get("train.validation"), max_iter=p.get("train.max_iter"), seed=p.pick(seed, "train.seed"))


def train_cmd(
    subjects: str | None = typer.Option(None, "--subjects", help="Whose samples to train on (default: params.yaml subjects.train; the paper: A,B)."),
    model: str = typer.Option("all", "--model", help="mlp, svm, all (both), rf (a random forest), cnn or rocket (DG datasets only: a 1-D CNN, "
                              "MiniRocket), or auto (per kind the method with the best nested leave-subject-out accuracy on the training subjects)."),
    optimizer: str | None = typer.Option(None, "--optimizer", help="scg (Moller's scaled conjugate gradient, as the paper) or adam (train.optimizer)."),
    seed: int | None = typer.Option(None, "--seed", help="Seed of the initial weights, the validation split and the SVM (train.seed)."),
) -> None:
    """Train the SG (30-50-8) and DG (504-20-4) classifiers and store them in artifacts/models/.

    On a workspace that holds recordings but no datasets, first makes the calibration and the
    datasets as hri calibrate and a plain hri dataset build would (and says so); later runs reuse them.

    MLPs are stored as torch state dicts, SVMs as ONNX, scalers and the training record
    (curves, timings, dataset sha256) as JSON.

    With --model auto each kind's head is chosen first: every storable method is trained on all
    training subjects but one and tested on that one, in turn; the best pooled accuracy wins
    (a tie: the earlier of mlp, svm, cnn, rf, rocket, said in a warning), only the winner is trained on all of them, and
    the choice is kept in the training record for hri export.

    Example: hri train --subjects A,B --model all --seed 0
    Example: hri train --subjects A,B --model auto
    """
    from pipeline.artifacts import dataset_path, dataset_subjects, workspace_datasets
    from pipeline.fileio import sha256_file
    from pipeline.history import keeping
    from pipeline.models import store
    from pipeline.prepare import training_steps
    from pipeline.training import METHODS, STORABLE, fit_head, labels, select

    ws = workspace()
    methods = METHODS if model == "all" else (model,)
    if model != "auto" and any(m not in STORABLE for m in methods):
        raise UserError(f"--model must be {', '.join(STORABLE)}, all or auto, got {model!r}")
    steps = training_steps(ws, params())
    if steps:  # recordings only: checked against them before the calibration and datasets are made
        known_subject_list(subjects, "--subjects", "subjects.train", ws.subjects(), "under recordings/")
    for step in steps:
        console.print(step.says)
        step.run()
    found = workspace_datasets(ws)
    names = known_subject_list(subjects, "--subjects", "subjects.train", dataset_subjects(found), "in the datasets")
    params_ = train_params(optimizer, seed)
    for kind, ds in found.items():
        if not select(ds, names).any():
            raise UserError(f"the {kind.upper()} dataset has no samples of {', '.join(names)}")
    choices = _choose(found, names, params_) if model == "auto" else {}
    per_kind = {kind: (choices[kind].winner_,) if choices else methods for kind in found}
    heads = []
    with progress() as bar:
        task = bar.add_task("train", total=sum(map(len, per_kind.values())))
        for kind, ds in found.items():
            rows = select(ds, names)
            for method in per_kind[kind]:
                bar.update(task, description=f"{kind.upper()} {method}")
                heads.append(fit_head(kind, method, ds.x[rows], labels(ds)[rows], params_, ds.meta["eta"]))
                bar.advance(task)
    folder = ws.artifacts / "models"
    first = next(iter(found.values()))
    record = {"subjects": names, "params": vars(params_), "feature_spec": first.meta.get("spec"),
              "eta": found["dg"].meta["eta"] if "dg" in found else None,
              "datasets": {k: sha256_file(dataset_path(ws, k)) for k in found}}
    if choices:
        record["choice"] = {kind: c.record() for kind, c in choices.items()}
    with keeping(ws.root, "train", [folder]) as kept:
        out = store.save(heads, folder, record)
    for h in heads:
        extra = f", {h.model.n_iter_} iterations" if h.method == "mlp" else ""
        console.print(f"{h.kind.upper()} {h.method}: {len(h.classes)} classes in {h.fit_seconds:.2f} s{extra}")
    say_kept(kept.line("trained", store.trained_on(kept.previous(folder))))
    echo(out)


def _choose(found: dict[str, Any], names: list[str], params_: Any) -> dict[str, Any]:
    """``--model auto``: each kind's nested leave-subject-out, under a progress bar, and a table per kind."""
    from rich.table import Table

    from pipeline.selection import choose

    with progress(transient=True) as bar:
        task = bar.add_task("choose", total=None)  # the pipeline gives the total with the first tick
        choices = choose(found, names, params_, lambda what, total: bar.update(task, description=what, total=total, advance=1))
    for kind, c in choices.items():
        table = Table(title=f"{kind.upper()}: nested leave-subject-out on {','.join(c.subjects_)} ({c.seconds_:.1f} s)")
        for column in ("method", "accuracy", "per subject", ""):
            table.add_column(column)
        runner_up = c.margin_
        for method, score in c.scores_.items():
            mark = "" if method != c.winner_ else "winner" + (f", +{100 * runner_up[1]:.1f} points over {runner_up[0]}" if runner_up else "")
            table.add_row(method, f"{100 * score:.1f} %", ", ".join(f"{s} {100 * a:.1f}" for s, a in c.per_subject_[method].items()), mark)
        console.print(table)
        tied = [m for m, score in c.scores_.items() if m != c.winner_ and score == c.scores_[c.winner_]]
        if tied:
            echo(f"hri: warning: {kind.upper()}: {', '.join([c.winner_, *tied])} tie at {100 * c.scores_[c.winner_]:.1f} % on "
                 f"{','.join(c.subjects_)}, so {c.winner_} by the order of the list; these subjects cannot tell the heads apart "
                 "(more training subjects, or --model to choose)", err=True)
    return choices


def eval_cmd(
    ctx: typer.Context,
    train: str | None = typer.Option(None, "--train", help="Training subjects for the Table 2 layout (default: params.yaml subjects.train)."),
    subjects: str | None = typer.Option(None, "--subjects", help="Subjects to test (default: all in the datasets)."),
    leave_subject_out: bool = typer.Option(False, "--leave-subject-out", help="For each subject, train on all others and test on it."),
    baselines: bool | None = typer.Option(None, "--baselines/--no-baselines", help="Also run RF (SG and DG), 1-NN DTW and MiniRocket (DG) (eval.baselines)."),
    seed: int | None = typer.Option(None, "--seed", help="Seed of every model (eval.seed)."),
    methods: str = typer.Option("mlp,svm", "--methods", help="Heads to evaluate besides the baselines, comma-separated: "
                                "mlp, svm (the paper's), cnn (DG only: a small 1-D convolutional net), rf (a random forest; DG: on window statistics), rocket (DG only: MiniRocket as a head)."),
    bundle: Path | None = typer.Option(None, "--bundle", help="Evaluate this bundle's own heads (the deployed file, in ONNX Runtime) "
                                       "instead of training models: -> artifacts/reports/eval-bundle-<version>.{md,json}."),
) -> None:
    """Table 2: SG and DG accuracy per subject for MLP and SVM, with the baselines.

    Every cell has accuracy with a 95 % Wilson interval, per-class precision/recall/F1,
    a confusion matrix, training time and per-sample inference time; composed gestures
    are scored from the subjects' composed sequences. Writes artifacts/reports/eval.md,
    eval.json, metrics.json and confusion/ (DVC confusion data and PNGs).

    Example: hri eval --leave-subject-out
    Example: hri eval --bundle artifacts/bundles/hri-1.0.0.onnx --subjects C,D
    """
    if ctx.invoked_subcommand is not None:
        return
    if bundle is not None:
        return eval_bundle(ctx, bundle, subjects)
    from pipeline.artifacts import composed_samples, dataset_subjects, workspace_datasets
    from pipeline.evaluation import classification
    from pipeline.evaluation.outputs import report_outputs, write_reports
    from pipeline.history import keeping
    from pipeline.training import STORABLE

    ws = workspace()
    found = workspace_datasets(ws)
    chosen = [m for m in methods.split(",") if m]
    if not chosen or any(m not in STORABLE for m in chosen):
        raise UserError(f"--methods takes some of {', '.join(STORABLE)}, got {methods!r}")
    held = dataset_subjects(found)
    tested = known_subject_list(subjects, "--subjects", None, held, "in the datasets") if subjects else held
    train_subjects = [] if leave_subject_out else known_subject_list(train, "--train", "subjects.train", held, "in the datasets")
    composed = composed_samples(ws, found, tested)
    p = params()
    params_ = train_params(None, p.pick(seed, "eval.seed"))
    baselines = p.pick(baselines, "eval.baselines")
    with progress(transient=True) as bar:
        task = bar.add_task("eval", total=None)  # the pipeline gives the total with the first tick
        tick = lambda what, total: bar.update(task, description=what, total=total, advance=1)  # noqa: E731
        if leave_subject_out:
            result = classification.leave_subject_out(found, tested, params=params_, baselines=baselines,
                                                      composed=composed, on_progress=tick, methods=chosen)
        else:
            result = classification.table2(found, train_subjects, tested, params=params_, baselines=baselines,
                                           composed=composed, on_progress=tick, methods=chosen)
    folder = ws.artifacts / "reports"
    with keeping(ws.root, "eval", report_outputs(folder, leave_subject_out)) as kept:
        text, md = write_reports(result, folder, leave_subject_out)
    report(text)
    say_kept(kept.line())
    echo(md)


def eval_stream(
    recordings: list[Path] = typer.Argument(None, help="Recordings to replay (default: every recording in the workspace)."),
    bundle: Path | None = typer.Option(None, "--bundle", help="The bundle to run (default: the highest version in artifacts/bundles)."),
    leave_subject_out: bool = typer.Option(False, "--leave-subject-out", help="Replay each subject on a calibration and bundle "
                                           "made without that subject (the workspace's datasets and params.yaml's recipe)."),
    gestures: str = typer.Option("default", "--gestures", help="Command-to-gesture mapping, as hri deploy takes it (its Stop is recognised while held)."),
    order: str | None = typer.Option(None, "--order", help="For recordings without prompted steps: the gestures each performs, in order, "
                                     "e.g. G1,G2,G3 (default: the order of an order-labelled DG dataset in the workspace)."),
    model: str | None = typer.Option(None, "--model", help="With --leave-subject-out: the heads' method, mlp, svm, rf, cnn or rocket "
                                     "(DG only; default: params.yaml export.model)."),
    seed: int | None = typer.Option(None, "--seed", help="With --leave-subject-out: seed of the held-out heads (train.seed)."),
    shots: int = typer.Option(0, "--shots", min=0, help="With --leave-subject-out: refit each held-out bundle's heads with the first K "
                              "of each gesture from its subject's earliest recordings, which are not replayed (0: none)."),
    calibration: Path | None = typer.Option(None, "--calibration", "-c", help="Segmentation thresholds (default: the bundle's)."),
    zone: float = typer.Option(1.0, "--zone", help="Interaction zone radius, m, as hri deploy (inf: no gate; no gate either for recordings without UWB)."),
    early_end: float | None = typer.Option(None, "--early-end", min=0.0, help="Seconds of stillness after which a DG the classifier "
                                           "is sure of is emitted, as hri deploy (0: at eq. 1's end only, the paper's delay)."),
    merge: float | None = typer.Option(None, "--merge", min=0.0, help="Longest pause, s, across which a motion too short for a DG "
                                       "is read with the next as one (default 1.5; 0: never, as the paper)."),
    tolerance: float = typer.Option(0.5, "--tolerance", min=0.0, help="A hit's block may lie this many seconds outside the truth block."),
    timelines: bool = typer.Option(True, "--timelines/--no-timelines", help="A PNG per recording: truth against emitted gestures."),
) -> None:
    """Gestures from the stream: replay recordings through the live recognizer and score its events.

    The frames go in deploy's 40 ms batches through the same recognizer hri deploy builds.
    Simulated sessions are scored on their prompted steps (a hit: the right label, its block
    within --tolerance of the truth block) and their work stretches (false activations per
    hour); recordings of gestures in a known order (EAAI) by aligning the emitted labels with
    the order (edit distance). Reports precision, recall, F1, recordings recognised exactly,
    false activations per hour and latency (end of motion to event, p50 and p99), per subject
    with 95 % Wilson intervals. Writes artifacts/reports/stream.{md,json}, stream-metrics.json
    and stream/<subject>-<recording>.png (stream-loso* with --leave-subject-out).

    Example: hri eval stream recordings/C/shift.mcap
    Example: hri eval stream --leave-subject-out
    Example: hri eval stream --leave-subject-out --shots 3
    """
    from pipeline.evaluation.heldout import Recipe
    from pipeline.evaluation.outputs import stream_outputs
    from pipeline.history import keeping
    from pipeline.evaluation.streamrun import StreamRun, StreamSetup, plan, run
    from pipeline.runtime.recognizer import RecognizerConfig
    from pipeline.runtime.tasks import load_mapping

    p = params()
    setup = StreamSetup(load_mapping(gestures), RecognizerConfig.from_options(zone, early_end, merge), tuple(x for x in (order or "").split(",") if x),
                        tolerance, calibration)
    from pipeline.training import STORABLE

    if not leave_subject_out and (model is not None or seed is not None or shots):
        raise UserError("--model, --seed and --shots make the held-out bundles: they go with --leave-subject-out")
    if model is not None and model not in STORABLE:
        raise UserError(f"--model must be one of {', '.join(STORABLE)}, got {model!r}")
    recipe = Recipe(p.pick(model, "export.model"), train_params(None, seed), p.get("dataset.calibration"), shots) if leave_subject_out else None
    ws = workspace()
    checked = plan(ws, StreamRun(tuple(recordings or ()), bundle, setup, recipe, timelines))
    with progress(transient=True) as bar, keeping(ws.root, "eval-stream", stream_outputs(ws.artifacts / "reports", leave_subject_out)) as kept:
        task = bar.add_task("stream", total=len(checked.recordings))
        text, md = run(checked, lambda what: bar.update(task, description=what, advance=1))
    report(text)
    say_kept(kept.line())
    echo(md)


#: ``hri eval``'s options (parameter: flag) that make models of its own, which ``--bundle`` does not.
TRAINING_OPTIONS = {"train": "--train", "leave_subject_out": "--leave-subject-out", "methods": "--methods",
                    "baselines": "--baselines", "seed": "--seed"}


def eval_bundle(ctx: typer.Context, path: Path, subjects: str | None) -> None:
    """``hri eval --bundle``: the bundle's own heads on ``subjects`` (default: every subject there
    are samples of) -> eval-bundle-<version>.{md,json}; one line if ``ctx`` has options that train models."""
    from pipeline.evaluation import bundled
    from pipeline.history import keeping
    from pipeline.runtime import load_bundle

    given = [flag for name, flag in TRAINING_OPTIONS.items()
             if getattr(ctx.get_parameter_source(name), "name", None) == "COMMANDLINE"]  # typer's own click: by name
    if given:
        raise UserError(f"--bundle evaluates the bundle's own heads, trained already: it does not go with {', '.join(given)}")
    ws, bundle = workspace(), load_bundle(path)
    where = bundled.testable(ws, bundle)
    names = known_subject_list(subjects, "--subjects", None, where.subjects, where.holding) if subjects else where.subjects
    if not names:
        raise UserError(f"no subject to evaluate {path} on: no datasets or recordings in {ws.root}")
    echo(f"bundle {bundle.version} ({path}, sha256 {bundle.manifest['content_sha256'][:16]}…)")
    trained = bundled.training_subjects(bundle, names)
    if trained:
        echo(f"hri: warning: {','.join(trained)} trained this bundle's heads: their figures are training figures, not a test", err=True)
    if where.datasets is not None:
        samples, source = bundled.samples_of(ws, bundle, where, names)
    else:  # cut from the recordings: a while
        with progress(transient=True) as bar:
            task = bar.add_task("features", total=None)
            samples, source = bundled.samples_of(ws, bundle, where, names, lambda total: bar.update(task, total=total, advance=1))
    folder = ws.artifacts / "reports"
    with keeping(ws.root, "eval-bundle", bundled.report_outputs(folder, bundle.version)) as kept:
        text, md = bundled.write_reports(bundled.evaluate(bundle, samples, source), folder)
    say_kept(kept.line())
    report(text)
    echo(md)
