"""Densifying refined knots into a motion."""

import numpy as np

from planner.trajectory import sample_times


def test_sample_times_contain_every_knot_and_no_gap_over_1_2_dt():
    knots = np.array([0.0, 0.6, 0.75, 0.9, 1.05, 1.2, 1.81, 2.6])
    t = sample_times(knots, 0.04)
    assert set(knots) <= set(t)
    assert t[0] == 0.0 and t[-1] == knots[-1]
    gaps = np.diff(t)
    assert np.all(gaps > 0) and gaps.max() <= 1.2 * 0.04 + 1e-12
