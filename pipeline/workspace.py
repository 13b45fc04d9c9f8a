"""The workspace convention: ``recordings/`` and ``artifacts/`` under one root directory.

The root is ``--workspace DIR``, else ``$HRI_WORKSPACE``, else the current directory.
"""

from __future__ import annotations

import difflib
import os
import re
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from datetime import datetime, timezone
from pathlib import Path

from pipeline.errors import UserError

_SUBJECT = re.compile(r"^[A-Za-z0-9][A-Za-z0-9_-]{0,63}$")


def check_subject(subject: str) -> str:
    """Subject ids become directory names: letters, digits, '_' and '-' only."""
    if not _SUBJECT.fullmatch(subject or ""):  # not match: "$" also matches before a final newline
        raise UserError(f"subject id {subject!r} is not allowed: use letters, digits, '_' and '-' (no '/', '..' or spaces)")
    return subject


def known_subjects(names: Sequence[str], present: Iterable[str], given: str, holding: str) -> list[str]:
    """``names`` (from ``given``: an option, or params.yaml's key) when each is one of ``present``,
    the subjects the workspace holds ``holding`` (e.g. "in the datasets", "under recordings/"); else
    one line naming the first that is not, with the nearest one held as a suggestion. Without the
    check a mistyped subject was dropped and the command ran on the others."""
    held = sorted(set(present))
    if not names:
        raise UserError(f"{given}: no subject given ({holding}: {', '.join(held) or 'none'})")
    for name in names:
        if name not in held:
            near = [h for h in held if h.lower() == name.lower()] or difflib.get_close_matches(name, held, n=1)
            hint = f"; did you mean {near[0]}?" if near else ""
            raise UserError(f"{given}: no subject {name!r} {holding} (there: {', '.join(held) or 'none'}){hint}")
    return list(names)


def unique_path(folder: Path, stem: str, suffix: str) -> Path:
    """``folder/<stem><suffix>``, or ``<stem>-2<suffix>``, ``-3``... the first that does not exist."""
    path, n = folder / f"{stem}{suffix}", 1
    while path.exists() or path.is_symlink():
        n += 1
        path = folder / f"{stem}-{n}{suffix}"
    return path


@dataclass(frozen=True)
class Workspace:
    root: Path

    @classmethod
    def resolve(cls, option: str | Path | None = None) -> Workspace:
        root = Path(option or os.environ.get("HRI_WORKSPACE") or ".").expanduser()
        if root.exists() and not root.is_dir():
            raise UserError(f"workspace {root} is not a directory")
        return cls(root)

    @property
    def recordings(self) -> Path:
        return self.root / "recordings"

    @property
    def artifacts(self) -> Path:
        return self.root / "artifacts"

    @property
    def trust(self) -> Path:
        """The public keys (``*.pub``) whose signed bundles ``hri deploy`` runs on a real robot."""
        return self.root / "trust"

    def new_recording(self, subject: str) -> Path:
        """``recordings/<subject>/<UTC timestamp>.mcap``, unique to the second."""
        return unique_path(self.subject_folder(subject), datetime.now(timezone.utc).strftime("%Y%m%dT%H%M%SZ"), ".mcap")

    def subject_folder(self, subject: str) -> Path:
        """``recordings/<subject>``: every command finds a subject's recordings through this."""
        return self._inside(self.recordings / check_subject(subject))

    def subject_recordings(self, subject: str) -> list[Path]:
        """A subject's recordings, oldest first (names sort by time)."""
        folder = self.subject_folder(subject)
        return sorted(self._inside(p) for p in folder.glob("*.mcap")) if folder.is_dir() else []

    def subjects(self) -> list[str]:
        """The subjects with at least one recording, by name."""
        return sorted({p.parent.name for p in self.all_recordings() if p.parent.parent == self.recordings})

    def all_recordings(self) -> list[Path]:
        """Every recording under ``recordings/`` (links that lead out of it refused: the glob does not follow them)."""
        if not self.recordings.is_dir():
            return []
        for entry in self.recordings.iterdir():
            self._inside(entry)
        return sorted(self._inside(p) for p in self.recordings.glob("**/*.mcap"))

    def _inside(self, path: Path) -> Path:
        """``path``, which must lead to a place inside ``recordings/``: a symbolic link that leaves
        it (a subject folder or a file) would read or write outside the workspace."""
        try:
            real, base = path.resolve(), self.recordings.resolve()
        except (OSError, RuntimeError) as exc:  # RuntimeError: a loop of links
            raise UserError(f"{path}: cannot follow its links ({exc})") from None
        if not real.is_relative_to(base):
            raise UserError(f"{path} is a link to {real}, outside the workspace: hri reads and writes recordings "
                            f"only inside {self.recordings}")
        return path
