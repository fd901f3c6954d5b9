"""The plan picture."""

import numpy as np
import pytest

from planner.pipeline import effective_settings, plan
from planner.plot import contact_intervals, footholds_in_order, plot_plan


def test_contact_intervals():
    contact = np.array([[1, 1], [1, 0], [0, 0], [1, 1]], dtype=bool)
    t = np.arange(4.0)
    assert contact_intervals(contact, t) == [[(0.0, 1.0), (3.0, 3.0)], [(0.0, 0.0), (3.0, 3.0)]]


@pytest.mark.slow
def test_plot_is_written_and_numbers_every_foothold(flat_scenario, tmp_path):
    result = plan(flat_scenario, effective_settings(flat_scenario))
    footholds = footholds_in_order(result.motion)
    assert len(footholds) == 4 + len(result.sequence.steps)
    path = plot_plan(result.motion, flat_scenario, tmp_path / "p.png", result.pose_path)
    assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
