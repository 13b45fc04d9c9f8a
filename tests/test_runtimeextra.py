"""The runtime extra (issue 20, point 8): what the cell PC runs works with ``hri[runtime]`` alone.

A fresh venv gets exactly the distributions ``pip install "hri[runtime]"`` would: the closure
of the tree's pyproject requirements (core and ``runtime``), each dependency's requirements read
from this venv's installed metadata, markers evaluated; each distribution's top-level entries
(its RECORD) linked in, and the tree on a ``.pth``. Offline and about a second to build. In it
the bundle commands and ``hri deploy --robot dry|kst://`` run; ``--robot sim`` is one line.

Then, in this venv: ``hri deploy`` checks every option before it opens anything. Each bad option
runs against a fake KST server, with the screen on a known port and ``--record``: the server
sees no connection, the port stays free, the workspace gains no file.
"""

from __future__ import annotations

import importlib.metadata as md
import os
import socket
import subprocess
import sys
import tomllib
import venv
from pathlib import Path

import pytest
from conftest import ROOT, invoke_hri
from fake_kst import FakeKstServer
from packaging.requirements import Requirement
from packaging.utils import canonicalize_name

#: What the cell PC must never need: the training stack, the simulator and its plots.
ABSENT = ("torch", "sklearn", "deap", "pandas", "pyarrow", "pybullet", "matplotlib", "skl2onnx", "aeon", "h5py")
BUNDLE = "artifacts/bundles/hri-1.0.0.onnx"
QUIET = ("--screen", "none", "--speech", "none", "--fast")


def runtime_closure(extra: str = "runtime") -> set[str]:
    """The distributions ``pip install "hri[EXTRA]"`` brings (hri's own requirements from the
    tree's pyproject.toml, theirs from this venv's metadata), by canonical name, hri left out."""
    project = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]
    todo = [Requirement(r) for r in (*project["dependencies"], *project["optional-dependencies"][extra])]
    seen: dict[str, set[str]] = {}
    while todo:
        req = todo.pop()
        name, extras = canonicalize_name(req.name), set(req.extras)
        if name in seen and extras <= seen[name]:
            continue
        seen.setdefault(name, set()).update(extras)
        for text in md.distribution(name).requires or ():
            dep = Requirement(text)
            if dep.marker is None or any(dep.marker.evaluate({"extra": e}) for e in seen[name] or {""}):
                todo.append(dep)
    return set(seen)


def make_venv(target: Path, distributions: set[str]) -> Path:
    """A venv (no pip) in which only ``distributions`` and the tree import; its python."""
    venv.EnvBuilder(with_pip=False, symlinks=True).create(target)
    site = next((target / "lib").glob("python3*/site-packages"))
    for name in distributions:
        dist = md.distribution(name)
        for top in {f.parts[0] for f in dist.files or ()} - {"..", "__pycache__"}:
            link = site / top
            if not link.exists():  # a namespace package two distributions share: linked once
                link.symlink_to(Path(dist.locate_file(top)))
    (site / "hri-tree.pth").write_text(f"{ROOT}\n")
    return target / "bin" / "python"


@pytest.fixture(scope="module")
def runtime_python(tmp_path_factory) -> Path:
    return make_venv(tmp_path_factory.mktemp("runtime") / "venv", runtime_closure())


def hri_in(python: Path, *args: str | os.PathLike, cwd: Path) -> tuple[int, str, str]:
    """``hri ARGS`` run by ``python`` with nothing of this venv on its path."""
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "HRI_WORKSPACE", "VIRTUAL_ENV")}
    env.update(COLUMNS="200", NO_COLOR="1")
    proc = subprocess.run([str(python), "-m", "cli.app", *map(str, args)], cwd=cwd, env=env,
                          capture_output=True, text=True, timeout=120, check=False)
    return proc.returncode, proc.stdout, proc.stderr


def files(root: Path) -> list[Path]:
    return sorted(root.rglob("*"))


def test_the_closure_is_the_cell_pcs_and_nothing_of_training_or_simulation(runtime_python):
    closure = runtime_closure()
    assert {"numpy", "scipy", "onnxruntime", "onnx", "cryptography", "mcap", "pyserial"} <= closure
    assert not {"torch", "scikit-learn", "deap", "pandas", "pyarrow", "pybullet", "matplotlib"} & closure
    probe = ("import importlib.util, pipeline, onnxruntime, serial; print(pipeline.__file__); "
             f"print(*[m for m in {ABSENT!r} if importlib.util.find_spec(m) is not None])")
    proc = subprocess.run([str(runtime_python), "-c", probe], capture_output=True, text=True, timeout=60,
                          env={"PATH": os.environ["PATH"]}, check=False)
    assert proc.returncode == 0, proc.stderr
    where, importable = proc.stdout.splitlines()
    assert where == str(ROOT / "pipeline" / "__init__.py") and importable == ""


def test_bundle_commands_run_on_the_runtime_extra(runtime_python, deploy_workspace, tmp_path):
    ws = deploy_workspace
    code, out, err = hri_in(runtime_python, "--help", cwd=ws)
    assert code == 0 and "deploy" in out, err
    code, out, err = hri_in(runtime_python, "bundle", "inspect", BUNDLE, cwd=ws)
    assert code == 0 and "content sha256" in out, err
    code, out, err = hri_in(runtime_python, "bundle", "keygen", tmp_path / "keys", cwd=ws)
    assert code == 0 and (tmp_path / "keys/hri-signing.pub").is_file(), err
    code, out, err = hri_in(runtime_python, "bundle", "verify", BUNDLE, "--trust", tmp_path / "keys/hri-signing.pub", cwd=ws)
    assert code == 0 and "reference outputs reproduced" in out and "unsigned" in out, err


def test_deploy_dry_on_a_replay_records_on_the_runtime_extra(runtime_python, deploy_workspace, tmp_path):
    ws = tmp_path / "ws"
    (ws / "artifacts/bundles").mkdir(parents=True)
    (ws / BUNDLE).write_bytes((deploy_workspace / BUNDLE).read_bytes())
    replay, log = deploy_workspace / "recordings/A/20260105T090000Z.mcap", tmp_path / "run.jsonl"
    code, out, err = hri_in(runtime_python, "deploy", "--robot", "dry", "--source", f"replay:{replay}", "--duration", "2",
                            *QUIET, "--record", "--log", log, cwd=ws)
    assert code == 0, err
    assert "frames" in out and log.is_file() and log.with_suffix(".summary.json").is_file()
    assert len(list((ws / "recordings/A").glob("*.mcap"))) == 1 and "recording:" in out


def test_deploy_drives_a_kst_robot_on_the_runtime_extra(runtime_python, deploy_workspace, tmp_path):
    """The default source, the simulated worker, needs no simulator package either (only the robot does)."""
    with FakeKstServer() as server:
        code, out, err = hri_in(runtime_python, "deploy", "--robot", f"kst://127.0.0.1:{server.port}", "--allow-unsigned",
                                "--duration", "1", *QUIET, "--log", tmp_path / "run.jsonl", cwd=deploy_workspace)
        connections, received = server.connections, list(server.received)
    assert code == 0, err
    assert connections >= 1 and "getJointsPositions" in received


def test_a_serial_kio_address_without_pyserial_is_refused_as_it_is_parsed(monkeypatch):
    from pipeline.errors import UserError
    from pipeline.sources import kio

    assert kio.parse_address("serial:///dev/ttyUSB0").device == "/dev/ttyUSB0"  # pyserial is here
    real = kio.importlib.util.find_spec
    monkeypatch.setattr(kio.importlib.util, "find_spec", lambda name, *a: None if name == "serial" else real(name, *a))
    with pytest.raises(UserError, match=r'serial addresses need pyserial: pip install "hri\[runtime\]"'):
        kio.parse_address("serial:///dev/ttyUSB0")
    assert kio.parse_address("tcp://127.0.0.1:7000").port == 7000


def test_robot_sim_without_the_simulator_is_one_line_naming_the_extra(runtime_python, deploy_workspace):
    before = files(deploy_workspace)
    for args in ((), ("--robot", "sim", "--snapshot", "end.png")):  # the default robot; and asked for
        code, out, err = hri_in(runtime_python, "deploy", *args, cwd=deploy_workspace)
        assert code == 1 and out == "", (args, err)
        assert err.startswith("hri: error: --robot sim") and 'pip install "hri[sim]"' in err and err.count("\n") == 1, err
    assert files(deploy_workspace) == before


# ---- every option checked before anything opens (in this venv, with the simulator) ----------------

def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _port_free(port: int) -> bool:
    with socket.socket() as s:
        try:
            s.bind(("127.0.0.1", port))
        except OSError:
            return False
        return True


#: Each bad option (or combination), by what it gets wrong; ``{ws}`` is the workspace, ``{tmp}``
#: a folder of the test's with ``taken.jsonl`` and ``tampered.onnx`` in it.
BAD = {
    "speech": ("--speech", "loud"),
    "screen": ("--screen", "tv"),
    "screen-port": ("--screen-port", "70000"),
    "snapshot without sim": ("--snapshot", "{tmp}/end.png"),
    "robot url": ("--robot", "kst://127.0.0.1:notaport"),
    "source kind": ("--source", "usb:0"),
    "source cell": ("--source", "cell"),
    "replay missing": ("--source", "replay:{tmp}/missing.mcap"),
    "techmcs without driver": ("--source", "techmcs:COM3"),
    "driver missing": ("--source", "techmcs:COM3", "--driver", "no_such_sdk:Hub"),
    "uwb with sim": ("--uwb", "tcp://127.0.0.1:7000"),
    "uwb address": ("--source", "techmcs:COM3", "--driver", "no_such_sdk:Hub", "--uwb", "udp://x"),
    "tasks": ("--tasks", "{tmp}/missing.yaml"),
    "gestures": ("--gestures", "{tmp}/missing.yaml"),
    "script": ("--script", "{tmp}/missing.yaml"),
    "script with replay": ("--script", "bring-tool", "--source",
                           "replay:{ws}/recordings/A/20260105T090000Z.mcap"),
    "calibration": ("--calibration", "{tmp}/missing.json"),
    "log exists": ("--log", "{tmp}/taken.jsonl"),
    "zone": ("--zone", "-1"),
    "subject": ("--subject", "a/b"),
    "bundle missing": ("{tmp}/missing.onnx",),
    "bundle tampered": ("{tmp}/tampered.onnx",),
    "trust key missing": ("--trust", "{tmp}/missing.pub"),
}


@pytest.fixture(scope="module")
def kst_server():
    with FakeKstServer() as server:
        yield server


def _deploy(ws: Path, server: FakeKstServer, port: int, *extra: str | Path) -> tuple[int, str, str]:
    """``hri deploy`` of an unsigned bundle (allowed) on the KST server, the screen on ``port``,
    recording; ``extra`` added last (the bundle's path may come among them)."""
    return invoke_hri("deploy", "--robot", f"kst://127.0.0.1:{server.port}", "--allow-unsigned", "--screen", "web",
                      "--screen-port", str(port), "--speech", "none", "--fast", "--duration", "0.5", "--record",
                      *extra, cwd=ws)


def test_the_good_options_do_connect_bind_and_write(deploy_workspace, kst_server, tmp_path):
    """The control: with nothing wrong the same command reaches the robot and writes its files."""
    before, connections = files(deploy_workspace), kst_server.connections
    code, out, err = _deploy(deploy_workspace, kst_server, _free_port(), "--log", tmp_path / "run.jsonl")
    assert code == 0, err
    assert kst_server.connections > connections and "screen: http://127.0.0.1:" in out
    assert len(files(deploy_workspace)) > len(before) and (tmp_path / "run.jsonl").is_file()


@pytest.mark.parametrize("what", BAD)
def test_a_bad_option_opens_nothing(what, deploy_workspace, kst_server, tmp_path):
    (tmp_path / "taken.jsonl").write_text("")
    (tmp_path / "tampered.onnx").write_bytes((deploy_workspace / BUNDLE).read_bytes().replace(b"SG1", b"SG9", 1))
    bad = [arg.format(ws=deploy_workspace, tmp=tmp_path) for arg in BAD[what]]
    before, connections, port = files(deploy_workspace), kst_server.connections, _free_port()
    code, out, err = _deploy(deploy_workspace, kst_server, port, *bad)
    assert code == 1 and err.startswith("hri: error: ") and err.count("\n") == 1, err
    assert kst_server.connections == connections, "the robot was connected"
    assert _port_free(port), "the screen was bound"
    assert files(deploy_workspace) == before and "screen:" not in out
