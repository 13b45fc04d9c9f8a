"""``replay_runs``: recognizers of different bundles fed one pass give what each bundle's own
replay gives (bench/stream.py compares bundles with and without ``none`` this way)."""

from __future__ import annotations

from conftest import simulate
from test_delay import EARLY, EQ1
from test_recognizer_gates import W, FakeBundle

from pipeline.protocol import expand
from pipeline.recording.reader import read_recording
from pipeline.runtime.replay import replay, replay_runs
from pipeline.runtime.tasks import Mapping
from pipeline.segmentation.features import feature_names


class AnyLayout(FakeBundle):
    """The stand-in bundle (one label per head at a fixed confidence) on the simulator's layout."""

    labels = {"sg": ["SG1"], "dg": ["DG1"]}

    def check_layout(self, layout: dict, source: str) -> None:
        pass


def test_bundles_replayed_in_one_pass_are_each_what_their_own_replay_gives(tmp_path):
    proto = expand({"name": "t", "seed": 0, "sections": [
        {"gestures": {"labels": ["SG1", "DG1"], "repetitions": 2, "sg_s": 3.0, "dg_s": 5.0, "rest_s": 3.0}}]})
    rec = read_recording(simulate(tmp_path / "t.mcap", "C", proto))
    thresholds = {name: 0.1 for name in feature_names(rec.layout)}
    sure, unsure = AnyLayout(0.95), AnyLayout(0.5)  # 0.5: below min_confidence, nothing emitted
    runs = ((sure, EQ1), (unsure, EQ1), (sure, EARLY))
    together = replay_runs(rec, runs, thresholds, W, 3.0, Mapping({}, "none"))
    for (bundle, config), r in zip(runs, together):
        alone = replay(rec, bundle, thresholds, W, 3.0, Mapping({}, "none"), config)
        assert (r.gestures, r.counters, r.config) == (alone.gestures, alone.counters, alone.config)
        assert len(r.push_s) == len(alone.push_s)
    assert together[0].gestures and not together[1].gestures and together[1].counters.low_confidence
