"""``hri record``: run a guided protocol and write one recording."""

from __future__ import annotations

import signal
from pathlib import Path

import typer
from rich.text import Text

from cli.common import console, echo, err_console, params, progress, workspace
from pipeline.errors import UserError
from pipeline.workspace import check_subject


def record(
    subject: str = typer.Option(..., "--subject", "-s", help="Subject id (letters, digits, '_' and '-')."),
    source: str = typer.Option("sim", "--source", help="sim (simulated worker), replay:PATH, or techmcs:PORT."),
    protocol: str = typer.Option("full", "--protocol", "-p", help="full, calibration, gestures, composed, segmentation, shift, or a YAML path (its format: docs/protocols.md)."),
    out: Path | None = typer.Option(None, "--out", "-o", help="New recording (default: recordings/<subject>/<UTC time>.mcap)."),
    resume: bool = typer.Option(False, "--resume", help="Continue the subject's newest recording of this protocol in a new file."),
    realtime: bool = typer.Option(False, "--realtime", help="Pace sim and replay sources at the recorded rate (25 Hz)."),
    seed: int | None = typer.Option(None, "--seed", help="Simulator seed: the same subject and seed give identical files (default: params.yaml record.seed)."),
    uwb: str | None = typer.Option(None, "--uwb", help="Merge KIO UWB fixes from tcp://HOST:PORT or serial:///dev/ttyUSB0."),
    driver: str | None = typer.Option(None, "--driver", help="Tech-MCS driver adapter, package.module:Class."),
    speech: bool = typer.Option(True, "--speech/--no-speech", help="Speak prompts with espeak-ng when installed (live or --realtime only)."),
) -> None:
    """Run a guided protocol (calibration blocks, 60 repetitions of each gesture, composed
    gestures), prompting each step, and write the session to a new MCAP file.

    Ctrl-C closes the file with everything recorded so far; --resume carries on in a new file.
    A protocol of your own is a YAML file: docs/protocols.md gives its fields and an example.

    Example: hri record --subject C --source sim --protocol full
    """
    from pipeline.protocol import load_protocol
    from pipeline.recorder import completed_steps, record_session
    from pipeline.recording.reader import read_recording
    from pipeline.recording.writer import RecordingWriter
    from pipeline.sources import open_source
    from pipeline.speech import Speaker

    check_subject(subject)
    seed = params().pick(seed, "record.seed")
    proto = load_protocol(protocol)
    ws = workspace()
    first, resumed_from = 0, None
    if resume:
        previous = [p for p in ws.subject_recordings(subject) if _protocol_of(p) == proto.name]
        if not previous:
            raise UserError(f"--resume: subject {subject} has no recording of protocol {proto.name!r} under {ws.recordings}")
        resumed_from = previous[-1]
        first = completed_steps(read_recording(resumed_from, strict=False))
        if first >= len(proto.steps):
            raise UserError(f"--resume: {resumed_from} already completed protocol {proto.name!r}")
    src = open_source(source, subject, seed=seed, realtime=realtime, driver=driver, uwb=uwb)
    target = out or ws.new_recording(subject)
    live = realtime or not source.startswith(("sim", "replay"))
    speaker = Speaker(enabled=speech and live)
    stop = {"signal": None}

    def on_signal(signum, _frame):
        stop["signal"] = signal.Signals(signum).name

    old = {s: signal.signal(s, on_signal) for s in (signal.SIGINT, signal.SIGTERM)}
    src.connect()
    try:
        session = {"subject": subject, "protocol": proto.name, "source": src.name, "seed": str(seed),
                   "first_step": str(first), "steps": str(len(proto.steps))}
        if resumed_from:
            session["resumed_from"] = str(resumed_from)
        with RecordingWriter(target, src.layout, session, wall_clock=live) as writer, progress() as bar:
            task = bar.add_task(f"{subject} {proto.name}", total=len(proto.steps), completed=first)

            def on_step(step):
                bar.update(task, completed=step.index, description=f"{subject} {step.label:>8}")
                if live:
                    bar.console.print(Text(f"{step.index + 1}/{len(proto.steps)}", style="bold"), step.prompt)
                    speaker.say(step.prompt)

            result = record_session(src, proto, writer, first, on_step, lambda: stop["signal"] is not None)
            bar.update(task, completed=result.steps_done)
    finally:
        src.close()
        speaker.stop()
        for s, h in old.items():
            signal.signal(s, h)
    if result.interrupted:
        err_console.print(f"{stop['signal']}: stopped after step {result.steps_done}/{len(proto.steps)}; "
                          f"the file is closed and complete. Continue with: hri record --subject {subject} "
                          f"--protocol {protocol} --resume")
    console.print(f"{result.frames} frames, steps {first + 1}-{result.steps_done} of {len(proto.steps)}")
    echo(target)
    if result.interrupted:
        raise typer.Exit(130 if stop["signal"] == "SIGINT" else 143)


def _protocol_of(path: Path) -> str | None:
    from pipeline.recording.reader import read_recording

    try:
        return read_recording(path, strict=False).session.get("protocol")
    except UserError:
        return None
