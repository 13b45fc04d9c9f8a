"""Table 1's error and boundary scores on hand-made blocks, at the edges of README's definition.

Truth throughout: a pose [0, 50), a motion [50, 100), a pose [100, 150) (frames, stop exclusive).
The conventions the tests pin down (``pipeline/segmentation/metrics.py``, with ``table1``'s
defaults): an overlap of 4 frames is ignored and one of 5 counts; a boundary is a hit when the
detected one lies within 5 frames either way (|detected - truth| <= 5), so 5 off is a hit and 6 a miss.
"""

import inspect

import numpy as np
import pytest

from pipeline.segmentation.blocks import Blocks
from pipeline.segmentation.evaluation import table1
from pipeline.segmentation.metrics import TruthBlocks, block_correct, boundary_scores

TRUTH = TruthBlocks(np.array([0, 50, 100]), np.array([50, 100, 150]), np.array([False, True, False]),
                    ("pose", "DG1", "pose"))
TOLERANCE = inspect.signature(table1).parameters["tolerance"].default
MARGIN = inspect.signature(table1).parameters["margin"].default


def detected(*spans: tuple[int, int, str]) -> Blocks:
    """Detected blocks from ``(start, stop, "static" | "dynamic")``, contiguous as segmentation gives them."""
    start, stop, kind = (np.array(v) for v in zip(*spans))
    return Blocks(start, stop, stop.copy(), kind == "dynamic")


@pytest.mark.parametrize("blocks, correct", [
    # each detected boundary 4 frames late: 4-frame overlaps with the neighbour are ignored
    (detected((0, 54, "static"), (54, 104, "dynamic"), (104, 150, "static")), [True, True, True]),
    # 5 frames late: the motion and the last pose each overlap two blocks by >= 5 frames
    (detected((0, 55, "static"), (55, 105, "dynamic"), (105, 150, "static")), [True, False, False]),
    # the motion split by a 4-frame pause: that pause is ignored, but two motion blocks remain
    (detected((0, 50, "static"), (50, 72, "dynamic"), (72, 76, "static"), (76, 100, "dynamic"),
              (100, 150, "static")), [True, False, True]),
    # the motion missed: one block overlaps it, of the wrong kind; the poses are each one static block
    (detected((0, 150, "static")), [True, False, True]),
    # every block found, but the motion is called static and the poses dynamic
    (detected((0, 50, "dynamic"), (50, 100, "static"), (100, 150, "dynamic")), [False, False, False]),
])
def test_a_truth_block_is_correct_with_exactly_one_block_of_its_kind_overlapping_5_frames_or_more(blocks, correct):
    assert block_correct(TRUTH, blocks, TOLERANCE).tolist() == correct


def test_a_truth_block_shorter_than_the_tolerance_counts_an_overlap_of_its_whole_length():
    short = TruthBlocks(np.array([0, 50, 53]), np.array([50, 53, 150]), np.array([False, True, False]), ("", "", ""))
    found = detected((0, 50, "static"), (50, 53, "dynamic"), (53, 150, "static"))
    assert block_correct(short, found, TOLERANCE).tolist() == [True, True, True]


@pytest.mark.parametrize("boundaries, scores", [
    ((55, 95), (1.0, 1.0)),  # 5 frames late and 5 early: both hits
    ((56, 94), (0.0, 0.0)),  # 6 frames off either way: both misses
    ((45, 106), (0.5, 0.5)),  # one of each
    ((50, 53, 100), (2 / 3, 1.0)),  # matched one to one: the second boundary near 50 is a false one
])
def test_boundaries_are_hits_within_5_frames_either_way(boundaries, scores):
    edges = (0, *boundaries, 150)
    kinds = ["static", "dynamic", "static", "dynamic"][:len(edges) - 1]
    found = detected(*((a, b, k) for a, b, k in zip(edges[:-1], edges[1:], kinds)))
    result = boundary_scores(TRUTH, found, MARGIN)
    precision, recall = scores
    f1 = 2 * precision * recall / (precision + recall) if precision + recall else 0.0
    assert result == pytest.approx({"precision": precision, "recall": recall, "f1": f1}, abs=1e-12)
