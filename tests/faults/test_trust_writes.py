"""Issue 18, points 6 and 8: text from files, bundles and the robot printed as it is; writes that
never overwrite, never leave half a file, and never leave the workspace.

Point 6: a label, a protocol name, a topic or a robot reply holding rich markup (``[/]``) or
terminal escapes reached the terminal as markup (a ``MarkupError`` traceback; in ``hri deploy``
it ended the run without a summary) or raw (ESC sequences). Point 8: a failed import left a
truncated recording that a rerun took as done; ``hri deploy --log`` overwrote any file;
``recordings export`` named the wrong option; a subject folder linked out of the workspace was
read and written.
"""

from __future__ import annotations

import ast
import contextlib
import errno
import io
import json
import unicodedata
from pathlib import Path

import numpy as np
import onnx
import pandas as pd
import pytest
from conftest import ROOT, invoke_hri
from hypothesis import given, settings
from hypothesis import strategies as st
from mcap.writer import Writer

from cli.common import console, echo, shown
from pipeline.bundle import manifest as mf
from pipeline.errors import UserError
from pipeline.layout import load_layout
from pipeline.recording import schemas as S
from pipeline.recording import tables
from pipeline.recording.synthetic import make_frames, write_recording
from pipeline.recording.writer import SESSION_METADATA, RecordingWriter
from pipeline.runtime.robots.base import RobotError
from pipeline.runtime.robots.dry import DryRobot
from pipeline.workspace import Workspace

pytestmark = pytest.mark.faults

#: Markup that rich refuses ("[/]" closes nothing), markup it would obey, a clear-screen and a
#: window-title escape ended by BEL.
EVIL = "[/] [bold]x [red]y :smile: \x1b[2J\x1b]0;x\x07\x9b31m"
#: What of it a reader may see: the same characters, the control ones removed.
SEEN = "[/] [bold]x [red]y :smile: [2J]0;x31m"
LAYOUT = load_layout("technaid-5")


def _clean(code: int, out: str, err: str) -> None:
    """Output a terminal can show as it is: no control character but line breaks and tabs, no
    traceback, and at most one error line, the last."""
    text = out + err
    assert not [c for c in text if unicodedata.category(c) == "Cc" and c not in "\n\t"], repr(text)
    assert "Traceback" not in text and "MarkupError" not in text, text
    errors = [line for line in err.splitlines() if "error" in line.lower()]
    assert code == 0 or (code == 1 and errors == err.strip().splitlines()[-1:] and errors[0].startswith("hri: error: ")), err


def _tree(root: Path) -> set[Path]:
    return {p.relative_to(root) for p in root.rglob("*")}


# -- point 6: untrusted text is printed literally --------------------------------------------

@settings(derandomize=True, database=None, deadline=None, max_examples=60)
@given(st.text(st.characters(codec="utf-8", exclude_categories=("Cs",)), max_size=40)
       | st.text(st.sampled_from("[]/\\:bold red\x1b\x07\x9b\r\n\t\x00\x7f"), max_size=40))
def test_whatever_text_is_printed_it_comes_out_literally_without_control_characters(text):
    buffer = io.StringIO()
    with contextlib.redirect_stdout(buffer):
        console.print(text)
        console.print(text, markup=True, emoji=True)  # not even when asked
        echo(text)
    printed = buffer.getvalue()
    assert not [c for c in printed if unicodedata.category(c) == "Cc" and c not in "\n\t"]
    visible = "".join(shown(text).split())  # rich wraps and pads lines: compare without white space
    assert "".join(printed.split()) == visible * 3


def _relabelled_bundle(workspace: Path, tmp_path: Path, suffix: str) -> Path:
    """The workspace's bundle with ``suffix`` on an SG label (its reference samples' labels
    too), re-hashed, so only the manifest's own checks stand in its way."""
    model = onnx.load(str(workspace / "artifacts/bundles/hri-1.0.0.onnx"))
    prop = next(p for p in model.metadata_props if p.key == mf.KEY)
    manifest = json.loads(prop.value)
    first = manifest["heads"]["sg"]["labels"][0]
    manifest["heads"]["sg"]["labels"][0] += suffix
    manifest["reference"]["sg"]["labels"] = [x + suffix if x == first else x for x in manifest["reference"]["sg"]["labels"]]
    prop.value = mf.canonical(manifest)
    manifest[mf.HASH_FIELD] = mf.content_hash(model)
    prop.value = mf.canonical(manifest)
    path = tmp_path / "relabelled.onnx"
    path.write_bytes(model.SerializeToString())
    return path


def test_a_bundle_label_with_markup_is_shown_as_it_is_and_one_with_escapes_refused(deploy_workspace, tmp_path):
    markup = EVIL.split(" \x1b")[0]
    bundle = _relabelled_bundle(deploy_workspace, tmp_path, markup)
    code, out, err = invoke_hri("bundle", "inspect", bundle)
    _clean(code, out, err)
    assert code == 0 and f"SG1{markup}" in out.replace("\n", ""), err
    code, out, err = invoke_hri("bundle", "verify", bundle)
    _clean(code, out, err)
    assert code == 0 and ": ok" in out
    for command in ("inspect", "verify"):  # a label is printable text (the manifest's schema): one line, shown safely
        code, out, err = invoke_hri("bundle", command, _relabelled_bundle(deploy_workspace, tmp_path, EVIL))
        _clean(code, out, err)
        assert code == 1 and "manifest field 'heads.sg.labels[0]': a printable string" in err, err


def test_a_protocol_name_with_markup_and_escapes_is_shown_as_it_is(tmp_path):
    path = tmp_path / "recordings/T1/a.mcap"
    path.parent.mkdir(parents=True)
    write_recording(path, seconds=1.0, session={"subject": "T1", "protocol": "p" + EVIL, "source": "s" + EVIL})
    code, out, err = invoke_hri("recordings", "info", path)
    _clean(code, out, err)
    assert code == 0 and f"protocol p{SEEN}  source s{SEEN}" in out, out
    code, out, err = invoke_hri("recordings", "ls", cwd=tmp_path)
    _clean(code, out, err)
    assert code == 0 and "[/] [bold]x" in out and "ok" in out, out


def test_a_topic_with_markup_and_escapes_is_quoted_safely_in_its_error(tmp_path):
    path = tmp_path / "topic.mcap"
    with open(path, "wb") as f:
        w = Writer(f)
        w.start()
        channel = w.register_channel("/imu/x" + EVIL, "cdr", w.register_schema(S.IMU, "ros2msg", S.DEFINITIONS[S.IMU]))
        w.add_metadata(SESSION_METADATA, {"subject": "T1", "protocol": "x", "layout": LAYOUT.to_json()})
        w.add_message(channel, log_time=1, publish_time=1, data=b"\0\1\0\0" + bytes(300))
        w.finish()
    code, out, err = invoke_hri("recordings", "info", path)
    _clean(code, out, err)
    assert code == 1 and f"topic /imu/x{SEEN} is not a site" in err, err


def test_an_error_quoting_a_line_break_stays_one_line(tmp_path):
    code, out, err = invoke_hri("recordings", "import", tmp_path / "a\nb.csv", "--layout", "technaid-5", "--subject", "S1",
                                cwd=tmp_path)
    _clean(code, out, err)
    assert code == 1 and "a b.csv" in err, err


#: The shortest deploy that moves the dry robot: sequence mode, no zone gate, one NEXT.
NEXT_ONCE = {"name": "next-once", "subject": "A", "steps": ["DG2", {"wait": 0.5}]}


def _deploy(ws: Path, tmp_path: Path, *extra) -> tuple[tuple[int, str, str], Path]:
    script = tmp_path / "next-once.yaml"
    script.write_text(json.dumps(NEXT_ONCE))  # JSON is YAML
    log = tmp_path / "run.jsonl"
    return invoke_hri("deploy", "--script", script, "--sequence", "--zone", "inf", "--robot", "dry", "--screen", "none",
                      "--speech", "none", "--log", log, *extra, cwd=ws), log


def test_a_robot_reply_with_markup_and_escapes_is_a_safe_stop_shown_as_it_is(deploy_workspace, tmp_path, monkeypatch):
    def refuse(robot, pose):
        raise RobotError(f"KUKA Sunrise server at 127.0.0.1:30001: doPTPinJS answered {EVIL}")

    monkeypatch.setattr(DryRobot, "move_to", refuse)
    (code, out, err), log = _deploy(deploy_workspace, tmp_path)
    _clean(code, out, err)
    assert code == 0, err
    assert f"robot    move: KUKA Sunrise server at 127.0.0.1:30001: doPTPinJS answered {SEEN}" in out, out
    assert f"moving -> safe (KUKA Sunrise server at 127.0.0.1:30001: doPTPinJS answered {SEEN})" in out, out
    entries = [json.loads(line) for line in log.read_text().splitlines()]  # the transcript keeps the reply whole
    assert any(e["type"] == "transition" and e["target"] == "safe" and EVIL in e["cause"] for e in entries)
    assert json.loads(log.with_suffix(".summary.json").read_text())["sent"] == 1


def test_a_failure_printing_a_live_line_stops_the_robot_and_writes_the_summary(deploy_workspace, tmp_path, monkeypatch):
    stops = []
    monkeypatch.setattr(DryRobot, "stop", lambda robot: stops.append(robot.state().motion))

    def show(entry):
        if entry["type"] == "robot" and entry["command"] == "move":
            raise BrokenPipeError(errno.EPIPE, "Broken pipe")  # `hri deploy | head`: the reader went away

    monkeypatch.setattr("cli.deploy._show", show)
    (code, out, err), log = _deploy(deploy_workspace, tmp_path)
    assert code == 1 and "error" not in err and "Traceback" not in err, err  # click ends a broken pipe quietly
    assert stops == ["moving"]  # the arm was stopped on its way
    summary = json.loads(log.with_suffix(".summary.json").read_text())
    assert summary["sent"] == 1 and summary["gesture_to_command_ms"]["n"] == 1


def test_the_cli_prints_only_through_its_safe_consoles():
    """No bare print, typer.echo or stream write in cli/ (but in echo itself), and no markup made from text."""
    banned = {"print", "typer.echo", "typer.secho", "click.echo", "sys.stdout.write", "sys.stderr.write", "Text.from_markup"}

    def dotted(expr) -> str:
        if isinstance(expr, ast.Attribute):
            return f"{dotted(expr.value)}.{expr.attr}"
        return expr.id if isinstance(expr, ast.Name) else "?"

    def calls(tree, where: str):
        for node in ast.iter_child_nodes(tree):
            inside = f"{where}.{node.name}" if isinstance(node, (ast.FunctionDef, ast.ClassDef)) else where
            if isinstance(node, ast.Call) and dotted(node.func) in banned:
                yield f"{inside} {dotted(node.func)}"
            yield from calls(node, inside)

    found = [c for path in sorted((ROOT / "cli").glob("*.py"))
             for c in calls(ast.parse(path.read_text(), str(path)), path.stem)]
    assert found == ["common.echo print"]  # echo's own


# -- point 8: writes ---------------------------------------------------------------------------

def _table(last_time: float | int | None = None) -> pd.DataFrame:
    imu, _ = make_frames(LAYOUT, 50, seed=3)
    columns = {"time": imu["torso"].stamp_ns / 1e9}
    for site in LAYOUT.sites:
        for c in site.channels:
            columns[c.name] = getattr(imu[site.name], c.quantity)[:, c.index]
    df = pd.DataFrame(columns)
    if last_time is not None:
        times = np.arange(len(df), dtype=np.uint64) if isinstance(last_time, int) else df["time"].to_numpy().copy()
        times[-1] = last_time
        df["time"] = times
    return df


@pytest.mark.parametrize("last_time", [2**64 - 1, 9.3e9, -0.5], ids=["uint64-max", "beyond-int64-ns", "negative"])
def test_a_time_a_recording_cannot_hold_is_one_line_and_leaves_nothing_so_a_rerun_tries_again(tmp_path, last_time):
    _table(last_time).to_parquet(tmp_path / "big.parquet", index=False)
    for _ in range(2):  # a batch rerun does not skip it: there is no file to take as done
        code, out, err = invoke_hri("recordings", "import", "big.parquet", "big.parquet", "--layout", "technaid-5",
                                    "--subject", "S1", cwd=tmp_path)
        _clean(code, out, err)
        assert code == 1 and "big.parquet: column 'time' has times outside 0 to 9.22e+09 s" in err, err
        assert _tree(tmp_path) <= {Path("big.parquet"), Path("recordings"), Path("recordings/S1")}


def test_an_import_that_fails_while_writing_leaves_no_file(tmp_path, monkeypatch):
    _table().to_csv(tmp_path / "t.csv", index=False)
    written = RecordingWriter.write

    def disk_full(writer, batch):
        written(writer, batch)
        writer.flush()  # half the recording is on disk
        raise OSError(errno.ENOSPC, "No space left on device", str(writer.path))

    monkeypatch.setattr(RecordingWriter, "write", disk_full)
    code, out, err = invoke_hri("recordings", "import", "t.csv", "--layout", "technaid-5", "--subject", "S1",
                                "--out", "S1.mcap", cwd=tmp_path)
    assert code == 1 and err.startswith("hri: error: disk full while writing"), err
    assert _tree(tmp_path) == {Path("t.csv")}
    monkeypatch.undo()
    code, out, err = invoke_hri("recordings", "import", "t.csv", "--layout", "technaid-5", "--subject", "S1",
                                "--out", "S1.mcap", cwd=tmp_path)
    assert code == 0 and out.endswith("S1.mcap\n") and _tree(tmp_path) == {Path("t.csv"), Path("S1.mcap")}, err


@pytest.mark.parametrize("existing", ["log", "summary", "snapshot", "dangling-link"])
def test_hri_deploy_refuses_to_overwrite_any_file_before_it_starts(deploy_workspace, tmp_path, existing):
    log, snapshot = tmp_path / "run.jsonl", tmp_path / "iiwa.png"
    victim = {"log": log, "summary": tmp_path / "run.summary.json", "snapshot": snapshot, "dangling-link": log}[existing]
    if existing == "dangling-link":
        victim.symlink_to(tmp_path / "elsewhere.mcap")
    else:
        victim.write_bytes(b"a recording, say")
    before = _tree(tmp_path)
    (code, out, err), _ = _deploy(deploy_workspace, tmp_path, "--snapshot", snapshot)
    _clean(code, out, err)
    option = "--snapshot" if existing == "snapshot" else "--log"
    assert code == 1 and err == f"hri: error: {victim} exists; choose another {option} (hri deploy never overwrites a file)\n"
    assert out == "" and _tree(tmp_path) == before | {Path("next-once.yaml")}
    assert existing == "dangling-link" or victim.read_bytes() == b"a recording, say"


def test_recordings_export_names_the_option_whose_file_is_in_the_way(technaid_file, tmp_path):
    (tmp_path / "labels.csv").write_text("mine\n")
    for args, option in ((("--out", "t.csv", "--annotations", "labels.csv"), "--annotations"),
                         (("--out", "labels.csv"), "--out"),
                         (("--out", "same.csv", "--annotations", "./same.csv"), "--annotations")):
        code, out, err = invoke_hri("recordings", "export", technaid_file.path, *args, cwd=tmp_path)
        _clean(code, out, err)
        assert code == 1 and err.rstrip().endswith(f"choose another {option}"), (args, err)
        assert _tree(tmp_path) == {Path("labels.csv")} and (tmp_path / "labels.csv").read_text() == "mine\n"
    with pytest.raises(UserError, match="choose another --annotations"):  # a file that appears meanwhile, too
        tables.write_table(pd.DataFrame({"a": [1]}), tmp_path / "labels.csv", "--annotations")


@pytest.fixture()
def linked_out(tmp_path) -> Path:
    """A workspace whose recordings/E is a link to a folder beside it, holding one recording."""
    ws, outside = tmp_path / "ws", tmp_path / "outside"
    (ws / "recordings").mkdir(parents=True)
    outside.mkdir()
    write_recording(outside / "20260101T000000Z.mcap", seconds=1.0, session={"subject": "E", "protocol": "calibration"})
    (ws / "recordings/E").symlink_to(outside, target_is_directory=True)
    _table().to_csv(tmp_path / "E.csv", index=False)
    return ws


@pytest.mark.parametrize("args", [
    ("recordings", "ls"),
    ("recordings", "import", "../E.csv", "--layout", "technaid-5", "--subject", "E"),
    ("recordings", "import", "../E.csv", "../E.csv", "--layout", "technaid-5", "--subject", "E"),
    ("record", "--subject", "E", "--protocol", "calibration", "--source", "sim"),
    ("calibrate", "--subject", "E", "--generations", "2"),
    ("dataset", "build", "--subjects", "E", "--segmentation", "oracle"),
], ids=["ls", "import", "import-batch", "record", "calibrate", "dataset-build"])
def test_a_subject_folder_linked_out_of_the_workspace_is_refused(linked_out, args):
    outside = linked_out.parent / "outside"
    code, out, err = invoke_hri(*args, cwd=linked_out)
    _clean(code, out, err)
    assert code == 1 and err.lstrip() == (f"hri: error: recordings/E is a link to {outside}, outside the workspace: "
                                 f"hri reads and writes recordings only inside recordings\n"), err
    assert [p.name for p in outside.iterdir()] == ["20260101T000000Z.mcap"]
    assert not (linked_out / "artifacts").exists()


def test_links_that_stay_inside_the_recordings_are_followed(tmp_path):
    ws = Workspace(tmp_path)
    write_recording(tmp_path / "recordings/A/20260101T000000Z.mcap", seconds=1.0)
    (tmp_path / "recordings/B").symlink_to("A", target_is_directory=True)
    assert [p.name for p in ws.subject_recordings("B")] == ["20260101T000000Z.mcap"]
    assert ws.all_recordings() == [tmp_path / "recordings/A/20260101T000000Z.mcap"]
    assert ws.new_recording("B").parent == tmp_path / "recordings/B"
    (tmp_path / "recordings/A/loop.mcap").symlink_to("loop.mcap")  # a link to itself: refused, not a traceback
    with pytest.raises(UserError, match="loop.mcap"):
        ws.all_recordings()
