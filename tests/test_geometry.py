"""pipeline.geometry: swept angle, wet polyline, centroid, the shared encapsulation rule."""

from __future__ import annotations

import math

import numpy as np
import pytest

from pipeline.geometry import (ENCAPSULATION_THRESHOLD, angle_swept, classify, encapsulation_of, polygon_centroid,
                               wet_polyline)


def _arc(r, a0, a1, n=50, c=(0.0, 0.0)):
    a = np.linspace(a0, a1, n)
    return np.column_stack([c[0] + r * np.cos(a), c[1] + r * np.sin(a)])


def test_angle_swept_closed_forms():
    assert angle_swept(_arc(2.0, 0.0, 0.5 * math.pi), (0, 0)) == pytest.approx(0.5 * math.pi, rel=1e-12)
    assert angle_swept(_arc(1.0, 1.0, -2.5), (0, 0)) == pytest.approx(-3.5, rel=1e-12)
    # more than a turn (a spiral)
    a = np.linspace(0, 3 * math.pi, 200)
    sp = np.column_stack([(1 + a) * np.cos(a), (1 + a) * np.sin(a)])
    assert angle_swept(sp, (0, 0)) == pytest.approx(3 * math.pi, rel=1e-12)
    # a straight segment of half-length a seen from height d: 2 atan(a / d)
    seg = np.column_stack([np.linspace(-3, 3, 7), np.zeros(7)])
    assert angle_swept(seg, (0, 2.0)) == pytest.approx(2 * math.atan(1.5), rel=1e-12)   # counter-clockwise


def test_wet_polyline_equal_segments_and_given_arc_lengths():
    q = np.column_stack([np.arange(11.0), np.zeros(11)])          # ds = 1
    w = wet_polyline(q, 2.25, 6.5)
    assert np.allclose(w[0], [2.25, 0]) and np.allclose(w[-1], [6.5, 0])
    assert np.allclose(w[1:-1, 0], [3, 4, 5, 6])
    # uneven nodes: arc lengths given
    q2 = np.array([[0, 0], [1, 0], [1, 3], [4, 3]], float)
    s = np.array([0, 1, 4, 7.0])
    w2 = wet_polyline(q2, 0.5, 5.5, s_nodes=s)
    assert np.allclose(w2, [[0.5, 0], [1, 0], [1, 3], [2.5, 3]])
    # the whole polyline
    assert np.allclose(wet_polyline(q2, 0.0, 7.0, s_nodes=s)[[0, -1]], q2[[0, -1]])


def test_polygon_centroid_closed_forms():
    r = 1.5
    half_disc = np.vstack([_arc(r, 0, math.pi, 2001)])          # closed by the diameter
    c = polygon_centroid(half_disc)
    assert c[0] == pytest.approx(0, abs=1e-9)
    assert c[1] == pytest.approx(4 * r / (3 * math.pi), rel=1e-5)
    tri = np.array([[0, 0], [3, 0], [0, 6.0]])
    assert np.allclose(polygon_centroid(tri), [1, 2])


def test_encapsulation_and_classification():
    # a flat wet strip of half-length a under a centroid at height d: 2 atan(a/d) / 2 pi
    wet = np.column_stack([np.linspace(-1, 1, 21), np.zeros(21)])
    assert encapsulation_of(wet, (0, 0.5)) == pytest.approx(2 * math.atan(2.0) / (2 * math.pi), rel=1e-12)
    # a circle wet over 300 degrees around its centre
    wrap = _arc(1.0, -0.5 * math.pi - 150 * math.pi / 180, -0.5 * math.pi + 150 * math.pi / 180, 301)
    e = encapsulation_of(wrap, (0, 0))
    assert e == pytest.approx(300 / 360, rel=1e-12)
    assert classify(e) == "encapsulated" and classify(0.5) == "open"
    assert classify(ENCAPSULATION_THRESHOLD) == "encapsulated" and classify(ENCAPSULATION_THRESHOLD - 1e-9) == "open"
    # more than a turn is clipped
    assert encapsulation_of(_arc(1.0, 0, 2.2 * math.pi, 400), (0, 0)) == 1.0


def _old_simulator_encapsulation(q, S1, S2, A):
    """The simulator's definition as it was written before the shared module (drop geometry + forces)."""
    from pipeline.sim import forces as fmod
    from pipeline.sim.drop import _check, drop_geometry, liquid_centroid, locate

    q, ds = _check(q, S1, S2, A, None)
    g = drop_geometry(q, S1, S2, A, ds=ds)
    c = liquid_centroid(q, S1, S2, A, ds=ds)
    nseg = q.shape[0] - 1
    j1, _ = locate(S1, ds, nseg)
    j2, _ = locate(S2, ds, nseg)
    wet = np.vstack([g.x1[None], q[j1 + 1:j2 + 1], g.x2[None]])
    return float(min(1.0, abs(fmod.angle_swept(wet, c)) / (2 * math.pi)))


@pytest.mark.parametrize("shape", ["flat", "v", "arc", "wrap"])
def test_simulator_encapsulation_unchanged(shape):
    from pipeline.sim import ENCAPSULATION_THRESHOLD as SIM_THRESHOLD, classify as sim_classify, encapsulation

    n, L = 40, 8.0
    s = np.linspace(0, L, n + 1)
    if shape == "flat":
        q, S1, S2, A = np.column_stack([s, 0 * s]), 2.7, 5.1, 1.2
    elif shape == "v":
        x = s - L / 2
        q, S1, S2, A = np.column_stack([x / math.sqrt(2), np.abs(x) / math.sqrt(2)]), 2.05, 5.9, 2.0
    else:
        span = 1.2 * math.pi if shape == "arc" else 1.9 * math.pi
        r = L / span
        a = -0.5 * math.pi - 0.5 * span + span * s / L
        q = np.column_stack([r * np.cos(a), r * np.sin(a) + r])
        S1, S2, A = (1.0, 7.0, 1.5) if shape == "arc" else (0.4, 7.6, 3.0)
    new = encapsulation(q, S1, S2, A)
    assert new == pytest.approx(_old_simulator_encapsulation(q, S1, S2, A), abs=1e-12)
    assert SIM_THRESHOLD == ENCAPSULATION_THRESHOLD == 0.75
    assert sim_classify(new) == classify(new)
    if shape == "wrap":
        assert new > 0.75
    if shape == "flat":
        assert new < 0.75
