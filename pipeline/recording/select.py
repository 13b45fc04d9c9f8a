"""A workspace's recordings chosen by the protocol steps their annotations hold."""

from __future__ import annotations

from pipeline.errors import UserError
from pipeline.recording.reader import Recording, read_recording
from pipeline.workspace import Workspace, check_subject


def gesture_recordings(ws: Workspace, subjects: list[str], steps: bool = True) -> list[Recording]:
    """Every intact recording of these subjects, oldest first: those with SG or DG steps, or all."""
    out = []
    for s in subjects:
        found = []
        for path in ws.subject_recordings(check_subject(s)):
            rec = read_recording(path)
            if not steps or any(a.kind in ("sg", "dg") for a in rec.annotations):
                found.append(rec)
        if not found:
            what = "gesture steps" if steps else "recordings"
            raise UserError(f"subject {s} has no {what} under {ws.recordings}; "
                            f"make one with: hri record --subject {s} --protocol gestures")
        out += found
    return out


def newest_with(ws: Workspace, subject: str, kinds: set[str], protocol: str = "segmentation") -> Recording:
    """The subject's newest intact recording that has steps of all ``kinds`` (damaged ones are passed
    over); the error names the ``protocol`` that records them."""
    for path in reversed(ws.subject_recordings(subject)):
        try:
            rec = read_recording(path)
        except UserError:
            continue
        if kinds <= {a.kind for a in rec.annotations}:
            return rec
    raise UserError(f"subject {subject} has no recording with {' and '.join(sorted(kinds))} steps under {ws.recordings}; "
                    f"make one with: hri record --subject {subject} --protocol {protocol}")
