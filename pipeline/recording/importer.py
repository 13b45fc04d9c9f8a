"""A table from another system into a new recording: its data report, its frames in SI, its annotations."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

from pipeline.fileio import write_new
from pipeline.layout import Layout
from pipeline.recording import quality, tables
from pipeline.recording.writer import RecordingWriter


def import_recording(data: Path, layout: Layout, subject: str, target: Path, annotations: Path | None = None,
                     on_findings: Callable[[list[quality.Finding]], None] = lambda found: None) -> tuple[int, int]:
    """Write ``target`` from the table ``data``; (frames, annotations) written.

    The table's data findings (``quality.check_table``) go to ``on_findings`` first, so they
    are told even when the import then refuses the table; the caller words them (one line
    each for one table, counts for a batch). The recording is written under a
    temporary name and linked into place whole: a failed import leaves no file, so a rerun of
    a batch (which skips the tables whose recording exists) tries it again.
    """
    table = tables.read_table(data, layout)
    on_findings(quality.check_table(*table, layout))
    batch = tables.import_table(data, layout, table)
    stamps = batch.imu[0].stamp_ns
    ann = tables.import_annotations(annotations, int(stamps[0]), int(stamps[-1])) if annotations else ()
    session = {"subject": subject, "protocol": "import", "source": f"table:{data.name}"}

    def write(tmp: Path) -> None:
        with RecordingWriter(tmp, layout, session, wall_clock=False) as w:
            w.write(batch)
            for a in ann:
                w.annotate(a)

    write_new(target, write)
    return len(stamps), len(ann)
