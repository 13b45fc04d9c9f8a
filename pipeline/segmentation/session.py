"""Segmentation applied to recordings: calibration blocks in, thresholds and block tables out."""

from __future__ import annotations

from dataclasses import asdict, dataclass, replace
from typing import Any

import numpy as np

from pipeline.errors import UserError
from pipeline.fileio import sha256_file
from pipeline.recording.reader import Recording
from pipeline.segmentation.blocks import Blocks, blocks_from_motion
from pipeline.segmentation.calibration import BlockCount, BlockError, ThresholdCalibrator
from pipeline.segmentation.features import FeatureTable, motion_features
from pipeline.segmentation.metrics import TruthBlocks
from pipeline.segmentation.motion import OfflineMotion

CALIBRATION_FORMAT = 1


@dataclass(frozen=True)
class MotionParams:
    """The segmentation knobs of params.yaml (paper defaults: w = 20, k_s = 3.0)."""

    w: int = 20
    k_s: float = 3.0
    population: int = 100
    mutation: float = 0.075
    generations: int = 40
    seed: int = 0
    trim_s: float = 0.5  # calibration block edges left out (the worker reacting, settling)
    min_dynamic_s: float = 0.0  # shorter dynamic blocks are not gestures (block-count fitness, order labels)


@dataclass(frozen=True)
class Calibration:
    """What ``hri calibrate`` writes: thresholds t0 per feature and how they were found."""

    subject: str
    features: tuple[str, ...]
    thresholds: tuple[float, ...]
    params: MotionParams
    error: float
    history: tuple[float, ...]
    recordings: tuple[dict[str, str], ...]  # path and sha256 of each calibration recording
    fitness: str = "block-error"  # or "block-count:<expected>"

    @property
    def motion(self) -> OfflineMotion:
        return OfflineMotion(np.asarray(self.thresholds), self.params.w, self.params.k_s)

    def to_json(self) -> dict[str, Any]:
        d = asdict(self)
        d["thresholds"] = dict(zip(self.features, self.thresholds))
        del d["features"]
        return {"format": CALIBRATION_FORMAT, **d}

    @classmethod
    def from_json(cls, data: Any, source: str) -> Calibration:
        try:
            if data.get("format") != CALIBRATION_FORMAT:
                raise UserError(f"{source}: calibration format {data.get('format')!r}, expected {CALIBRATION_FORMAT}")
            thresholds = data["thresholds"]
            return cls(data["subject"], tuple(thresholds), tuple(float(v) for v in thresholds.values()),
                       MotionParams(**data["params"]), float(data["error"]), tuple(data["history"]),
                       tuple(data["recordings"]), str(data.get("fitness", "block-error")))
        except (KeyError, TypeError, AttributeError, ValueError):
            raise UserError(f"{source}: not a calibration file written by hri calibrate") from None

    def check(self, table: FeatureTable, what: str) -> None:
        if tuple(table.names) != self.features:
            raise UserError(f"{what} has motion features {', '.join(table.names)}, but the calibration of subject "
                            f"{self.subject} was made for {', '.join(self.features)}")


def _frames(stamps: np.ndarray, start_ns: int, stop_ns: int) -> slice:
    return slice(int(np.searchsorted(stamps, start_ns)), int(np.searchsorted(stamps, stop_ns)))


#: The protocol steps the GA calibrates on (eq. 2): a static and a slow-motion block.
CALIBRATION_KINDS = ("calibration-static", "calibration-motion")


def calibration_blocks(rec: Recording, table: FeatureTable, trim_s: float = 0.5) -> tuple[np.ndarray, np.ndarray]:
    """The features of the recording's last static and slow-motion calibration steps."""
    found = {}
    for kind in CALIBRATION_KINDS:
        steps = [a for a in rec.annotations if a.kind == kind]
        if steps:
            found[kind] = steps[-1]
    if not found:
        raise UserError(f"{rec.path} has no calibration blocks; record them with "
                        f"hri record --subject {rec.subject or 'ID'} --protocol calibration")
    if len(found) == 1:
        (kind,) = found
        other = "calibration-motion" if kind == "calibration-static" else "calibration-static"
        raise UserError(f"{rec.path} has a {kind} block but no {other} block; the GA needs both")
    static, motion = found["calibration-static"], found["calibration-motion"]
    period = 1e9 / rec.layout.rate_hz
    if abs((static.stop_ns - static.start_ns) - (motion.stop_ns - motion.start_ns)) > period:
        raise UserError(f"{rec.path}: calibration blocks of unequal length ({(static.stop_ns - static.start_ns) / 1e9:.2f} s "
                        f"static, {(motion.stop_ns - motion.start_ns) / 1e9:.2f} s motion); the paper's method needs equal ones")
    trim = int(trim_s * 1e9)
    out = []
    for a in (static, motion):
        block = table.values[_frames(table.stamp_ns, a.start_ns + trim, a.stop_ns - trim)]
        if len(block) < 2:
            raise UserError(f"{rec.path}: the {a.kind} block holds no frames")
        out.append(block)
    n = min(len(out[0]), len(out[1]))  # dropped frames may leave one block a frame or two short
    return out[0][:n], out[1][:n]


def fit_thresholds(static: np.ndarray, motion: np.ndarray, params: MotionParams) -> tuple[ThresholdCalibrator, float]:
    """The GA on one pair of calibration blocks: the fitted calibrator and its final error."""
    fitness = BlockError(static, motion, params.w, params.k_s)
    ga = ThresholdCalibrator(params.population, params.generations, params.mutation, seed=params.seed).fit(fitness, fitness.bounds)
    return ga, float(fitness(ga.thresholds_[None, :])[0])


def _feature_tables(recordings: list[Recording]) -> list[FeatureTable]:
    tables = [motion_features(r) for r in recordings]
    for r, t in zip(recordings, tables):
        if t.names != tables[0].names:
            raise UserError(f"{r.path} has motion features {', '.join(t.names)}, unlike {recordings[0].path}")
    return tables


def _calibration(recordings: list[Recording], subject: str, names: tuple[str, ...], ga: ThresholdCalibrator,
                 error: float, params: MotionParams, fitness: str) -> Calibration:
    return Calibration(subject, names, tuple(ga.thresholds_[:len(names)].tolist()), params, error, tuple(ga.history_),
                       tuple({"path": str(r.path), "sha256": sha256_file(r.path)} for r in recordings), fitness)


def calibrate(recordings: list[Recording], subject: str, params: MotionParams = MotionParams()) -> Calibration:
    """GA thresholds from the calibration blocks of one or more recordings (pooled)."""
    tables = _feature_tables(recordings)
    blocks = [calibration_blocks(r, t, params.trim_s) for r, t in zip(recordings, tables)]
    ga, error = fit_thresholds(np.vstack([b[0] for b in blocks]), np.vstack([b[1] for b in blocks]), params)
    return _calibration(recordings, subject, tables[0].names, ga, error, params, "block-error")


def calibrate_by_count(recordings: list[Recording], subject: str, expected: int, params: MotionParams = MotionParams(),
                       w_range: tuple[int, int] | None = None) -> Calibration:
    """GA thresholds (and with ``w_range`` the window) that segment each recording into
    ``expected`` dynamic blocks (``BlockCount``); the error is the share of recordings missed."""
    tables = _feature_tables(recordings)
    fitness = BlockCount(tuple(t.values for t in tables), expected, params.w, params.k_s,
                         min_dynamic_frames(params, recordings[0].layout.rate_hz), w_range)
    ga = ThresholdCalibrator(params.population, params.generations, params.mutation, seed=params.seed).fit(fitness, fitness.bounds)
    best = ga.thresholds_[None, :]
    params = replace(params, w=int(fitness.windows(best)[0]))
    error = float((fitness.counts(best)[0] != expected).mean())
    return _calibration(recordings, subject, tables[0].names, ga, error, params, f"block-count:{expected}")


def min_dynamic_frames(params: MotionParams, rate_hz: float) -> int:
    return int(round(params.min_dynamic_s * rate_hz))


def segment(rec: Recording, calibration: Calibration) -> tuple[FeatureTable, Blocks]:
    table = motion_features(rec)
    calibration.check(table, str(rec.path))
    return table, blocks_from_motion(calibration.motion.transform(table.values), calibration.params.w)


def block_table(rec: Recording, table: FeatureTable, blocks: Blocks) -> dict[str, Any]:
    """Columns of the block table ``hri segment`` writes (one row per block)."""
    stamps = table.stamp_ns
    last = len(stamps) - 1
    at = lambda frames: stamps[np.minimum(frames, last)] / 1e9  # noqa: E731
    return {
        "recording": [str(rec.path)] * len(blocks),
        "start_frame": blocks.start, "stop_frame": blocks.stop,
        "start_s": at(blocks.start), "stop_s": at(blocks.stop), "detected_stop_s": at(blocks.detected_stop),
        "kind": np.where(blocks.dynamic, "dynamic", "static"),
    }


def truth_blocks(rec: Recording, table: FeatureTable) -> TruthBlocks:
    """The simulator's ground-truth blocks (annotation kinds static/dynamic) in frames."""
    truth = sorted((a for a in rec.annotations if a.kind in ("static", "dynamic")), key=lambda a: a.start_ns)
    if not truth:
        raise UserError(f"{rec.path} has no ground-truth blocks (annotations of kind static/dynamic)")
    start = np.searchsorted(table.stamp_ns, [a.start_ns for a in truth])
    stop = np.searchsorted(table.stamp_ns, [a.stop_ns for a in truth])
    return TruthBlocks(start, stop, np.array([a.kind == "dynamic" for a in truth]), tuple(a.label for a in truth))


def composed_truth(rec: Recording, truth: TruthBlocks, table: FeatureTable) -> list[np.ndarray]:
    """For each composed step, the indices of its 5 truth blocks (B-DG, DG, E-DG, IGT, SG)."""
    out = []
    for step in (a for a in rec.annotations if a.kind == "composed"):
        dg, sg = step.label.split("+")
        window = _frames(table.stamp_ns, step.start_ns, step.stop_ns)
        wanted = [f"B-{dg}", dg, f"E-{dg}", "IGT", sg]
        picked, k = [], 0
        for i in np.flatnonzero((truth.start >= window.start) & (truth.start < window.stop)):
            if k < len(wanted) and truth.label[i] == wanted[k]:
                picked.append(i)
                k += 1
        if len(picked) == len(wanted):
            out.append(np.array(picked))
    return out


