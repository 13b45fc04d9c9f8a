"""The README a new user reads first (issue 20, point 9): the two-command quickstart at the top,
the walkthrough's commands real, and every link in it and in docs/ leading somewhere."""

from __future__ import annotations

import re
import shlex
from pathlib import Path

import pytest
from conftest import ROOT, invoke_hri

PAGES = [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]
LINK = re.compile(r"\[[^\]]+\]\(([^)\s]+)\)")


def _anchor(heading: str) -> str:
    """GitHub's anchor of a Markdown heading: lower case, punctuation dropped, spaces as dashes."""
    return re.sub(r"[^\w\- ]", "", heading.strip().lower()).replace(" ", "-")


def _fenced(text: str, after: str) -> list[str]:
    """The lines of the first fenced block after the heading ``after``."""
    section = text.split(after, 1)[1]
    return section.split("```sh\n", 1)[1].split("```", 1)[0].splitlines()


def test_the_readme_opens_with_the_two_command_quickstart():
    text = (ROOT / "README.md").read_text()
    assert re.findall(r"^## (.+)$", text, re.M)[0] == "Quickstart"  # the first section
    commands = [line.split("#")[0].strip() for line in _fenced(text, "## Quickstart")]
    assert commands == ["make demo", "make test"]
    assert "make test" in (ROOT / ".ci/run").read_text().splitlines()[-1]


@pytest.mark.parametrize("page", PAGES, ids=lambda p: p.name)
def test_every_link_leads_to_a_file_and_heading_that_exist(page):
    for target in LINK.findall(page.read_text()):
        if re.match(r"[a-z]+://", target):
            continue
        path, _, anchor = target.partition("#")
        file = (page.parent / path).resolve() if path else page
        assert file.exists(), f"{page.name}: {target} leads nowhere"
        if anchor:
            headings = [_anchor(h) for h in re.findall(r"^#+ (.+)$", file.read_text(), re.M)]
            assert anchor in headings, f"{page.name}: no heading #{anchor} in {file.name}"


def test_the_walkthrough_commands_are_hri_commands_with_options_it_knows():
    """Each ``hri ...`` line of the walkthrough parses: ``--help`` of its command lists every option used."""
    lines = _fenced((ROOT / "README.md").read_text(), "## Your own workspace: a walkthrough")
    used = [shlex.split(line.split(" #")[0]) for line in lines if line.startswith("hri ")]
    assert [words[1] for words in used] == ["record", "record", "record", "train", "eval", "export", "eval", "deploy", "record", "adapt", "recordings"]
    for words in used:
        command = words[1:3] if words[1] == "recordings" else words[1:2]
        code, out, _ = invoke_hri(*command, "--help")
        assert code == 0
        for option in (w for w in words if w.startswith("--")):
            assert option in out, f"{' '.join(words)}: {option} is not in hri {' '.join(command)} --help"
