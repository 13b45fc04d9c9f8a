"""Batch import with annotations: each table paired with its own file by a template, the pairing
checked before anything is written, and the data findings counted per table."""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from conftest import invoke_hri
from hypothesis import given, settings
from hypothesis import strategies as st
from test_real_data import DEVICE, DEVICE_LAYOUT, device_csv

from pipeline.recording import quality, tables
from pipeline.recording.reader import read_recording

MATCH = ("--match", r"person(?P<p>\d+)_", "--subject", "P{p:0>2}")
TAKES = ("person1_take1", "person1_take2", "person2_take1")


def faulty(path: Path, seed: int, gaps: int = 0, frozen: bool = False) -> Path:
    """A device CSV with ``gaps`` runs of missing rows and, if ``frozen``, its site held for 1.6 s."""
    rows = np.loadtxt(device_csv(path, seed), delimiter=",")
    if frozen:
        rows[301:400, :6] = rows[300, :6]
    for g in range(gaps):
        rows = np.delete(rows, slice(500 + 100 * g, 510 + 100 * g), axis=0)
    np.savetxt(path, rows, fmt="%d", delimiter=",")
    return path


def labels(path: Path, table: Path, names: list[str]) -> Path:
    """One annotation per name, spread over the table's time span."""
    path.parent.mkdir(parents=True, exist_ok=True)
    t = np.loadtxt(table, delimiter=",")[:, -1] / 1000
    edges = np.linspace(t[0], t[-1], len(names) + 1)
    pd.DataFrame({"start": edges[:-1] + 0.1, "stop": edges[1:] - 0.1, "label": names, "kind": "dg"}).to_csv(path, index=False)
    return path


@pytest.fixture
def work(tmp_path: Path) -> Path:
    """device.yaml, raw/<take>.csv for three takes of two people, and labels for each take."""
    (tmp_path / "device.yaml").write_text(DEVICE)
    (tmp_path / "raw").mkdir()
    for i, take in enumerate(TAKES):
        table = device_csv(tmp_path / "raw" / f"{take}.csv", i)
        labels(tmp_path / "labels" / f"{take}.csv", table, [f"D{k}" for k in range(1, i + 3)])
    return tmp_path


def batch(work: Path, *extra: str, takes: tuple[str, ...] = TAKES) -> tuple[int, str, str]:
    return invoke_hri("--workspace", work, "recordings", "import", *(work / "raw" / f"{t}.csv" for t in takes),
                      "--layout", work / "device.yaml", *MATCH, *extra, cwd=work)


def snapshot(root: Path) -> dict[str, bytes]:
    return {p.relative_to(root).as_posix(): p.read_bytes() for p in sorted(root.rglob("*")) if p.is_file()}


def recorded_labels(work: Path, subject: str, take: str) -> list[str]:
    return [a.label for a in read_recording(work / "recordings" / subject / f"{take}.mcap").annotations]


@pytest.mark.parametrize("template, layout_of_labels", [
    ("labels/{stem}.csv", "labels/{stem}.csv"),
    ("by-person/P{p}/{name}", "by-person/P{p}/{stem}.csv"),  # --match's group and the whole file name
])
def test_a_template_pairs_each_table_with_its_own_annotations(work: Path, template: str, layout_of_labels: str) -> None:
    if template != layout_of_labels:
        for take in TAKES:
            p = re.match(r"person(\d+)_", take).group(1)
            moved = work / layout_of_labels.format(p=p, stem=take)
            moved.parent.mkdir(parents=True, exist_ok=True)
            (work / "labels" / f"{take}.csv").rename(moved)
    code, out, err = batch(work, "--annotations", template)
    assert code == 0, err
    assert recorded_labels(work, "P01", "person1_take1") == ["D1", "D2"]
    assert recorded_labels(work, "P01", "person1_take2") == ["D1", "D2", "D3"]
    assert recorded_labels(work, "P02", "person2_take1") == ["D1", "D2", "D3", "D4"]
    assert "imported 3 tables (" in out and ", 9 annotations) into " in out
    assert out.splitlines()[:3] == [str(work / "recordings" / s / f"{t}.mcap") for s, t in zip(("P01", "P01", "P02"), TAKES)]


def test_a_missing_annotations_file_stops_the_batch_before_any_write(work: Path) -> None:
    code, _, err = batch(work, "--annotations", "labels/{stem}.csv", takes=TAKES[:2])  # two recordings already there
    assert code == 0, err
    labels(work / "labels" / "person3_take1.csv", device_csv(work / "raw" / "person3_take1.csv", 3), ["D1"])
    (work / "labels" / "person2_take1.csv").unlink()
    before = snapshot(work)
    code, out, err = batch(work, "--annotations", "labels/{stem}.csv", takes=(*TAKES, "person3_take1"))
    assert code == 1 and out == ""
    assert err.strip().splitlines() == [
        "hri: error: --annotations labels/{stem}.csv: no annotations file for 1 of the 2 tables to import: "
        "labels/person2_take1.csv (for person2_take1.csv); nothing imported"]
    assert snapshot(work) == before  # person3_take1, whose labels exist, was not imported either


def test_many_missing_files_are_named_up_to_three(work: Path) -> None:
    for i in range(4, 7):
        device_csv(work / "raw" / f"person{i}_take1.csv", i)
    takes = (*TAKES, *(f"person{i}_take1" for i in range(4, 7)))
    code, _, err = batch(work, "--annotations", "labels/{stem}.csv", takes=takes)
    assert code == 1
    assert ("no annotations file for 3 of the 6 tables to import: labels/person4_take1.csv (for person4_take1.csv), "
            "labels/person5_take1.csv (for person5_take1.csv), labels/person6_take1.csv (for person6_take1.csv); nothing") in err
    assert not (work / "recordings").exists()


@pytest.mark.parametrize("extra, says", [
    (("--annotations", "labels/person1_take1.csv"), "--annotations labels/person1_take1.csv is one file for 3 tables; give a template"),
    (("--annotations", "labels/{take}.csv"), "--annotations 'labels/{take}.csv': cannot fill it for person1_take1.csv (no field 'take';"),
    (("--annotations", "labels/{stem.csv"), "--annotations 'labels/{stem.csv': cannot fill it for person1_take1.csv"),
    (("--out", "x.mcap"), "--out takes one table"),
])
def test_a_plain_path_or_a_bad_template_with_several_tables_is_refused(work: Path, extra: tuple[str, ...], says: str) -> None:
    before = snapshot(work)
    code, out, err = batch(work, *extra)
    assert code == 1 and out == ""
    assert len(err.strip().splitlines()) == 1 and says in err, err
    assert snapshot(work) == before


def test_two_tables_that_would_become_one_recording_are_refused_and_one_named_twice_is_imported_once(work: Path) -> None:
    (work / "other").mkdir()
    (work / "other" / "person1_take1.csv").write_bytes((work / "raw" / "person1_take1.csv").read_bytes())
    code, _, err = invoke_hri("--workspace", work, "recordings", "import", work / "raw" / "person1_take1.csv",
                              work / "other" / "person1_take1.csv", "--layout", work / "device.yaml", *MATCH)
    assert code == 1 and "would both become" in err and str(work / "recordings" / "P01" / "person1_take1.mcap") in err
    assert not (work / "recordings").exists()
    code, out, err = invoke_hri("--workspace", work, "recordings", "import", *[work / "raw" / "person1_take1.csv"] * 2,
                                "--layout", work / "device.yaml", *MATCH)
    assert code == 0, err
    assert "imported 1 tables" in out and [p.name for p in (work / "recordings" / "P01").iterdir()] == ["person1_take1.mcap"]


def test_a_batch_counts_each_tables_findings_on_one_line(work: Path) -> None:
    faulty(work / "raw" / "person1_take1.csv", 0, gaps=2, frozen=True)
    faulty(work / "raw" / "person2_take1.csv", 2, gaps=1)
    code, out, err = batch(work)
    assert code == 0, err
    warnings = [line for line in err.splitlines() if line.startswith("warning:")]
    assert warnings == ["warning: person1_take1.csv: 1 frozen stretch, 2 gaps", "warning: person2_take1.csv: 1 gap"]
    assert out.splitlines()[-1].endswith("; findings in 2 of them: 1 frozen stretch, 3 gaps (import one alone to list their rows)")


def test_one_table_still_lists_each_finding_with_its_rows(work: Path) -> None:
    table = faulty(work / "raw" / "person1_take1.csv", 0, gaps=2, frozen=True)
    code, out, err = invoke_hri("--workspace", work, "recordings", "import", table, "--layout", work / "device.yaml",
                                "--subject", "P01", "--annotations", work / "labels" / "person1_take1.csv", cwd=work)
    assert code == 0, err
    listed = quality.report(quality.check_table(*tables.read_table(table, DEVICE_LAYOUT), DEVICE_LAYOUT))
    assert len(listed) == 3 and listed[0].startswith("frozen w at lines ")
    assert [line for line in out.splitlines() if line.startswith("warning:")] == [f"warning: person1_take1.csv: {x}" for x in listed]
    assert f"imported {len(np.loadtxt(table, delimiter=','))} frames x 1 sites, 2 annotations" in out
    made = Path(out.strip().splitlines()[-1])
    assert made.parent == work / "recordings" / "P01" and [a.label for a in read_recording(made).annotations] == ["D1", "D2"]


def test_one_table_with_a_missing_annotations_file_is_one_line(work: Path) -> None:
    code, out, err = invoke_hri("--workspace", work, "recordings", "import", work / "raw" / "person1_take1.csv", "--layout",
                                work / "device.yaml", "--subject", "P01", "--annotations", "labels/nope.csv", cwd=work)
    assert code == 1 and out == "" and err.strip() == "hri: error: --annotations labels/nope.csv: no such file"
    assert not (work / "recordings").exists()


FINDINGS = st.lists(st.builds(lambda kind, row, rows: quality.Finding(kind, "time", row, 0.0, row + rows - 1, 0.0),
                              st.sampled_from(quality.KINDS), st.integers(0, 99), st.integers(1, 5)), max_size=12)


@settings(max_examples=50, deadline=None)
@given(FINDINGS, FINDINGS)
def test_a_summary_adds_up_and_reads_back_as_its_counts(first: list, second: list) -> None:
    """Counts of two tables add to those of both; the summary gives each kind's count once, in KINDS order."""
    assert quality.counts(first) + quality.counts(second) == quality.counts(first + second)
    counted = quality.counts(first)
    parts = quality.summary(counted).split(", ") if counted else []
    assert [int(p.split(" ", 1)[0]) for p in parts] == [counted[k] for k in quality.KINDS if counted[k]]
