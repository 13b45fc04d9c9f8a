"""`hri record`: a guided protocol into one file; signals close it cleanly; --resume goes on."""

import signal
import subprocess
import sys
import time
from pathlib import Path

import yaml
from conftest import invoke_hri

from pipeline.protocol import STEP_KINDS
from pipeline.recording.reader import read_recording
from pipeline.recording.synthetic import write_recording

def _source_recording(path, seconds=30.0):
    """A plain technaid-5 recording to replay as a source."""
    return write_recording(path, "technaid-5", seconds=seconds, seed=1, annotations=False).path


def _protocol(path, reps=3, step_s=1.0, ready_s=5.0):
    path.write_text(yaml.safe_dump({"name": "short", "seed": 1, "sections": [
        {"gestures": {"labels": ["SG1", "DG1"], "repetitions": reps, "sg_s": step_s, "dg_s": step_s, "rest_s": 0.5,
                      "ready_s": ready_s}}]}))
    return path


def _hri(*args, cwd, **kw):
    return subprocess.Popen([sys.executable, "-m", "cli.app", *args], cwd=cwd, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, **kw)


def _wait_recording(p: subprocess.Popen, folder: Path) -> None:
    """Until ``hri record`` has opened its file in ``folder``: its signal handlers are set by then,
    however long the start took."""
    deadline = time.monotonic() + 120
    while not any(folder.glob("*.mcap")):
        assert p.poll() is None, p.communicate()
        assert time.monotonic() < deadline, "hri record opened no file in 120 s"
        time.sleep(0.02)


def test_replay_source_records_the_protocol_with_an_annotation_per_step(tmp_path):
    src = _source_recording(tmp_path / "src.mcap")
    proto = _protocol(tmp_path / "p.yaml")
    p = _hri("record", "--subject", "R1", "--source", f"replay:{src}", "--protocol", str(proto), cwd=tmp_path)
    out, err = p.communicate(timeout=60)
    assert p.returncode == 0, err
    path = tmp_path / out.strip().splitlines()[-1]
    assert path.parent == tmp_path / "recordings" / "R1"
    rec = read_recording(path)
    steps = [a for a in rec.annotations if a.kind in STEP_KINDS]
    assert [a.label for a in steps].count("SG1") == 3 and len(steps) == 1 + 3 * 4
    assert all(a.stop_ns - a.start_ns == (1_000_000_000 if a.kind in ("sg", "dg") else a.stop_ns - a.start_ns) for a in steps)
    assert len(rec.imu["torso"]) > 0 and rec.session["protocol"] == "short"


def test_sigint_closes_the_file_with_everything_and_resume_continues(tmp_path):
    src = _source_recording(tmp_path / "src.mcap", seconds=60.0)
    proto = _protocol(tmp_path / "p.yaml", reps=2, step_s=12.0, ready_s=1.0)  # 1 + 2 x 4 steps, 51 s
    p = _hri("record", "-s", "R2", "--source", f"replay:{src}", "-p", str(proto), "--realtime", cwd=tmp_path)
    _wait_recording(p, tmp_path / "recordings" / "R2")
    time.sleep(4.0)  # of recording in real time: past the 1 s first step, well inside the 12 s second
    p.send_signal(signal.SIGINT)
    out, err = p.communicate(timeout=30)
    assert p.returncode == 130, err
    assert "Traceback" not in err and "--resume" in err
    first = tmp_path / out.strip().splitlines()[-1]
    rec = read_recording(first)  # strict: closed cleanly
    done = sum(a.kind in STEP_KINDS for a in rec.annotations)
    assert 1 <= done < 1 + 2 * 4
    # frames up to the moment of the signal are kept, not only the completed steps
    last_step_end = max(a.stop_ns for a in rec.annotations)
    assert rec.imu["torso"].stamp_ns[-1] > last_step_end

    code, out, err = invoke_hri("record", "-s", "R2", "--source", f"replay:{src}", "-p", proto, "--resume", cwd=tmp_path)
    assert code == 0, err
    second = tmp_path / out.strip().splitlines()[-1]
    assert second != first and first.exists()
    rec2 = read_recording(second)
    assert int(rec2.session["first_step"]) == done
    assert done + sum(a.kind in STEP_KINDS for a in rec2.annotations) == 1 + 2 * 4


def test_sigterm_also_closes_cleanly(tmp_path):
    src = _source_recording(tmp_path / "src.mcap")
    p = _hri("record", "-s", "R3", "--source", f"replay:{src}", "-p", str(_protocol(tmp_path / "p.yaml")),
             "--realtime", cwd=tmp_path)
    _wait_recording(p, tmp_path / "recordings" / "R3")
    time.sleep(1.0)
    p.send_signal(signal.SIGTERM)
    out, err = p.communicate(timeout=30)
    assert p.returncode == 143, err
    read_recording(tmp_path / out.strip().splitlines()[-1])


def test_existing_out_and_bad_subject_are_refused(tmp_path):
    src = _source_recording(tmp_path / "src.mcap")
    for args, needle in [(["-s", "R4", "--out", str(src)], "exists"), (["-s", "../x"], "subject id"),
                         (["-s", "a b"], "subject id"), (["-s", "a/b"], "subject id")]:
        code, _, err = invoke_hri("record", *args, "--source", f"replay:{src}", "-p", "calibration", cwd=tmp_path)
        assert code == 1 and needle in err and len(err.strip().splitlines()) == 1, err
    assert read_recording(src).session["subject"] == "T1"  # untouched


def test_resume_without_a_previous_recording_says_so(tmp_path):
    code, _, err = invoke_hri("record", "-s", "R5", "-p", "calibration", "--resume", cwd=tmp_path)
    assert code == 1 and "no recording" in err


def test_simulated_sessions_are_byte_identical_for_the_same_subject_and_seed(tmp_path):
    proto = _protocol(tmp_path / "p.yaml", reps=1)
    paths = {}
    for name, subject, seed in [("a", "C", "3"), ("b", "C", "3"), ("c", "C", "4"), ("d", "D", "3")]:
        code, _, err = invoke_hri("record", "-s", subject, "-p", str(proto), "--seed", seed, "--out", tmp_path / f"{name}.mcap",
                                  cwd=tmp_path)
        assert code == 0, err
        paths[name] = (tmp_path / f"{name}.mcap").read_bytes()
    assert paths["a"] == paths["b"]
    assert paths["a"] != paths["c"] and paths["a"] != paths["d"]
