"""Issue 20, point 1: every subject name a command takes is checked against the workspace.

A mistyped or empty subject ends in one line naming it, with the nearest subject held as a
suggestion, exit 1, and nothing written. Before, ``hri train --subjects A,Bb`` trained on A
alone, overwrote the models and recorded the mistyped list as valid.
"""

from __future__ import annotations

import hashlib
import shutil
from pathlib import Path

import pytest
from conftest import invoke_hri
from hypothesis import given
from hypothesis import strategies as st

from pipeline.errors import UserError
from pipeline.workspace import known_subjects

ids = st.from_regex(r"[A-Za-z0-9][A-Za-z0-9_-]{0,6}", fullmatch=True)


@given(st.sets(ids, min_size=1, max_size=6), st.data())
def test_names_held_pass_and_any_other_is_one_line_naming_it(held, data):
    names = data.draw(st.lists(st.sampled_from(sorted(held)), min_size=1, max_size=4))
    assert known_subjects(names, held, "--subjects", "in the datasets") == names
    stranger = data.draw(ids.filter(lambda s: s not in held))
    with pytest.raises(UserError) as exc:
        known_subjects([*names, stranger], held, "--subjects", "in the datasets")
    message = str(exc.value)
    assert "\n" not in message and message.startswith(f"--subjects: no subject {stranger!r} in the datasets")


@pytest.mark.parametrize(("name", "hint"), [("Bb", "; did you mean B?"), ("a", "; did you mean A?"),
                                            ("S7", "; did you mean S07?"), ("Q", "")])
def test_the_suggestion_is_the_nearest_subject_held_or_none(name, hint):
    with pytest.raises(UserError) as exc:
        known_subjects(["A", name], ["A", "B", "S07"], "--train", "in the datasets")
    assert str(exc.value) == f"--train: no subject {name!r} in the datasets (there: A, B, S07){hint}"


def test_no_subject_at_all_is_an_error_too():
    with pytest.raises(UserError, match=r"^--from: no subject given \(under recordings/: A, B\)$"):
        known_subjects([], ["B", "A"], "--from", "under recordings/")


def _snapshot(root: Path) -> dict[str, str]:
    """Every file under ``artifacts/`` and ``recordings/`` by its hash: what a refused command must leave."""
    return {str(p.relative_to(root)): hashlib.sha256(p.read_bytes()).hexdigest()
            for p in sorted(root.rglob("*")) if p.is_file() and p.parts[len(root.parts)] in ("artifacts", "recordings")}


@pytest.fixture
def ws(gesture_workspace, tmp_path) -> Path:
    root = Path(shutil.copytree(gesture_workspace, tmp_path / "ws"))
    code, _, err = invoke_hri("train", "--subjects", "A,B", "--model", "svm", cwd=root)
    assert code == 0, err
    return root


@pytest.mark.parametrize(("args", "said"), [
    (("train", "--subjects", "A,Bb", "--model", "svm"), "--subjects: no subject 'Bb' in the datasets (there: A, B, C); did you mean B?"),
    (("train", "--subjects", "A,D", "--model", "svm"), "--subjects: no subject 'D' in the datasets (there: A, B, C)"),
    (("train", "--subjects", ",", "--model", "svm"), "--subjects: no subject given (in the datasets: A, B, C)"),
    (("eval", "--train", "A,Bb", "--no-baselines"), "--train: no subject 'Bb' in the datasets (there: A, B, C); did you mean B?"),
    (("eval", "--subjects", "Q", "--no-baselines"), "--subjects: no subject 'Q' in the datasets (there: A, B, C)"),
    (("dataset", "build", "--subjects", "A,c", "--segmentation", "oracle"),
     "--subjects: no subject 'c' under recordings/ (there: A, B, C); did you mean C?"),
    (("calibrate", "--subject", "experts", "--from", "A,b"),
     "--from: no subject 'b' under recordings/ (there: A, B, C); did you mean B?"),
], ids=["train-typo", "train-no-data", "train-empty", "eval-train", "eval-subjects", "dataset", "calibrate"])
def test_a_mistyped_subject_is_one_line_exit_1_and_nothing_written(ws, args, said):
    before = _snapshot(ws)
    code, out, err = invoke_hri(*args, cwd=ws)
    assert (code, err.strip()) == (1, f"hri: error: {said}"), (out, err)
    assert _snapshot(ws) == before
