"""Previous runs are kept: what a command replaces moves to ``artifacts/previous/<UTC time>-<command>/``.

A command that rewrites derived outputs (models, reports, datasets, calibrations, segments)
runs inside :func:`keeping`, given the outputs it owns (under ``artifacts/``). Before it
writes, every file there is linked (or copied) into a new run folder at the same path
relative to ``artifacts/`` (``artifacts/models/training.json`` is kept as
``artifacts/previous/20261217T230401Z-train/models/training.json``);
afterwards each one is

- dropped from the run folder when the command rewrote it with the same bytes, or never
  touched it because it failed first: nothing was lost;
- kept when the command replaced it with other bytes, or removed it;
- moved out of place (kept, and gone from its path) when the command succeeded without
  rewriting it: it is the previous run's, and would otherwise be read with this run's
  (an ``sg.parquet`` left beside a new ``dg.parquet``, a head no longer trained).

The writes themselves stay temporary-name-then-rename (:func:`~pipeline.fileio.write_atomic`),
which is what leaves the linked previous file intact. Kept runs are never deleted
automatically: :meth:`Kept.line` says where each is, and removing ``artifacts/previous/``
(or a run in it) is the user's call. The folder is not a DVC output, so ``dvc repro``, which
removes a stage's outputs before running it, just finds nothing to keep.
"""

from __future__ import annotations

import filecmp
import os
import shutil
import time
from collections.abc import Iterable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path

PREVIOUS = "previous"


def _stamp(path: Path) -> tuple[int, int, int, int]:
    st = path.stat()
    return st.st_dev, st.st_ino, st.st_size, st.st_mtime_ns


@dataclass
class Kept:
    """One command's run folder under ``artifacts/previous/`` and what it holds once the command is done."""

    root: Path
    folder: Path
    replaced: list[Path] = field(default_factory=list)  # relative to root: rewritten with other bytes
    moved: list[Path] = field(default_factory=list)  # relative to root: not made by this run, moved out of place
    written_ns: int = 0  # newest modification time of the kept files
    folders: list[Path] = field(default_factory=list)  # the outputs that are folders: named whole
    _pending: dict[Path, tuple[Path, tuple[int, int, int, int]]] = field(default_factory=dict)

    def add(self, path: str | Path) -> None:
        """Keep the file at ``path`` (a file, or every file under a folder) if this run replaces it."""
        path = Path(path).absolute()
        files = sorted(p for p in path.rglob("*") if p.is_file()) if path.is_dir() else [path] if path.is_file() else []
        for f in files:
            if f in self._pending:
                continue
            backup = self.previous(f)
            backup.parent.mkdir(parents=True, exist_ok=True)
            try:
                os.link(f, backup)
            except OSError:  # no hard links here: a copy keeps it as well
                shutil.copy2(f, backup)
            self._pending[f] = (backup, _stamp(f))

    def previous(self, path: str | Path) -> Path:
        """Where the previous version of ``path`` is kept (if it was)."""
        return self.folder / Path(path).absolute().relative_to(self.root / "artifacts")

    def _settle(self, succeeded: bool) -> None:
        for f, (backup, stamp) in self._pending.items():
            rel = f.relative_to(self.root)
            if f.is_file() and _stamp(f) == stamp:
                if not succeeded:
                    backup.unlink()
                    continue
                f.unlink()
                self.moved.append(rel)
            elif f.is_file() and filecmp.cmp(f, backup, shallow=False):
                backup.unlink()
                continue
            else:
                self.replaced.append(rel)
            self.written_ns = max(self.written_ns, backup.stat().st_mtime_ns)
        for d in sorted((p for p in self.folder.rglob("*") if p.is_dir()), key=lambda p: len(p.parts), reverse=True):
            if not any(d.iterdir()):
                d.rmdir()
        for d in (self.folder, self.folder.parent):
            if d.is_dir() and not any(d.iterdir()):
                d.rmdir()

    def line(self, verb: str = "written", about: str = "") -> str | None:
        """What this run replaced and where the previous run is, in one line; None if nothing was kept.

        E.g. ``replaced artifacts/models/ (trained 2026-12-17 21:03 UTC on A,B); the previous
        run is in artifacts/previous/20261217T230401Z-train/``."""
        if not (self.replaced or self.moved):
            return None
        when = time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime(self.written_ns / 1e9))
        folders = {d.relative_to(self.root) for d in self.folders}
        parts = [f"replaced {_names(self.replaced, folders)}"] if self.replaced else []
        if self.moved:
            parts.append(f"moved {_names(self.moved, set())} aside, not made by this run")
        return (f"{' and '.join(parts)} ({verb} {when}{' ' + about if about else ''}); "
                f"the previous run is in {self.folder.relative_to(self.root)}/")


def _names(paths: list[Path], folders: set[Path]) -> str:
    """``paths`` for a person: a folder output whole (``artifacts/models/``), up to three files by
    name, more as a count in their common folder."""
    shown: list[str] = []
    for p in paths:
        folder = next((d for d in folders if d in p.parents), None)
        name = f"{folder}/" if folder else str(p)
        if name not in shown:
            shown.append(name)
    if len(shown) <= 3:
        return ", ".join(shown)
    common = Path(os.path.commonpath(shown))
    return f"{len(paths)} files in {common}/"


@contextmanager
def keeping(root: str | Path, command: str, outputs: Iterable[str | Path] = ()) -> Iterator[Kept]:
    """Run the body with the previous ``outputs`` (files or folders; more with :meth:`Kept.add`)
    kept in a new ``<root>/artifacts/previous/<UTC time>-<command>/``, settled as the module says
    when the body ends, even by an exception."""
    root = Path(root).absolute()
    base = root / "artifacts" / PREVIOUS
    stamp = time.strftime("%Y%m%dT%H%M%SZ", time.gmtime())
    folder, n = base / f"{stamp}-{command}", 1
    while folder.exists():  # two runs in one second
        n += 1
        folder = base / f"{stamp}-{command}-{n}"
    kept = Kept(root, folder)
    for out in map(Path, outputs):
        if out.is_dir():
            kept.folders.append(out.absolute())
        kept.add(out)
    succeeded = False
    try:
        yield kept
        succeeded = True
    finally:
        kept._settle(succeeded)
