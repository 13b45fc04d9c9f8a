"""Shared helpers: synthetic recordings (``pipeline.recording.synthetic``), simulated
workspaces built once per run, and running ``hri`` as a user would."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
from collections.abc import Callable
from pathlib import Path

import pytest

from pipeline.recording.synthetic import Written, write_recording
from pipeline.recording.writer import RecordingWriter

ROOT = Path(__file__).resolve().parents[1]
#: How far a float64 graph's float32 probabilities may be from float64 ones: half a float32 step
#: below 1 (2^-25, 3.0e-8), plus float64 noise. The bundle's MLP and CNN heads agree to this.
FLOAT32_ROUNDING = 2.0**-25 + 1e-12

#: A layout that exercises the less common paths: partial axes, a magnetometer, euler.
PARTIAL_LAYOUT = {
    "name": "partial-mag-euler",
    "rate_hz": 50,
    "sites": {
        "wrist": {"acc": "xyz", "gyr": "xz", "quat": "wxyz", "mag": "xyz"},
        "head": {"acc": "xyz", "euler": "xyz"},  # no gyr: the Imu marks it absent
        "chest": {"mag": "xyz"},  # a magnetometer alone: only a MagneticField channel
    },
}


def run_hri(*args: str | os.PathLike, cwd: str | os.PathLike | None = None, env: dict[str, str] | None = None,
            timeout: float = 60) -> tuple[int, str, str]:
    """Run ``python -m cli.app ARGS`` in a new process, as a user runs ``hri``; (returncode, stdout, stderr).

    For what only a process shows (its start-up, its exit status); every other command test uses
    :func:`invoke_hri`, which skips the second or more of Python and import start-up per run."""
    full_env = {k: v for k, v in os.environ.items() if k != "HRI_WORKSPACE"}
    full_env.update({"COLUMNS": "200", "NO_COLOR": "1", "PYTHONPATH": str(ROOT)})
    full_env.update(env or {})
    proc = subprocess.run([sys.executable, "-m", "cli.app", *map(str, args)], cwd=cwd, env=full_env,
                          capture_output=True, text=True, timeout=timeout, check=False)
    return proc.returncode, proc.stdout, proc.stderr


def invoke_hri(*args: str | os.PathLike, cwd: str | os.PathLike | None = None,
               env: dict[str, str] | None = None) -> tuple[int, str, str]:
    """``hri ARGS`` through ``cli.app.main`` in this process; what ``run_hri`` returns.

    The same ``main`` a process runs: a user error is one stderr line and exit 1, and anything
    else it raises fails the test, as a traceback would fail the user.
    """
    import contextlib
    import io

    from cli.app import main
    from cli.common import console, err_console

    out, err = io.StringIO(), io.StringIO()
    with pytest.MonkeyPatch.context() as mp:
        mp.delenv("HRI_WORKSPACE", raising=False)
        for key, value in {"COLUMNS": "200", "NO_COLOR": "1", **(env or {})}.items():
            mp.setenv(key, value)
        for shared in (console, err_console):  # made at import, they read COLUMNS then: as wide as run_hri's
            mp.setattr(shared, "width", 200)
        if cwd is not None:
            mp.chdir(cwd)
        mp.setattr(sys, "argv", ["hri", *map(str, args)])
        with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
            try:
                main()
                code = 0
            except SystemExit as exc:
                code = exc.code if isinstance(exc.code, int) else int(exc.code is not None)
    return code, out.getvalue(), err.getvalue()


def run_steps(root: Path, *commands: tuple[str, ...]) -> None:
    """Run each ``hri`` command in workspace ``root``, in order; a failure fails with its error."""
    for args in commands:
        code, _, err = invoke_hri(*args, cwd=root)
        assert code == 0, f"hri {' '.join(args)}: {err}"


def wait_until(condition: Callable[[], bool], timeout_s: float = 3.0) -> bool:
    """Poll ``condition()`` (another thread's doing: a server's, a fake robot's) until it holds or
    ``timeout_s`` passes; whether it came true."""
    import time

    deadline = time.monotonic() + timeout_s
    while not condition():
        if time.monotonic() > deadline:
            return False
        time.sleep(0.002)
    return True


@pytest.fixture(scope="session")
def technaid_file(tmp_path_factory) -> Written:
    """A 10-second technaid-5 session (with UWB and annotations), written once per run."""
    return write_recording(tmp_path_factory.mktemp("rec") / "technaid.mcap", "technaid-5", seconds=10.0, seed=1)


@pytest.fixture(scope="session")
def partial_file(tmp_path_factory) -> Written:
    """A session of ``PARTIAL_LAYOUT``: gyr xz, a magnetometer, an euler site."""
    return write_recording(tmp_path_factory.mktemp("rec") / "partial.mcap", PARTIAL_LAYOUT, seconds=6.0, seed=2)


def simulate(path: str | Path, subject: str, protocol="segmentation", seed: int = 0) -> Path:
    """Record a simulated session of ``protocol`` (a name, a path or a ``Protocol``) to ``path``."""
    from pipeline.protocol import Protocol, load_protocol
    from pipeline.recorder import record_session
    from pipeline.sim.source import SimSource

    proto = protocol if isinstance(protocol, Protocol) else load_protocol(protocol)
    src = SimSource(subject, seed=seed)
    src.connect()
    Path(path).parent.mkdir(parents=True, exist_ok=True)
    with RecordingWriter(path, src.layout, {"subject": subject, "protocol": proto.name}, wall_clock=False) as w:
        record_session(src, proto, w)
    return Path(path)


GESTURE_LABELS = [f"SG{i}" for i in range(1, 9)] + [f"DG{i}" for i in range(1, 5)]


def built_once(tmp_path_factory, name: str, build: Callable[[Path], None]) -> Path:
    """A directory that ``build(root)`` fills once per run, and this process's own copy of it.

    Under pytest-xdist the workers share one build: the first to ask builds under a lock, the
    others wait and copy. Each gets a copy so that what one writes no other worker sees.
    """
    if "PYTEST_XDIST_WORKER" not in os.environ:
        root = tmp_path_factory.mktemp(name)
        build(root)
        return root
    from filelock import FileLock

    run = tmp_path_factory.getbasetemp().parent  # this run's directory, common to its workers
    shared, done = run / name, run / f"{name}.done"
    with FileLock(str(run / f"{name}.lock")):
        if not done.exists():
            shutil.rmtree(shared, ignore_errors=True)  # a worker before this one failed half-way
            shared.mkdir()
            build(shared)
            done.touch()
    return Path(shutil.copytree(shared, tmp_path_factory.mktemp(name) / "ws"))


def _build_gestures(root: Path) -> None:
    """Small gesture sessions of A, B and C, and their oracle-segmented datasets."""
    from pipeline.protocol import expand

    proto = expand({"name": "small", "seed": 0, "sections": [
        {"gestures": {"labels": GESTURE_LABELS, "repetitions": 8, "sg_s": 3.0, "dg_s": 5.0, "rest_s": 1.0}},
        {"composed": {"sequences": [["DG1", "SG2"], ["DG3", "SG7"]], "repetitions": 4, "step_s": 12}}]})
    for subject in ("A", "B", "C"):
        simulate(root / "recordings" / subject / "20260105T090000Z.mcap", subject, proto)
    code, _, err = invoke_hri("dataset", "build", "--subjects", "A,B,C", "--segmentation", "oracle", cwd=root)
    assert code == 0, err


@pytest.fixture(scope="session")
def gesture_workspace(tmp_path_factory) -> Path:
    """A workspace with small gesture sessions of A, B and C and their datasets (built once per run).
    Tests that write into it copy it first."""
    return built_once(tmp_path_factory, "gestures", _build_gestures)


@pytest.fixture(scope="session")
def trained_workspace(gesture_workspace, tmp_path_factory) -> Path:
    """``gesture_workspace`` with ``hri train --subjects A,B`` run in it (the default heads: MLP and
    SVM, for SG and DG), trained once per run. Tests that write into it copy it first."""

    def build(root: Path) -> None:
        shutil.copytree(gesture_workspace, root, dirs_exist_ok=True)
        code, _, err = invoke_hri("train", "--subjects", "A,B", cwd=root)
        assert code == 0, err

    return built_once(tmp_path_factory, "trained", build)


@pytest.fixture(scope="session")
def deploy_workspace(gesture_workspace, tmp_path_factory) -> Path:
    """``gesture_workspace`` plus the experts' calibration, motion-segmented datasets, MLPs and a
    bundle (artifacts/bundles/hri-1.0.0.onnx) that ships the experts' thresholds."""

    def build(root: Path) -> None:
        shutil.copytree(gesture_workspace, root, dirs_exist_ok=True)
        for subject in ("A", "B"):
            simulate(root / "recordings" / subject / "20260105T080000Z.mcap", subject, "calibration")
        run_steps(root, ("calibrate", "--subject", "experts", "--from", "A,B", "--generations", "20"),
                  ("dataset", "build", "--subjects", "A,B,C", "--segmentation", "motion",
                   "--calibration", "artifacts/calibration/experts.json"),
                  ("train", "--subjects", "A,B", "--model", "mlp"),
                  ("export",))

    return built_once(tmp_path_factory, "deploy", build)


def run_scenario(ws: Path, script_name: str, robot, config=None, **kw):
    """``pipeline/data/scenarios/<script_name>`` acted out by the simulated worker (seed 0) against ``robot`` with
    the workspace's bundle, as ``hri deploy`` runs it: (runtime, stats, transcript entries)."""
    import io
    import json

    from pipeline.runtime import load_bundle
    from pipeline.runtime.deploy import DeployConfig, Runtime
    from pipeline.runtime.script import ScriptRunner, load_script
    from pipeline.runtime.tasks import load_mapping, load_tasks
    from pipeline.sim.source import SimSource

    bundle = load_bundle(ws / "artifacts/bundles/hri-1.0.0.onnx")
    seg = bundle.manifest["segmentation"]
    script = load_script(ROOT / "pipeline" / "data" / "scenarios" / script_name)
    source = SimSource(script.subject, seed=0)
    transcript = io.StringIO()
    runtime = Runtime(bundle, source, robot, load_tasks(), load_mapping(), seg["thresholds"], seg["w"], seg["k_s"],
                      transcript=transcript, script=ScriptRunner(script, source.cue),
                      config=config or DeployConfig(max_s=150), **kw)
    stats = runtime.run()
    return runtime, stats, [json.loads(line) for line in transcript.getvalue().splitlines()]


def causes(entries: list[dict]) -> list[tuple[str, str]]:
    """The (source, target) of every PRTM transition in a transcript."""
    return [(e["source"], e["target"]) for e in entries if e["type"] == "transition"]


#: Inputs to the PRTM other than commands, for the property tests: a timer tick, the robot
#: arriving at its target, the robot link failing, the safety condition clearing.
PRTM_EVENTS = ("tick", "arrive", "fault", "clear")


def prtm_event(prtm, kind: str, now: float) -> None:
    """Feed one of ``PRTM_EVENTS`` to ``prtm`` at ``now``."""
    from pipeline.runtime.robots.base import RobotState

    if kind == "tick":
        prtm.tick(now)
    elif kind == "arrive":
        prtm.robot(RobotState(True, "arrived", prtm.target), now)
    elif kind == "fault":
        prtm.robot(RobotState(False, "failed", error="link lost"), now)
    else:
        prtm.clear(now)


# ---- strict skips (issue 16): the only skips a run may have -------------------------------------------

from strict_skips import StrictSkips  # noqa: E402 - kept in this block

pytest_plugins = ["pytester"]  # tests/test_strict_skips.py runs small suites with it

#: The skips allowed: only things outside the project's control, each as (test id without its
#: parameters, pattern its skip reason must match, why it is allowed). Any other skip, or one of
#: these for another reason, fails the session (tests/strict_skips.py).
ALLOWED_SKIPS = (
    ("tests/test_recording.py::test_go_mcap_info_and_doctor", r"^(no official Go `mcap` binary on PATH|`mcap` on PATH)",
     "the official Go mcap CLI is a separate binary that no Python package installs"),
    ("tests/test_real_data.py::test_the_shipped_eaai_layout_reads_the_real_files", r"^the shared EAAI dataset is not here$",
     "the EAAI files are in ../shared/datasets, which only a clone with shared/ beside it has"),
    ("tests/test_uc2017.py::test_real_file", r"^the UC2017 data set is not here$",
     "the UC2017 file is in ../shared/datasets, which only a clone with shared/ beside it has"),
    ("tests/faults/test_link_and_security.py::test_the_prtm_socket_off_loopback_needs_its_token_on_every_connection",
     r"^(binding 0\.0\.0\.0 is not permitted here|no non-loopback local address)", "the host's network may forbid it"),
    ("tests/faults/test_link_and_security.py::test_the_screen_off_loopback_needs_its_token_on_every_request",
     r"^(binding 0\.0\.0\.0 is not permitted here|no non-loopback local address)", "the host's network may forbid it"),
    ("tests/faults/test_recorder_faults.py::test_disk_full_on_a_real_tmpfs", r"^(cannot mount a tmpfs here|no mount command)",
     "mounting needs a privilege a container may not have"),
)


def pytest_configure(config: pytest.Config) -> None:
    """Check skips in the main process only: pytest-xdist's workers hand their reports to it."""
    if not hasattr(config, "workerinput"):
        config.pluginmanager.register(StrictSkips(ALLOWED_SKIPS), "strict-skips")
