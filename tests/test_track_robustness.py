"""Tracker accuracy over a grid of imaging conditions (pipeline.bench.track grid, synthetic truth).

A handful of grid points (small 384 x 192 recordings, 44 frames): every
target is checked against the truth files at each.  The whole grid (every
condition x flat / open fold / encapsulating fold) is run by ``pipeline bench
track`` (reports/bench/track.md).  Targets: R 0.2 %, U 0.5 %, impact time
0.3 frame, contact lines 1 px RMS after impact, spreading_max 1 %,
centreline 0.5 px RMS in every frame, length 1 %, final state right.
"""

from __future__ import annotations

import pytest

from pipeline.bench.track import GRID_CONDITIONS, TARGETS, grid_point, track_grid_point

POINTS = [
    ("backlit", "fold-open"),
    ("frontlit", "fold-open"),
    ("no support", "fold-open"),
    ("dust 10", "fold-open"),
    ("vignetting 0.4", "flat"),
    ("jpeg 70", "fold-open"),
    ("no scale", "fold-open"),
    ("16 bit", "flat"),
    ("strip 3 px", "fold-open"),
    ("R 25 px", "fold-open"),
    ("defocus 1.5 px + exposure 0.8", "flat"),
    ("defocus 1.5 px + exposure 0.8", "fold-open"),
    ("reflective + dust + vignetting", "fold-open"),
    # the strip wrapping the drop (encapsulated by the shared rule)
    ("backlit", "fold-encapsulated"),
    ("noise 4 %", "fold-encapsulated"),
    ("jpeg 70", "fold-encapsulated"),
    ("strip 3 px", "fold-encapsulated"),
    ("R 25 px", "fold-encapsulated"),
    ("frontlit", "fold-encapsulated"),
    ("reflective support", "fold-encapsulated"),
    ("reflective support", "fold-open"),
]


@pytest.mark.parametrize("condition,preset", POINTS)
def test_every_target_at_grid_point(condition, preset):
    r = track_grid_point(condition, preset)
    assert "error" not in r, r.get("error")
    for key, limit in TARGETS.items():
        assert abs(r[key]) < limit, f"{key} = {r[key]:.3g} (target {limit})"
    assert r["contact_missing"] == 0
    assert r["final_state_ok"]


def test_grid_points_are_what_they_say():
    """The grid's conditions reach the renderer (a mislabelled point would test nothing)."""
    sc, op = grid_point("strip 3 px", "fold-open")
    assert sc.strip_thickness_mm / sc.mm_per_px == pytest.approx(3.0) and sc.fold == "open"
    sc, op = grid_point("R 25 px", "flat")
    assert sc.drop_radius_mm / sc.mm_per_px == pytest.approx(25.0) and op.noise == 0.02
    sc, op = grid_point("reflective + dust + vignetting", "fold-encapsulated")
    assert (op.support, op.dust, op.vignetting, sc.fold) == ("reflective", 8, 0.3, "wrap")
    assert sc.final_state_truth == "encapsulated"
    sc, op = grid_point("no scale", "flat")
    assert not sc.scale_given
    assert set(c for c, _ in POINTS) <= set(GRID_CONDITIONS)
