"""The recorder under faults: SIGKILL, SIGINT/SIGTERM, a full disk and a failing write.

Live runs use ``hri record --realtime --no-speech`` on the simulated worker, started through
a small launcher that runs the real ``cli.app.main`` with a tap on ``SimSource``: every batch
the source hands the recorder is appended (with its wall time) to a side file by one
``os.write``, so the truth of "what the source emitted up to the kill" survives the kill too.
The tap only observes. In real time the worker reacts to prompts when the wall clock shows
them, so only stamps and link times repeat an offline ``simulate()`` run; the tap is the
reference for values. Offline runs (disk full) are deterministic: ``simulate()`` is their
reference, values included.
"""

from __future__ import annotations

import errno
import os
import pickle
import shutil
import signal
import struct
import subprocess
import sys
import time
import warnings
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest
import yaml
from conftest import ROOT, invoke_hri, simulate

from pipeline.frames import Annotation, ImuBatch
from pipeline.protocol import STEP_KINDS, load_protocol
from pipeline.recording.reader import Recording, read_recording

pytestmark = pytest.mark.faults

SUBJECT, SEED = "A", 7
RATE_HZ = 25
#: The writer's promise: a killed recorder keeps every frame older than this (it closes a live
#: chunk every half second of wall clock; the rest is for reading, on a busy machine too).
LOSS_S = 1.0
#: How far behind the wall clock the recorder may have read when a signal stops it: reads are
#: <= 0.1 s apart (0.04 s at 25 Hz), and the machine may be busy.
SLACK_S = 0.3

# Runs the real CLI; HRI_TEST_TAP logs SimSource's connect and every batch it returns;
# HRI_TEST_ENOSPC_AFTER makes the recording's file a disk that fills after that many bytes.
LAUNCHER = r"""
import errno, io, os, pickle, struct, sys, time
tap, budget = os.environ.get("HRI_TEST_TAP"), os.environ.get("HRI_TEST_ENOSPC_AFTER")
if tap:
    from pipeline.sim.source import SimSource
    fd = os.open(tap, os.O_WRONLY | os.O_CREAT | os.O_APPEND, 0o644)
    def log(item):
        data = pickle.dumps(item)
        os.write(fd, struct.pack("<Q", len(data)) + data)
    connect, read = SimSource.connect, SimSource.read
    def tapped_connect(self):
        connect(self)
        log(("connect", self._wall0, self.start_ns))
    def tapped_read(self, until_ns=None):
        batch = read(self, until_ns)
        log(("read", time.monotonic_ns(), batch))
        return batch
    SimSource.connect, SimSource.read = tapped_connect, tapped_read
if budget:
    import pipeline.recording.writer as writer
    class FillingDisk(io.FileIO):
        def write(self, b):
            room = int(budget) - self.tell()
            if room <= 0:
                raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))
            return super().write(memoryview(b)[:room])  # a short write as the disk fills
    writer.open = lambda path, mode: io.BufferedWriter(FillingDisk(path, "x"))
sys.argv = ["hri", *sys.argv[1:]]
from cli.app import main
main()
"""


# -- helpers ------------------------------------------------------------------------------------

def _env(**extra: str) -> dict[str, str]:
    env = {k: v for k, v in os.environ.items() if k != "HRI_WORKSPACE"}
    env.update(COLUMNS="200", NO_COLOR="1", PYTHONPATH=str(ROOT), PYTHONDONTWRITEBYTECODE="1", **extra)
    return env


def _spawn(*args, cwd: Path, preexec_fn=None, **env: str) -> subprocess.Popen:
    """``hri ARGS`` through the launcher, in its own process group."""
    return subprocess.Popen([sys.executable, "-c", LAUNCHER, *map(str, args)], cwd=cwd, env=_env(**env),
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            start_new_session=True, preexec_fn=preexec_fn)


def _reap(procs) -> None:
    for p in procs:
        if p.poll() is None:
            try:
                os.killpg(p.pid, signal.SIGKILL)
            except ProcessLookupError:
                pass
        p.communicate(timeout=30)


@dataclass
class Tap:
    """What the source emitted: per-site frames, UWB fixes, and when each batch was handed over."""

    wall0_ns: int  # the source's connect: its clock is start_ns + (wall - wall0)
    start_ns: int
    imu: dict[str, ImuBatch]
    uwb_stamp: np.ndarray
    uwb_pos: np.ndarray


def _tap_items(path: Path) -> list[tuple]:
    data, pos, items = path.read_bytes() if path.exists() else b"", 0, []
    while pos + 8 <= len(data):
        (n,) = struct.unpack_from("<Q", data, pos)
        if pos + 8 + n > len(data):
            break  # killed mid-record: that batch never reached the writer either
        items.append(pickle.loads(data[pos + 8:pos + 8 + n]))
        pos += 8 + n
    return items


def _wait_connect(path: Path, proc: subprocess.Popen, timeout: float = 30.0) -> int:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        items = _tap_items(path)
        if items:
            return items[0][1]
        assert proc.poll() is None, proc.communicate()[1]
        time.sleep(0.005)
    raise AssertionError(f"no source connect within {timeout} s")


def _read_tap(path: Path) -> Tap:
    items = _tap_items(path)
    (_, wall0, start), reads = items[0], [b for kind, _, b in items[1:] if kind == "read"]
    imu: dict[str, list[ImuBatch]] = {}
    for batch in reads:
        for b in batch.imu:
            imu.setdefault(b.site, []).append(b)
    cat = lambda parts, q: None if getattr(parts[0], q) is None else np.concatenate([getattr(p, q) for p in parts])
    sites = {s: ImuBatch(s, *(cat(parts, q) for q in ("stamp_ns", "log_ns", "quat", "gyr", "acc", "mag")))
             for s, parts in imu.items()}
    uwb = [b.uwb for b in reads if b.uwb is not None and len(b.uwb)]
    return Tap(wall0, start, sites, np.concatenate([u.stamp_ns for u in uwb]) if uwb else np.empty(0, np.int64),
               np.concatenate([u.pos for u in uwb]) if uwb else np.empty((0, 3)))


def _read_strict(path: Path) -> Recording:
    """A strict read that also fails on any warning."""
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        return read_recording(path)


def _frames(rec: Recording) -> int:
    """Frames per site, which must agree: a chunk never holds half a frame."""
    counts = {site: len(b) for site, b in rec.imu.items()}
    assert len(set(counts.values())) == 1, f"sites differ in frame count: {counts}"
    first = next(iter(rec.imu.values())).stamp_ns
    assert all(np.array_equal(b.stamp_ns, first) for b in rec.imu.values())
    return next(iter(counts.values()))


def _assert_prefix(rec: Recording, imu: dict[str, ImuBatch], n: int, quantities=("stamp_ns", "log_ns", "quat", "gyr", "acc"),
                   uwb: tuple[np.ndarray, np.ndarray] | None = None) -> None:
    """``rec``'s frames are exactly the first ``n`` of ``imu`` (bit for bit), site by site."""
    assert set(rec.imu) == set(imu)
    for site, got in rec.imu.items():
        ref = imu[site]
        assert len(got) == n <= len(ref), (site, len(got), n, len(ref))
        for q in quantities:
            assert getattr(got, q) is not None, (site, q)
            np.testing.assert_array_equal(getattr(got, q), getattr(ref, q)[:n], err_msg=f"{site}.{q}")
    if uwb is not None:
        stamp, pos = uwb
        m = len(rec.uwb)
        assert m <= len(stamp)
        np.testing.assert_array_equal(rec.uwb.stamp_ns, stamp[:m])
        np.testing.assert_array_equal(rec.uwb.pos, pos[:m])


def _step_annotations(rec: Recording) -> list[Annotation]:
    return [a for a in rec.annotations if a.kind in STEP_KINDS]


def _recover(broken: Path, out: Path) -> Recording:
    code, stdout, err = invoke_hri("recordings", "recover", broken, "--out", out, cwd=out.parent)
    assert code == 0, err
    assert "Traceback" not in err and stdout.strip().splitlines()[-1] == str(out)
    return _read_strict(out)


# -- fixtures -----------------------------------------------------------------------------------

@pytest.fixture(scope="module")
def protocol(tmp_path_factory) -> Path:
    """A 10 s session: ready (2 s), then SG1 and DG1 twice in a seeded order, each with a rest."""
    path = tmp_path_factory.mktemp("faults") / "faults.yaml"
    path.write_text(yaml.safe_dump({"name": "faults", "seed": 3, "sections": [{"gestures": {
        "labels": ["SG1", "DG1"], "repetitions": 2, "sg_s": 1.5, "dg_s": 1.5, "rest_s": 0.5, "ready_s": 2.0}}]}))
    return path


@pytest.fixture(scope="module")
def reference(protocol, tmp_path_factory) -> Recording:
    """The same subject, seed and protocol simulated offline and uninterrupted."""
    return _read_strict(simulate(tmp_path_factory.mktemp("ref") / "ref.mcap", SUBJECT, protocol, seed=SEED))


def _record_args(protocol: Path, out: Path, realtime: bool = True) -> list:
    return ["record", "--subject", SUBJECT, "--protocol", protocol, "--seed", SEED, "--out", out,
            *(["--realtime", "--no-speech"] if realtime else [])]


# -- 1. SIGKILL ---------------------------------------------------------------------------------

def test_sigkill_at_random_points_loses_at_most_the_last_second(tmp_path, protocol, reference):
    """Four real-time recordings SIGKILLed at seeded random moments (1.5-9 s into a 10 s session):
    each killed file is rebuilt by ``hri recordings recover`` into a file that reads strictly; its
    frames are exactly the first N the source emitted (stamps, link times, quat, gyr, acc, UWB;
    whole frames at every site), its stamps those of the offline reference, and no frame stamped
    more than LOSS_S before the kill is missing, read by the recorder or not."""
    kill_after = np.sort(np.random.default_rng(20261216).uniform(1.5, 9.0, 4))
    runs = [(tmp_path / f"kill{i}.mcap", tmp_path / f"kill{i}.tap") for i in range(len(kill_after))]
    procs = [_spawn(*_record_args(protocol, out), cwd=tmp_path, HRI_TEST_TAP=str(tap)) for out, tap in runs]
    killed_at = []
    try:
        deadlines = [_wait_connect(tap, p) + int(k * 1e9) for (_, tap), p, k in zip(runs, procs, kill_after)]
        for deadline, p in sorted(zip(deadlines, procs), key=lambda d: d[0]):
            time.sleep(max(0.0, (deadline - time.monotonic_ns()) / 1e9))
            assert p.poll() is None, f"the recorder ended before its kill: {p.communicate()[1]}"
            killed_at.append((p, time.monotonic_ns()))
            os.killpg(p.pid, signal.SIGKILL)
        for p in procs:
            p.wait(timeout=30)
    finally:
        _reap(procs)
    killed = {p.pid: t for p, t in killed_at}
    results = [invoke_hri("recordings", "recover", out, "--out", out.with_suffix(".fixed.mcap"), cwd=tmp_path)
               for out, _ in runs]
    for (out, tap_path), p, k, (code, stdout, err) in zip(runs, procs, kill_after, results):
        where = f"kill at {k:.2f} s ({out.name})"
        assert p.returncode == -signal.SIGKILL, where
        assert code == 0 and "Traceback" not in err, f"{where}: {err}"
        assert "damaged" in stdout, f"{where}: a killed file has no summary: {stdout}"
        rec = _read_strict(out.with_suffix(".fixed.mcap"))
        tap = _read_tap(tap_path)
        n = _frames(rec)
        _assert_prefix(rec, tap.imu, n, uwb=(tap.uwb_stamp, tap.uwb_pos))
        _assert_prefix(rec, reference.imu, n, quantities=("stamp_ns", "log_ns"))
        # The source's clock is the wall clock since connect (read just before the kill, so this
        # asks a little less than the promise, never more); the first frame missing is the
        # reference's next one, whether the recorder had read it or not.
        source_at_kill = tap.start_ns + killed[p.pid] - tap.wall0_ns
        missing_s = (source_at_kill - int(reference.imu["torso"].stamp_ns[n])) / 1e9
        assert missing_s <= LOSS_S, f"{where}: lost a frame {missing_s:.3f} s old at the kill ({n} frames kept)"
        labels = [a.label for a in _step_annotations(rec)]
        assert labels == [s.label for s in load_protocol(protocol).steps[:len(labels)]], where


# -- 2. SIGINT / SIGTERM ------------------------------------------------------------------------

@pytest.mark.parametrize("sig,after_s,code", [(signal.SIGINT, 3.3, 130), (signal.SIGTERM, 4.7, 143)], ids=["SIGINT", "SIGTERM"])
def test_signal_closes_a_live_sim_recording_with_every_frame(tmp_path, protocol, reference, sig, after_s, code):
    """tests/test_record.py covers replay sources; here the real-time simulator: the file reads
    strictly without a warning, holds every frame the source emitted (bit for bit) and so as
    many frames as the wall clock allowed by the signal, and its last step annotation is the
    last step that ended before the signal, as the stderr message says."""
    out, tap_path = tmp_path / "sig.mcap", tmp_path / "sig.tap"
    p = _spawn(*_record_args(protocol, out), cwd=tmp_path, HRI_TEST_TAP=str(tap_path))
    try:
        wall0 = _wait_connect(tap_path, p)
        time.sleep(max(0.0, (wall0 + int(after_s * 1e9) - time.monotonic_ns()) / 1e9))
        assert p.poll() is None
        sent = time.monotonic_ns()
        os.killpg(p.pid, sig)  # as a terminal's Ctrl-C reaches the foreground group
        stdout, err = p.communicate(timeout=30)
    finally:
        _reap([p])
    assert p.returncode == code, err
    assert "Traceback" not in err and "--resume" in err
    assert stdout.strip().splitlines()[-1] == str(out)
    rec = _read_strict(out)
    tap = _read_tap(tap_path)
    n, emitted = _frames(rec), len(tap.imu["torso"])
    assert n == emitted, f"the source emitted {emitted} frames, the file holds {n}"
    _assert_prefix(rec, tap.imu, n, uwb=(tap.uwb_stamp, tap.uwb_pos))
    assert len(rec.uwb) == len(tap.uwb_stamp)
    _assert_prefix(rec, reference.imu, n, quantities=("stamp_ns", "log_ns"))
    elapsed_s = (sent - tap.wall0_ns) / 1e9
    assert RATE_HZ * (elapsed_s - SLACK_S) <= n <= RATE_HZ * (elapsed_s + 0.5), (n, elapsed_s)

    steps = _step_annotations(rec)
    proto = load_protocol(protocol).steps
    assert [a.label for a in steps] == [s.label for s in proto[:len(steps)]] and steps
    assert f"{sig.name}: stopped after step {len(steps)}/{len(proto)}" in err
    at_signal = tap.start_ns + sent - tap.wall0_ns
    assert steps[-1].stop_ns <= at_signal, "a step annotated that had not ended by the signal"
    assert steps[-1].stop_ns + proto[len(steps)].duration_ns > at_signal - SLACK_S * 1e9, \
        "the step running at the signal had ended well before it, yet is not annotated"


# -- 3. disk full -------------------------------------------------------------------------------

def _assert_one_error_line(err: str, *needles: str) -> None:
    assert "Traceback" not in err, err
    errors = [line for line in err.strip().splitlines() if "error" in line.lower()]
    assert len(errors) == 1 and errors[0] == err.strip().splitlines()[-1], err
    assert errors[0].startswith("hri: error: ") and all(n in errors[0] for n in needles), errors[0]


def _assert_partial_is_a_recoverable_prefix(partial: Path, fixed: Path, reference: Recording) -> None:
    rec = _recover(partial, fixed)
    n = _frames(rec)
    assert 0 < n < len(reference.imu["torso"]), n
    _assert_prefix(rec, reference.imu, n, uwb=(reference.uwb.stamp_ns, reference.uwb.pos))


def test_disk_full_on_a_real_tmpfs(tmp_path, protocol, reference):
    """A 2 MiB tmpfs filled to 64 KiB free: ``hri record`` exits 1 with one line saying the disk
    is full and naming the file, no traceback; the partial file recovers to a prefix of the
    offline reference, values included. Skipped where mounting is not permitted."""
    mnt = tmp_path / "mnt"
    mnt.mkdir()
    if shutil.which("mount") is None:
        pytest.skip("no mount command")
    mounted = subprocess.run(["mount", "-t", "tmpfs", "-o", "size=2m", "tmpfs", str(mnt)], check=False, capture_output=True, text=True)
    if mounted.returncode != 0:
        pytest.skip(f"cannot mount a tmpfs here: {mounted.stderr.strip()}")
    try:
        st = os.statvfs(mnt)
        (mnt / "filler").write_bytes(b"\0" * (st.f_bavail * st.f_frsize - 64 * 1024))
        out = mnt / "full.mcap"
        code, _, err = invoke_hri(*_record_args(protocol, out, realtime=False), cwd=tmp_path)
        assert code == 1, err
        _assert_one_error_line(err, "disk full", str(out))
        _assert_partial_is_a_recoverable_prefix(out, tmp_path / "fixed.mcap", reference)
    finally:
        if subprocess.run(["umount", str(mnt)], check=False, capture_output=True).returncode != 0:
            subprocess.run(["umount", "-l", str(mnt)], check=False, capture_output=True)


def _fsize_limit(limit: int):
    def apply() -> None:
        import resource

        signal.signal(signal.SIGXFSZ, signal.SIG_IGN)  # a write past the limit then fails with EFBIG
        resource.setrlimit(resource.RLIMIT_FSIZE, (limit, limit))
    return apply


@pytest.mark.parametrize("fault", ["enospc", "rlimit_fsize"])
def test_a_failing_write_ends_in_one_line_and_a_recoverable_file(tmp_path, protocol, reference, fault):
    """The writer's file fails after 48 KiB, either with ENOSPC (injected into its file object,
    short write first) or with EFBIG under RLIMIT_FSIZE: exit 1, one line naming the problem and
    the file, no traceback; the partial file recovers to a prefix of the offline reference."""
    out, budget = tmp_path / "out.mcap", 48 * 1024
    if fault == "enospc":
        p = _spawn(*_record_args(protocol, out, realtime=False), cwd=tmp_path, HRI_TEST_ENOSPC_AFTER=str(budget))
        needles = ("disk full", str(out))
    else:
        p = _spawn(*_record_args(protocol, out, realtime=False), cwd=tmp_path, preexec_fn=_fsize_limit(budget))
        needles = (str(out), os.strerror(errno.EFBIG))
    try:
        _, err = p.communicate(timeout=60)
    finally:
        _reap([p])
    assert p.returncode == 1, err
    _assert_one_error_line(err, *needles)
    assert out.stat().st_size <= budget
    _assert_partial_is_a_recoverable_prefix(out, tmp_path / "fixed.mcap", reference)
