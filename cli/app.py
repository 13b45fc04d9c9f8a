"""The ``hri`` command: every workflow step is one verb."""

from __future__ import annotations

import errno
import inspect
import os
import sys
from pathlib import Path
from typing import NoReturn

import typer

from cli import adapt, bundle, common, dataset, deploy, plot, record, recordings, segmentation, train

app = typer.Typer(
    name="hri",
    help="Gesture-based human-robot interaction: record, calibrate, train, export and deploy.",
    no_args_is_help=True,
    pretty_exceptions_enable=False,
    add_completion=False,
    context_settings={"help_option_names": ["-h", "--help"]},
)


def _version(asked: bool) -> None:
    """``hri --version``: the installed package's version and the bundle format it writes."""
    if not asked:
        return
    from importlib.metadata import PackageNotFoundError, version

    from pipeline.bundle.manifest import FORMAT, FORMAT_VERSION

    try:
        installed = version("hri")
    except PackageNotFoundError:
        installed = "(not installed: run from a checkout)"
    common.echo(f"hri {installed}, {FORMAT} format {FORMAT_VERSION}")
    raise typer.Exit()


@app.callback()
def _root(workspace: Path | None = common.WorkspaceOption,
          version: bool = typer.Option(False, "--version", is_eager=True, callback=_version,
                                       help="Print hri's version and the bundle format it writes, and exit.")) -> None:
    common.State.workspace = workspace


app.command("record", short_help="Run a guided recording protocol and write one MCAP session.")(record.record)
app.add_typer(recordings.app, name="recordings", help="List, inspect, import, export and recover recordings.")
app.command("calibrate", short_help="GA thresholds for a subject's segmentation (paper eq. 1-3).")(segmentation.calibrate_cmd)
app.command("segment", short_help="Static and dynamic blocks of recordings, as Parquet tables.")(segmentation.segment_cmd)
app.add_typer(dataset.app, name="dataset", help="Build and inspect the SG and DG classifier datasets.")
app.command("train", short_help="Train the SG and DG classifiers (MLP with SCG, SVM).")(train.train_cmd)
eval_app = typer.Typer(help="Table 2 (classifiers), or a subcommand: segmentation (Table 1), stream (the live recognizer on recordings).")
eval_app.callback(invoke_without_command=True)(train.eval_cmd)
eval_app.command("segmentation")(segmentation.eval_segmentation)
eval_app.command("stream")(train.eval_stream)
app.add_typer(eval_app, name="eval", help="Evaluations: Table 2 (classifiers); segmentation (Table 1); stream (gestures from the stream).")
app.command("adapt", short_help="Adapt a bundle to a new person from their 5-minute recording.")(adapt.adapt_cmd)
app.command("export", short_help="Write a versioned ONNX bundle of the trained heads.")(bundle.export_cmd)
app.add_typer(bundle.app, name="bundle", help="Inspect and verify bundles.")
app.command("deploy", short_help="Run a bundle live: gestures -> PRTM -> robot, speech, screen.")(deploy.deploy_cmd)
app.add_typer(plot.app, name="plot", help="Plots a person can look at: recordings, segments, gestures.")


def _reflow(typer_app: typer.Typer) -> None:
    """Every command's docstring with each paragraph on one line, so that --help wraps it to the
    terminal (typer keeps a docstring's line breaks); ``Example:`` lines stay lines."""
    callbacks = [c.callback for c in typer_app.registered_commands]
    for group in typer_app.registered_groups:
        _reflow(group.typer_instance)
        callbacks.append(getattr(group.typer_instance.registered_callback, "callback", None))
    for fn in filter(None, callbacks):
        paragraphs = inspect.cleandoc(fn.__doc__ or "").split("\n\n")
        fn.__doc__ = "\n\n".join(p if p.startswith("Example:") else " ".join(p.split()) for p in paragraphs)


_reflow(app)


def main() -> None:
    """Entry point: user mistakes end in one line on stderr and exit 1, never a traceback."""
    from pipeline.errors import UserError

    try:
        app()
    except BaseException as exc:
        # Ctrl-C, or what became of it on the way up: typer's silent exit 130, or a library's own
        # error raised from it (an interrupted import)
        if _by_ctrl_c(exc):
            _interrupted()
        if isinstance(exc, UserError):
            _error(exc)
        if isinstance(exc, OSError):
            _error(f"disk full while writing {exc.filename or 'a file'}; what was flushed is on disk "
                   f"(recover it with hri recordings recover)" if exc.errno == errno.ENOSPC else
                   f"{exc.filename or ''}{': ' if exc.filename else ''}{exc.strerror or exc}")
        raise


def _by_ctrl_c(exc: BaseException | None) -> bool:
    """Whether ``exc`` is a KeyboardInterrupt or was raised from one (``raise … from``; for an exit,
    also while handling one). Not an error met while handling one: deploy's stop of the robot on
    Ctrl-C can fail, and that failure is what must be said."""
    exits = isinstance(exc, SystemExit)
    while exc is not None and not isinstance(exc, KeyboardInterrupt):
        exc = exc.__cause__ or (exc.__context__ if exits else None)
    return exc is not None


def _interrupted() -> NoReturn:
    """Ctrl-C: one line on stderr, exit 130. The stack has unwound (files closed, temporary ones
    removed); ``os._exit`` because CPython ends by SIGINT instead, whatever ``sys.exit`` says, when
    the interrupt passed through a C extension running Python code (during an import, say)."""
    common.echo("hri: interrupted", err=True)
    sys.stdout.flush()
    sys.stderr.flush()
    os._exit(130)


def _error(what: object) -> NoReturn:
    """``hri: error: WHAT`` as one line on stderr (WHAT may quote a file: its line breaks become spaces), exit 1."""
    common.echo(f"hri: error: {str(what).replace(chr(10), ' ')}", err=True)
    sys.exit(1)


if __name__ == "__main__":
    main()
