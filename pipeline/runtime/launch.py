"""``hri deploy`` assembled from its options: bundle, worker script, segmentation thresholds,
tasks, source, robot, speech, screen, transcript and recording, then one live run.

:func:`check` makes every option a :class:`DeployPlan` before anything opens (no source, robot,
screen or file): each check a one-line :class:`~pipeline.errors.UserError`, in a fixed order.
The robot's spec comes first (``--robot sim`` needs ``hri[sim]``, which ``hri[runtime]`` lacks),
then the bundle: loaded, verified and admitted (:func:`pipeline.bundle.signing.admit`: a real
robot runs only a bundle signed by a trusted key, unless ``allow_unsigned``); no file the run
writes (transcript, summary, snapshot) may exist yet. What only an open source can tell (a
replay's layout against the bundle's) is checked at start, before the robot connects.
The run ends with the script, ``duration``, Ctrl-C (SIGTERM too, where the command maps it so)
or an error: whichever it is, the robot is stopped, speech ends, the recording is closed and
``<transcript>.summary.json`` gets the run's latencies.
"""

from __future__ import annotations

import contextlib
import json
from collections.abc import Callable
from dataclasses import dataclass
from datetime import datetime, timezone
from pathlib import Path
from typing import TYPE_CHECKING, Any

from pipeline.bundle.load import Bundle
from pipeline.errors import UserError
from pipeline.fileio import write_new
from pipeline.workspace import Workspace, check_subject, unique_path

if TYPE_CHECKING:
    from pipeline.runtime.deploy import DeployConfig
    from pipeline.runtime.robots import RobotSpec
    from pipeline.runtime.script import Script
    from pipeline.runtime.tasks import Mapping, Tasks
    from pipeline.sources import SourceSpec


@dataclass(frozen=True)
class DeployOptions:
    """What ``hri deploy`` was asked for (its options' help says what each one means)."""

    bundle: Path | None
    source: str
    driver: str | None
    uwb: str | None
    subject: str | None
    robot: str
    tasks: str
    gestures: str
    calibration: Path | None
    script: Path | None
    sequence: bool
    speech: str
    screen: str
    screen_port: int
    record: bool
    log: Path | None
    snapshot: Path | None
    realtime: bool | None
    duration: float | None
    zone: float
    seed: int
    trust: tuple[Path, ...] = ()
    allow_unsigned: bool = False
    early_end: float | None = None
    merge: float | None = None


@dataclass(frozen=True)
class DeployResult:
    """How the run went: :meth:`~pipeline.runtime.deploy.Stats.summary`, the transcript, the MCAP if recorded."""

    summary: dict[str, Any]
    log: Path
    interrupted: bool
    recording: Path | None


@dataclass(frozen=True)
class DeployPlan:
    """A run with every option checked and nothing opened yet: what :func:`deploy` opens and runs."""

    bundle: Bundle
    warning: str | None  # said before the run: the bundle is unsigned or its key untrusted
    worker: Script | None
    subject: str
    live: bool  # paced by the clock: speech on with --speech auto, the recording's wall clock
    thresholds: dict[str, float]
    w: int
    k_s: float
    tasks: Tasks
    mapping: Mapping
    source: SourceSpec
    robot: RobotSpec
    speak: bool
    screen: bool
    log: Path
    config: DeployConfig


def _recording(ws: Workspace, o: DeployOptions, who: str, bundle: Bundle, src: Any, live: bool):
    """The new MCAP of the live session and its writer."""
    from pipeline.recording.writer import RecordingWriter

    session = {"subject": who, "protocol": "deploy", "source": o.source, "bundle": bundle.version, "robot": o.robot}
    target = ws.new_recording(who)
    target.parent.mkdir(parents=True, exist_ok=True)
    return target, RecordingWriter(target, src.layout, session, wall_clock=live)


def _outputs(ws: Workspace, o: DeployOptions) -> Path:
    """The transcript's path (``--log``, else a new one in artifacts/deploy); it, the summary
    beside it and the ``--snapshot`` must not exist: a run never overwrites a file."""
    log = o.log or unique_path(ws.artifacts / "deploy", datetime.now(timezone.utc).strftime("%Y%m%dT%H%M%SZ"), ".jsonl")
    for path, option in ((log, "--log"), (log.with_suffix(".summary.json"), "--log"), (o.snapshot, "--snapshot")):
        if path is not None and (path.exists() or path.is_symlink()):
            raise UserError(f"{path} exists; choose another {option} (hri deploy never overwrites a file)")
    return log


def _admit(ws: Workspace, o: DeployOptions, b: Bundle, real: bool) -> str | None:
    """Refuse a bundle the robot may not run; the warning to show for one it runs unsigned."""
    from pipeline.bundle.signing import admit, trusted_keys

    return admit(b.source, b.signer, trusted_keys(o.trust, ws.trust), real, o.allow_unsigned).warning


def _check_choices(o: DeployOptions) -> None:
    """The options whose values are a fixed set or a range."""
    if o.speech not in ("espeak", "none", "auto"):
        raise UserError(f"--speech must be espeak, none or auto, got {o.speech!r}")
    if o.screen not in ("web", "none"):
        raise UserError(f"--screen must be web or none, got {o.screen!r}")
    if not 0 <= o.screen_port <= 65535:
        raise UserError(f"--screen-port must be 0 to 65535, got {o.screen_port}")
    if not o.zone > 0:
        raise UserError(f"--zone must be a radius above 0 m (inf: no gate), got {o.zone}")


def check(ws: Workspace, o: DeployOptions) -> DeployPlan:
    """Every check of the run, in the module docstring's order; opens nothing and writes nothing."""
    from pipeline.runtime.robots import parse_robot

    robot = parse_robot(o.robot)
    _check_choices(o)  # before the imports the rest needs: a bad option is told at once

    from pipeline.bundle.load import newest as newest_bundle
    from pipeline.runtime import load_bundle
    from pipeline.runtime.deploy import DeployConfig
    from pipeline.runtime.recognizer import RecognizerConfig, segmentation_for
    from pipeline.runtime.script import load_script
    from pipeline.runtime.tasks import load_mapping, load_tasks
    from pipeline.sources import parse_source

    b = load_bundle(o.bundle or newest_bundle(ws.artifacts / "bundles"))
    b.verify()
    warning = _admit(ws, o, b, robot.real)  # said once every check has passed: a refused run needs no warning
    worker = load_script(o.script) if o.script else None
    if worker and not o.source.startswith("sim"):
        raise UserError("--script drives the simulated worker: use it with --source sim")
    who = check_subject(o.subject or (worker.subject if worker else "A"))
    live = o.realtime if o.realtime is not None else worker is None
    thresholds, w, k_s = segmentation_for(b, o.calibration)
    task_tree, mapping = load_tasks(o.tasks), load_mapping(o.gestures)
    mapping.check(b.labels, b.source)
    source = parse_source(o.source, o.driver, o.uwb)
    config = DeployConfig(RecognizerConfig.from_options(o.zone, o.early_end, o.merge), max_s=o.duration)
    log = _outputs(ws, o)
    if o.snapshot is not None and robot.kind != "sim":
        raise UserError("--snapshot needs --robot sim")
    return DeployPlan(b, warning, worker, who, live, thresholds, w, k_s, task_tree, mapping, source, robot,
                      o.speech == "espeak" or (o.speech == "auto" and live), o.screen == "web", log, config)


def deploy(ws: Workspace, o: DeployOptions, on_log: Callable[[dict[str, Any]], None],
           on_ready: Callable[[str | None], None], *, on_warning: Callable[[str], None]) -> DeployResult:
    """:func:`check` the options, open the source, robot, speech and screen, call ``on_ready``
    with the screen's URL (None without one) and run.

    ``on_log`` sees every transcript entry as it is written; ``on_warning`` gets the one line
    said before the run when the bundle is unsigned or its key untrusted."""
    plan = check(ws, o)  # before these imports: a bad --robot or --screen is told before a second of them
    from pipeline.runtime.deploy import Runtime
    from pipeline.runtime.screen import Screen
    from pipeline.runtime.script import ScriptRunner
    from pipeline.speech import Speaker

    b, log_path, who, live = plan.bundle, plan.log, plan.subject, plan.live
    src = plan.source.open(who, seed=o.seed, realtime=live)
    bot = plan.robot.open(plan.tasks.rel_vel)
    speaker = Speaker(enabled=plan.speak)
    view = Screen(port=o.screen_port).start() if plan.screen else None
    folder = ws.subject_folder(who)
    made = [d for d in (*log_path.parents, folder, *folder.parents) if not d.exists()]  # deepest first
    log_path.parent.mkdir(parents=True, exist_ok=True)
    target, writer = _recording(ws, o, who, b, src, live) if o.record else (None, None)
    interrupted = False
    try:
        transcript = open(log_path, "x")  # exclusive: a file that appeared since the check stays as it is
    except FileExistsError:
        raise UserError(f"{log_path} exists; choose another --log (hri deploy never overwrites a file)") from None
    with transcript:
        runtime = Runtime(b, src, bot, plan.tasks, plan.mapping, plan.thresholds, plan.w, plan.k_s, speak=speaker.say,
                          screen=view, transcript=transcript, writer=writer,
                          script=ScriptRunner(plan.worker, src.cue) if plan.worker else None,
                          sequence_mode=o.sequence, config=plan.config, on_log=on_log, snapshot=o.snapshot)
        try:
            if plan.warning:
                on_warning(plan.warning)
            on_ready(view.url if view is not None else None)
            runtime.run()
        except KeyboardInterrupt:
            interrupted = True
        finally:  # on every way out, an error too (even one in on_log): the robot was stopped by run()
            speaker.stop()
            if writer is not None:
                writer.close()
            summary = runtime.stats.summary()
            if runtime.started:
                write_new(log_path.with_suffix(".summary.json"),
                          lambda tmp: tmp.write_text(json.dumps(summary, indent=2) + "\n"), "--log")
            else:  # a run that never began (the robot unreachable, ...) leaves nothing behind: it made these, empty
                for path in (log_path, target):
                    if path is not None:
                        path.unlink(missing_ok=True)
                for folder in made:
                    with contextlib.suppress(OSError):  # one another process has filled meanwhile stays
                        folder.rmdir()
    return DeployResult(summary, log_path, interrupted, target)
