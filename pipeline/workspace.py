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
        stamp = datetime.now(timezone.utc).strftime("%Y%m%dT%H%M%SZ")
        path = self.recordings / check_subject(subject) / f"{stamp}.mcap"
        n = 1
        while path.exists():
            n += 1
            path = path.with_name(f"{stamp}-{n}.mcap")
        return path

    def subject_recordings(self, subject: str) -> list[Path]:
        """A subject's recordings, oldest first (names sort by time)."""
        folder = self.recordings / check_subject(subject)
        return sorted(folder.glob("*.mcap")) if folder.is_dir() else []

    def all_recordings(self) -> list[Path]:
        return sorted(self.recordings.glob("**/*.mcap")) if self.recordings.is_dir() else []
