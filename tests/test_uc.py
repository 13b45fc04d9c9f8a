"""Per-user rank normalisation (pipeline.features.pergroup): what bench/uc2017_zero.py's
transductive rows rely on."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from pipeline.features.pergroup import rank_by_group

#: Whole-number features (so that a gain and an offset are exact in float64) and 1..3 users.
samples = st.integers(2, 30).flatmap(lambda n: st.tuples(
    arrays(np.float64, (n, 3), elements=st.integers(-1000, 1000).map(float)),
    arrays(np.int64, n, elements=st.integers(0, 2))))


@settings(max_examples=60, deadline=None)
@given(samples, st.integers(1, 50), st.integers(-10**6, 10**6))
def test_a_gain_and_an_offset_on_one_users_sensors_change_nothing(data, gain, offset):
    x, groups = data
    recalibrated = x.copy()
    one = groups == groups[0]
    recalibrated[one] = gain * recalibrated[one] + offset
    np.testing.assert_array_equal(rank_by_group(recalibrated, groups), rank_by_group(x, groups))


@settings(max_examples=60, deadline=None)
@given(samples)
def test_ranks_lie_in_0_1_average_one_half_per_group_and_keep_the_order(data):
    x, groups = data
    r = rank_by_group(x, groups, [0, 2])
    np.testing.assert_array_equal(r[:, 1], x[:, 1])  # an unlisted column is left as it was
    for g in np.unique(groups):
        block, ranks = x[groups == g][:, [0, 2]], r[groups == g][:, [0, 2]]
        assert ((ranks > 0) & (ranks < 1)).all()
        np.testing.assert_allclose(ranks.mean(axis=0), 0.5)
        for c in range(2):  # a larger value never gets a smaller rank, equal values the same one
            order = np.argsort(block[:, c], kind="stable")
            assert (np.diff(ranks[order, c]) >= 0).all()
            assert (np.diff(ranks[order, c])[np.diff(block[order, c]) == 0] == 0).all()


def test_ties_share_their_mid_rank_and_a_lone_sample_gets_one_half():
    x = np.array([[1.0], [1.0], [5.0], [-3.0]])
    np.testing.assert_allclose(rank_by_group(x, np.array(["a", "a", "a", "b"]))[:, 0], [1 / 3, 1 / 3, 5 / 6, 1 / 2])


def test_one_group_per_sample():
    with pytest.raises(ValueError, match="one group per sample"):
        rank_by_group(np.zeros((3, 2)), np.zeros(2))
