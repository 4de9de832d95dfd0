"""Results over seeds (jaxheat.evaluation.seeds): the mean, a 95% percentile-bootstrap interval and the worst seed."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from jaxheat.evaluation.seeds import summarize_seeds


@settings(max_examples=50, deadline=None)
@given(values=st.lists(st.floats(-100.0, 100.0), min_size=2, max_size=12), higher=st.booleans())
def test_the_interval_holds_the_mean_within_the_seeds_and_the_worst_is_a_seed(values, higher):
    s = summarize_seeds(values, higher_is_better=higher, resamples=2000)
    x = np.asarray(values)
    assert s.n == len(values) and s.mean == pytest.approx(x.mean())
    assert x.min() - 1e-9 <= s.low <= s.mean + 1e-9 <= s.high + 2e-9 <= x.max() + 3e-9
    assert s.worst == (x.min() if higher else x.max())
    assert summarize_seeds(values, higher, resamples=2000) == s  # the generator's seed is fixed


def test_five_seeds_give_the_interval_of_their_mean():
    s = summarize_seeds([1.0, 2.0, 3.0, 4.0, 10.0])
    assert (s.mean, s.worst) == (4.0, 1.0)
    assert 1.6 < s.low < 2.6 and 6.4 < s.high < 7.4  # the bootstrap means of five seeds
    assert "95% CI" in s.text() and "over 5 seeds" in s.text()


def test_one_seed_says_it_has_no_interval_and_bad_values_are_refused():
    s = summarize_seeds([2.5])
    assert (s.low, s.high, s.worst) == (2.5, 2.5, 2.5) and "one seed" in s.text()
    with pytest.raises(ValueError, match="one finite value per seed"):
        summarize_seeds([])
    with pytest.raises(ValueError, match="one finite value per seed"):
        summarize_seeds([1.0, float("nan")])
    with pytest.raises(ValueError, match="resamples"):
        summarize_seeds([1.0, 2.0], resamples=0)
