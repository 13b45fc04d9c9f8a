"""The workspace convention: ``recordings/`` and ``artifacts/`` under one root directory.

The root is ``--workspace DIR``, else ``$HRI_WORKSPACE``, else the current directory.
"""

from __future__ import annotations

import os
import re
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
