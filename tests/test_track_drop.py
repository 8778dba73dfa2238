"""The drop finder: circle fits and the sub-pixel outline (pipeline.track.drop)."""

from __future__ import annotations

import numpy as np
import pytest

from pipeline.track import artificial as art
from pipeline.track.drop import fit_circle_algebraic, fit_circle_geometric, fit_circle_robust, fit_drop, rough_drop
from pipeline.track.image import make_normalizer
from pipeline.track.strip import tangents_normals


def circle_points(xc, yc, r, n, rng, noise=0.0, arc=2 * np.pi):
    a = rng.uniform(0, arc, n)
    return xc + r * np.cos(a) + rng.normal(0, noise, n), yc + r * np.sin(a) + rng.normal(0, noise, n)


def test_algebraic_and_geometric_fits_are_exact_on_exact_points():
    rng = np.random.default_rng(1)
    x, y = circle_points(12.3, -4.5, 7.7, 40, rng, arc=1.5)   # a short arc: the hard case
    c = fit_circle_algebraic(x, y)
    assert np.allclose(c, (12.3, -4.5, 7.7), atol=1e-8)
    g = fit_circle_geometric(x, y, (c[0] + 0.5, c[1] - 0.3, c[2] * 1.1))
    assert np.allclose(g, (12.3, -4.5, 7.7), atol=1e-8)


def test_robust_fit_rejects_outliers():
    rng = np.random.default_rng(2)
    x, y = circle_points(50.0, 40.0, 30.0, 200, rng, noise=0.05)
    a = np.arctan2(y[:20] - 40, x[:20] - 50)
    push = rng.uniform(3, 8, 20)           # 10 % of the points on specks outside the edge
    x[:20] += push * np.cos(a)
    y[:20] += push * np.sin(a)
    xc, yc, r, keep = fit_circle_robust(x, y)
    assert not keep[:20].any()
    assert abs(r - 30.0) < 0.02 and np.hypot(xc - 50, yc - 40) < 0.02
    # the plain algebraic fit is pulled off by them
    assert abs(fit_circle_algebraic(x, y)[2] - 30.0) > 0.1


def _frame(drop, rng, **kw):
    strip = np.array([[60.0, 200.3], [460.0, 200.3]])
    img = art.render((256, 512), strip, 4.0, drop, support_y=202.3, rng=rng, **kw)
    return art.to_uint8(img)


@pytest.mark.parametrize("bright", [False, True])
def test_drop_fit_subpixel_with_spot_dust_and_noise(bright):
    """Backlit (bright spot inside) and front-lit contrast; a dust speck touching the rim."""
    rng = np.random.default_rng(3)
    errs_r, errs_c = [], []
    for k in range(6):
        x, y, r = 250 + rng.uniform(-3, 3), 90 + rng.uniform(-3, 3), 25 + rng.uniform(0, 10)
        img = _frame((x, y, r), rng, dust=[(x + r + 1.0, y + 3, 1.5), (x - 60, y, 2.0)], bright_features=bright)
        norm = make_normalizer(img, 255)
        assert norm.invert == bright
        f = norm(img)
        allowed = np.zeros(f.shape, bool)
        allowed[:190] = True
        guess = rough_drop(f, allowed)
        assert guess is not None and abs(guess[2] - r) < 0.2 * r
        c = fit_drop(f, guess, blocked=~allowed)
        errs_r.append((c.r - r) / r)
        errs_c.append(np.hypot(c.x - x, c.y - y))
    assert np.max(np.abs(errs_r)) < 0.002          # R within 0.2 %
    assert np.max(errs_c) < 0.05                   # centre within 0.05 px


def test_reflection_below_the_support_does_not_move_the_drop():
    """A mirror image of the drop below the support surface is outside the search zone."""
    rng = np.random.default_rng(4)
    x, y, r = 240.3, 150.2, 30.0
    img = art.render((256, 512), np.array([[60.0, 200.3], [460.0, 200.3]]), 4.0, (x, y, r), rng=rng,
                     support_y=202.3)
    mirror = art.render((256, 512), None, 4.0, (x, 2 * 202.3 - y, r), rng=rng, spot=0)
    img = np.where(np.arange(256)[:, None] > 203, np.minimum(img, mirror), img)
    f = make_normalizer(art.to_uint8(img), 255)(art.to_uint8(img))
    allowed = np.zeros(f.shape, bool)
    allowed[:197] = True
    c = fit_drop(f, rough_drop(f, allowed), blocked=~allowed)
    assert abs(c.r - r) / r < 0.002 and np.hypot(c.x - x, c.y - y) < 0.05


def test_no_drop_gives_none():
    rng = np.random.default_rng(5)
    img = _frame(None, rng, dust=[(100, 50, 1.5)])
    f = make_normalizer(img, 255)(img)
    allowed = np.zeros(f.shape, bool)
    allowed[:190] = True
    assert rough_drop(f, allowed) is None


def test_rough_drop_on_a_textured_backlight():
    """A static pattern on the backlight (10 % of its level, over 6 px: a grainy diffuser, specks
    on the optics) spreads the background so far that Otsu's threshold, between it and the drop,
    fell short of five of its sigmas: no drop was found in any frame.  Each blob is now judged by its
    own mean level: the drop is found; a patch of the pattern alone is not taken for one."""
    import cv2
    rng = np.random.default_rng(6)
    tex = cv2.GaussianBlur(rng.standard_normal((256, 512)).astype(np.float32), (0, 0), 6.0)
    tex = 1.0 + 0.1 * tex / tex.std()
    allowed = np.zeros((256, 512), bool)
    allowed[:190] = True
    x, y, r = 251.3, 92.6, 30.0
    for drop in ((x, y, r), None):
        img = _frame(drop, rng).astype(np.float64) * tex
        img = np.clip(np.round(img), 0, 255).astype(np.uint8)
        f = make_normalizer(img, 255)(img)
        guess = rough_drop(f, allowed)
        if drop is None:
            assert guess is None
        else:
            assert guess is not None and np.hypot(guess[0] - x, guess[1] - y) < 3.0 and abs(guess[2] - r) < 0.2 * r


def test_contact_lines_hold_far_jumps_but_follow_fast_spreading():
    """Continuity of the contact lines: a jump is judged from the prediction prev + damped last motion."""
    from pipeline.track.contact import VELOCITY_DAMPING, contact_velocity, hold_jumps
    # spreading at 10 px/frame per side, max_jump 8 px: held without the motion, followed with it
    track = [(100.0 - 10 * k, 200.0 + 10 * k) for k in range(6)]
    held = track[1]
    for new in track[2:]:
        held = hold_jumps(new, held, 8.0)
    assert held == track[1]                          # stuck: every move exceeds 8 px from the last place
    got = [track[0], track[1]]
    for new in track[2:]:
        got.append(hold_jumps(new, got[-1], 8.0, contact_velocity(got[-1], got[-2])))
    assert got == track
    # a crossing 30 px away (another part of the strip) is held at the prediction
    v = contact_velocity(track[3], track[2])
    assert v == pytest.approx((-10 * VELOCITY_DAMPING, 10 * VELOCITY_DAMPING))
    out = hold_jumps((track[3][0] - 30.0, track[3][1] + 3.0), track[3], 8.0, v)
    assert out[0] == pytest.approx(track[3][0] + v[0]) and out[1] == pytest.approx(track[3][1] + 3.0)


def test_contact_hold_released_when_both_methods_agree_or_a_lone_one_holds_steady():
    """A wrongly held contact line (a bad frame) is released once the circle and the dark run agree on
    the new place for two frames; a lone method releases it only after ``release_lone`` frames in a row
    of steady moves (each claim within the jump limit of the last), never while it jumps about."""
    from pipeline.track.contact import ContactHold
    prev = (100.0, 200.0)
    hold = ContactHold(release_after=2)
    # frame 1: the left side jumps 20 px (held at the prediction, no motion); the right stays
    out, rel = hold.apply((80.0, 200.0), (True, True), prev, (0.0, 0.0), 8.0)
    assert out == (100.0, 200.0) and not rel
    # frame 2: both methods still agree on 80: released
    out, rel = hold.apply((80.2, 200.0), (True, True), out, (0.0, 0.0), 8.0)
    assert rel and out == (80.2, 200.0)
    # a lone method (no agreement) jumping about far from the hold (each frame more than the jump
    # limit from its last claim) stays held
    hold = ContactHold(release_after=2, release_lone=3)
    cur = prev
    for k in range(8):
        cur, rel = hold.apply((60.0 if k % 2 else 75.0, 200.0), (False, True), cur, (0.0, 0.0), 8.0)
        assert cur[0] == 100.0 and not rel
    # ... claiming one far place steadily: the hold is the outlier, released after three steady moves
    # (the first frame held jumped there)
    hold = ContactHold(release_after=2, release_lone=3)
    cur = prev
    for k in range(4):
        cur, rel = hold.apply((60.0 + 0.5 * k, 200.0), (False, True), cur, (0.0, 0.0), 8.0)
        assert (cur[0] == 100.0 and not rel) if k < 3 else (rel and cur[0] == 61.5), (k, cur)
    # a side held last frame is predicted without motion (its last motion was not measured)
    hold = ContactHold(release_after=5)
    cur, _ = hold.apply((70.0, 200.0), (False, False), prev, (-3.0, 0.0), 8.0)
    assert cur[0] == pytest.approx(97.0)
    cur, _ = hold.apply((70.0, 200.0), (False, False), cur, (-3.0, 0.0), 8.0)
    assert cur[0] == pytest.approx(97.0)


def test_liquid_region_closed_by_the_arc_that_holds_the_drops_area():
    """The liquid region between the wet strip and the free-surface circle: of the circle's two arcs the
    one whose region holds the drop's area, a bulging cap and a meniscus curving into the liquid alike;
    without a circle the chord closes the region."""
    import math

    from pipeline.track.tracker import _liquid_centroid
    # a strip wrapped on a circle of radius 50 round (0, 0), wet over +-150 deg from the bottom
    # (image axes: y down, bottom = +y); the free surface: a concave meniscus between the contact lines,
    # a circle of radius 20 centred at the top of the wrap (0, -50)
    a = np.radians(np.linspace(-150, 150, 301))
    wet = np.column_stack([50 * np.sin(a), 50 * np.cos(a)])
    circle = (0.0, -50.0, float(np.hypot(wet[0, 0], wet[0, 1] + 50.0)))
    wrap_area = 0.5 * 50 ** 2 * (np.radians(300) + math.sin(np.radians(60)))  # region under the chord
    # the two candidate regions: chord region minus / plus the circle's lens
    c_in, area_in = _liquid_centroid(wet, circle, 0.9 * wrap_area)
    c_out, area_out = _liquid_centroid(wet, circle, 1.3 * wrap_area)
    assert area_in < wrap_area < area_out
    assert abs(area_in - 0.9 * wrap_area) < abs(area_out - 0.9 * wrap_area)
    # no circle: the chord closes it; a circular segment's centroid lies 4 R sin^3(al) / (3 (2 al - sin 2 al))
    # from the centre towards the arc's middle (al = 150 deg: 1.365 here)
    c_ch, area_ch = _liquid_centroid(wet, None, 0.9 * wrap_area)
    al = np.radians(150)
    assert area_ch == pytest.approx(wrap_area, rel=2e-3)
    assert c_ch[0] == pytest.approx(0.0, abs=1e-6)
    assert c_ch[1] == pytest.approx(4 * 50 * math.sin(al) ** 3 / (3 * (2 * al - math.sin(2 * al))), rel=1e-2)
    # the meniscus curving in takes a lens off the top (centroid lower), the bulging arc adds one
    assert c_in[1] > c_ch[1] > c_out[1]


def test_jump_limits_follow_the_contact_lines_speed():
    from pipeline.track.contact import MIN_JUMP_PX, hold_jumps, jump_limits
    # a big drop's contact lines at rest: a 14 px jump (onto a dry arm) is held
    lim = jump_limits((28.0, 372.0), (28.3, 371.8), 60.0)
    assert lim == (MIN_JUMP_PX, MIN_JUMP_PX)
    assert hold_jumps((14.0, 372.3), (28.0, 372.0), lim) == (28.0, 372.3)
    # spreading fast: the limit grows with the last move, up to R/4
    assert jump_limits((95.0, 305.0), (110.0, 290.0), 60.0) == (15.0, 15.0)
    assert jump_limits((95.0, 305.0), (103.0, 299.0), 60.0) == (8.0, 6.0)
    # speed unknown: R/4
    assert jump_limits((95.0, 305.0), None, 60.0) == (15.0, 15.0)


def test_outline_rays_find_the_free_surface_and_drop_rays_into_the_strip_or_out_of_view():
    """A blurred disc of radius 40 px: every ray's edge lies on the circle (sub-pixel); rays that run into
    the strip band before leaving the disc, and rays that leave the image, give no point."""
    from scipy.ndimage import gaussian_filter

    from pipeline.track.contact import outline_rays
    k = 4
    yy, xx = (np.mgrid[0:220 * k, 0:300 * k] + 0.5) / k - 0.5

    def disc_at(cx, cy):
        d = (np.hypot(xx - cx, yy - cy) < 40.0).astype(float)
        return gaussian_filter(d, 1.0 * k).reshape(220, k, 300, k).mean(axis=(1, 3)).astype(np.float32)

    F = disc_at(150.3, 100.6)
    band = np.zeros((220, 300), np.uint8)
    pts = outline_rays(F, (150.0, 100.0), 40.0, 0.5, band)
    assert len(pts) == 128
    r = np.hypot(pts[:, 0] - 150.3, pts[:, 1] - 100.6)
    assert np.max(np.abs(r - 40.0)) < 0.15
    # a strip band across the disc's lower part: the rays crossing it inside the disc are dropped
    band[125:130] = 1
    pts = outline_rays(F, (150.0, 100.0), 40.0, 0.5, band)
    assert 60 < len(pts) < 128 and np.all(pts[:, 1] < 125 - 1.5)
    # the disc near the image's top border: rays running out of the image are dropped
    # (the rays run to 1.9 R + 3 px = 79 px: those rising by more than 45 px over that leave the image)
    pts = outline_rays(disc_at(150.3, 45.6), (150.0, 45.0), 40.0, 0.5, np.zeros_like(band))
    ang = np.linspace(0, 2 * np.pi, 128, endpoint=False)
    radii = np.arange(0.3 * 40.0, 1.9 * 40.0 + 3, 0.35)
    in_view = 45.0 + np.sin(ang) * radii[-1] >= 0.0
    assert len(pts) == int(in_view.sum()) < 128
    r = np.hypot(pts[:, 0] - 150.3, pts[:, 1] - 45.6)
    assert np.max(np.abs(r - 40.0)) < 0.15


def test_frame_quality_levels_from_the_histogram():
    """Blank, black and saturated frames are not usable; a frame with an image is; the saturated fraction
    is counted at full scale (8 and 16 bit)."""
    from pipeline.track.image import frame_quality
    rng = np.random.default_rng(0)
    for dt, full in ((np.uint8, 255), (np.uint16, 4095)):
        img = (rng.random((64, 128)) * 0.6 * full).astype(dt)
        img[:, :8] = full
        ok, sat = frame_quality(img, full)
        assert ok and abs(sat - 8 / 128) < 0.02
        assert not frame_quality(np.zeros((64, 128), dt), full)[0]
        assert not frame_quality(np.full((64, 128), full, dt), full)[0]
        flat = np.full((64, 128), full // 2, dt)
        flat[0, 0] = full   # one hot pixel is not an image
        assert not frame_quality(flat, full)[0]


@pytest.mark.parametrize("angle_deg", [5.0, 20.0, 60.0, 90.0])
def test_crossing_slope_is_the_sine_of_the_crossing_angle(angle_deg):
    """A straight wet face crossing a circle of radius 40 px at angle a to its tangent there: the gap
    |face - centre| - r grows along the face at sin(a) per px at the crossing (closed form)."""
    from pipeline.track.contact import crossing_slope
    r, a = 40.0, np.deg2rad(angle_deg)
    p = np.array([r, 0.0])            # the crossing, on the circle about the origin
    tangent = np.array([0.0, 1.0])
    d = np.cos(a) * tangent + np.sin(a) * np.array([1.0, 0.0])   # outward at angle a to the tangent
    s = np.linspace(-30.0, 30.0, 121)
    nodes = p + s[:, None] * d
    # the face is the centreline offset by half along the normal: put the centreline half inside
    _, q = tangents_normals(nodes)
    half = 2.0
    slope = crossing_slope((0.0, 0.0, r), nodes - half * q, half, 30.0, window=1.0)
    assert slope == pytest.approx(np.sin(a), abs=0.01)


def test_grazing_crossing_keeps_the_prediction_a_steep_one_the_measurement():
    """Inverse-variance weights: at a crossing of slope GAP_SIGMA / sigma_pred the two count equally;
    a grazing crossing (slope 0.01) moves the prediction by a few hundredths of the difference, a steep
    one (slope 1) keeps the measurement to within 4 %; no slope (no circle there): the measurement."""
    from pipeline.track.contact import GAP_SIGMA_PX, fuse_with_prediction
    assert fuse_with_prediction(10.0, 0.0, GAP_SIGMA_PX / 1.0, 1.0) == pytest.approx(5.0)
    assert fuse_with_prediction(10.0, 0.0, 0.01, 1.0) < 0.03 * 10.0
    assert fuse_with_prediction(10.0, 0.0, -1.0, 1.0) > 0.96 * 10.0
    assert fuse_with_prediction(10.0, 0.0, float("nan"), 1.0) == 10.0
    # a fast line (its prediction uncertain by its last move, 8 px) keeps even a shallow crossing
    assert fuse_with_prediction(10.0, 0.0, 0.2, 8.0) > 0.98 * 10.0


def test_mouth_seed_lies_in_the_liquid_beyond_the_wet_zone():
    """A U-shaped wet face (a cup) holding liquid that rises into a ball above its mouth: the seed is
    half a chord above the middle of the chord between the contact lines, inside the ball; where the
    mouth opens onto the air it is None."""
    from pipeline.track.contact import mouth_seed
    from pipeline.track.strip import arc_length
    th = np.linspace(np.pi * 0.1, np.pi * 0.9, 161)
    nodes = np.column_stack([100 + 30 * np.cos(th), 100 + 30 * np.sin(th)])   # the cup, opening upwards
    s = arc_length(nodes)
    face = nodes.copy()
    F = np.zeros((200, 200), np.float32)
    yy, xx = np.mgrid[0:200, 0:200]
    F[np.hypot(xx - 100, yy - 80) < 25] = 1.0          # the ball above the mouth (y = 100 + 30 sin 0.1 pi)
    p = mouth_seed(F, nodes, face, s, (s[0], s[-1]), 0.5)
    chord = 2 * 30 * np.cos(0.1 * np.pi)
    assert p is not None
    assert p[0] == pytest.approx(100.0, abs=1e-6)
    assert p[1] == pytest.approx(100 + 30 * np.sin(0.1 * np.pi) - 0.5 * chord, abs=1e-6)
    assert mouth_seed(np.zeros_like(F), nodes, face, s, (s[0], s[-1]), 0.5) is None


def test_stuck_sensor_column_found_and_repaired_but_no_line_of_the_image():
    """A sensor column stuck bright (or dark) through a rendered first frame (drop, strip, dust, 2 %
    noise) is found and replaced by the mean of its neighbours, every other pixel left as it was;
    the image's own vertical structures are not taken for one: a sharp step, a dark bar three
    pixels wide, a column stuck over only half the frame, and the clean frames (the fold's too)
    have none."""
    from pipeline.bench.track import grid_point
    from pipeline.synth import render_frames
    from pipeline.track.image import StuckPixels
    sc, op = grid_point("reflective + dust + vignetting", "fold-encapsulated", 3)
    frames = list(render_frames(sc, op, seed=3))
    clean = np.asarray(frames[0])     # the first frame, where the tracker looks for them
    assert all(StuckPixels(np.asarray(f), op.full_scale).line_cols.size == 0 for f in frames[::10])
    for value in (op.full_scale, 0):
        bad = clean.copy()
        bad[:, 250] = value
        sp = StuckPixels(bad, op.full_scale)
        assert sp.line_cols.tolist() == [250]
        fixed = sp(bad)
        assert np.array_equal(np.delete(fixed, 250, axis=1), np.delete(bad, 250, axis=1))
        expect = 0.5 * (bad[:, 249].astype(float) + bad[:, 251])
        assert np.max(np.abs(fixed[:, 250] - expect)) <= 1.0
    scene = clean.copy()
    scene[:, 60:] = np.minimum(scene[:, 60:].astype(int) + 40, op.full_scale).astype(scene.dtype)   # a step
    scene[:, 120:123] = 0                                                                            # a bar
    half = scene.copy()
    half[: scene.shape[0] // 2, 300] = op.full_scale                                                  # half a column
    assert StuckPixels(scene, op.full_scale).line_cols.size == 0
    assert StuckPixels(half, op.full_scale).line_cols.size == 0


def test_stuck_pixels_found_and_repaired_without_touching_the_image():
    """Hot pixels (saturated single pixels) scattered over a rendered frame (drop, strip, dust, 2 %
    noise): those that stand out of a flat neighbourhood are found, none elsewhere (the blurred edges
    of the strip, the drop and the dust are never a single pixel), the repair puts the neighbours'
    median there and leaves every other pixel as it was; a clean frame has none."""
    from pipeline.bench.track import grid_point
    from pipeline.synth import render_frames
    from pipeline.track.image import StuckPixels
    sc, op = grid_point("reflective + dust + vignetting", "fold-encapsulated", 3)
    frames = list(render_frames(sc, op, seed=3))
    clean = np.asarray(frames[len(frames) // 2])
    assert len(StuckPixels(clean, op.full_scale)) == 0
    rng = np.random.default_rng(1)
    h, w = clean.shape
    ys, xs = rng.integers(1, h - 1, 300), rng.integers(1, w - 1, 300)
    hot = clean.copy()
    hot[ys, xs] = op.full_scale
    sp = StuckPixels(hot, op.full_scale)
    found = set(zip(sp.rows.tolist(), sp.cols.tolist()))
    injected = set(zip(ys.tolist(), xs.tolist()))
    assert found <= injected and len(found) > 150
    fixed = sp(hot)
    # every lone hot pixel on a dark, flat neighbourhood (the drop, the strip, the support) is found:
    # not one beside another, nor one on a steep edge (its neighbours spread over 10 % of the range)
    on_dark = [(r, c) for r, c in zip(ys, xs) if clean[r, c] < 0.5 * op.full_scale
               and np.ptp(clean[r - 1:r + 2, c - 1:c + 2]) < 0.1 * op.full_scale
               and not any((r + dy, c + dx) in injected for dy in (-1, 0, 1) for dx in (-1, 0, 1) if dy or dx)]
    assert len(on_dark) > 50 and all((r, c) in found for r, c in on_dark)
    r, c = np.array(on_dark).T
    assert np.max(np.abs(fixed[r, c].astype(float) - clean[r, c])) < 0.2 * op.full_scale
    untouched = np.ones_like(clean, bool)
    untouched[sp.rows, sp.cols] = False
    assert np.array_equal(fixed[untouched], hot[untouched])


def test_overlay_bands_only_for_a_drawn_bar(real_data):
    """A bar is a band of 6 or more rows at the top or bottom, black (or white) over 30 % or more of
    each row: a 14-row bar with text is found; two black rows at a sensor's edge, a saturated
    background reaching over 15 % of the height, and real 12-bit frames are not."""
    import cv2

    from pipeline.io import open_recording
    from pipeline.track.image import overlay_bands
    rng = np.random.default_rng(0)
    img = np.clip(rng.normal(200, 5, (192, 384)), 0, 255).astype(np.uint8)
    bar = img.copy()
    bar[-14:] = 0
    cv2.putText(bar, "Frame 00012  10000 fps  1/20000 s", (4, 189), cv2.FONT_HERSHEY_PLAIN, 0.8, 255, 1)
    assert overlay_bands(bar, 255) == (0, 14)
    edge = img.copy()
    edge[:2] = 0
    assert overlay_bands(edge, 255) == (0, 0)
    sat = img.copy()
    sat[:60] = 255
    assert overlay_bands(sat, 255) == (0, 0)
    assert overlay_bands(img, 255) == (0, 0)
    for name in ("ball_12bit.mraw", "beam.mraw", "cine_781.cine"):
        with open_recording(real_data / name) as rec:
            assert overlay_bands(rec.get_frame(0), (1 << rec.bit_depth) - 1) == (0, 0), name


def test_rays_see_only_what_touches_the_strip():
    """A liquid disc on a strip band with a bright spot inside it and a smaller disc 12 px above it
    (a satellite droplet): attached_only lowers the satellite below the level and leaves the liquid,
    its spot and the background as they are; the rays from inside the liquid then find its circle
    on every ray that leaves it upwards (with the satellite, those rays took its far edge)."""
    from scipy.ndimage import gaussian_filter

    from pipeline.track.contact import attached_only, outline_rays, strip_band
    yy, xx = np.mgrid[0:240, 0:300].astype(float)
    liquid = np.hypot(xx - 150, yy - 140) < 40
    spot = np.hypot(xx - 150, yy - 140) < 10
    sat = np.hypot(xx - 150, yy - 72) < 16
    F = gaussian_filter((liquid & ~spot | sat).astype(float), 1.0).astype(np.float32)
    nodes = np.column_stack([np.linspace(60, 240, 91), np.full(91, 182.0)])
    band = strip_band(F.shape, nodes, np.ones(91, bool), 2.0, window=(150.0, 140.0, 110.0))
    out = attached_only(F, band, 0.5)
    assert out[72, 150] < 0.5 <= F[72, 150]                         # the satellite lowered
    assert np.array_equal(out[100:, :], F[100:, :])                # the liquid, its spot, the band kept
    assert attached_only(out, band, 0.5) is out                     # nothing apart any more
    up = lambda p: p[p[:, 1] < 130]
    r_with = np.hypot(*(up(outline_rays(F, (150.0, 140.0), 40.0, 0.5, band, reach=110.0)) - [150, 140]).T)
    r_clean = np.hypot(*(up(outline_rays(out, (150.0, 140.0), 40.0, 0.5, band, reach=110.0)) - [150, 140]).T)
    assert np.max(np.abs(r_clean - 40.0)) < 0.6                     # (a disc drawn on whole pixels)
    assert np.max(r_with) > 60.0                                    # the satellite's far side


def test_strip_band_window_is_the_full_band_there_and_rays_agree():
    """The strip band drawn only around the rays' seed (strip_band's window, a Band) holds the full
    frame's band pixel for pixel inside its square, and the rays find the same points with either; a
    window too small for the rays would miss the band beyond it (the rays then run on: more points)."""
    from scipy.ndimage import gaussian_filter

    from pipeline.track.contact import Band, outline_rays, ray_reach, strip_band

    yy, xx = np.mgrid[0:220, 0:300].astype(float)
    F = gaussian_filter((np.hypot(xx - 150.3, yy - 100.6) < 40.0).astype(float), 1.0).astype(np.float32)
    t = np.linspace(0.0, 1.0, 80)
    nodes = np.column_stack([20 + 260 * t, 128.0 + 6 * np.sin(3 * t)])   # a strip across the disc's lower part
    inc = np.ones(len(nodes), bool)
    full = strip_band(F.shape, nodes, inc, 2.0)
    r = ray_reach(40.0)
    win = strip_band(F.shape, nodes, inc, 2.0, window=(150.0, 100.0, r))
    assert isinstance(win, Band) and win.mask.shape[0] < F.shape[0] and win.mask.any()
    h, w = win.mask.shape
    assert np.array_equal(win.mask, full[win.y0:win.y0 + h, win.x0:win.x0 + w])
    a = outline_rays(F, (150.0, 100.0), 40.0, 0.5, full)
    b = outline_rays(F, (150.0, 100.0), 40.0, 0.5, win)
    assert 40 < len(a) < 128 and np.array_equal(a, b)
    small = strip_band(F.shape, nodes, inc, 2.0, window=(150.0, 100.0, 20.0))
    assert len(outline_rays(F, (150.0, 100.0), 40.0, 0.5, small)) > len(a)


@pytest.mark.parametrize("optics", [dict(spot_size=0.6, spot_level=0.9), dict(), dict(lighting="frontlit")])
def test_drop_radius_under_a_large_soft_refraction_spot(optics):
    """A backlit drop with a refraction spot of sigma 0.6 R at 0.9 of the background (a diffuse
    backlight) is lighter towards its centre all the way to its rim.  The rim level was the median
    over 0.7 to 0.95 R, lighter than the rim itself, and R came out +0.64 % large; the darkest radial
    level just inside the outline keeps R within 0.2 % (the default spot and front light, whose drop
    is darker towards its centre, too).  At sigma 0.7 R: +0.78 % before, +0.21 % now."""
    from pipeline.synth import Optics, Scenario
    from pipeline.synth.render import Renderer
    from pipeline.synth import truth_frames

    sc = Scenario(n_frames=12, width_px=384, height_px=192, strip_length_mm=6.0, drop_radius_mm=0.7,
                  impact_frame=10.4)
    op = Optics(noise=0.02, **optics)
    rd = Renderer(sc, op, seed=5)
    tf = truth_frames(sc).set_index("frame")
    r_true = sc.drop_radius_mm / sc.mm_per_px
    errs = []
    for k in (2, 4, 6, 8):
        img = rd.frame(k)
        f = make_normalizer(img, op.full_scale, feature_px=0.6 * min(img.shape))(img)
        x, y = rd.to_px(np.array([[tf.drop_x_mm[k], tf.drop_z_mm[k]]]))[0]
        c = fit_drop(f, (x + 1.0, y - 1.0, 0.95 * r_true))
        errs.append(c.r / r_true - 1.0)
    assert np.max(np.abs(errs)) < 0.002


def test_a_drop_seen_as_a_bright_rim_is_found():
    """Front light on a clear drop before a black background: a bright rim around a body as dark as the
    background.  The ring fills a fifth of its bounding box and had been passed over as not compact
    (no drop found, or a highlight taken for it); its enclosed body is filled now."""
    h, w = 200, 300
    yy, xx = np.mgrid[0:h, 0:w].astype(float)
    d = np.hypot(xx - 140.3, yy - 90.7)
    f = np.where((d <= 30.0) & (d >= 28.5), 0.7, 0.0) + np.where(d < 28.5, 0.05, 0.0)
    f = (f + np.random.default_rng(0).normal(0, 0.02, f.shape)).astype(np.float32)
    allowed = np.ones((h, w), bool)
    g = rough_drop(f, allowed)
    assert g is not None
    x, y, r = g
    assert abs(x - 140.3) < 1.0 and abs(y - 90.7) < 1.0 and abs(r / 30.0 - 1) < 0.1
    c = fit_drop(f, g)
    assert c is not None and abs(c.r / 30.0 - 1) < 0.02 and np.hypot(c.x - 140.3, c.y - 90.7) < 0.3


def test_rim_level_is_not_biased_up_by_noise():
    """The drop's rim level is the largest of the rays' median levels over radii just inside the
    outline; the largest of ~18 noisy medians is biased up by the noise, which pulls the half-way
    crossing in (front light with noise 4 %: R -0.20 to -0.22 %).  Each median averaged over 1 px of
    radius first: on a disc at level 1 (blurred 0.8 px) with noise 0.1, the rim level over 20 noise
    draws is within 0.006 of 1 (0.0087 without the averaging, 0.0040 with it)."""
    from scipy.ndimage import gaussian_filter
    from pipeline.track.drop import ray_edges
    rng = np.random.default_rng(0)
    yy, xx = np.mgrid[0:200, 0:300]
    base = gaussian_filter((np.hypot(xx - 150.3, yy - 100.2) < 35.0).astype(float), 0.8)
    rims = [ray_edges((base + rng.normal(0, 0.1, base.shape)).astype(np.float32), 150.3, 100.2, 35.0, 128,
                      0.25)[3] for _ in range(20)]
    assert abs(np.mean(rims) - 1.0) < 0.006


@pytest.mark.parametrize("rim_px,sigma", [(2.0, 0.7), (3.0, 0.9)])
def test_steepest_fall_of_a_blurred_narrow_rim_is_its_edge(rim_px, sigma):
    """A narrow bright rim (level 1, rim_px wide) over a dim body (0.25), blurred (Gaussian sigma):
    the blur lowers its peak, so the half-way crossing of the peak lies outside the edge; the
    steepest point of the fall lies within 0.05 px of the edge over sub-sample phases (0.045 px
    for a 2 px rim at sigma 0.7, 0.015 px for 3 px at 0.9), under 0.4 of the crossing's 0.09-0.12
    px outside it.  A plain blurred step: both at the edge."""
    from scipy.special import ndtr
    from pipeline.track.image import steepest_fall
    step = 0.25
    for phase in np.linspace(0.0, step, 5, endpoint=False):
        radii = np.arange(20.0, 40.0, step) + phase
        edge = 30.0
        rim = (ndtr((edge - radii) / sigma) - ndtr((edge - rim_px - radii) / sigma)
               + 0.25 * ndtr((edge - rim_px - radii) / sigma))
        step_edge = ndtr((edge - radii) / sigma)
        for prof, narrow in ((rim, True), (step_edge, False)):
            mid = 0.5 * prof.max()
            jb = int(np.flatnonzero((prof[:-1] >= mid) & (prof[1:] < mid))[-1])
            r0 = radii[jb] + (prof[jb] - mid) / (prof[jb] - prof[jb + 1]) * step
            r1 = steepest_fall(prof.astype(np.float32), radii, jb, r0, step)
            if narrow:
                assert r0 - edge > 0.09
                assert abs(r1 - edge) < min(0.05, 0.4 * (r0 - edge))
            else:
                assert abs(r0 - edge) < 0.002 and abs(r1 - edge) < 0.002
