"""The ballistic fit and the impact instant (pipeline.track.trajectory); the spreading's running median (pipeline.track.tracker)."""

from __future__ import annotations

import numpy as np
import pytest

from pipeline.track.trajectory import fit_ballistic, impact_instant


def test_gravity_fit_recovers_the_impact_speed_where_a_straight_line_is_biased():
    # drop falling 4 px/frame at impact, g = 0.3 px/frame^2, centre noise 0.02 px
    rng = np.random.default_rng(0)
    g, v_imp, t_imp, y_face, r = 0.3, 4.0, 14.37, 200.0, 30.0
    t = np.arange(0, 14, dtype=float)
    y = (y_face - r) - v_imp * (t_imp - t) + 0.5 * g * (t_imp - t) ** 2
    x = 250 + 0.01 * t
    yn = y + rng.normal(0, 0.02, t.size)
    fit = fit_ballistic(t, x, yn, g)
    ti = impact_instant(fit, r, lambda _x: y_face, 0.0, 30.0)
    assert abs(ti - t_imp) < 0.05
    assert abs(fit.vy(ti) / v_imp - 1) < 0.005
    # g left free is recovered too
    free = fit_ballistic(t, x, yn, None)
    assert abs(free.g / g - 1) < 0.1
    # a straight line through the last 5 frames misses U by more than 0.5 %
    a = np.polyfit(t[-5:], yn[-5:], 1)[0]
    assert abs(a / v_imp - 1) > 0.005


def test_no_impact_when_the_drop_stops_short():
    t = np.arange(10.0)
    fit = fit_ballistic(t, np.full(10, 5.0), 50 + 0 * t, 0.0)    # hovering drop
    assert impact_instant(fit, 10.0, lambda _x: 200.0, 0.0, 20.0) is None


@pytest.mark.parametrize("k, half", [(1, 2), (4, 2), (9, 3), (150, 2), (150, 6), (20, 0)])
def test_running_median_cuts_the_window_at_the_ends(k, half):
    """The spreading's running median (used to find the first maximum of Delta) equals the median of
    the window cut at the series' ends, frame by frame (ties and an even count at the ends included)."""
    from pipeline.track.tracker import _running_median

    rng = np.random.default_rng(k + half)
    d = np.round(rng.random(k) * 10, 1)            # rounded: ties
    want = np.array([np.median(d[max(0, j - half):j + half + 1]) for j in range(k)])
    assert np.array_equal(_running_median(d, half), want)
