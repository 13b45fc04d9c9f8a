"""Issue 20, point 7: the terminal. Reports as rich tables on a terminal and as Markdown to a pipe;
progress bars that know their total; no numba warning; Ctrl-C as one line and exit 130; plain
``hri deploy`` saying how to stop it; ``hri --version``; built-in scenarios; the protocol format's
page; ``hri plot recording`` readable for a long session."""

from __future__ import annotations

import io
import os
import re
import signal
import subprocess
import sys
import time
import types
import warnings
from importlib.metadata import version
from pathlib import Path

import numpy as np
import pytest
from conftest import ROOT, invoke_hri, simulate
from hypothesis import given
from hypothesis import strategies as st

from cli import common, deploy
from pipeline import datasets
from pipeline.errors import UserError
from pipeline.evaluation import classification
from pipeline.plots.recording import label_rows
from pipeline.protocol import expand, load_protocol
from pipeline.runtime.script import load_script
from pipeline.training import TrainParams
from pipeline.yamlfiles import parse

REPORT = ("# Table\n\nSome words.\n\n| | A | B |\n|---|---|---|\n| SG MLP | 99.6 <sub>97.7–99.9</sub> | 9\x1b[31m |\n"
          "| **all** | 1 | 2 |\n")


def _console(terminal: bool) -> tuple[common._Console, io.StringIO]:
    out = io.StringIO()
    return common._Console(file=out, force_terminal=terminal, width=200, color_system=None), out


def test_a_report_is_a_rich_table_on_a_terminal(monkeypatch):
    shown, out = _console(terminal=True)
    monkeypatch.setattr(common, "console", shown)
    common.report(REPORT)
    text = out.getvalue()
    assert "|---" not in text and "<sub>" not in text and "**" not in text and "\x1b" not in text
    assert "─" in text  # the table's rule
    row = next(line for line in text.splitlines() if "SG MLP" in line)
    assert re.search(r"SG MLP\s+99\.6 97\.7–99\.9\s+9", row)
    assert "Some words." in text and "Table" in text


def test_a_report_to_a_pipe_is_the_markdown_as_written(monkeypatch, capsys):
    shown, out = _console(terminal=False)
    monkeypatch.setattr(common, "console", shown)
    common.report(REPORT)
    assert capsys.readouterr().out == common.shown(REPORT) + "\n" and out.getvalue() == ""


def _sg_dataset() -> datasets.Dataset:
    labels = (["SG1"] * 6 + ["SG2"] * 6) * 2
    x = np.random.default_rng(0).normal(size=(len(labels), 3)) + np.array([5.0 * (lb == "SG2") for lb in labels])[:, None]
    cols = {"label": labels, "subject": ["A", "B", "C"] * 8, "repetition": [1, 1, 1, 2, 2, 2] * 4}
    return datasets.Dataset("sg", ("a", "b", "c"), x, cols, {"eta": 42})


@pytest.mark.parametrize("mode,ticks", [("table2", 1 + 3), ("loso", 3 + 3)])
def test_the_evaluation_gives_its_progress_total_and_keeps_to_it(mode, ticks):
    seen: list[tuple[str, int]] = []
    kw = {"params": TrainParams(), "baselines": False, "methods": ("svm",), "on_progress": lambda what, total: seen.append((what, total))}
    if mode == "table2":
        classification.table2({"sg": _sg_dataset()}, ["A"], **kw)  # one head, fitted once; three subjects tested
    else:
        classification.leave_subject_out({"sg": _sg_dataset()}, **kw)  # a head per held-out subject
    assert len(seen) == ticks and {total for _, total in seen} == {ticks}


def test_numba_type_safety_warnings_of_the_dtw_are_kept_from_the_user_and_nothing_else(monkeypatch):
    from numba.core.errors import NumbaTypeSafetyWarning

    from pipeline.models.baselines import DtwNearestNeighbour

    def dtw_pairwise_distance(x, y, window):
        warnings.warn("unsafe cast from uint64 to int64", NumbaTypeSafetyWarning)
        warnings.warn("something else", UserWarning)
        return np.zeros((len(x), len(y)))

    monkeypatch.setitem(sys.modules, "aeon", types.ModuleType("aeon"))
    monkeypatch.setitem(sys.modules, "aeon.distances", types.SimpleNamespace(dtw_pairwise_distance=dtw_pairwise_distance))
    x = np.random.default_rng(0).normal(size=(4, 9 * 2))
    model = DtwNearestNeighbour(eta_channels=2).fit(x, ["DG1", "DG2"] * 2)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        model.predict(x)
    assert [type(w.message) for w in caught] == [UserWarning]


def test_ctrl_c_in_a_long_command_is_one_line_exit_130_and_leaves_no_file(tmp_path):
    simulate(tmp_path / "recordings/C/cal.mcap", "C", "calibration")
    env = {k: v for k, v in os.environ.items() if k != "HRI_WORKSPACE"} | {"PYTHONPATH": str(ROOT), "NO_COLOR": "1"}
    # SIGINT as a terminal gives it: a test run started in the background of a script inherits SIGINT
    # ignored (POSIX shells do that to background jobs), and so would hri, which then rightly ignores it
    proc = subprocess.Popen([sys.executable, "-m", "cli.app", "calibrate", "--subject", "C", "--generations", "100000"],
                            cwd=tmp_path, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    deadline = time.monotonic() + 30
    # numpy is loaded only once a command runs (test_startup): from then on the GA is at most a second away
    while proc.poll() is None and "_multiarray_umath" not in Path(f"/proc/{proc.pid}/maps").read_text() and time.monotonic() < deadline:
        time.sleep(0.02)
    time.sleep(0.3)
    proc.send_signal(signal.SIGINT)
    out, err = proc.communicate(timeout=30)
    assert (proc.returncode, out, err) == (130, "", "hri: interrupted\n")
    assert [p.name for p in tmp_path.rglob("*") if p.is_file()] == ["cal.mcap"]  # no calibration, whole or partial


def _raised_from_ctrl_c():
    try:
        raise KeyboardInterrupt
    except KeyboardInterrupt as exc:  # what an interrupted import of numpy did once in the test above
        raise ImportError("the C-extensions failed") from exc


def _failed_while_handling_ctrl_c():
    try:
        raise KeyboardInterrupt
    except KeyboardInterrupt:
        raise UserError("kst://127.0.0.1: the stop was not confirmed") from None


@pytest.mark.parametrize("body, code, line", [(_raised_from_ctrl_c, 130, "hri: interrupted"),
                                              (_failed_while_handling_ctrl_c, 1, "hri: error: kst://127.0.0.1: the stop was not confirmed")])
def test_an_error_raised_from_ctrl_c_is_the_interrupt_but_one_met_while_handling_it_is_said(body, code, line, monkeypatch, capsys):
    from cli import app as app_module

    def exit_(status):
        raise SystemExit(status)

    monkeypatch.setattr(app_module.os, "_exit", exit_)  # not this test process
    monkeypatch.setattr(app_module, "app", body)
    with pytest.raises(SystemExit) as ended:
        app_module.main()
    assert ended.value.code == code and capsys.readouterr().err == line + "\n"


def test_a_deploy_no_script_ends_says_how_to_stop_it_and_what_the_simulated_worker_does(monkeypatch):
    shown, out = _console(terminal=False)
    monkeypatch.setattr(deploy, "console", shown)
    monkeypatch.setattr(deploy.signal, "signal", lambda *a: None)  # not this test process's SIGTERM
    deploy._ready(None, scripted=False, simulated=True)
    lines = out.getvalue().splitlines()
    assert len(lines) == 2 and "Ctrl-C" in lines[0] and "no gesture" in lines[1] and "--script bring-tool" in lines[1]
    out.truncate(0)
    out.seek(0)
    deploy._ready("http://127.0.0.1:8765/", scripted=True, simulated=True)
    assert out.getvalue() == "screen: http://127.0.0.1:8765/\n"
    out.truncate(0)
    out.seek(0)
    deploy._ready(None, scripted=False, simulated=False)  # a real worker: only how to stop it
    assert out.getvalue().count("\n") == 1 and "Ctrl-C" in out.getvalue()


def test_version_names_the_package_and_the_bundle_format():
    from pipeline.bundle.manifest import FORMAT_VERSION

    code, out, err = invoke_hri("--version")
    assert (code, out, err) == (0, f"hri {version('hri')}, hri-bundle format {FORMAT_VERSION}\n", "")


def test_a_built_in_scenario_is_named_as_a_protocol_is():
    packaged = ROOT / "pipeline" / "data" / "scenarios" / "bring-tool.yaml"
    assert load_script("bring-tool") == load_script(packaged)
    assert {load_script(n).name for n in ("bring-tool", "stop-during-motion", "soak")} == {"bring-tool", "stop-during-motion", "soak"}
    with pytest.raises(UserError, match=r"unknown worker script 'bring-tol'.*bring-tool, soak, stop-during-motion"):
        load_script("bring-tol")


DOC = (ROOT / "docs" / "protocols.md").read_text()


def test_the_documented_protocol_example_parses_into_what_the_page_says():
    example = re.search(r"```yaml\n(.*?)```", DOC, re.S).group(1)
    proto = expand(parse(example, "docs/protocols.md"), "docs/protocols.md")
    steps, minutes, seconds = map(int, re.search(r"It expands into (\d+) steps, (\d+) min (\d+) s", DOC).groups())
    assert (len(proto.steps), proto.duration_s) == (steps, 60 * minutes + seconds)
    assert [s.prompt for s in proto.steps if s.label == "SG2"][0] == "Thumbs up, and hold it."


def test_the_page_gives_every_built_in_protocol_and_its_length():
    from pipeline.protocol import builtin_protocols

    lengths = dict(re.findall(r"^\| `([a-z]+)` \|.*\| ((?:\d+ min )?\d+ s) \|$", DOC, re.M))
    assert sorted(lengths) == builtin_protocols()
    for name, text in lengths.items():
        parts = re.fullmatch(r"(?:(\d+) min )?(\d+) s", text).groups()
        assert load_protocol(name).duration_s == 60 * int(parts[0] or 0) + int(parts[1]), name


def test_record_help_points_to_the_page():
    code, out, _ = invoke_hri("record", "--help")
    assert code == 0 and "docs/protocols.md" in out


@given(st.lists(st.tuples(st.floats(0, 3600), st.text("SGD0123456789+", min_size=1, max_size=9)), max_size=60),
       st.floats(0.1, 500))
def test_step_labels_placed_in_a_row_never_overlap(labels, seconds_per_inch):
    labels.sort()
    rows = label_rows(labels, seconds_per_inch)
    assert len(rows) == len(labels)
    for row in range(3):
        placed = [(start, text) for (start, text), r in zip(labels, rows) if r == row]
        for (a, text), (b, _) in zip(placed, placed[1:]):
            assert b - a >= len(text) * 0.6 * 6.5 / 72 * seconds_per_inch  # a label's width at 6.5 pt
    if labels:
        assert rows[0] == 0  # the first always has room


def test_plot_recording_shows_a_window_with_a_legend(partial_file, monkeypatch, tmp_path):
    from pipeline.plots import recording
    from pipeline.recording.reader import read_recording

    figures = []
    monkeypatch.setattr(recording, "save_figure", lambda fig, out: figures.append(fig) or Path(out))
    rec = read_recording(partial_file.path)
    recording.plot_recording(rec, tmp_path / "r.png", 1.0, 3.0)
    fig = figures[0]
    assert fig.axes[0].get_xlim() == (1.0, 4.0)
    assert "1–4 s of 6 s" in fig._suptitle.get_text()
    legend = [t.get_text() for t in fig.legends[0].get_texts()]
    assert legend[:3] == ["x / roll", "y / pitch", "z / yaw"]
