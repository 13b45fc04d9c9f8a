"""Which recording each table of ``hri recordings import`` becomes: its subject, its file and its
annotations, filled from the table's name and all checked before anything is written.

``--subject`` and ``--annotations`` are templates with the fields ``{stem}`` (the table's file
name without its suffix), ``{name}`` (its file name) and the named groups of ``--match``
searched in the file name, with ``str.format``'s specs (``S{s:0>2}``). An ``--annotations``
without a field is one file, for one table. Checking the pairing up front means a batch of 140
tables with one label file missing stops at once, with nothing written, instead of after the
first 139 recordings.
"""

from __future__ import annotations

import re
import string
from dataclasses import dataclass
from pathlib import Path

from pipeline.errors import UserError
from pipeline.workspace import Workspace, check_subject

_LISTED = 3  # missing annotation files named in the error line


@dataclass(frozen=True)
class TableImport:
    """One table to import: the subject and the recording it becomes, the annotations it gets."""

    table: Path
    subject: str
    target: Path
    annotations: Path | None


@dataclass(frozen=True)
class Plan:
    """The tables to import, and those skipped because their recording exists (a batch rerun)."""

    todo: list[TableImport]
    skipped: list[TableImport]


def is_template(text: str) -> bool:
    """Whether ``text`` names a field (``{stem}``); a lone brace counts, so filling it reports it."""
    try:
        return any(field is not None for _, field, _, _ in string.Formatter().parse(text))
    except ValueError:
        return True


def name_fields(table: Path, pattern: re.Pattern | None) -> dict[str, str]:
    """The template fields of one table: stem, name and ``pattern``'s named groups in its file name."""
    fields = {"stem": table.stem, "name": table.name}
    if pattern is None:
        return fields
    found = pattern.search(table.name)
    if found is None:
        raise UserError(f"{table.name}: --match {pattern.pattern!r} does not match the file name")
    return {**fields, **found.groupdict("")}


def fill(template: str, option: str, table: Path, fields: dict[str, str]) -> str:
    """``template`` filled from ``fields``; one line naming the option and the table if it cannot be."""
    try:
        return template.format(**fields)
    except (KeyError, IndexError, ValueError, AttributeError) as exc:
        why = f"no field {exc}" if isinstance(exc, KeyError) else str(exc)
        raise UserError(f"{option} {template!r}: cannot fill it for {table.name} ({why}; the fields are "
                        f"{', '.join(sorted(fields))}, and --match's named groups are fields)") from None


def plan(tables: list[Path], ws: Workspace, subject: str, match: str | None = None,
         annotations: str | None = None, out: Path | None = None) -> Plan:
    """Each table's subject, recording and annotations file, or one line for the first problem.

    One table becomes ``out`` or a new ``recordings/<subject>/<time>.mcap``; several become
    ``recordings/<subject>/<table stem>.mcap`` each, their annotations named by a template. Refused
    before any write: ``--out`` or a plain ``--annotations`` with several tables, a name that
    ``--match`` misses, a template that cannot be filled, a bad subject id, two tables that would
    become one recording (one table named twice is imported once), and any table to import whose
    annotations file is missing.
    """
    several = len(tables) > 1
    if several and out is not None:
        raise UserError("--out takes one table; several tables become recordings/<subject>/<table name>.mcap")
    if several and annotations is not None and not is_template(annotations):
        raise UserError(f"--annotations {annotations} is one file for {len(tables)} tables; give a template "
                        "such as 'labels/{stem}.csv' to pair each table with its own")
    try:
        pattern = re.compile(match) if match else None
    except re.error as exc:
        raise UserError(f"--match: not a regular expression ({exc})") from None
    todo: list[TableImport] = []
    skipped: list[TableImport] = []
    sources: dict[Path, Path] = {}
    for table in tables:
        fields = name_fields(table, pattern)
        who = check_subject(fill(subject, "--subject", table, fields))
        target = ws.subject_folder(who) / f"{table.stem}.mcap" if several else out or ws.new_recording(who)
        if target in sources and sources[target].resolve() == table.resolve():
            continue  # one file named twice (overlapping globs): imported once
        if target in sources:
            raise UserError(f"{sources[target]} and {table} would both become {target}; rename one of them")
        sources[target] = table
        ann = Path(fill(annotations, "--annotations", table, fields)) if annotations is not None else None
        (skipped if several and target.exists() else todo).append(TableImport(table, who, target, ann))
    missing = [t for t in todo if t.annotations is not None and not t.annotations.is_file()]
    if missing and not several:
        raise UserError(f"--annotations {missing[0].annotations}: no such file")
    if missing:
        named = ", ".join(f"{t.annotations} (for {t.table.name})" for t in missing[:_LISTED])
        more = f" and {len(missing) - _LISTED} more" if len(missing) > _LISTED else ""
        raise UserError(f"--annotations {annotations}: no annotations file for {len(missing)} of the {len(todo)} tables "
                        f"to import: {named}{more}; nothing imported")
    return Plan(todo, skipped)
