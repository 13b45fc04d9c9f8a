"""``hri eval --bundle FILE``: the deployed file's own heads scored on the tested subjects."""

from __future__ import annotations

from pathlib import Path

import typer

from cli.common import echo, known_subject_list, progress, workspace
from pipeline.errors import UserError

#: ``hri eval``'s options (parameter: flag) that make models of its own, which a bundle's evaluation does not.
TRAINING_OPTIONS = {"train": "--train", "leave_subject_out": "--leave-subject-out", "methods": "--methods",
                    "baselines": "--baselines", "seed": "--seed"}


def eval_bundle(ctx: typer.Context, path: Path, subjects: str | None) -> None:
    """Score the bundle at ``path`` on ``subjects`` (default: every subject there are samples of) and
    write the reports; one line if ``ctx`` (``hri eval``'s) was given options that train models."""
    given = [flag for name, flag in TRAINING_OPTIONS.items()
             if getattr(ctx.get_parameter_source(name), "name", None) == "COMMANDLINE"]  # typer's own click: compare by name
    if given:
        raise UserError(f"--bundle evaluates the bundle's own heads, trained already: it does not go with {', '.join(given)}")
    from pipeline.artifacts import KINDS, dataset_path, dataset_subjects, workspace_datasets
    from pipeline.evaluation import bundled
    from pipeline.runtime import load_bundle

    ws = workspace()
    bundle = load_bundle(path)
    found = workspace_datasets(ws) if any(dataset_path(ws, k).is_file() for k in KINDS) else {}
    use_datasets = bundled.matching_datasets(found, bundle.manifest)
    present, holding = (dataset_subjects(found), "in the datasets") if use_datasets else (ws.subjects(), "under recordings/")
    names = known_subject_list(subjects, "--subjects", None, present, holding) if subjects else present
    if not names:
        raise UserError(f"no subject to evaluate {path} on: no recordings under {ws.recordings}")
    trained = [s for s in names if s in bundle.manifest.get("training", {}).get("subjects", [])]
    echo(f"bundle {bundle.version} ({path}, sha256 {bundle.manifest['content_sha256'][:16]}…)")
    if trained:
        echo(f"hri: warning: {','.join(trained)} trained this bundle's heads: their figures are training figures, not a test", err=True)
    if use_datasets:
        samples, source = bundled.by_subject(found, names), "the workspace's datasets (built with the bundle's feature spec and layout)"
    else:
        with progress(transient=True) as bar:
            task = bar.add_task("features", total=None)
            samples = bundled.from_recordings(ws, bundle, names, lambda: bar.advance(task))
        source = "the subjects' recordings, segmented with the bundle's thresholds, features of its spec"
    text, md = bundled.write_reports(bundled.evaluate(bundle, samples, source), ws.artifacts / "reports")
    echo(text)
    echo(md)
