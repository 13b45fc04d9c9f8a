"""``hri deploy``: the live runtime on the cell PC (or entirely in simulation)."""

from __future__ import annotations

import signal
from pathlib import Path
from typing import Any

import typer
from rich.text import Text

from cli.common import console, echo, workspace

_SHOWN = {"say": ("say", "cyan"), "transition": ("prtm", "magenta"), "robot": ("robot", "green"), "gesture": ("gesture", "yellow")}


def _line(entry: dict[str, Any]) -> tuple[str, Text, str] | None:
    """A transcript entry as printed: its time, its kind in colour, what happened (text from the
    robot, the bundle or a script is printed as it is, never read as markup)."""
    kind = entry["type"]
    if kind not in _SHOWN:
        return None
    if kind == "say":
        what = entry["text"]
    elif kind == "transition":
        what = f"{entry['source']} -> {entry['target']} ({entry['cause']})"
    elif kind == "robot":
        what = entry["command"] + "".join(f" {entry[k]}" for k in ("pose", "mode") if k in entry) + (f": {entry['error']}" if "error" in entry else "")
    else:
        what = f"{entry['gesture']} {100 * entry['confidence']:.0f} %" + ("" if entry["sent"] else " (not expected now)")
    name, colour = _SHOWN[kind]
    return f"{entry['t']:7.2f} s ", Text(f"{name:<8}", style=colour), what


def _warn(text: str) -> None:
    echo(f"hri: warning: {text}", err=True)


def _interrupt(signum: int, frame: object) -> None:
    """SIGTERM ends a deploy as Ctrl-C does: the robot is stopped on the way out."""
    raise KeyboardInterrupt


def _show(entry: dict[str, Any]) -> None:
    parts = _line(entry)
    if parts:
        console.print(*parts, highlight=False)


def _ready(url: str | None, scripted: bool, simulated: bool) -> None:
    """The runtime is assembled: from now on SIGTERM stops it; say where the screen is and, for a
    run no script ends, how to end it and (simulated) that the worker will not move by itself."""
    signal.signal(signal.SIGTERM, _interrupt)
    if url is not None:
        console.print(f"screen: {url}", highlight=False)
    if not scripted:
        console.print("Ctrl-C stops the robot and ends the run", highlight=False)
    if simulated and not scripted:
        console.print("simulated worker: waits at the bench, no gestures (try --script bring-tool)", highlight=False)


def deploy_cmd(
    bundle: Path | None = typer.Argument(None, help="The bundle to run (default: the highest version in artifacts/bundles)."),
    source: str = typer.Option("sim", "--source", help="sim, replay:PATH or techmcs:PORT (the cell's IMU hub; needs --driver)."),
    driver: str | None = typer.Option(None, "--driver", help="Tech-MCS SDK adapter, package.module:Class."),
    uwb: str | None = typer.Option(None, "--uwb", help="The cell's KIO UWB tag, tcp://HOST:PORT or serial:///dev/ttyUSB0?baud=115200."),
    subject: str | None = typer.Option(None, "--subject", help="The simulated worker (default: the script's, else A)."),
    robot: str = typer.Option("sim", "--robot", help="sim (pybullet iiwa 7 R800, needs hri\\[sim]), kst://HOST[:PORT][?mode=servo|ptp] (KST 1.7 server; mode found at connect) or dry."),
    tasks: str = typer.Option("cell", "--tasks", help="Task tree and taught poses (YAML, or the built-in cell)."),
    gestures: str = typer.Option("default", "--gestures", help="Command-to-gesture mapping (YAML, or the built-in default)."),
    calibration: Path | None = typer.Option(None, "--calibration", "-c", help="Segmentation thresholds (default: the bundle's)."),
    script: Path | None = typer.Option(None, "--script", help="A worker script, built in (bring-tool, stop-during-motion, soak) or a YAML path: "
                                         "the simulated worker acts it out, deploy ends with it."),
    sequence: bool = typer.Option(False, "--sequence", help="Sequence mode: the tasks' preset sequence, each started with NEXT, no validation."),
    speech: str = typer.Option("auto", "--speech", help="espeak, none, or auto (espeak when running in real time)."),
    screen: str = typer.Option("web", "--screen", help="web (a page on 127.0.0.1) or none."),
    screen_port: int = typer.Option(8765, "--screen-port", help="Port of the screen page (0: any free port)."),
    record: bool = typer.Option(False, "--record", help="Write the live session (frames, gestures, PRTM, robot) to a new MCAP in recordings/."),
    log: Path | None = typer.Option(None, "--log", help="Transcript, JSON lines (default: artifacts/deploy/<UTC time>.jsonl)."),
    snapshot: Path | None = typer.Option(None, "--snapshot", help="With --robot sim: a PNG of the robot at the end."),
    realtime: bool | None = typer.Option(None, "--realtime/--fast", help="Pace a simulated source by the clock (default: real time, fast with --script)."),
    duration: float | None = typer.Option(None, "--duration", min=0.0, help="Stop after this many seconds of runtime."),
    zone: float = typer.Option(1.0, "--zone", help="Interaction zone radius around the robot base, m (inf: no gate)."),
    early_end: float | None = typer.Option(None, "--early-end", min=0.0, help="Seconds of stillness after which a DG the classifier "
                                           "is sure of is emitted (default 0.25; 0: at eq. 1's end only, the paper's delay)."),
    merge: float | None = typer.Option(None, "--merge", min=0.0, help="Longest pause, s, across which a motion too short for a DG "
                                       "is read with the next as one (default 1.5; 0: never, as the paper)."),
    seed: int = typer.Option(0, "--seed", help="Seed of the simulated worker."),
    trust: list[Path] = typer.Option([], "--trust", help="A trusted public key (PEM; repeatable), besides the workspace's trust/*.pub."),
    allow_unsigned: bool = typer.Option(False, "--allow-unsigned", help="Let a real robot run a bundle that is unsigned or signed by an untrusted key."),
) -> None:
    """Run a bundle live: recognise gestures, drive the PRTM, the robot, speech and the screen.

    With no hardware everything is simulated: the worker, the IMUs and UWB, and a pybullet
    iiwa. Ctrl-C stops the robot and ends the run. A real robot (kst://) runs only a bundle
    signed by a trusted key (--trust, or <workspace>/trust/*.pub) unless --allow-unsigned;
    sim and dry run an unsigned one with a warning. The transcript logs every recognised
    gesture, PRTM transition, spoken line and robot command; the summary gives latencies.

    Example: hri deploy --script bring-tool --snapshot artifacts/deploy/iiwa.png
    Example: hri deploy artifacts/bundles/hri-1.0.0.onnx --source techmcs:COM3 --driver lab.sdk:Hub --uwb tcp://10.0.0.5:7000 --robot kst://172.31.1.147
    """
    from pipeline.runtime.launch import DeployOptions, deploy

    options = DeployOptions(bundle, source, driver, uwb, subject, robot, tasks, gestures, calibration, script, sequence, speech,
                            screen, screen_port, record, log, snapshot, realtime, duration, zone, seed, tuple(trust), allow_unsigned,
                            early_end, merge)
    result = deploy(workspace(), options, on_log=_show, on_ready=lambda url: _ready(url, script is not None, source == "sim"),
                    on_warning=_warn)
    if result.interrupted:
        console.print("interrupted: robot stopped")
    summary = result.summary
    frame, command = summary["frame_ms"], summary["gesture_to_command_ms"]
    console.print(f"{summary['frames']} frames, {summary['gestures']} gestures ({summary['sent']} sent to the PRTM); "
                  f"per frame p50 {frame.get('p50', 0):.2f} / p99 {frame.get('p99', 0):.2f} ms; "
                  f"gesture to robot command p99 {command.get('p99', 0):.1f} ms over {command['n']}", highlight=False)
    if snapshot is not None:
        console.print(f"snapshot: {snapshot}")
    if result.recording is not None:
        console.print(f"recording: {result.recording}")
    echo(result.log)
    if result.interrupted:
        raise typer.Exit(130)
