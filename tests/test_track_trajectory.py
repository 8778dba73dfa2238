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


def test_first_maximum_of_a_jittering_spreading_is_less_biased_up():
    """Delta(t) rising to a plateau (a wrap's contact lines slowing to a stop at the wet zone's ends) or
    to a rounded peak (a flat strip's lines receding), with contact-line jitter of 1 px: the mean of
    the two largest raw values near the smoothed peak is biased up by 0.8-0.9 px (the largest of a few
    noisy values); the parabola fitted to the raw values within 3 frames of it (capped at that mean) by
    under 0.55 px, at least 0.3 px less, with no more scatter (200 draws each)."""
    from pipeline.track.tracker import _first_maximum
    t = np.arange(40, dtype=float)
    shapes = {"plateau": 220.0 * (1.0 - np.exp(-np.maximum(t - 3.0, 0.0) / 4.0)),
              "peak": 90.0 - 0.02 * (t - 22.0) ** 2}
    rng = np.random.default_rng(2)
    for name, true in shapes.items():
        err, top2 = [], []
        for _ in range(200):
            d = true + rng.normal(0.0, 1.0, t.size)
            k, v = _first_maximum(d, 5)
            err.append(v - true.max())
            near = np.sort(d[max(0, k - 2):k + 3])[::-1]
            top2.append(near[:2].mean() - true.max())
        err, top2 = np.array(err), np.array(top2)
        assert 0.7 < top2.mean(), (name, top2.mean())
        assert abs(err.mean()) < 0.55 and err.mean() < top2.mean() - 0.3, (name, err.mean(), top2.mean())
        assert err.std() < top2.std() + 0.05, (name, err.std(), top2.std())


def test_first_maximum_of_a_sharp_peak_after_a_fast_rise_is_not_cut():
    """A drop spreading over 3 frames to its peak, which it holds for one frame, then receding by 0.6 %
    a frame (jitter 0.1 px, 200 draws): the parabola about the peak overshoots such a rise, and its cap
    must not lie below the peak.  The mean of the two largest raw values near it (the cap used before)
    is 0.3 px low there; the value found must be within 0.05 px of the peak on average."""
    from pipeline.track.tracker import _first_maximum
    t = np.arange(40, dtype=float)
    true = np.where(t < 10, np.nan, np.minimum(100.0 * (t - 9.0) / 4.0, 100.0 - 0.6 * (t - 13.0)))
    rng = np.random.default_rng(1)
    err, top2 = [], []
    for _ in range(200):
        d = true + rng.normal(0.0, 0.1, t.size)
        k, v = _first_maximum(d, 5)
        err.append(v - 100.0)
        near = np.sort(d[max(0, k - 2):k + 3])[::-1]
        top2.append(near[:2].mean() - 100.0)
    assert np.mean(top2) < -0.25, np.mean(top2)          # the case is one the old cap cut
    assert abs(np.mean(err)) < 0.05, np.mean(err)
    assert np.std(err) < 0.2, np.std(err)
