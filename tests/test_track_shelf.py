"""A strip no darker than its support: found as the step of the support's upper edge.

Backlit, an opaque strip on an opaque support makes one dark region: the
strip has no dark line of its own, and the only trace of it at rest is the
support's upper edge standing higher, by its thickness, over its columns
(before: "no strip found", or a line found in pieces and the recording lost).
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from scipy.ndimage import gaussian_filter

from pipeline.bench.track import TARGETS, grid_point, track_synthetic
from pipeline.errors import MeasurementError
from pipeline.synth import render_frames
from pipeline.track import track_frames
from pipeline.track.strip import shelf_rest


def _scene(strip_level, support_level=0.9, h=4.0, tilt_deg=2.0, x0=60.0, x1=300.0, width=384, blur=0.7,
           seed=0):
    """Feature map: a support below the line y = 150 + tan(tilt) (x - 192), the strip (h thick, x0..x1)
    lying on it; anti-aliased by 8x supersampling, blurred, noise 0.02."""
    H, W, k = 220, width, 8
    yy, xx = np.mgrid[0:H * k, 0:W * k] / k + 0.5 / k - 0.5
    t = np.tan(np.deg2rad(tilt_deg))
    surf = 150.0 + t * (xx - 192.0)
    f = np.where(yy >= surf, support_level, 0.0)
    on = (yy >= surf - h) & (yy < surf) & (xx >= x0) & (xx < x1)
    f = np.where(on, strip_level, f)
    f = f.reshape(H, k, W, k).mean(axis=(1, 3))
    f = gaussian_filter(f, blur) + np.random.default_rng(seed).normal(0, 0.02, (H, W))
    centre = lambda x: 150.0 + t * (x - 192.0) - 0.5 * h   # noqa: E731
    return f.astype(np.float32), centre


@pytest.mark.parametrize("strip_level", [0.9, 0.75, 1.0])
def test_shelf_finds_the_strip_on_a_support_as_dark_or_darker(strip_level):
    f, centre = _scene(strip_level)
    r = shelf_rest(f)
    assert r is not None
    assert abs(r.thickness - 4.0) < 0.2
    # the centre along its whole length, and the ends
    assert np.max(np.abs(r.nodes[:, 1] - centre(r.nodes[:, 0]))) < 0.1
    assert abs(r.nodes[0, 0] - 60.0) < 0.5 and abs(r.nodes[-1, 0] - 300.0) < 0.5
    assert r.thickness_clean is False
    with_hint = shelf_rest(f, thickness_hint=4.0)
    assert with_hint is not None and abs(with_hint.nodes[:, 1].mean() - r.nodes[:, 1].mean()) < 1e-9
    assert shelf_rest(f, thickness_hint=10.0) is None       # a 4 px step is no 10 px strip


def test_shelf_needs_a_support_beside_the_strip_and_a_step():
    f, _ = _scene(0.9, x0=0.0, x1=384.0)       # the strip spans the whole width: no surface beside it
    assert shelf_rest(f) is None
    f, _ = _scene(0.9, h=0.0)                  # the support alone
    assert shelf_rest(f) is None
    f, _ = _scene(0.9, support_level=0.0)      # no support: nothing dark reaches the bottom
    assert shelf_rest(f) is None


@pytest.mark.parametrize("strip, support, preset, thickness", [
    (0.05, 0.05, "flat", False),            # as dark as the support (both opaque)
    (0.05, 0.05, "fold-open", True),
    (0.05, 0.05, "fold-closing", True),
    (0.35, 0.3, "flat", True),              # a grey strip on a slightly darker support
    (0.35, 0.3, "fold-open", False),
    (0.35, 0.3, "fold-closing", True),
    (0.25, 0.05, "fold-open", True),        # the dark line had run past the strip's end (86 px)
    (0.25, 0.3, "flat", True),              # the dark line found in pieces (147 px)
])
def test_strip_no_darker_than_its_support_meets_every_target(strip, support, preset, thickness):
    sc, op = grid_point("backlit", preset)
    op = dataclasses.replace(op, strip_level=strip, support_level=support)
    sc = dataclasses.replace(sc, thickness_given=thickness)
    res, e = track_synthetic(sc, op, list(render_frames(sc, op, seed=3)))
    assert any("step of the support's upper edge" in w for w in res.summary["warnings"])
    assert res.summary["strip_rest_found_as"] == "support step"
    for key, limit in TARGETS.items():
        assert abs(e[key]) < limit, f"{key} = {e[key]:.3g} (target {limit})"
    assert e["contact_missing"] == 0 and e["final_state_ok"]


def test_a_strip_much_paler_than_its_support_is_a_clear_error():
    """Blocking half the light on a support blocking 62 %: found at rest, but lost where the drop lands
    (6-93 px): refused with a reason, not tracked wrong."""
    sc, op = grid_point("backlit", "flat")
    op = dataclasses.replace(op, strip_level=0.4, support_level=0.3)
    frames = list(render_frames(sc, op, seed=3))
    with pytest.raises(MeasurementError, match="paler than the support"):
        track_frames(frames, fps=sc.fps, strip_length_mm=sc.strip_length_mm, mm_per_px=sc.mm_per_px,
                     strip_thickness_mm=sc.strip_thickness_mm, full_scale=op.full_scale)


def _curled_scene(lift_px: float):
    """The grid's base scene, flat strip (L 6 mm, 4 px thick, 0.02 mm/px), its last quarter curled up
    off the support as u^2 to ``lift_px`` at the tip, static; the drop landing on the flat middle."""
    from pipeline.synth import Scenario
    L, mpp, fps, nf, t_imp = 6.0, 0.02, 10000.0, 44, 8.37e-4
    s = np.linspace(0.0, L, 201)
    z = lift_px * mpp * np.clip((s - 0.75 * L) / (0.25 * L), 0.0, None) ** 2
    dz = np.gradient(z, s)
    x = np.concatenate([[0.0], np.cumsum(np.sqrt(1.0 - dz[1:] ** 2) * np.diff(s))])
    times = np.arange(nf) / fps
    xz = np.repeat(np.column_stack([x, z])[None], nf, axis=0)
    tp = times - t_imp
    spread = np.where(tp > 0, 1.8 * np.sqrt(np.sin(np.pi * np.clip(tp, 0, 1.5e-3) / 3e-3)), np.nan)
    return Scenario.from_centerlines(times, s, xz, L / 2 - spread / 2, L / 2 + spread / 2, final_state="open",
                                     drop_radius_mm=0.7, impact_velocity_m_s=1.0, fps=fps, impact_time_s=t_imp,
                                     width_px=384, height_px=192, mm_per_px=mpp, strip_thickness_mm=0.08)


def test_rest_ends_followed_where_the_strip_curls_up():
    """extend_rest_ends: beyond a flat strip's ends nothing is added; a strip curled 3 px up over its
    last quarter, whose straight rest line stops 20-30 px short of the tip, is followed to within
    1.5 px of the tip, every node within 0.5 px of the strip's centreline."""
    from pipeline.synth import Optics, truth_centerline
    from pipeline.track.image import make_normalizer
    from pipeline.track.strip import extend_rest_ends, measure_rest
    op = Optics(noise=0.02)
    for lift, seed in ((0.0, 3), (3.0, 3), (3.0, 5)):
        sc = _curled_scene(lift)
        f0 = next(iter(render_frames(sc, op, seed=seed))).astype(np.float32)
        F0 = make_normalizer(f0, op.full_scale, feature_px=0.6 * min(f0.shape))(f0)
        rest = measure_rest(F0, thickness_hint=4.0)
        out, added = extend_rest_ends(F0, rest)
        col0, row0 = sc.origin_px
        tc = truth_centerline(sc)
        t0 = tc[tc.frame == 0]
        tx, ty = col0 + t0.x_mm.values / sc.mm_per_px, row0 - t0.z_mm.values / sc.mm_per_px
        fine = np.column_stack([np.interp(np.linspace(0, 1, 4000), np.linspace(0, 1, tx.size), v) for v in (tx, ty)])
        if lift == 0.0:
            assert added == (0, 0) and out is rest
            continue
        assert added[0] == 0 and added[1] >= 15
        assert np.hypot(rest.nodes[-1, 0] - tx[-1], rest.nodes[-1, 1] - ty[-1]) > 15.0   # the line stops short
        assert np.hypot(out.nodes[-1, 0] - tx[-1], out.nodes[-1, 1] - ty[-1]) < 1.5
        d = np.min(np.hypot(out.nodes[:, None, 0] - fine[None, :, 0], out.nodes[:, None, 1] - fine[None, :, 1]), axis=1)
        assert d[-added[1]:].max() < 0.5
        # the same frame mirrored left to right: the curled end is now the left one
        w = F0.shape[1]
        rest_m = measure_rest(np.ascontiguousarray(F0[:, ::-1]), thickness_hint=4.0)
        out_m, added_m = extend_rest_ends(np.ascontiguousarray(F0[:, ::-1]), rest_m)
        assert added_m[1] == 0 and abs(added_m[0] - added[1]) <= 2
        assert np.hypot(out_m.nodes[0, 0] - (w - 1 - tx[-1]), out_m.nodes[0, 1] - ty[-1]) < 1.5


@pytest.mark.parametrize("lift,seed", [(3.0, 3), (6.0, 3), (3.0, 7)])
def test_strip_with_a_curled_end_meets_every_target(lift, seed):
    """A strip whose right end curls up 3 or 6 px off the support: its rest had been the straight part
    only (the support's step overruling the dark line), 20-45 px short of the tip, and the strip was
    thrown 15-209 px off (contact lines 11-69 px RMS).  With the curled end followed at rest every
    target is met, and the lifted end is warned about."""
    from pipeline.synth import Optics
    sc, op = _curled_scene(lift), Optics(noise=0.02)
    res, e = track_synthetic(sc, op, list(render_frames(sc, op, seed=seed)))
    for key, limit in TARGETS.items():
        assert abs(e[key]) < limit, f"{key} = {e[key]:.3g} (target {limit})"
    assert e["contact_missing"] == 0 and e["final_state_ok"]
    assert any("right end is lifted off the support at rest" in w for w in res.summary["warnings"])
