"""Scoring the gesture events of a stream: matching, alignment, intervals, truth from a recording, the plot."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import maximum_bipartite_matching

from conftest import simulate
from pipeline.evaluation.metrics import wilson
from pipeline.evaluation.stream import (RecordingScore, TruthEvent, align, markdown, poisson_interval, score_blocks, score_order,
                                        steps_without_truth, summarise, truth_events, work_spans)
from pipeline.frames import Annotation
from pipeline.plots.stream import plot_timeline
from pipeline.protocol import expand
from pipeline.recording.reader import read_recording
from pipeline.runtime.recognizer import Gesture

S = 1_000_000_000  # ns per second


def gesture(label: str, start_s: float, stop_s: float, detected_ns: int | None = None, confidence: float = 0.9) -> Gesture:
    start, stop = round(start_s * S), round(stop_s * S)
    kind = "composed" if "+" in label else label[:2].lower()
    return Gesture(label, kind, confidence, start, stop, stop if detected_ns is None else detected_ns)


def truth(label: str, start_s: float, stop_s: float) -> TruthEvent:
    return TruthEvent(label, round(start_s * S), round(stop_s * S))


def test_hits_misses_false_positives_substitutions_and_false_activations_on_a_hand_stream():
    t = [truth("SG2", 0, 2), truth("DG1", 10, 12), truth("SG7", 20, 22)]
    e = [gesture("SG2", 1.0, 2.5, detected_ns=2 * S + 123_456_789),  # hit, 0.123456789 s after the motion
         gesture("SG3", 10.5, 11.5),                                  # wrong label over DG1: substitution
         gesture("SG7", 20.0, 22.0, detected_ns=22 * S - 1),          # both over SG7: the one ending first
         gesture("SG7", 20.5, 21.9, detected_ns=22 * S - 1),          # hits, the other is a false positive
         gesture("DG2", 30.0, 34.0),                                  # inside work: a false activation
         gesture("DG3", 39.0, 41.0)]                                  # exactly half in work: not one
    score = score_blocks(t, e, work=[(28 * S, 36 * S), (35 * S, 40 * S)])
    assert score.matches == ((0, 0), (3, 2))
    assert (score.hits, score.fps, score.misses, score.substitutions) == (2, 4, 1, 1)
    assert score.substituted == (1,)
    assert score.false_activations == 1
    assert score.work_s == 12.0  # the overlapping spans counted once
    assert score.latencies_s == (0.123456789, -1e-9)
    assert not score.exact


@pytest.mark.parametrize(("start_s", "stop_s", "hit"), [
    (8.0, 9.5, True), (8.0, 9.5 - 1e-9, False),      # ends 0.5 s before the truth starts / 1 ns earlier
    (12.5, 14.0, True), (12.5 + 1e-9, 14.0, False),  # starts 0.5 s after the truth ends / 1 ns later
])
def test_a_hit_overlaps_the_truth_widened_by_half_a_second_to_the_ns(start_s, stop_s, hit):
    score = score_blocks([truth("DG1", 10, 12)], [gesture("DG1", start_s, stop_s)], work=[])
    assert score.hits == int(hit)
    assert score.substitutions == 0


def test_matching_takes_the_most_hits_where_the_first_candidate_would_lose_one():
    # E0 overlaps both truths; E1 only the first. Giving E0 to the first truth would leave the second unhit.
    t = [truth("SG1", 0, 2), truth("SG1", 3, 4)]
    e = [gesture("SG1", 1.0, 3.5), gesture("SG1", 1.5, 1.6)]
    assert score_blocks(t, e, work=[], tolerance_s=0).matches == ((0, 1), (1, 0))


def test_an_instant_block_is_a_false_activation_when_it_lies_in_work():
    e = [gesture("SG8", 5, 5), gesture("SG8", 12, 12)]
    assert score_blocks([], e, work=[(0, 10 * S)]).false_activations == 1


def test_a_hit_inside_work_is_no_false_activation():
    score = score_blocks([truth("SG1", 2, 4)], [gesture("SG1", 2, 4)], work=[(0, 10 * S)])
    assert (score.hits, score.false_activations) == (1, 0)


LABELS = ("SG1", "SG2", "DG1")
spans = st.tuples(st.sampled_from(LABELS), st.integers(0, 80), st.integers(0, 12))  # label, start, length in 1/4 s


@settings(max_examples=200, deadline=None)
@given(st.lists(spans, max_size=8), st.lists(spans, max_size=8))
def test_any_streams_score_consistently_and_hit_as_many_as_a_maximum_matching(truth_spans, emitted_spans):
    t = [truth(label, a / 4, (a + n) / 4) for label, a, n in truth_spans]
    e = [gesture(label, a / 4, (a + n) / 4) for label, a, n in emitted_spans]
    score = score_blocks(t, e, work=[])
    assert score.hits + score.misses == len(t) and score.hits + score.fps == len(e)
    overlap = lambda x, y: x.start_ns <= y.stop_ns + S // 2 and x.stop_ns >= y.start_ns - S // 2  # noqa: E731
    near = np.array([[x.label == y.label and overlap(x, y) for y in t] for x in e], dtype=bool).reshape(len(e), len(t))
    assert len({i for i, _ in score.matches}) == len({j for _, j in score.matches}) == score.hits
    assert all(near[i, j] for i, j in score.matches)
    best = int((maximum_bipartite_matching(csr_matrix(near.astype(int)), perm_type="column") >= 0).sum()) if near.size else 0
    assert score.hits == best
    assert set(score.substituted) == {i for i in range(len(e)) if i not in dict(score.matches)
                                      and any(e[i].label != y.label and overlap(e[i], y) for y in t)}


@settings(max_examples=50, deadline=None)
@given(st.lists(spans, max_size=8))
def test_emitting_the_truth_scores_perfectly(truth_spans):
    t = [truth(label, a / 4, (a + n) / 4) for label, a, n in truth_spans]
    score = score_blocks(t, [gesture(x.label, x.start_ns / S, x.stop_ns / S) for x in t], work=[])
    assert score.exact and score.latencies_s == (0.0,) * len(t)
    pooled = summarise({"A": [score]})["pooled"]
    if t:
        assert pooled["precision"]["value"] == pooled["recall"]["value"] == pooled["f1"]["value"] == 1.0
    assert pooled["exact"]["k"] == 1


def _labels(labels: list[str]) -> list[Gesture]:
    return [gesture(label, i, i + 1, detected_ns=(i + 1) * S + 250_000_000) for i, label in enumerate(labels)]


ORDER = ["G1", "G2", "G3"]


@pytest.mark.parametrize(("emitted", "matches", "substituted", "fps", "misses"), [
    (["G1", "G2", "G3"], ((0, 0), (1, 1), (2, 2)), (), 0, 0),
    (["G1", "G2", "G7", "G3"], ((0, 0), (1, 1), (3, 2)), (), 1, 0),  # insertion
    (["G1", "G3"], ((0, 0), (1, 2)), (), 0, 1),                      # deletion
    (["G1", "G5", "G3"], ((0, 0), (2, 2)), (1,), 1, 1),               # substitution
    ([], (), (), 0, 3),
])
def test_an_ordered_recording_is_aligned_by_edit_distance(emitted, matches, substituted, fps, misses):
    score = score_order(ORDER, _labels(emitted))
    assert (score.matches, score.substituted, score.fps, score.misses) == (matches, substituted, fps, misses)
    assert score.exact == (emitted == ORDER)
    assert score.latencies_s == ()


def test_alignment_names_each_insertion_deletion_and_pair():
    # two substitutions cost as much as this insertion and deletion, and would keep one match, not two
    assert align(["a", "b", "c"], ["x", "a", "c"]) == [(0, None), (1, 0), (None, 1), (2, 2)]
    # a swap: one match either way; backtracking from the end, the deletion comes first
    assert align(["a", "b"], ["b", "a"]) == [(0, None), (1, 0), (None, 1)]


def test_ordered_latency_is_detection_after_the_given_motion_ends():
    score = score_order(ORDER, _labels(["G1", "G9", "G3"]), motion_ends_ns=[S, 2 * S, 3 * S + 1])
    assert score.latencies_s == (0.25, 0.249999999)
    with pytest.raises(ValueError, match="2 motion ends for 3"):
        score_order(ORDER, _labels(["G1", "G2", "G3"]), motion_ends_ns=[S, 2 * S])


def _levenshtein(a: list[str], b: list[str]) -> int:
    row = list(range(len(b) + 1))
    for i, x in enumerate(a, 1):
        prev, row[0] = row[0], i
        for j, y in enumerate(b, 1):
            prev, row[j] = row[j], min(row[j] + 1, row[j - 1] + 1, prev + (x != y))
    return row[-1]


@settings(max_examples=200, deadline=None)
@given(st.lists(st.sampled_from("abc"), max_size=7), st.lists(st.sampled_from("abc"), max_size=7))
def test_the_alignment_costs_the_edit_distance(order, emitted):
    score = score_order(order, _labels(emitted))
    assert score.hits + score.misses == len(order) and score.hits + score.fps == len(emitted)
    assert score.fps + score.misses - score.substitutions == _levenshtein(emitted, order)
    assert all(emitted[i] == order[j] for i, j in score.matches)


def test_summary_per_subject_and_pooled():
    a = score_blocks([truth("SG1", 0, 2), truth("SG2", 5, 7)],
                     [gesture("SG1", 0, 2, detected_ns=2 * S + S // 10), gesture("SG2", 5, 7, detected_ns=7 * S + S // 5)],
                     work=[])
    b = score_blocks([truth("SG1", 0, 2)], [gesture("SG1", 0, 2, detected_ns=2 * S + 3 * S // 10), gesture("DG1", 20, 24)],
                     work=[(10 * S, 1810 * S)])  # half an hour of work, one false activation
    summary = summarise({"A": [a], "B": [b]})
    assert summary["subjects"]["A"]["exact"]["k"] == 1 and summary["subjects"]["B"]["exact"]["k"] == 0
    pooled = summary["pooled"]
    assert (pooled["hits"], pooled["fps"], pooled["misses"]) == (3, 1, 0)
    assert pooled["precision"]["value"] == 0.75 and pooled["precision"]["wilson"] == list(wilson(3, 4))
    assert pooled["recall"]["value"] == 1.0
    assert pooled["f1"]["value"] == pytest.approx(2 * 0.75 / 1.75)
    assert pooled["false_activations"]["per_h"] == 2.0
    assert pooled["false_activations"]["interval"] == pytest.approx([2 * 0.0253178, 2 * 5.5716434], rel=1e-5)
    assert pooled["latency_s"]["n"] == 3
    assert pooled["latency_s"]["p50"] == pytest.approx(0.2) and pooled["latency_s"]["p99"] == pytest.approx(0.298)
    assert summary["subjects"]["A"]["false_activations"]["per_h"] is None


def test_nothing_emitted_scores_zero_without_dividing_by_zero():
    pooled = summarise({"A": [score_blocks([truth("SG1", 0, 1)], [], work=[])]})["pooled"]
    assert pooled["precision"]["value"] == pooled["f1"]["value"] == 0.0
    assert pooled["latency_s"] == {"n": 0, "p50": None, "p99": None}


def test_the_intervals_of_no_count_are_the_known_ones():
    assert poisson_interval(0) == pytest.approx((0.0, 3.6888794541))
    assert wilson(0, 48)[0] == 0.0 and wilson(48, 48)[1] == 1.0  # not 7e-18 past the point by rounding


@given(st.integers(0, 200), st.integers(0, 200), st.integers(0, 200))
def test_intervals_contain_their_point(hits, fps, misses):
    low, high = poisson_interval(fps)
    assert low <= fps <= high
    score = RecordingScore(n_truth=hits + misses, n_emitted=hits + fps, matches=tuple((i, i) for i in range(hits)),
                           substituted=(), false_activations=fps, work_s=3600.0, latencies_s=())
    pooled = summarise({"A": [score]})["pooled"]
    for name in ("precision", "recall"):
        assert pooled[name]["wilson"][0] <= pooled[name]["value"] <= pooled[name]["wilson"][1]
    assert pooled["f1"]["interval"][0] <= pooled["f1"]["value"] <= pooled["f1"]["interval"][1]
    assert pooled["false_activations"]["interval"][0] <= pooled["false_activations"]["per_h"] == fps


def test_the_markdown_table_has_a_row_per_subject_and_the_pool():
    a = score_blocks([truth("SG1", 0, 2)], [gesture("SG1", 0, 2, detected_ns=2 * S + S // 4)], work=[(5 * S, 3605 * S)])
    text = markdown(summarise({"A": [a], "B": [a, a]}), "Stream events", ["simulated"])
    lines = text.splitlines()
    assert lines[0] == "# Stream events" and "- simulated" in lines
    rows = [line for line in lines if line.startswith("| A ") or line.startswith("| B ") or line.startswith("| **all**")]
    assert len(rows) == 3
    assert rows[2].startswith("| **all** | 3 | 100.0 <sub>")
    assert "3/3" in rows[2] and "0.0 <sub>0.0–1.2</sub> (0 in 3.00 h)" in rows[2] and "250 / 250 <sub>n 3</sub>" in rows[2]


def test_truth_events_of_invented_annotations_and_a_step_without_its_block():
    ann = [Annotation("SG2", "sg", 1, 0, 3 * S), Annotation("SG2", "static", 1, S, 4 * S),
           Annotation("DG1+SG6", "composed", 1, 5 * S, 17 * S), Annotation("DG1", "dynamic", 1, 6 * S, 8 * S),
           Annotation("SG6", "static", 1, 10 * S, 18 * S),
           Annotation("DG3", "dg", 1, 20 * S, 25 * S), Annotation("DG1", "dynamic", 2, 21 * S, 23 * S),  # DG3 not shown
           Annotation("bins", "work", 0, 30 * S, 40 * S)]
    assert truth_events(ann) == [TruthEvent("SG2", S, 4 * S), TruthEvent("DG1+SG6", 6 * S, 18 * S)]
    assert steps_without_truth(ann) == 1
    assert work_spans(ann) == [(30 * S, 40 * S)]


@pytest.fixture(scope="module")
def session(tmp_path_factory):
    """Work, one SG, one DG and one composed gesture, simulated for subject B."""
    proto = expand({"name": "scoring", "sections": [
        {"work": {"seconds": 20, "activities": ["bins", "talk"]}},
        {"gestures": {"labels": ["SG2", "DG1"], "repetitions": 1}},
        {"composed": {"sequences": [["DG3", "SG7"]], "repetitions": 1, "step_s": 12}}]})
    return read_recording(simulate(tmp_path_factory.mktemp("scoring") / "B.mcap", "B", proto))


def test_a_recorded_session_gives_one_truth_event_per_gesture_step(session):
    steps = [a for a in session.annotations if a.kind in ("sg", "dg", "composed")]
    events = truth_events(session.annotations)
    assert [e.label for e in events] == [s.label for s in steps] == ["SG2", "DG1", "DG3+SG7"]
    assert steps_without_truth(session.annotations) == 0
    for step, event in zip(steps, events):
        assert event.start_ns < step.stop_ns and event.stop_ns > step.start_ns
    blocks = {(a.kind, a.label): a for a in session.annotations if a.repetition == 1}
    assert (events[2].start_ns, events[2].stop_ns) == (blocks["dynamic", "DG3"].start_ns, blocks["static", "SG7"].stop_ns)
    work = work_spans(session.annotations)
    assert len(work) == 2 and sum(b - a for a, b in work) == pytest.approx(20 * S, abs=1000)


def test_the_timeline_is_written_as_a_png(session, tmp_path):
    events = truth_events(session.annotations)
    work = work_spans(session.annotations)
    emitted = [Gesture(e.label, "sg", 0.8, e.start_ns, e.stop_ns, e.stop_ns + S // 3) for e in events[:2]]
    emitted += [Gesture(label, "sg", 0.7, work[0][0] + a, work[0][0] + a + S, work[0][0] + a + S)  # overlapping
                for label, a in (("SG5", 3 * S), ("SG2", 3 * S + S // 2))]                       # false activations
    score = score_blocks(events, emitted, work)
    out = plot_timeline(events, emitted, score, work, tmp_path / "timeline.png", "B scoring", start_ns=session.start_ns)
    assert out == tmp_path / "timeline.png" and out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert [p.name for p in tmp_path.iterdir()] == ["timeline.png"]
    assert (score.hits, score.false_activations) == (2, 2)
