"""``hri deploy``: the live runtime on the cell PC (or entirely in simulation)."""

from __future__ import annotations

import json
import signal
from datetime import datetime, timezone
from pathlib import Path
from typing import Any

import typer

from cli.common import console, workspace
from pipeline.errors import UserError

_SHOWN = {"say": ("say", "cyan"), "transition": ("prtm", "magenta"), "robot": ("robot", "green"), "gesture": ("gesture", "yellow")}


def _line(entry: dict[str, Any]) -> str | None:
    kind = entry["type"]
    if kind not in _SHOWN:
        return None
    if kind == "say":
        what = entry["text"]
    elif kind == "transition":
        what = f"{entry['source']} -> {entry['target']} ({entry['cause']})"
    elif kind == "robot":
        what = entry["command"] + (f" {entry['pose']}" if "pose" in entry else "") + (f": {entry['error']}" if "error" in entry else "")
    else:
        what = f"{entry['gesture']} {100 * entry['confidence']:.0f} %" + ("" if entry["sent"] else " (not expected now)")
    name, colour = _SHOWN[kind]
    return f"{entry['t']:7.2f} s  [{colour}]{name:<8}[/] {what}"


def _interrupt(signum: int, frame: object) -> None:
    """SIGTERM ends a deploy as Ctrl-C does: the robot is stopped on the way out."""
    raise KeyboardInterrupt


def deploy_cmd(
    bundle: Path | None = typer.Argument(None, help="The bundle to run (default: the highest version in artifacts/bundles)."),
    source: str = typer.Option("sim", "--source", help="sim, replay:PATH or techmcs:PORT (the cell's IMU hub; needs --driver)."),
    driver: str | None = typer.Option(None, "--driver", help="Tech-MCS SDK adapter, package.module:Class."),
    uwb: str | None = typer.Option(None, "--uwb", help="The cell's KIO UWB tag, tcp://HOST:PORT or serial:///dev/ttyUSB0?baud=115200."),
    subject: str | None = typer.Option(None, "--subject", help="The simulated worker (default: the script's, else A)."),
    robot: str = typer.Option("sim", "--robot", help="sim (pybullet iiwa 7 R800), kst://HOST[:PORT] (Sunrise toolbox server) or dry."),
    tasks: str = typer.Option("cell", "--tasks", help="Task tree and taught poses (YAML, or the built-in cell)."),
    gestures: str = typer.Option("default", "--gestures", help="Command-to-gesture mapping (YAML, or the built-in default)."),
    calibration: Path | None = typer.Option(None, "--calibration", "-c", help="Segmentation thresholds (default: the bundle's)."),
    script: Path | None = typer.Option(None, "--script", help="A worker script (scenarios/*.yaml): the simulated worker acts it out, deploy ends with it."),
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
    seed: int = typer.Option(0, "--seed", help="Seed of the simulated worker."),
) -> None:
    """Run a bundle live: recognise gestures, drive the PRTM, the robot, speech and the screen.

    With no hardware everything is simulated: the worker, the IMUs and UWB, and a pybullet
    iiwa. Ctrl-C stops the robot and ends the run. The transcript logs every recognised
    gesture, PRTM transition, spoken line and robot command; the summary gives latencies.

    Example: hri deploy --script scenarios/bring-tool.yaml --snapshot artifacts/deploy/iiwa.png
    Example: hri deploy artifacts/bundles/hri-1.0.0.onnx --source techmcs:COM3 --driver lab.sdk:Hub --uwb tcp://10.0.0.5:7000 --robot kst://172.31.1.147
    """
    from pipeline.fileio import write_atomic
    from pipeline.bundle.load import newest as newest_bundle
    from pipeline.runtime import load_bundle
    from pipeline.runtime.deploy import DeployConfig, Runtime
    from pipeline.runtime.recognizer import RecognizerConfig
    from pipeline.runtime.robots.base import open_robot
    from pipeline.runtime.script import ScriptRunner, load_script
    from pipeline.runtime.tasks import load_mapping, load_tasks
    from pipeline.sources import open_source
    from pipeline.speech import Speaker
    from pipeline.workspace import check_subject

    ws = workspace()
    path = bundle or newest_bundle(ws.artifacts / "bundles")
    b = load_bundle(path)
    b.verify()
    worker = load_script(script) if script else None
    if worker and not source.startswith("sim"):
        raise UserError("--script drives the simulated worker: use it with --source sim")
    who = check_subject(subject or (worker.subject if worker else "A"))
    live = realtime if realtime is not None else worker is None
    seg = b.manifest.get("segmentation", {})
    if calibration:
        from cli.segmentation import load_calibration

        cal = load_calibration(calibration)
        thresholds, w, k_s = dict(zip(cal.features, cal.thresholds)), cal.params.w, cal.params.k_s
    elif seg.get("thresholds"):
        thresholds, w, k_s = seg["thresholds"], seg["w"], seg["k_s"]
    else:
        raise UserError(f"{path} ships no segmentation thresholds: give --calibration artifacts/calibration/<subject>.json")
    task_tree, mapping = load_tasks(tasks), load_mapping(gestures)
    if source == "cell":
        raise UserError("--source cell: name the IMU hub's port, --source techmcs:PORT --driver package.module:Class, "
                        "and the UWB tag with --uwb")
    src = open_source(source, who, seed=seed, realtime=live, driver=driver, uwb=uwb)
    bot = open_robot(robot, task_tree.rel_vel)
    if speech not in ("espeak", "none", "auto"):
        raise UserError(f"--speech must be espeak, none or auto, got {speech!r}")
    speaker = Speaker(enabled=speech == "espeak" or (speech == "auto" and live))
    view = None
    if screen == "web":
        from pipeline.runtime.screen import Screen

        view = Screen(port=screen_port).start()
    elif screen != "none":
        raise UserError(f"--screen must be web or none, got {screen!r}")
    if snapshot is not None and not hasattr(bot, "snapshot"):
        raise UserError("--snapshot needs --robot sim")
    stamp = datetime.now(timezone.utc).strftime("%Y%m%dT%H%M%SZ")
    log_path = log or ws.artifacts / "deploy" / f"{stamp}.jsonl"
    log_path.parent.mkdir(parents=True, exist_ok=True)
    writer = None
    if record:
        from pipeline.recording.writer import RecordingWriter

        session = {"subject": who, "protocol": "deploy", "source": source, "bundle": b.version, "robot": robot}
        target = ws.new_recording(who)
        target.parent.mkdir(parents=True, exist_ok=True)
        writer = RecordingWriter(target, src.layout, session, wall_clock=live)
    config = DeployConfig(RecognizerConfig(zone_m=zone), max_s=duration)

    def show(entry: dict[str, Any]) -> None:
        text = _line(entry)
        if text:
            console.print(text, highlight=False)

    signal.signal(signal.SIGTERM, _interrupt)
    with open(log_path, "w") as transcript:
        runtime = Runtime(b, src, bot, task_tree, mapping, thresholds, w, k_s, speak=speaker.say, screen=view,
                          transcript=transcript, writer=writer, script=ScriptRunner(worker, src.cue) if worker else None,
                          sequence_mode=sequence, config=config, source_name=source, on_log=show, snapshot=snapshot)
        if view is not None:
            console.print(f"screen: {view.url}", highlight=False)
        try:
            stats = runtime.run()
        except KeyboardInterrupt:
            console.print("interrupted: robot stopped")
            stats = runtime.stats
        finally:
            speaker.stop()
            if writer is not None:
                writer.close()
    summary = stats.summary()
    frame, command = summary["frame_ms"], summary["gesture_to_command_ms"]
    console.print(f"{summary['frames']} frames, {summary['gestures']} gestures ({summary['sent']} sent to the PRTM); "
                  f"per frame p50 {frame.get('p50', 0):.2f} / p99 {frame.get('p99', 0):.2f} ms; "
                  f"gesture to robot command p99 {command.get('p99', 0):.1f} ms over {command['n']}", highlight=False)
    write_atomic(log_path.with_suffix(".summary.json"), lambda tmp: tmp.write_text(json.dumps(summary, indent=2) + "\n"))
    if snapshot is not None:
        console.print(f"snapshot: {snapshot}")
    if writer is not None:
        console.print(f"recording: {target}")
    print(log_path)
