"""GA calibration of the threshold vector t0 (paper section 2, eq. 3), with DEAP.

Genes are the thresholds, one per motion feature, bounded by the feature's minimum and
maximum over the calibration data. The fitness is pluggable: any object with ``bounds``
and a call mapping a (P, genes) array to P errors to minimise. ``BlockError`` is the
paper's: the segmentation error on equal-length static and slow-motion calibration
blocks. ``BlockCount`` needs no calibration blocks, only recordings with a known number
of gestures each. The whole population is scored in one vectorised call per generation.
"""

from __future__ import annotations

import random
from collections.abc import Callable
from dataclasses import dataclass, field
from functools import cached_property

import numpy as np

from pipeline.errors import UserError
from pipeline.segmentation.motion import exceedances, window_any

Fitness = Callable[[np.ndarray], np.ndarray]


@dataclass(frozen=True)
class BlockError:
    """Fraction of calibration frames on the wrong side: motion in the static block, or
    static in the motion block. Each block is segmented on its own (the window starts
    empty at the block's first frame).

    The error alone has wide flat optima: once the calibration blocks are segmented
    right, any threshold in a large range scores the same, and the GA stops at an
    arbitrary one (often one feature low enough to fire on any sway, the others too high
    to ever fire). Ties are therefore broken, by at most ``tie_break`` frames' worth of
    error, toward the middle of each feature's gap in log scale: k_s * t0 halfway between
    the static block's maximum and the motion block's upper quartile, so each threshold
    keeps a margin on both sides. A feature whose motion quartile does not clear its
    static maximum is pulled to its upper bound, where it stays silent.
    """

    static: np.ndarray  # (n, p)
    motion: np.ndarray  # (m, p)
    w: int = 20
    k_s: float = 3.0
    tie_break: float = 0.5  # in frames of error: never outweighs one wrong frame

    def __post_init__(self) -> None:
        if len(self.static) == 0 or len(self.motion) == 0:
            raise UserError("calibration needs both a static and a motion block")
        if self.static.shape[1] != self.motion.shape[1]:
            raise UserError("static and motion calibration blocks have different features")

    @cached_property
    def bounds(self) -> tuple[np.ndarray, np.ndarray]:
        both = np.vstack([self.static, self.motion])
        return np.nanmin(both, axis=0), np.nanmax(both, axis=0)

    def __call__(self, thresholds: np.ndarray) -> np.ndarray:
        wrong_static = window_any(exceedances(self.static, thresholds, self.k_s), self.w).sum(axis=1)
        wrong_motion = (~window_any(exceedances(self.motion, thresholds, self.k_s), self.w)).sum(axis=1)
        error = (wrong_static + wrong_motion) / (len(self.static) + len(self.motion))
        return error + self.tie_break / (len(self.static) + len(self.motion)) * self._off_target(thresholds)

    @cached_property
    def _target(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Each feature's target threshold in log scale, with the floor and span of ``_log_scale``."""
        lo, hi = self.bounds
        floor, span = _log_scale(lo, hi)
        quiet, busy = np.nanmax(self.static, axis=0), np.nanpercentile(self.motion, 75, axis=0)
        target = np.where(busy > quiet, np.sqrt(np.maximum(quiet, 1e-9) * busy) / self.k_s, hi)
        return np.log(np.clip(target, floor, np.maximum(hi, floor))), floor, span

    def _off_target(self, thresholds: np.ndarray) -> np.ndarray:
        """Mean distance in log scale from each feature's target threshold, in [0, 1]."""
        target, floor, span = self._target
        return (np.abs(np.log(np.maximum(thresholds, floor)) - target) / span).mean(axis=1)


def _log_scale(lo: np.ndarray, hi: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The floor (a positive lower bound) and the log-scale span of threshold bounds, for the tie-breaks."""
    floor = np.maximum(lo, 1e-9)
    return floor, np.maximum(np.log(np.maximum(hi, floor)) - np.log(floor), 1e-9)


def dynamic_counts(features: np.ndarray, thresholds: np.ndarray, w: int, k_s: float, min_frames: int = 0) -> np.ndarray:
    """Dynamic blocks per threshold vector (P, p) in one recording's features (n, p): runs of
    m(i) = 1 lasting at least ``min_frames`` once their w - 1 detection frames are taken off
    (``blocks_from_motion``'s correction)."""
    m = window_any(exceedances(features, thresholds, k_s), w)
    edges = np.diff(m.astype(np.int8), axis=1, prepend=0, append=0)
    rows, starts = np.nonzero(edges == 1)
    _, stops = np.nonzero(edges == -1)  # row-major: the k-th stop closes the k-th start
    length = stops - starts - np.where(stops < m.shape[1], w - 1, 0)
    return np.bincount(rows[length >= min_frames], minlength=len(m))


@dataclass(frozen=True)
class BlockCount:
    """For recordings without calibration blocks, each known to hold ``expected`` gestures
    with pauses between them: the fraction of recordings not segmented into exactly that
    many dynamic blocks, plus a hundredth of the mean miss |count - expected| / expected,
    so that among equal scores the GA moves toward nearer counts.

    Many vectors cut the calibration recordings equally well. Ties are broken, by at most
    ``tie_break`` recordings' worth, toward the most sensitive of them: the lowest
    thresholds (log scale, within the bounds) and the longest window, the detector that
    merges the most while still separating the calibration gestures. A gesture with a
    pause inside it (one the calibration subjects may not make) then stays one block
    more often; on EAAI the held-out share cut right rose from 81 % to 85 % (bench/README.md).

    Blocks shorter than ``min_frames`` are not counted (a bump, not a gesture; the live
    recognizer also drops DGs shorter than its ``dg_min_s``). With ``w_bounds`` the window
    w is a gene too, the last one, rounded to whole frames: how long a pause must be to
    split two gestures is then learnt from the data instead of fixed.

    Upper bounds are each feature's 99.5th percentile: at k_s times that, a feature is
    silent, which the GA may choose for a noisy one.
    """

    recordings: tuple[np.ndarray, ...]
    expected: int = 9
    w: int = 20
    k_s: float = 3.0
    min_frames: int = 0
    w_bounds: tuple[int, int] | None = None
    tie_break: float = 0.5  # in recordings: never outweighs one recording cut wrong

    def __post_init__(self) -> None:
        if not self.recordings:
            raise UserError("block-count calibration needs at least one recording")
        if len({r.shape[1] for r in self.recordings}) != 1:
            raise UserError("block-count calibration recordings have different features")
        if self.expected < 1:
            raise UserError(f"the expected number of gestures per recording must be at least 1, got {self.expected}")
        if self.w_bounds is not None and not 1 <= self.w_bounds[0] <= self.w_bounds[1]:
            raise UserError(f"the window range must be 1 <= low <= high frames, got {self.w_bounds}")

    @cached_property
    def bounds(self) -> tuple[np.ndarray, np.ndarray]:
        both = np.vstack(self.recordings)
        lo, hi = np.nanmin(both, axis=0), np.nanpercentile(both, 99.5, axis=0)
        if self.w_bounds is None:
            return lo, hi
        return np.r_[lo, self.w_bounds[0]], np.r_[hi, self.w_bounds[1]]

    def windows(self, genes: np.ndarray) -> np.ndarray:
        """The window of each individual (P,): its last gene, or the fixed ``w``."""
        genes = np.atleast_2d(genes)
        return np.rint(genes[:, -1]).astype(int) if self.w_bounds else np.full(len(genes), self.w)

    def thresholds(self, genes: np.ndarray) -> np.ndarray:
        genes = np.atleast_2d(genes)
        return genes[:, :-1] if self.w_bounds else genes

    def counts(self, genes: np.ndarray) -> np.ndarray:
        """Dynamic blocks per individual and recording (P, R)."""
        genes = np.atleast_2d(np.asarray(genes, dtype=float))
        windows, thresholds = self.windows(genes), self.thresholds(genes)
        out = np.zeros((len(genes), len(self.recordings)), dtype=int)
        for w in np.unique(windows):
            rows = windows == w
            for j, features in enumerate(self.recordings):
                out[rows, j] = dynamic_counts(features, thresholds[rows], int(w), self.k_s, self.min_frames)
        return out

    def __call__(self, genes: np.ndarray) -> np.ndarray:
        c = self.counts(genes)
        miss = (c != self.expected).mean(axis=1) + 0.01 * np.abs(c - self.expected).mean(axis=1) / self.expected
        return miss + self.tie_break / len(self.recordings) * self._insensitivity(np.atleast_2d(genes))

    def _insensitivity(self, genes: np.ndarray) -> np.ndarray:
        """0 for the lowest thresholds and longest window within the bounds, 1 for the opposite."""
        lo, hi = self.bounds
        p = genes.shape[1] - (1 if self.w_bounds else 0)
        floor, span = _log_scale(lo[:p], hi[:p])
        rank = ((np.log(np.maximum(genes[:, :p], floor)) - np.log(floor)) / span).mean(axis=1)
        if not self.w_bounds:
            return rank
        return (rank + (hi[-1] - genes[:, -1]) / max(hi[-1] - lo[-1], 1)) / 2


@dataclass
class ThresholdCalibrator:
    """Find t0 minimising ``fitness`` within ``bounds`` (paper: population 100, mutation 0.075).

    ``mutation`` is the per-gene probability of a bounded polynomial mutation; crossover
    is simulated binary, selection a tournament of 3, and the best individual always
    survives (elitism). Seeded: the same inputs give the same thresholds.
    """

    population: int = 100
    generations: int = 40
    mutation: float = 0.075
    crossover: float = 0.7
    seed: int = 0
    thresholds_: np.ndarray | None = field(default=None, init=False)
    history_: list[float] = field(default_factory=list, init=False)

    def fit(self, fitness: Fitness, bounds: tuple[np.ndarray, np.ndarray]) -> ThresholdCalibrator:
        """Run the GA; ``thresholds_`` is the best gene vector, ``history_`` the best error per generation."""
        from deap import base, creator, tools

        lo, hi = (np.asarray(b, dtype=float) for b in bounds)
        if lo.shape != hi.shape or not np.isfinite(lo).all() or not np.isfinite(hi).all():
            raise UserError("calibration data has features with no finite values")
        hi = np.where(hi > lo, hi, lo + 1e-9)
        if not hasattr(creator, "HriFitnessMin"):
            creator.create("HriFitnessMin", base.Fitness, weights=(-1.0,))
            creator.create("HriThresholds", list, fitness=creator.HriFitnessMin)
        rng = random.Random(self.seed)
        state = random.getstate()
        random.seed(self.seed)  # DEAP's operators draw from the random module
        try:
            low, up = lo.tolist(), hi.tolist()
            tb = base.Toolbox()
            tb.register("mate", tools.cxSimulatedBinaryBounded, eta=15.0, low=low, up=up)
            tb.register("mutate", tools.mutPolynomialBounded, eta=20.0, low=low, up=up, indpb=self.mutation)
            tb.register("select", tools.selTournament, tournsize=3)
            pop = [creator.HriThresholds(rng.uniform(a, b) for a, b in zip(low, up)) for _ in range(self.population)]
            self._evaluate(fitness, pop)
            self.history_ = [min(ind.fitness.values[0] for ind in pop)]
            for _ in range(self.generations):
                elite = tools.selBest(pop, 1)[0]
                offspring = [tb.clone(ind) for ind in tb.select(pop, len(pop) - 1)]
                for a, b in zip(offspring[::2], offspring[1::2]):
                    if rng.random() < self.crossover:
                        tb.mate(a, b)
                        del a.fitness.values, b.fitness.values
                for ind in offspring:
                    before = list(ind)
                    tb.mutate(ind)
                    if list(ind) != before:
                        del ind.fitness.values
                self._evaluate(fitness, [ind for ind in offspring if not ind.fitness.valid])
                pop = [tb.clone(elite)] + offspring
                self.history_.append(min(ind.fitness.values[0] for ind in pop))
            best = tools.selBest(pop, 1)[0]
        finally:
            random.setstate(state)
        self.thresholds_ = np.asarray(best, dtype=float)
        return self

    @staticmethod
    def _evaluate(fitness: Fitness, individuals: list) -> None:
        if not individuals:
            return
        scores = fitness(np.asarray(individuals, dtype=float))
        for ind, s in zip(individuals, scores.tolist()):
            ind.fitness.values = (s,)
