"""Segmentation artifacts in a workspace: each subject's calibration and each recording's block table.

A calibration lives at ``artifacts/calibration/<subject>.json`` (with its GA convergence
beside it as ``<subject>.convergence.json``, DVC plot data); ``hri segment`` writes one
Parquet block table per recording under ``artifacts/segments/<subject>/``.
"""

from __future__ import annotations

from collections.abc import Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from pipeline import jsonfiles
from pipeline.errors import UserError
from pipeline.fileio import write_atomic, write_json
from pipeline.recording.reader import Recording, read_recording
from pipeline.segmentation.blocks import Blocks
from pipeline.segmentation.features import FeatureTable
from pipeline.segmentation.session import Calibration, block_table, segment
from pipeline.workspace import Workspace


def calibration_path(ws: Workspace, subject: str) -> Path:
    return ws.artifacts / "calibration" / f"{subject}.json"


def segment_calibration(ws: Workspace, subject: str, shared: str) -> Path:
    """The calibration that segments ``subject``'s recordings by default: their own, else the one
    named ``shared`` (params.yaml's dataset.calibration: the experts', which segments everyone's
    sessions in a dataset build; ``own``: none other)."""
    names = [subject] if shared == "own" else [subject, shared]
    for name in names:
        if calibration_path(ws, name).is_file():
            return calibration_path(ws, name)
    paths = [str(calibration_path(ws, n)) for n in names]
    missing = f"neither {paths[0]} nor {paths[1]} exists" if len(paths) == 2 else f"{paths[0]} does not exist"
    raise UserError(f"no calibration for subject {subject}: {missing} "
                    f"(make one with: {' or '.join(f'hri calibrate --subject {n}' for n in names)})")


def load_calibration(path: Path) -> Calibration:
    """A calibration file; one-line errors when it is missing or damaged."""
    if not path.is_file():
        raise UserError(f"calibration not found: {path} (run hri calibrate first)")
    try:
        data = jsonfiles.parse(path.read_bytes(), str(path))
    except UserError as exc:
        raise UserError(f"{exc} (a damaged calibration? run hri calibrate again)") from None
    return Calibration.from_json(data, str(path))


def calibration_outputs(ws: Workspace, subject: str) -> list[Path]:
    """What ``save_calibration`` writes for ``subject``: the calibration, its convergence and its plot."""
    path = calibration_path(ws, subject)
    return [path, path.with_suffix(".convergence.json"), path.with_suffix(".png")]


def save_calibration(ws: Workspace, cal: Calibration, plot: bool = False) -> Path:
    """Write the calibration of ``cal.subject`` and its convergence (best fitness per generation),
    with ``plot`` also as a PNG curve beside it."""
    out, convergence, png = calibration_outputs(ws, cal.subject)
    write_json(out, cal.to_json())
    write_json(convergence, [{"generation": i, "error": e} for i, e in enumerate(cal.history)])
    if plot:
        from pipeline.plots import save_figure
        from pipeline.plots.segments import convergence_figure

        save_figure(convergence_figure(cal), png)
    return out


def segments_path(ws: Workspace, rec: Recording) -> Path:
    """Where ``write_segments`` puts the recording's block table."""
    return ws.artifacts / "segments" / rec.subject / f"{rec.path.stem}.parquet"


def write_segments(ws: Workspace, rec: Recording, table: FeatureTable, blocks: Blocks) -> Path:
    """The recording's block table as ``artifacts/segments/<subject>/<recording>.parquet``."""
    import pandas as pd

    out = segments_path(ws, rec)
    frame = pd.DataFrame(block_table(rec, table, blocks))
    write_atomic(out, lambda tmp: frame.to_parquet(tmp, index=False))
    return out


@dataclass(frozen=True)
class Segmented:
    """One recording ``hri segment`` cut: its blocks, the calibration that cut them (``own``: the
    one asked for or the subject's own, else the shared one stood in) and the table written."""

    path: Path
    subject: str
    dynamic: int
    static: int
    calibration: Path
    own: bool
    out: Path


def segment_recordings(ws: Workspace, paths: Sequence[Path], calibration: Path | None, shared: str,
                       kept: Any) -> Iterator[Segmented]:
    """Each recording segmented with ``calibration`` (else its subject's own, else the one named
    ``shared``: :func:`segment_calibration`) and its table written, one at a time; ``kept`` (a
    :class:`~pipeline.history.Kept`) keeps each table it replaces."""
    fixed = load_calibration(calibration) if calibration else None
    for path in paths:
        rec = read_recording(path)
        used = calibration or segment_calibration(ws, rec.subject, shared)
        table, blocks = segment(rec, fixed or load_calibration(used))
        kept.add(segments_path(ws, rec))
        out = write_segments(ws, rec, table, blocks)
        yield Segmented(Path(path), rec.subject, int(blocks.dynamic.sum()), int((~blocks.dynamic).sum()), used,
                        calibration is not None or used == calibration_path(ws, rec.subject), out)
