"""Live recognition: online segmentation, classification of blocks, composed gestures, zone gate.

Per frame: the motion features t(i) (eq. 5-6, 9) go through the same :class:`OnlineMotion`
as offline segmentation; m(i) rising ends a static block at once, m falling ends a dynamic
block w - 1 frames after the motion did (eq. 1; the block is dated back by that delay).

- A **static** block held at least ``sg_min_s`` is an SG candidate. Arms hanging down (every
  upper arm and forearm within ``rest_deg`` of straight down, in the torso frame) is rest, not
  a gesture. A static block straight after a DG is that DG's end pose (E-DG), not an SG. An SG
  is emitted when its block ends; SGs in ``immediate`` (Stop) are emitted as soon as they have
  been held ``sg_min_s``, so the worker need not let go of a stop sign for it to count.
- A **dynamic** block lasting ``dg_min_s`` to ``dg_max_s`` is classified as a DG and emitted
  when it ends; shorter ones are transitions and IGTs, longer ones walking. A start pose held
  for less than the window (w frames) joins the transition before it to the DG's block, as in
  the motion-segmented training data.
- **Merge** (``merge_s``, 1.5 s by default; None: off): a dynamic block shorter than ``dg_min_s``
  is kept as a fragment; the next dynamic block, when the pause between them lasts at most
  ``merge_s`` and gave no gesture, is classified both alone and from the fragment's start
  (each within the DG gates), and the more confident reading counts (the block alone on a tie).
  A gesture with an inner pause of w frames or more (EAAI's G7) is cut in two by eq. 1, and
  its parts are too short to be DGs on their own.
- **Early end** (``early_end_s``, 0.25 s by default; None: eq. 1 only): a dynamic block still for ``early_end_s``
  (far less than the window) is classified once, up to where the stillness began, and its DG
  is emitted at once if it lies within the DG gates and is at least ``early_confidence``
  sure. Each further still frame lowers the confidence needed, linearly to ``min_confidence``
  at ``early_floor_s`` of stillness (None: ``early_confidence`` until eq. 1's end), and the DG
  is emitted on the first frame its confidence meets it: the longer the arm stays still, the
  surer it is that the motion is over. The block up to where the stillness began is the same
  on every frame of it, so it is classified once per stillness. Never met, eq. 1's end decides
  as above. A block is decided once: motion resuming within w keeps it one block, and eq. 1's
  end emits nothing for it again. A confirmation of w frames or more is eq. 1 itself.
- A **composed** gesture (Fig. 9: B-DG, DG, E-DG, IGT, SG) is a DG, its E-DG, and then the SG
  of the next static block, within ``composed_s``; it is emitted as ``DGn+SGm`` instead of the SG
  when it is one of ``composed`` (live: the mapping's), else the SG is an SG of its own.
- A block the heads classify ``none`` (not a gesture: a bundle trained on work stretches) is
  dropped, and a composed gesture ending in one.
- Classifications below ``min_confidence`` are dropped, and so is every gesture whose block
  began before the worker was in the zone (the UWB tag within ``zone_m`` of the robot base,
  section 4.1), so the walk to the station is no gesture; no UWB fix yet means outside
  (``zone_m = inf`` switches the gate off). The ``immediate`` SGs (Stop) are the exception:
  a Stop counts wherever the worker is, since the worker waits outside the zone while the arm
  moves (speed and separation monitoring keeps anyone in it from the moving arm) and a Stop
  shown by mistake only stops the robot. A Stop mapped to a DG is emitted when its block ends,
  like any DG, and counts wherever the worker is too.

The length gates ``sg_min_s``, ``dg_min_s`` and ``dg_max_s`` are the bundle's, fitted at export
to its training blocks (manifest ``gates``, :mod:`pipeline.bundle.gates`); a bundle without them
gets :data:`DEFAULT_GATES`, fitted to the simulator. A bundle with one head recognises that
kind only: with a DG head alone static blocks are never classified (no SG, no composed
gesture), with an SG head alone dynamic blocks are not. A layout without orientation cannot
tell rest, so no static block reads as rest.

A frame with a site missing or not finite counts as motion (as offline), and so does a site
repeating its reading exactly for ``FROZEN_FRAMES`` frames (a stuck sensor or hub): a dropout
never reads as a held pose. A block without the frames to classify gives no gesture.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np

from pipeline.bundle.gates import DEFAULT_GATES
from pipeline.bundle.load import Bundle
from pipeline.datasets import NONE
from pipeline.errors import UserError
from pipeline.features.arm import ARM_AXIS, arm_vectors, dg_vector
from pipeline.features.resample import resample_matrix
from pipeline.features.spec import FeatureSpec
from pipeline.features.static import sg_vector
from pipeline.frames import Batch, ImuBatch, UwbBatch
from pipeline.layout import Layout
from pipeline.recording.reader import Recording
from pipeline.runtime.tasks import Mapping
from pipeline.segmentation.features import LayoutFeatures, feature_names
from pipeline.segmentation.motion import OnlineMotion

#: A site whose readings repeat exactly this many frames in a row (200 ms at 25 Hz) is stuck.
FROZEN_FRAMES = 5
_NO_UWB = UwbBatch(np.empty(0, np.int64), np.empty(0, np.int64), np.empty((0, 3)))


@dataclass(frozen=True)
class RecognizerConfig:
    """Gates of live recognition (see the module docstring). A length gate left None is the
    bundle's (:meth:`for_bundle`)."""

    sg_min_s: float | None = None
    dg_min_s: float | None = None
    dg_max_s: float | None = None
    composed_s: float = 8.0
    min_confidence: float = 0.6
    rest_deg: float = 35.0
    zone_m: float = 1.0
    buffer_s: float = 15.0
    immediate: tuple[str, ...] = ()
    composed: tuple[str, ...] | None = None  # the composed gestures to recognise (None: any DG+SG)
    early_end_s: float | None = 0.25  # None: a DG is known at eq. 1's end only
    early_confidence: float = 0.95
    early_floor_s: float | None = 0.4  # stillness at which an early end needs only min_confidence
    merge_s: float | None = 1.5  # a fragment and the block after a pause this long may be one DG (None: never)

    def for_bundle(self, bundle: Bundle) -> RecognizerConfig:
        """The length gates left None filled from the bundle's manifest ``gates`` (fitted to its
        training blocks at export, :mod:`pipeline.bundle.gates`), else from :data:`DEFAULT_GATES`;
        a gate given explicitly stays."""
        shipped = bundle.manifest.get("gates") or {}
        return replace(self, **{k: shipped.get(k, default) for k, default in DEFAULT_GATES.items() if getattr(self, k) is None})

    @classmethod
    def from_options(cls, zone_m: float, early_end_s: float | None, merge_s: float | None = None) -> RecognizerConfig:
        """The config of ``hri deploy``'s and ``hri eval stream``'s options: ``early_end_s`` and
        ``merge_s`` None keep the default, 0 switches it off (a DG known at eq. 1's end only; no merge)."""
        config = cls(zone_m=zone_m)
        given = {k: v or None for k, v in (("early_end_s", early_end_s), ("merge_s", merge_s)) if v is not None}
        return replace(config, **given)


def live_config(config: RecognizerConfig, mapping: Mapping, has_uwb: bool, bundle: Bundle) -> RecognizerConfig:
    """The gates a live run uses: the bundle's length gates (:meth:`RecognizerConfig.for_bundle`);
    the mapping's Stop is ``immediate``; the composed gestures are the mapping's (any other DG, end
    pose and SG are a DG and an SG, as a worker gives two commands in a row); a source without a
    UWB tag has no zone gate (``zone_m = inf``; the robot still moves only with fixes, see
    :mod:`pipeline.runtime.ssm`). ``hri deploy`` and ``hri eval stream`` both build it here."""
    stop = mapping.commands.get("stop", "")
    immediate = (stop,) if stop and "+" not in stop else ()
    composed = tuple(sorted(g for g in mapping.commands.values() if "+" in g))
    return replace(config.for_bundle(bundle), immediate=immediate, composed=composed,
                   zone_m=config.zone_m if has_uwb else math.inf)


def segmentation_for(bundle: Bundle, calibration: Path | None = None) -> tuple[dict[str, float], int, float]:
    """Thresholds, w and k_s of live segmentation: the given calibration's, else the bundle's."""
    if calibration:
        from pipeline.segmentation.store import load_calibration

        cal = load_calibration(calibration)
        return dict(zip(cal.features, cal.thresholds)), cal.params.w, cal.params.k_s
    seg = bundle.manifest.get("segmentation", {})
    if seg.get("thresholds"):
        return seg["thresholds"], seg["w"], seg["k_s"]
    raise UserError(f"{bundle.source} ships no segmentation thresholds: give --calibration artifacts/calibration/<subject>.json")


def live_recognizer(bundle: Bundle, source: Any, mapping: Mapping, thresholds: dict[str, float], w: int, k_s: float,
                    config: RecognizerConfig) -> Recognizer:
    """The recognizer of a live run on ``source`` (connected): the bundle checked against the
    source's layout and the mapping, the gates of :func:`live_config`. ``hri deploy`` and a
    replay both start here."""
    bundle.check_layout(source.layout.to_dict(), source.name)
    mapping.check(bundle.labels, bundle.source)
    return Recognizer(bundle, source.layout, thresholds, w, k_s, live_config(config, mapping, source.has_uwb, bundle))


@dataclass(frozen=True)
class Gesture:
    """A recognised gesture: ``label`` SGn, DGn or DGn+SGm, its block span and when it was known."""

    label: str
    kind: str  # sg, dg, composed
    confidence: float
    start_ns: int
    stop_ns: int
    detected_ns: int


class _SiteBuffer:
    """The latest frames of one site in preallocated arrays; slices are views, not copies."""

    FIELDS = ("stamp_ns", "log_ns", "quat", "gyr", "acc", "mag")

    def __init__(self, site: str, capacity: int):
        self.site, self.capacity, self.n = site, capacity, 0
        self.arrays: dict[str, np.ndarray] | None = None

    def append(self, b: ImuBatch) -> None:
        if self.arrays is None:
            self.arrays = {f: np.empty((self.capacity, *getattr(b, f).shape[1:]), getattr(b, f).dtype)
                           for f in self.FIELDS if getattr(b, f) is not None}
        k = len(b)
        if self.n + k > self.capacity:  # keep the newer half
            keep = max(0, min(self.n, self.capacity // 2 - k))
            for a in self.arrays.values():
                a[:keep] = a[self.n - keep:self.n]
            self.n = keep
        for f, a in self.arrays.items():
            a[self.n:self.n + k] = getattr(b, f)[-self.capacity:]
        self.n += min(k, self.capacity)

    def between(self, start_ns: int, stop_ns: int) -> ImuBatch:
        if self.arrays is None:
            empty = np.empty(0, np.int64)
            return ImuBatch(self.site, empty, empty)
        stamps = self.arrays["stamp_ns"][:self.n]
        i, j = np.searchsorted(stamps, [start_ns, stop_ns])
        get = lambda f: self.arrays[f][i:j] if f in self.arrays else None  # noqa: E731
        return ImuBatch(self.site, get("stamp_ns"), get("log_ns"), get("quat"), get("gyr"), get("acc"), get("mag"))


@dataclass
class _Block:
    start_ns: int
    dynamic: bool
    emitted: bool = False
    checked: bool = False
    early: Gesture | None = None  # the DG of the current stillness (early end), not yet sure enough


@dataclass
class _Composed:
    dg: Gesture
    statics: int = 0  # static blocks since the DG: the first is its E-DG


@dataclass
class Counters:
    frames: int = 0
    blocks: int = 0
    rest: int = 0
    not_gesture: int = 0  # blocks classified none
    low_confidence: int = 0
    outside_zone: int = 0
    incomplete: int = 0  # blocks a dropout left without the frames to classify
    recognised: int = 0


class Recognizer:
    """Frames in (``push``), gestures out; ``thresholds`` from the calibration (eq. 3)."""

    def __init__(self, bundle: Bundle, layout: Layout, thresholds: dict[str, float], w: int = 20, k_s: float = 3.0,
                 config: RecognizerConfig = RecognizerConfig()):
        self.bundle, self.layout, self.config = bundle, layout, config.for_bundle(bundle)
        self.spec = FeatureSpec.from_dict(bundle.manifest["feature_spec"], "bundle")
        self.eta = int(bundle.manifest["feature_spec"]["eta"])
        self._rest_spec = FeatureSpec.from_dict({**self.spec.to_dict(), "dg": "arm_vectors"}, "bundle")  # arm directions
        self.names = feature_names(layout)
        missing = [n for n in self.names if n not in thresholds]
        if missing:
            raise UserError(f"the calibration has no threshold for {', '.join(missing)}")
        self.motion = OnlineMotion(np.array([thresholds[n] for n in self.names]), w, k_s)
        self.w = w
        early = self.config.early_end_s
        self._early_frames = None if early is None else max(1, round(early * layout.rate_hz))  # the confirmation, frames
        floor = self.config.early_floor_s
        self._floor_frames = None if floor is None or early is None else max(self._early_frames + 1, round(floor * layout.rate_hz))
        capacity = int(2 * config.buffer_s * layout.rate_hz) + 1
        self._buffers = {s.name: _SiteBuffer(s.name, capacity) for s in layout.sites}
        self._features = LayoutFeatures(layout)
        self._stamps: deque[int] = deque(maxlen=w)
        self._block: _Block | None = None
        self._composed: _Composed | None = None
        self._fragment: tuple[int, int] | None = None  # the last dynamic block shorter than dg_min_s
        self.zone_since_ns: int | None = None  # the tag has been in the zone since then
        self.counters = Counters()
        self._last_row: dict[str, bytes] = {}  # each site's last reading, as bytes
        self._repeats: dict[str, int] = {}
        if "dg" in self.bundle.kinds:  # each DG length's resampling matrix built now, not in a classification pass
            for n in range(1, math.ceil(self.config.dg_max_s * layout.rate_hz) + 2):
                resample_matrix(n, self.eta)

    # -- input ------------------------------------------------------------------------------

    def _in_zone(self, start_ns: int) -> bool:
        """Was the worker in the zone for all of a block that began at ``start_ns``?"""
        if math.isinf(self.config.zone_m):
            return True
        return self.zone_since_ns is not None and self.zone_since_ns <= start_ns

    def push(self, batch: Batch) -> list[Gesture]:
        """Feed a batch of frames (and UWB fixes); the gestures it completes."""
        if batch.uwb is not None and len(batch.uwb):
            self._uwb(batch.uwb)
        imu = {b.site: b for b in batch.imu if len(b)}
        if not imu:
            return []
        for b in imu.values():
            self._buffers[b.site].append(b)
        stamps = np.unique(np.concatenate([b.stamp_ns for b in imu.values()]))
        values = np.full((len(stamps), len(self.names)), np.nan)
        features = self._features(imu)
        for site, b in imu.items():
            rows = np.searchsorted(stamps, b.stamp_ns)
            frozen = self._frozen(b)
            for name, column in features[site].items():
                values[rows, self.names.index(name)] = np.where(frozen, np.nan, column)
        out: list[Gesture] = []
        for stamp, frame in zip(stamps.tolist(), values):
            out += self._frame(int(stamp), frame)
        return out

    def _frozen(self, b: ImuBatch) -> np.ndarray:
        """Frames of a site that repeat its previous frame exactly, the ``FROZEN_FRAMES``-th time or
        later in a row: a stuck sensor or hub, not a still worker (real readings always carry noise)."""
        arrays = [a for a in (b.quat, b.gyr, b.acc) if a is not None]
        previous, run = self._last_row.get(b.site), self._repeats.get(b.site, 0)
        out = np.empty(len(b), bool)
        for i in range(len(b)):  # a batch holds a frame or two: bytes compare faster than numpy calls
            row = b"".join(a[i].tobytes() for a in arrays)
            run = run + 1 if row == previous else 0
            out[i] = run >= FROZEN_FRAMES
            previous = row
        self._repeats[b.site], self._last_row[b.site] = run, previous
        return out

    def _uwb(self, u: UwbBatch) -> None:
        for stamp, pos in zip(u.stamp_ns.tolist(), u.pos):
            inside = bool(np.isfinite(pos[:2]).all() and math.hypot(pos[0], pos[1]) <= self.config.zone_m)
            if not inside:
                self.zone_since_ns = None
            elif self.zone_since_ns is None:
                self.zone_since_ns = int(stamp)

    # -- blocks -----------------------------------------------------------------------------

    def _frame(self, stamp: int, frame: np.ndarray) -> list[Gesture]:
        self.counters.frames += 1
        dynamic = self.motion.update(np.where(np.isfinite(frame), frame, np.inf))
        self._stamps.append(stamp)
        out: list[Gesture] = []
        block = self._block
        if block is None:
            self._block = _Block(stamp, dynamic)
            return out
        if dynamic == block.dynamic:
            if dynamic and self._early_frames is not None:
                out += self._early_end(block, stamp)
            elif not dynamic and not block.checked and stamp - block.start_ns >= self.config.sg_min_s * 1e9:
                block.checked = True
                out += self._held(block, stamp)
            return out
        self.counters.blocks += 1
        if block.dynamic:  # m fell: the motion ended w - 1 frames ago
            end = self._stamps[0] if len(self._stamps) == self.w else block.start_ns
            end = max(end, block.start_ns)
            out += self._dynamic_end(block, end, stamp)
            self._block = _Block(end, False)
        else:
            out += self._static_end(block, stamp, stamp)
            self._block = _Block(stamp, True)
        return out

    def _recording(self, start_ns: int, stop_ns: int) -> Recording:
        """The buffered frames of ``[start_ns, stop_ns)`` as a Recording for the feature functions."""
        imu = {site: b.between(start_ns, stop_ns) for site, b in self._buffers.items()}
        return Recording(Path("live"), {}, self.layout, imu, _NO_UWB, ())

    def _is_rest(self, rec: Recording, start_ns: int, stop_ns: int) -> bool:
        """Both arms hanging: every segment direction (torso frame) within ``rest_deg`` of down."""
        try:
            x = arm_vectors(rec, start_ns, stop_ns, self._rest_spec)
        except UserError:  # a layout without orientation cannot tell rest: assume not
            return False
        directions = x.mean(axis=0).reshape(-1, 3)
        directions /= np.linalg.norm(directions, axis=1, keepdims=True)
        return bool((directions @ ARM_AXIS >= math.cos(math.radians(self.config.rest_deg))).all())

    def _classify_static(self, start_ns: int, stop_ns: int) -> tuple[str, float] | None:
        rec = self._recording(start_ns, stop_ns)
        if self._is_rest(rec, start_ns, stop_ns):
            self.counters.rest += 1
            return None
        try:
            x = sg_vector(rec, start_ns, stop_ns, self.spec)
        except UserError:  # a site sent nothing usable in the block: no gesture, not a guess
            self.counters.incomplete += 1
            return None
        labels, conf = self.bundle.predict("sg", x)
        return str(labels[0]), float(conf[0])

    def _held(self, block: _Block, stamp: int) -> list[Gesture]:
        """A static block just reached ``sg_min_s``: emit it now if it is an immediate SG."""
        if "sg" not in self.bundle.kinds or not self.config.immediate or self._composed and self._composed.statics == 0:
            return []
        found = self._classify_static(block.start_ns, stamp)
        if found and found[0] in self.config.immediate and found[1] >= self.config.min_confidence:
            block.emitted = True
            return self._emit(Gesture(found[0], "sg", found[1], block.start_ns, stamp, stamp))
        return []

    def _static_end(self, block: _Block, stop_ns: int, now_ns: int) -> list[Gesture]:
        if "sg" not in self.bundle.kinds:  # a DG-only bundle: static blocks are no gestures
            return []
        composed = self._composed
        if composed and now_ns - composed.dg.detected_ns > self.config.composed_s * 1e9:
            composed = self._composed = None
        if composed:
            composed.statics += 1
        if block.emitted or stop_ns - block.start_ns < self.config.sg_min_s * 1e9:
            return []
        if composed and composed.statics == 1:  # the DG's end pose, unless the arms are already down
            if self._is_rest(self._recording(block.start_ns, stop_ns), block.start_ns, stop_ns):
                self._composed = None
            return []
        found = self._classify_static(block.start_ns, stop_ns)
        if found is None:
            self._composed = None
            return []
        label, conf = found
        if composed and composed.statics == 2:
            self._composed = None
            whole = f"{composed.dg.label}+{label}"
            if self.config.composed is None or whole in self.config.composed:  # else a DG, then an SG
                return self._emit(Gesture(whole, "composed", min(conf, composed.dg.confidence), composed.dg.start_ns,
                                          stop_ns, now_ns))
        return self._emit(Gesture(label, "sg", conf, block.start_ns, stop_ns, now_ns))

    def _dg_span(self, start_ns: int, stop_ns: int) -> bool:
        """A block the DG head classifies: the bundle has one (an SG-only bundle: dynamic blocks
        are no gestures) and the block lasts ``dg_min_s`` to ``dg_max_s``."""
        return "dg" in self.bundle.kinds and self.config.dg_min_s <= (stop_ns - start_ns) / 1e9 <= self.config.dg_max_s

    def _dynamic_end(self, block: _Block, stop_ns: int, now_ns: int) -> list[Gesture]:
        starts = self._dg_starts(block.start_ns, stop_ns)
        if not starts:
            too_long = (stop_ns - block.start_ns) / 1e9 > self.config.dg_max_s
            if too_long:
                self._composed = None
            self._fragment = None if too_long else (block.start_ns, stop_ns)
            return []
        self._fragment = None
        if block.emitted:  # decided at its early end
            return []
        g = self._classify_best(starts, stop_ns, now_ns)
        return [] if g is None else self._dg_found(g)

    def _dg_starts(self, start_ns: int, stop_ns: int) -> list[int]:
        """Where the DG of a dynamic block ending at ``stop_ns`` may begin, each within the DG gates:
        the block's own start, and that of the fragment (a block shorter than ``dg_min_s``) that
        ended at most ``merge_s`` before it, as a gesture the segmentation split at an inner pause."""
        starts = [start_ns]
        fragment, merge = self._fragment, self.config.merge_s
        if fragment is not None and merge is not None and 0 <= start_ns - fragment[1] <= merge * 1e9:
            starts.append(fragment[0])
        return [s for s in starts if self._dg_span(s, stop_ns)]

    def _classify_best(self, starts: list[int], stop_ns: int, now_ns: int) -> Gesture | None:
        """The most confident DG among the spans from ``starts`` to ``stop_ns`` (the first of equals)."""
        found = [g for start in starts if (g := self._classify_dynamic(start, stop_ns, now_ns)) is not None]
        return max(found, key=lambda g: g.confidence, default=None)

    def _early_end(self, block: _Block, stamp: int) -> list[Gesture]:
        """The motion has been still for ``early_end_s`` or more: the DG up to where the stillness
        began, now if it meets the confidence this much stillness needs (:meth:`_early_needed`),
        else nothing (a later still frame, or eq. 1's end, decides). One classification per stillness."""
        frames, still = self._early_frames, self.motion.still_frames
        if block.emitted or frames >= self.w or still < frames:
            return []
        if still == frames:
            block.early = None
            stop_ns = max(self._stamps[-frames], block.start_ns)  # the first still frame
            starts = self._dg_starts(block.start_ns, stop_ns)
            if not starts:
                return []
            g = self._classify_best(starts, stop_ns, stamp)
            if g is None:  # a site missing for the whole block: decided, no gesture
                block.emitted = True
                return []
            if g.label == NONE:
                return []  # no gesture yet (the move into a DG's start pose): the block goes on
            block.early = g
        g = block.early
        if g is None or g.confidence < self._early_needed(still):
            return []
        block.emitted, block.early = True, None
        return self._dg_found(replace(g, detected_ns=stamp))

    def _early_needed(self, still: int) -> float:
        """The confidence an early end needs after ``still`` still frames: ``early_confidence`` at
        the confirmation, falling linearly to ``min_confidence`` at ``early_floor_s``."""
        high, low, frames, floor = self.config.early_confidence, self.config.min_confidence, self._early_frames, self._floor_frames
        if floor is None:
            return high
        return low if still >= floor else high - (high - low) * (still - frames) / (floor - frames)

    def _classify_dynamic(self, start_ns: int, stop_ns: int, now_ns: int) -> Gesture | None:
        """The DG of ``[start_ns, stop_ns)``; None (counted) if a site was missing for all of it."""
        rec = self._recording(start_ns, stop_ns)
        try:
            x = dg_vector(rec, start_ns, stop_ns, self.spec, self.eta)
        except UserError:  # a site was missing for the whole block (a dropout): no gesture
            self.counters.incomplete += 1
            self._composed = None
            return None
        labels, conf = self.bundle.predict("dg", x)
        return Gesture(str(labels[0]), "dg", float(conf[0]), start_ns, stop_ns, now_ns)

    def _dg_found(self, g: Gesture) -> list[Gesture]:
        """A classified DG block: a confident one (not ``none``) may begin a composed gesture; emit it if it passes."""
        if g.confidence >= self.config.min_confidence and g.label != NONE:
            self._composed = _Composed(g)
        return self._emit(g)

    def _emit(self, g: Gesture) -> list[Gesture]:
        if NONE in g.label.split("+"):
            self.counters.not_gesture += 1
            return []
        if g.confidence < self.config.min_confidence:
            self.counters.low_confidence += 1
            return []
        if g.label not in self.config.immediate and not self._in_zone(g.start_ns):  # Stop counts anywhere
            self.counters.outside_zone += 1
            return []
        self.counters.recognised += 1
        self._fragment = None  # a gesture between a fragment and the next block: they are not one
        return [g]
