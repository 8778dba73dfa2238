"""The peer benchmark's reference problems and its speed-ratio rule (PyElastica itself runs in the benchmark)."""

from __future__ import annotations

import numpy as np
import pytest

from pipeline.bench.peer import BETA1, PERIOD1, _ratio, mode1, static_reference


def test_mode_shape_satisfies_cantilever_boundary_conditions_and_the_beam_equation():
    h = 1e-3
    w = lambda s: mode1(np.asarray(s, float))
    assert abs(w(0.0)) < 1e-12 and abs((w(h) - w(-h)) / (2 * h)) < 1e-6          # clamped
    s = 1.0
    d2 = (w(s + h) - 2 * w(s) + w(s - h)) / h ** 2
    d3 = (w(s + 2 * h) - 2 * w(s + h) + 2 * w(s - h) - w(s - 2 * h)) / (2 * h ** 3)
    assert abs(d2) < 1e-4 and abs(d3) < 1e-3                                          # free end: M = V = 0
    x, h = 0.4, 1e-2                                                                 # w'''' = beta^4 w
    d4 = (w(x + 2 * h) - 4 * w(x + h) + 6 * w(x) - 4 * w(x - h) + w(x - 2 * h)) / h ** 4
    assert d4 == pytest.approx(BETA1 ** 4 * w(x), rel=3e-4)       # O(h^2) stencil error ~ 1e-4
    assert PERIOD1 == pytest.approx(2 * np.pi / 3.5160152, rel=1e-7)


def test_static_reference_matches_the_heavy_cantilever_table():
    x, z = static_reference()
    assert -z == pytest.approx(0.70020, abs=0.5e-5) and x - 1 == pytest.approx(-0.34365, abs=0.5e-5)


def test_speed_ratio_uses_the_fastest_run_with_equal_or_better_error():
    rows = [dict(problem="p", solver="pyelastica", segments=10, error=1e-2, wall_s=10.0),
            dict(problem="p", solver="pyelastica", segments=20, error=1e-4, wall_s=20.0),
            dict(problem="p", solver="project", segments=10, tolerance=1e-4, error=5e-3, wall_s=0.1),
            dict(problem="p", solver="project", segments=40, tolerance=1e-6, error=1e-5, wall_s=0.5),
            dict(problem="p", solver="project", segments=80, tolerance=1e-8, error=1e-6, wall_s=2.0)]
    r = _ratio(rows, "p", "project")
    assert [p["ratio"] for p in r["points"]] == [pytest.approx(100.0), pytest.approx(40.0)]
    assert r["min_ratio"] == pytest.approx(40.0) and r["all_peer_points_matched"]
    rows.append(dict(problem="p", solver="pyelastica", segments=40, error=1e-7, wall_s=40.0))
    r = _ratio(rows, "p", "project")
    assert r["points"][-1]["ratio"] is None and not r["all_peer_points_matched"]
