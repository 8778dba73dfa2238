"""The strip centreline: rest detection and tracking through a fold (pipeline.track.strip)."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.ndimage import gaussian_filter
from scipy.spatial import cKDTree

from pipeline.track import artificial as art
from pipeline.track.image import make_normalizer
from pipeline.track.strip import (StripState, arc_length, bridge_hidden, doubling_back, lost_end_nodes,
                                  measure_rest, mirrored_thickness, reacquire_end, resample, resting_thickness,
                                  self_touching, strip_over_mirror, support_surface_beside, update_strip)

H, W = 256, 512


def folded(length, x0, y0, rc, angle, n=2001):
    """A strip of given length: an arc of radius rc (total turn 2*angle) between straight arms."""
    s = np.linspace(0, length, n)
    sc = length / 2
    th = np.where(np.abs(s - sc) < rc * angle, (s - sc) / rc, np.sign(s - sc) * angle)
    ds = s[1] - s[0]
    x = np.concatenate([[0], np.cumsum(np.cos(th[:-1]) * ds)])
    z = np.concatenate([[0], np.cumsum(np.sin(th[:-1]) * ds)])
    x, z = x - x[n // 2], z - z[n // 2]
    return np.column_stack([x0 + x, y0 - z])


def test_rest_detection_subpixel_row_ends_and_thickness():
    rng = np.random.default_rng(0)
    y0, x_left, length, h = 180.37, 81.6, 330.0, 4.0
    strip = np.array([[x_left, y0], [x_left + length, y0]])
    img = art.to_uint8(art.render((H, W), strip, h, (250, 70, 30), rng=rng, vignetting=0.3))
    f = make_normalizer(img, 255)(img)
    st = measure_rest(f)
    assert st is not None
    assert np.all(np.abs(st.nodes[:, 1] - y0) < 0.1)
    assert abs(st.nodes[0, 0] - x_left) < 0.3 and abs(st.nodes[-1, 0] - (x_left + length)) < 0.3
    assert abs(st.thickness - h) < 0.3 and st.thickness_clean


@pytest.mark.parametrize("vignetting", [0.0, 0.4])
def test_front_light_feature_map_does_not_depend_on_vignetting(vignetting):
    """Front light, the background lit by the same lamp (level 0.08 of the range): vignetting scales
    features and background alike.  The strip's feature level along its length stays within 5 % of
    its median (with F = 1 - (1 - raw) / B it fell by 18 % towards the strip's ends, which were then
    found 20-30 px short: 25 px worst-frame centreline on the robustness grid), and without
    vignetting the map is that one's within 0.03."""
    from pipeline.synth import Optics, Scenario
    from pipeline.synth.render import Renderer
    from pipeline.track.image import Normalizer
    sc = Scenario(strip_row_px=170.3)
    op = Optics(noise=0.0, lighting="frontlit", vignetting=vignetting)
    img = Renderer(sc, op, seed=2).frame(0)
    norm = make_normalizer(img, op.full_scale, feature_px=0.6 * min(img.shape))
    assert norm.invert and norm.lit_background
    f = norm(img)
    x0, row = sc.origin_px
    cols = np.arange(int(x0) + 6, int(x0 + sc.strip_length_mm / sc.mm_per_px) - 6)
    level = f[int(round(row)), cols]
    assert np.max(np.abs(level / np.median(level) - 1)) < 0.05
    unlit = Normalizer(norm.full_scale, True, norm.background)(img)
    if vignetting == 0.0:
        assert np.max(np.abs(f - unlit)) < 0.03
    else:
        ref = unlit[int(round(row)), cols]
        assert np.max(np.abs(ref / np.median(ref) - 1)) > 0.15    # the case this is about


def test_no_strip_found():
    rng = np.random.default_rng(1)
    img = art.to_uint8(art.render((H, W), None, 4.0, (250, 70, 30), rng=rng))
    f = make_normalizer(img, 255)(img)
    assert measure_rest(f) is None


def test_tracking_through_a_fold_with_the_drop_attached():
    """Centreline within 0.5 px RMS (in arc length too) and length within 1 % while the strip folds."""
    rng = np.random.default_rng(2)
    length, h, rc, xc, y0 = 300.0, 3.0, 40.0, 256.3, 200.0
    img = art.to_uint8(art.render((H, W), folded(length, xc, y0, rc, 0.0), h, None, rng=rng))
    norm = make_normalizer(img, 255)
    st = measure_rest(norm(img))
    st = StripState(resample(st.nodes, 151), st.thickness, st.level, st.length, rest_length=length)
    worst = 0.0
    for angle in np.linspace(0.03, 2.0, 30):
        pts = folded(length, xc, y0, rc, angle)
        img = art.to_uint8(art.render((H, W), pts, h, (xc, y0 - rc, rc - 1.0), rng=rng, support_y=y0 + h / 2))
        st = update_strip(norm(img), st, search=6.0)
        fine = resample(pts, 20000)
        s_true = np.linspace(0, length, st.nodes.shape[0])
        sf = arc_length(fine)
        truth = np.column_stack([np.interp(s_true, sf, fine[:, 0]), np.interp(s_true, sf, fine[:, 1])])
        rms = np.sqrt(np.mean(np.sum((st.nodes - truth) ** 2, axis=1)))
        worst = max(worst, rms)
        assert abs(st.length / length - 1) < 0.01
        d, _ = cKDTree(fine).query(st.nodes)
        assert np.sqrt(np.mean(d ** 2)) < 0.5
    assert worst < 0.5


def test_rest_on_a_shiny_support_with_the_known_thickness():
    """Strip and its mirror image form one band 2 h thick: with h known, the strip is its upper half."""
    from pipeline.synth import Optics, Scenario
    from pipeline.synth.render import Renderer
    sc = Scenario(strip_row_px=170.3)
    op = Optics(support="reflective", noise=0.02)
    img = Renderer(sc, op, seed=2).frame(0)
    f = make_normalizer(img, op.full_scale, feature_px=0.6 * min(img.shape))(img)
    h = sc.strip_thickness_mm / sc.mm_per_px
    st = measure_rest(f, thickness_hint=h)
    assert st is not None and st.thickness == pytest.approx(h)
    assert np.all(np.abs(st.nodes[:, 1] - sc.origin_px[1]) < 0.15)
    assert abs(st.nodes[0, 0] - sc.origin_px[0]) < 0.3


def _first_frame(**optics):
    from pipeline.synth import Optics, Scenario
    from pipeline.synth.render import Renderer
    sc = Scenario(strip_row_px=170.3)
    op = Optics(noise=0.02, **optics)
    img = Renderer(sc, op, seed=2).frame(0)
    return sc, make_normalizer(img, op.full_scale, feature_px=0.6 * min(img.shape))(img)


@pytest.mark.parametrize("reflectivity", [0.3, 0.6, 0.9, 0.95])
def test_shiny_support_found_without_the_thickness(reflectivity):
    """Without strip_thickness_mm, a strip on a mirror and its reflection are one band 1.6-1.9 h thick
    (at reflectance 0.95 the support beside the strip is 0.03 of the range below the background),
    its centre at the support's surface (what the tracker took for the strip, and lost once it
    lifted).  The support's surface seen beside the strip lies inside the band, so the band is the
    strip over its mirror image: the thickness from the band's top down to that surface is h within
    0.1 px (0.2 px at 0.95), and the strip that thickness above the surface is the truth's rest line within 0.15 px."""
    sc, f = _first_frame(support="reflective", reflectivity=reflectivity)
    h = sc.strip_thickness_mm / sc.mm_per_px
    rest = measure_rest(f)
    assert rest.thickness > 1.5 * h                       # the double band this is about
    surface = sc.origin_px[1] + 0.5 * h                   # the strip's lower face
    off = support_surface_beside(f, rest)
    assert off is not None and np.polyval(np.polyfit(rest.nodes[:, 0], rest.nodes[:, 1], 1), 100.0) + off \
        == pytest.approx(surface, abs=0.15)
    t = mirrored_thickness(f, rest)
    # (the surface's crossing on a step of 0.03 of the range, at 0.95, within 0.2 px)
    assert t == pytest.approx(h, abs=0.1 if reflectivity <= 0.9 else 0.2)
    # the strip from the band: its lower face on the surface, between the band's ends
    st = strip_over_mirror(f, rest, t)
    assert np.all(np.abs(st.nodes[:, 1] - sc.origin_px[1]) < 0.15)
    assert abs(st.nodes[0, 0] - sc.origin_px[0]) < 0.3 and abs(st.length - sc.strip_length_mm / sc.mm_per_px) < 0.6
    assert st.level > 0.7 and not st.thickness_clean


@pytest.mark.parametrize("optics", [dict(), dict(support_level=0.5), dict(support_level=0.7),
                                    dict(lighting="frontlit"), dict(support="none"), dict(support_level=0.2)])
def test_no_mirror_on_a_matte_support(optics):
    """On a matte support (grey levels 0.2-0.7 of the range, front light, no support) the band found is
    the strip alone: where a support is seen beside the strip its surface is the strip's lower face
    (within 0.15 px), and no mirror image is claimed."""
    sc, f = _first_frame(**optics)
    h = sc.strip_thickness_mm / sc.mm_per_px
    rest = measure_rest(f)
    assert abs(rest.thickness - h) < 0.4
    off = support_surface_beside(f, rest)
    if optics.get("support") == "none":
        assert off is None
    elif off is not None:
        assert off == pytest.approx(0.5 * h, abs=0.15)
    else:   # only a support nearly as dark as the strip may go unmeasured
        assert optics.get("support_level") == 0.2
    assert mirrored_thickness(f, rest) is None


@pytest.mark.parametrize("defocus", [0.0, 1.2, 1.5])
def test_resting_strip_placed_from_the_support_surface(defocus):
    """A strip on a grey support, its thickness not given: under a 1.2 px defocus the band's lower edge
    (the crossing between the strip's level and the support's) moves down, the band is 4.32 px wide and
    its centre 0.17 px low.  The surface seen beside the strip is at the band's foot, so the strip rests
    on it: its thickness from the upper edge down to the surface is h within 0.2 px, and the rest line
    half of that under the upper edge is the truth's within 0.1 px (0.02 px; 0.07 px in focus, where
    the band gives 0.06 px; at a 1.5 px defocus the band is 4.64 px wide, 0.32 px low, and the strip's
    level within 0.14 of the support's: 0.03 px).  No resting thickness on a mirror
    (the surface inside the band) or without a support."""
    sc, f = _first_frame(defocus_px=defocus)
    h = sc.strip_thickness_mm / sc.mm_per_px
    rest = measure_rest(f)
    t = resting_thickness(f, rest)
    assert t == pytest.approx(h, abs=0.2)
    st = measure_rest(f, thickness_hint=t)
    assert np.all(np.abs(st.nodes[:, 1] - sc.origin_px[1]) < 0.1)
    if defocus:
        assert np.median(rest.nodes[:, 1]) - sc.origin_px[1] > 0.1       # the band's centre, low
    for optics in (dict(support="reflective"), dict(support="none")):
        _, g = _first_frame(**optics)
        assert resting_thickness(g, measure_rest(g)) is None


def test_strip_stays_on_a_shiny_support_under_the_drop():
    """Flat strip on a mirror, the drop landing: strip, drop and their reflections leave no edge under
    the wet zone; the strip stays on its support (within 0.3 px) rather than follow the drop."""
    from pipeline.synth import Optics, Scenario, render_frames, truth_centerline
    sc = Scenario(n_frames=16, width_px=320, height_px=160, strip_length_mm=5.0, drop_radius_mm=0.6,
                  spreading_max_mm=1.5, impact_frame=6.4)
    op = Optics(support="reflective", noise=0.02)
    frames = list(render_frames(sc, op, seed=4))
    norm = make_normalizer(frames[0], op.full_scale, feature_px=0.6 * min(frames[0].shape))
    h = sc.strip_thickness_mm / sc.mm_per_px
    rest = measure_rest(norm(frames[0]), thickness_hint=h)
    a, b = np.polyfit(rest.nodes[:, 0], rest.nodes[:, 1], 1)
    noise = float(1.4826 * np.median(np.abs(np.diff(norm(frames[0])[::2, ::2], axis=1))) / np.sqrt(2.0))
    st = StripState(nodes=resample(rest.nodes, 126), thickness=rest.thickness, level=rest.level,
                    length=rest.length, thickness_clean=rest.thickness_clean, rest_length=rest.length)
    tc = truth_centerline(sc)
    col0, row0 = sc.origin_px
    L = rest.length
    for k in range(1, sc.n_frames):
        s_mid = 0.5 * L
        wet = (s_mid - 0.6 * h * (k - 6), s_mid + 0.6 * h * (k - 6)) if k > 7 else None
        st = update_strip(norm(frames[k]), st, 6.0, 2, 1.0, wet=wet, floor=(a, b + 0.05), noise=noise)
        g = tc[tc.frame == k]
        yt = row0 - g.z_mm.to_numpy() / sc.mm_per_px
        xt = col0 + g.x_mm.to_numpy() / sc.mm_per_px
        y = np.interp(xt, st.nodes[:, 0], st.nodes[:, 1])
        inner = (xt > xt[0] + 3) & (xt < xt[-1] - 3)
        assert np.max(np.abs(y - yt)[inner]) < 0.3, k


def _blurred(fine: np.ndarray, k: int, sigma: float, noise: float, seed: int) -> np.ndarray:
    """Area-average a k-times supersampled map to pixels, blur (sigma px), add seeded noise."""
    from scipy.ndimage import gaussian_filter
    h, w = fine.shape[0] // k, fine.shape[1] // k
    img = fine.reshape(h, k, w, k).mean(axis=(1, 3))
    img = gaussian_filter(img, sigma)
    return (img + np.random.default_rng(seed).normal(0.0, noise, img.shape)).astype(np.float32)


@pytest.mark.parametrize("gap", [0.0, 2.5, 4.0])
def test_gap_lift_under_the_drop_on_a_defocused_grey_support(gap):
    """Strip (4 px, level 0.8) under the drop (0.85) above a grey support (0.6), lifted by a bright gap
    of ``gap`` px, blurred 1.5 px: resting on it (no gap) gives no lift; lifted, the centre offset from
    its rest line is found within 0.2 px RMS, 0.4 px at any node (the lower edge half-way between the gap's background level and
    the strip's local level)."""
    from pipeline.track.strip import gap_lift
    k = 8
    yy = (np.arange(60 * k) + 0.5) / k - 0.5          # pixel-centre coordinates of the fine grid
    top_support, h = 40.0 - 0.5, 4.0
    low = top_support - gap                               # strip's lower edge
    col = np.where(yy >= top_support, 0.6, np.where(yy >= low, 0.0, np.where(yy >= low - h, 0.8, 0.85)))
    fine = np.repeat(col[:, None], 40 * k, axis=1)
    F = _blurred(fine, k, 1.5, 0.01, seed=int(10 * gap))
    rest_y = top_support - 0.5 * h
    nodes = np.column_stack([np.arange(10.0, 30.0), np.full(20, rest_y)])
    normals = np.tile([0.0, -1.0], (20, 1))
    off = gap_lift(F, nodes, normals, 0.5 * h, 0.8, 6.0, 0.01)
    if gap == 0.0:
        assert np.isnan(off).all()
    else:
        assert np.isfinite(off).all()
        assert np.sqrt(np.mean((off - gap) ** 2)) < 0.2 and np.max(np.abs(off - gap)) < 0.4, off


def test_end_of_a_defocused_strip_at_the_half_way_of_the_local_level():
    """A thin strip (3 px, level 0.8) ending at column 60.3, blurred 1.5 px: its blurred level is below
    0.8, so the half-way of 0.8 would put the end inside; with the level measured inside the end the
    end is within 0.15 px of the truth (both ends, given the chain's end nodes 2 px short)."""
    from pipeline.track.strip import find_ends
    k = 8
    yy = (np.arange(60 * k) + 0.5) / k - 0.5
    xx = (np.arange(120 * k) + 0.5) / k - 0.5
    x0, x1, yc = 20.6, 60.3, 30.2
    fine = 0.8 * ((np.abs(yy - yc) < 1.5)[:, None] & ((xx > x0) & (xx < x1))[None, :])
    F = _blurred(fine.astype(float), k, 1.5, 0.005, seed=1)
    nodes = np.column_stack([np.linspace(x0 + 2, x1 - 2, 30), np.full(30, yc)])
    el, er = find_ends(F, nodes, 0.8, 6.0)
    assert abs(el - 2.0) < 0.15 and abs(er - 2.0) < 0.15, (el, er)


def _on_a_mirror(lift: float, h: float = 4.0, blur: float = 1.0, seed: int = 0):
    """Strip (h px, level 0.85) lifted ``lift`` px off a shiny support (surface at row 39.5) that shows
    it mirrored (0.9) on its own level (0.4, the reflected background), blurred: (F, rest row, surface)."""
    k = 8
    yy = (np.arange(60 * k) + 0.5) / k - 0.5
    surf = 40.0 - 0.5
    low = surf - lift
    col = np.where(yy < low - h, 0.0, np.where(yy < low, 0.85, np.where(yy < surf, 0.0, 0.4)))
    col = np.where((yy >= surf + lift) & (yy < surf + lift + h), 0.9, col)
    fine = np.repeat(col[:, None], 40 * k, axis=1)
    return _blurred(fine, k, blur, 0.01, seed), surf - 0.5 * h, surf


def test_core_search_stays_above_a_shiny_support():
    """The strip lifted 3 px in one frame, its prediction still on the rest line (in the gap between
    the strip and its mirror image): the core search kept above the support finds the strip, its upper
    edge within 0.15 px and its centre within 0.45 px (the lower edge's outer level, 2.5-5 px under the
    core, takes in the support in this one round); searched on the whole profile it would take the as
    dark mirror image."""
    from pipeline.track.strip import edges_along_normals
    F, rest_y, _ = _on_a_mirror(3.0)
    nodes = np.column_stack([np.arange(10.0, 30.0), np.full(20, rest_y)])
    normals = np.tile([0.0, -1.0], (20, 1))
    top, bot, *_ = edges_along_normals(F, nodes, normals, 2.0, 0.85, 6.0, floor=(0.0, rest_y + 0.05))
    assert np.all(np.abs(top - 5.0) < 0.15) and np.all(np.abs(0.5 * (top + bot) - 3.0) < 0.45), (top, bot)
    top, bot, *_ = edges_along_normals(F, nodes, normals, 2.0, 0.85, 6.0)
    assert np.all(0.5 * (top + bot) < 0.0)


@pytest.mark.parametrize("lift", [0.0, 0.3, 1.5, 2.5])
def test_gap_lift_over_a_mirror_counts_only_a_resolved_gap(lift):
    """Over a shiny support the gap to the mirror image is twice the lift: a lift of a fraction of a
    pixel already dips, and the blurred-dip crossing would lift the node by up to h/4.  With
    ``resolved`` only a gap whose dip falls below half the strip's level counts: resting or barely
    lifted, no lift (within 0.35 px of the truth either way); lifted, found within 0.45 px (a little
    low where the blurred dip does not reach the background level whose half-way is taken)."""
    from pipeline.track.strip import gap_lift
    F, rest_y, _ = _on_a_mirror(lift, seed=int(10 * lift))
    nodes = np.column_stack([np.arange(10.0, 30.0), np.full(20, rest_y)])
    normals = np.tile([0.0, -1.0], (20, 1))
    off = gap_lift(F, nodes, normals, 2.0, 0.85, 6.0, 0.01, resolved=np.ones(20, bool))
    if lift < 1.0:
        assert np.all(np.abs(np.nan_to_num(off, nan=0.0) - lift) < 0.35), off
    else:
        assert np.isfinite(off).all() and np.max(np.abs(off - lift)) < 0.45, off


def test_tip_nodes_put_on_the_observed_axis():
    """The tip nodes (no profile of their own) keep the prediction's shape; where the nodes inward of a
    tip have both edges clean and the prediction was capped there (bent), they are put on the straight
    line through those nodes, so that the end is searched along the strip, not out of its side."""
    from pipeline.track.strip import _tips_on_axis

    s = np.arange(20) * 2.0
    d = np.array([np.cos(0.6), np.sin(0.6)])
    nodes = s[:, None] * d[None, :]
    bent = nodes.copy()
    bent[:2] += [[3.0, -2.0], [1.5, -1.0]]   # left tip bent off the axis
    bent[-2:] += [[0.5, 2.0], [1.0, 4.0]]     # right tip bent off the axis
    paired = np.ones(20, bool)
    out = _tips_on_axis(bent, paired, 2, 6)
    assert np.allclose(out, nodes, atol=1e-9)
    # an end whose inward nodes are not all seen with both edges (on the drop's outline) is left alone
    paired[15] = False
    out = _tips_on_axis(bent, paired, 2, 6)
    assert np.allclose(out[:2], nodes[:2], atol=1e-9) and np.allclose(out[-2:], bent[-2:])
    # an end whose prediction was not capped is not bent by it: left alone
    capped = np.zeros(20, bool)
    capped[0] = True
    out = _tips_on_axis(bent, np.ones(20, bool), 2, 6, capped)
    assert np.allclose(out[:2], nodes[:2], atol=1e-9) and np.allclose(out[-2:], bent[-2:])


def test_end_inside_a_dark_silhouette_is_not_pushed_out():
    """Beyond an end that stands inside the drop's dark silhouette the next crossing is the silhouette's
    outline: the end is not extended to it."""
    from pipeline.track.strip import find_ends

    F = np.zeros((60, 120), np.float32)
    F[28:33, 20:70] = 0.8          # the strip, ending at x = 70
    F[10:50, 60:100] = 0.9         # a dark silhouette around and beyond its end
    nodes = np.column_stack([np.linspace(24, 66, 22), np.full(22, 30.0)])
    el, er = find_ends(F, nodes, 0.8, 6.0)
    assert er <= 0.0, er


@pytest.mark.parametrize("d, off", [(8.0, 2.0), (10.0, 1.0)])
def test_spread_edges_of_a_smeared_strip(d, off):
    """A strip 4 px thick (level 0.75) moving ``d`` px across itself during the exposure, blurred
    1.5 px: its profile is a plateau about 0.75 h / d high (0.4-0.5 of the level) and d wide.  The
    half-way of the level lies above it (no edges); with ``spread`` the edges are taken relative to the
    profile's own peak: their midpoint is the strip at mid-exposure (centre row 30.4, the nodes ``off``
    px from it: the edges are searched up to 2 h + 6 px from the smear's highest sample), within 0.2 px
    on average and 0.5 px in every profile, and their distance the one :func:`spread_width` expects from the peak
    within 1.5 px (the noise on the plateau moves the peak)."""
    from pipeline.track.strip import edges_along_normals, spread_width
    k, h, level = 8, 4.0, 0.75
    yy = (np.arange(60 * k) + 0.5) / k - 0.5
    yc = 30.4
    # the box of the strip (h) swept over d: a trapezoid, integral level x h
    col = np.zeros_like(yy)
    for t in np.linspace(-0.5, 0.5, 25):
        col += level * (np.abs(yy - (yc + t * d)) < 0.5 * h)
    fine = np.repeat((col / 25.0)[:, None], 40 * k, axis=1)
    F = _blurred(fine, k, 1.5, 0.01, seed=int(d))
    nodes = np.column_stack([np.arange(10.0, 30.0), np.full(20, yc - off)])
    normals = np.tile([0.0, -1.0], (20, 1))   # offsets along -y: the centre lies at -off
    top, bot, peak, *_ = edges_along_normals(F, nodes, normals, 0.5 * h, level, 6.0)
    assert not np.isfinite(top + bot).any()
    top, bot, peak, *_ = edges_along_normals(F, nodes, normals, 0.5 * h, level, 6.0, spread=True)
    assert np.isfinite(top + bot).all(), (top, bot)
    mid = 0.5 * (top + bot) + off
    assert abs(mid.mean()) < 0.2 and np.all(np.abs(mid) < 0.5), mid
    assert np.all(np.abs((top - bot) - spread_width(h, level, peak)) < 1.5), (top - bot, peak)
    assert np.all(np.abs((top - bot) - (d - 0.25 * h)) < 1.5), top - bot


def _arm(m=81, spacing=2.0, angle=0.3, radius=None):
    """Nodes along a straight arm (or an arc of ``radius``), from (100, 200)."""
    s = np.arange(m) * spacing
    if radius is None:
        th = np.full(m, angle)
        x = 100 + s * np.cos(angle)
        y = 200 - s * np.sin(angle)
    else:
        th = angle + s / radius
        x = 100 + radius * (np.sin(th) - np.sin(angle))
        y = 200 + radius * (np.cos(th) - np.cos(angle))
    return np.column_stack([x, y])


def test_bridge_puts_a_hidden_straight_stretch_back_on_the_arm():
    """An unobserved stretch of a straight dry arm, left where a lagging prediction put it (3 px off),
    is bridged onto the line through the observed parts (both tangents: the Hermite curve is the line);
    with one side the wet zone (no tangent imposed there) the parabola tangent to the other arm is
    the line too.  Observed nodes are not moved."""
    truth = _arm()
    nodes = truth.copy()
    hid = np.zeros(len(nodes), bool)
    hid[30:50] = True
    nodes[hid] += np.array([np.sin(0.3), np.cos(0.3)]) * 3.0
    observed = ~hid
    for dry in (np.ones(len(nodes), bool), np.arange(len(nodes)) < 52):
        out = bridge_hidden(nodes, observed, dry, span=6)
        assert np.max(np.hypot(*(out - truth).T)) < 1e-6
        assert np.array_equal(out[observed], nodes[observed])


def test_bridge_over_a_stray_observation_in_front_of_a_dark_drop():
    """A hidden stretch of a straight arm with two nodes "observed" amid it, pulled 6 px off (in
    front of a drop as dark as the strip: an edge of its refraction spot or outline): without
    ``islands`` the two nodes split the stretch and neither part is bridged (each lacks observed
    neighbours); with it the stretch is bridged onto the arm through them.  Three such nodes, or a
    pair next to the wet zone, are kept as observed."""
    truth = _arm()
    nodes = truth.copy()
    hid = np.zeros(len(nodes), bool)
    hid[28:52] = True
    off = np.array([np.sin(0.3), np.cos(0.3)])
    nodes[hid] += off * 3.0
    nodes[39:41] += off * 3.0
    observed = ~hid
    observed[39:41] = True
    dry = np.ones(len(nodes), bool)
    kept = bridge_hidden(nodes, observed, dry, span=6)
    assert np.array_equal(kept, nodes)
    out = bridge_hidden(nodes, observed, dry, span=6, islands=True)
    assert np.max(np.hypot(*(out - truth).T)) < 1e-6
    three = observed.copy()
    three[41] = True
    out3 = bridge_hidden(nodes, three, dry, span=6, islands=True)
    assert np.array_equal(out3[39:42], nodes[39:42])
    # the pair next to the wet zone (not dry on both sides) is not an island of the dry arm
    wet_next = dry.copy()
    wet_next[38] = False
    assert np.array_equal(bridge_hidden(nodes, observed, wet_next, span=6, islands=True)[39:41], nodes[39:41])


def test_bridge_follows_a_gently_curved_arm_and_leaves_short_or_open_runs():
    """On an arc of radius 400 px (a dry arm bent by its inertia) the Hermite bridge over 32 px stays
    within 0.12 px of it (the chord is 0.32 px off in the middle; the tangents, principal axes of 12 px
    of arm, lag the arc's by 0.015 rad).  A run shorter than ``min_run`` dry nodes, or one
    reaching the chain's end (no observed part beyond), is left to the interpolation."""
    truth = _arm(radius=400.0)
    nodes = truth.copy()
    nodes[30:45] += 2.0
    observed = np.ones(len(nodes), bool)
    observed[30:45] = False
    out = bridge_hidden(nodes, observed, np.ones(len(nodes), bool), span=6)
    arc_px = np.hypot(out[30:45, 0] - (100 - 400 * np.sin(0.3)), out[30:45, 1] - (200 - 400 * np.cos(0.3)))
    assert np.max(np.abs(arc_px - 400.0)) < 0.12
    short = np.ones(len(nodes), bool)
    short[30:33] = False
    assert np.array_equal(bridge_hidden(nodes, short, np.ones(len(nodes), bool), span=6, min_run=4), nodes)
    at_end = np.ones(len(nodes), bool)
    at_end[70:] = False
    assert np.array_equal(bridge_hidden(nodes, at_end, np.ones(len(nodes), bool), span=6), nodes)


@pytest.mark.parametrize("gap, expect", [(5.0, True), (7.5, True), (8.5, False)])
def test_self_touching_marks_arms_lying_against_each_other(gap, expect):
    """A hairpin with straight arms ``gap`` px apart (centreline to centreline, strip 4 px): the arms
    touch within thickness + 4 px (TOUCH_MARGIN_PX: at 7.5 px the 3.5 px gap between their faces,
    blurred, no longer reaches the background); the bend, where the chain is near itself only along
    its length, does not count."""
    r = 0.5 * gap
    arm = np.arange(60.0, 0.0, -1.0)
    upper = np.column_stack([arm, np.full(arm.size, 100 - r)])
    th = np.linspace(np.pi / 2, 3 * np.pi / 2, 11)[1:-1]
    cap = np.column_stack([r * np.cos(th), 100 - r * np.sin(th)])
    lower = np.column_stack([arm[::-1], np.full(arm.size, 100 + r)])
    nodes = resample(np.vstack([upper, [[0.0, 100 - r]], cap, [[0.0, 100 + r]], lower]), 81)
    t = self_touching(nodes, 4.0)
    far_from_bend = np.abs(nodes[:, 0]) > 12.0
    assert np.all(t[far_from_bend] == expect)
    assert not t[np.abs(nodes[:, 0]) < 1.0].any()


def _line_map(pivot, angle, length, half, drop=None):
    """Feature map of a dark straight strip (level 1, half thickness ``half``) from ``pivot`` at
    ``angle`` (image axes), with an optional dark disc (cx, cy, r) for a drop's silhouette."""
    yy, xx = np.mgrid[0:H, 0:W].astype(float)
    d = np.array([np.cos(angle), np.sin(angle)])
    u = (xx - pivot[0]) * d[0] + (yy - pivot[1]) * d[1]
    v = -(xx - pivot[0]) * d[1] + (yy - pivot[1]) * d[0]
    F = np.clip(half + 0.5 - np.abs(v), 0.0, 1.0) * np.clip(np.minimum(u, length - u) + 0.5, 0.0, 1.0)
    if drop is not None:
        F = np.maximum(F, np.clip(drop[2] + 0.5 - np.hypot(xx - drop[0], yy - drop[1]), 0.0, 1.0))
    return gaussian_filter(F, 0.8).astype(np.float32)   # the optics' blur


def test_reacquire_turns_a_lost_arm_back_onto_the_strip():
    """An arm left behind on the background (8 degrees off, its tip 8 px from the strip) is turned
    about its pivot back onto the dark line: within 0.3 px of it all along (the turns tried step the
    tip by 0.5 px).  A dark disc beside the strip (a drop's silhouette, dark on both sides of a node
    inside it) does not pull it in, and an arm already on the strip is left alone (None)."""
    pivot, angle, length = np.array([150.0, 200.0]), -1.2, 60.0
    d_true = np.array([np.cos(angle), np.sin(angle)])
    s = np.linspace(length, 0.0, 31)
    drop = (pivot[0] + 45 * np.cos(angle - 0.6), pivot[1] + 45 * np.sin(angle - 0.6), 14.0)
    for disc in (None, drop):
        F = _line_map(pivot, angle, length, 2.0, disc)
        a_off = angle + np.deg2rad(8.0) * (1 if disc is None else -1)
        lost = pivot + s[:, None] * np.array([np.cos(a_off), np.sin(a_off)])
        assert np.max(np.abs((lost - pivot) @ np.array([-d_true[1], d_true[0]]))) > 7.0
        out = reacquire_end(F, lost, 0, len(s) - 1, 1.0, 2.0, reach=24.0)
        assert out is not None
        v = (out - pivot) @ np.array([-d_true[1], d_true[0]])
        assert np.max(np.abs(v)) < 0.3
        assert np.array_equal(out[-1], lost[-1])   # the pivot stays
    on = pivot + s[:, None] * d_true
    assert reacquire_end(_line_map(pivot, angle, length, 2.0), on, 0, len(s) - 1, 1.0, 2.0, reach=24.0) is None


def test_lost_end_nodes_counts_only_unmeasured_dry_nodes_on_the_background():
    """Nodes on the background count as lost only where dry and not measured this frame, tips apart."""
    F = np.zeros((H, W), np.float32)
    F[100:104, 50:150] = 1.0
    nodes = np.column_stack([np.linspace(50, 250, 41), np.full(41, 101.5)])   # half on the strip
    st = StripState(nodes=nodes, thickness=4.0, level=1.0, length=200.0, measured=np.zeros(41, bool))
    dry = np.ones(41, bool)
    left, right = lost_end_nodes(F, st, dry, tip=1)
    assert left == 0 and right == 20   # x >= 150 off the strip: nodes 20..39 (node 40 is the tip)
    st.measured = np.arange(41) > 30
    assert lost_end_nodes(F, st, dry, tip=1) == (0, 11)   # nodes 20..30
    assert lost_end_nodes(F, st, np.arange(41) < 25, tip=1) == (0, 5)   # nodes 20..24


@pytest.mark.parametrize("degrees", [-3.0, 1.0, 4.0])
def test_rest_detection_of_a_tilted_strip(degrees):
    """The first frame of a synthetic recording seen by a tilted camera (rotated about the image
    centre): both ends within 0.3 px of the rotated truth and the length within 0.3 px of L (a search
    along the row the strip was first found on had kept only the part of it within 4 px of that row:
    180 of 300 px at 1 degree)."""
    import cv2

    from pipeline.bench.track import grid_point
    from pipeline.synth import render_frames
    from pipeline.synth.render import Renderer

    sc, op = grid_point("backlit", "fold-open")
    f0 = next(iter(render_frames(sc, op, seed=3)))
    h, w = f0.shape
    M = cv2.getRotationMatrix2D(((w - 1) / 2, (h - 1) / 2), degrees, 1.0)
    r0 = cv2.warpAffine(f0.astype(np.float32), M, (w, h), flags=cv2.INTER_LINEAR,
                        borderMode=cv2.BORDER_REPLICATE).astype(f0.dtype)
    st = measure_rest(make_normalizer(r0, op.full_scale)(r0))
    ends = Renderer(sc, op, 3).to_px(np.array([[0.0, 0.0], [sc.strip_length_mm, 0.0]])) @ M[:, :2].T + M[:, 2]
    assert st is not None
    assert np.hypot(*(st.nodes[0] - ends[0])) < 0.3
    assert np.hypot(*(st.nodes[-1] - ends[1])) < 0.3
    assert abs(st.length - sc.strip_length_mm / sc.mm_per_px) < 0.3


def test_compiled_sampler_is_bilinear_and_matches_opencv_up_to_the_border():
    """The compiled sampler (used inside the profile kernels) is exact on a linear image (bilinear
    interpolation reproduces a plane), agrees with OpenCV's remap elsewhere (including points within
    a pixel outside the image, blended with the fill value), and gives the fill value further out."""
    from pipeline.track.image import sample
    from pipeline.track.strip import _normal_profiles
    rng = np.random.default_rng(4)
    yy, xx = np.mgrid[0:40, 0:60].astype(np.float32)
    plane = (0.01 * xx - 0.02 * yy + 0.5).astype(np.float32)
    pts = np.column_stack([rng.uniform(0, 59, 200), rng.uniform(0, 39, 200)])
    one = np.array([[1.0, 0.0]])
    got = _normal_profiles(plane, pts, np.repeat(one, 200, axis=0), np.array([0.0]))[:, 0]
    assert np.allclose(got, 0.01 * pts[:, 0] - 0.02 * pts[:, 1] + 0.5, atol=2e-6)
    img = rng.random((40, 60)).astype(np.float32)
    pts = np.column_stack([rng.uniform(-3, 62, 2000), rng.uniform(-3, 42, 2000)])
    got = _normal_profiles(img, pts, np.repeat(one, 2000, axis=0), np.array([0.0]))[:, 0]
    ref = sample(img, pts[:, 0], pts[:, 1], fill=0.0)
    assert np.allclose(got, ref, atol=1e-4)
    far = (pts[:, 0] <= -1) | (pts[:, 0] >= 60) | (pts[:, 1] <= -1) | (pts[:, 1] >= 40)
    assert far.sum() > 50 and np.all(got[far] == 0.0)


def test_chain_geometry_kernels_on_a_circle():
    """Tangents, normals, arc length and even resampling of a chain on a circle of radius 50 px: the
    arc length is the chord sum (converging to r theta), tangents are perpendicular to the radius, the
    normals point to the centre for a chain running clockwise in image axes, and resampling spaces the
    nodes evenly along the same curve."""
    from pipeline.track.strip import tangents_normals
    th = np.linspace(0.0, np.pi, 301) ** 1.3 / np.pi ** 0.3   # uneven spacing
    nodes = np.column_stack([100 + 50 * np.cos(th), 100 - 50 * np.sin(th)])
    s = arc_length(nodes)
    assert np.isclose(s[-1], 50 * np.pi, rtol=1e-4)
    assert np.allclose(np.diff(s), np.hypot(*np.diff(nodes, axis=0).T))
    t, q = tangents_normals(nodes)
    radial = (nodes - 100.0) / 50.0
    assert np.allclose(np.hypot(t[:, 0], t[:, 1]), 1.0)
    assert np.abs(np.einsum("ij,ij->i", t[1:-1], radial[1:-1])).max() < 1e-3
    assert np.allclose(np.einsum("ij,ij->i", q[1:-1], -radial[1:-1]), 1.0, atol=1e-4)
    even = resample(nodes, 101)
    assert np.allclose(np.hypot(*(even - 100.0).T), 50.0, atol=0.05)
    d = np.hypot(*np.diff(even, axis=0).T)
    assert d.std() / d.mean() < 1e-3


def test_fill_of_unobserved_nodes_is_exact_on_a_linear_displacement():
    """Displacements that vary linearly along the chain are reproduced exactly where nodes are
    unobserved: between observed nodes (interpolation) and beyond the first and last observed ones
    (the line through the outermost observed nodes, extrapolated); a quadratic is not (the
    extrapolation is a line)."""
    from pipeline.track.strip import _fill_unobserved
    m = 60
    i = np.arange(m, dtype=float)
    okn = np.ones(m, bool)
    okn[:7] = okn[25:31] = okn[50:] = False
    line = 0.3 - 0.02 * i
    got = _fill_unobserved(np.where(okn, line, np.nan), okn, 6)
    assert np.allclose(got, line, atol=1e-12)
    quad = 1e-3 * (i - 20.0) ** 2
    got = _fill_unobserved(np.where(okn, quad, np.nan), okn, 6)
    assert np.abs(got[50:] - quad[50:]).max() > 1e-3


def test_principal_axis_of_points_along_a_line():
    """The closed-form major axis of points scattered along a line at any angle is that line's
    direction (up to sign)."""
    from pipeline.track.strip import principal_axis
    rng = np.random.default_rng(2)
    for ang in np.deg2rad([0.0, 17.0, 45.0, 89.9, 90.0, 135.0, -60.0]):
        t = np.linspace(-6.0, 6.0, 7)
        p = np.column_stack([10 + t * np.cos(ang), -4 + t * np.sin(ang)]) + rng.normal(0, 0.02, (7, 2))
        d = principal_axis(p)
        assert abs(np.hypot(*d) - 1.0) < 1e-12
        assert abs(abs(d @ [np.cos(ang), np.sin(ang)]) - 1.0) < 1e-4


@pytest.mark.parametrize("q", [0.0, 37.5, 79.0, 93.3, 100.0])
def test_row_percentile_matches_numpy(q):
    """The rest detection's per-row percentile (a partial sort of the two ranks it needs) equals
    np.percentile's linear interpolation, on rows with ties and zeros (masked columns) as well."""
    from pipeline.track.strip import _row_percentile

    rng = np.random.default_rng(4)
    a = rng.random((40, 301)).astype(np.float32)
    a[:, rng.random(301) < 0.4] = 0.0                 # masked columns
    a[5] = 0.25                                        # a constant row
    assert np.allclose(_row_percentile(a, q), np.percentile(a, q, axis=1), rtol=0, atol=1e-6)



@pytest.mark.parametrize("k", [2, 3, 5])
def test_doubling_back_on_arcs_and_hairpins(k):
    # on a circular arc of radius r with nodes ds apart the chords from k nodes before a node and to k
    # nodes after it meet at k ds / r: a chain doubles back where that exceeds 90 degrees
    ds = 1.5
    bound = 2 * k * ds / np.pi
    for r, expect in ((1.05 * bound, False), (0.95 * bound, True)):
        u = np.arange(40) * ds / r
        arc = np.column_stack([r * np.sin(u), r * (1 - np.cos(u))])
        assert doubling_back(arc, k).all() == expect and doubling_back(arc, k).any() == expect
    # a straight chain with a hairpin (out 20 nodes, back 20): only the nodes within k of the turn
    out = np.column_stack([np.arange(21) * ds, np.zeros(21)])
    back = np.column_stack([np.arange(19, -1, -1) * ds, np.full(20, 2.0)])
    bent = np.vstack([out, back])
    d = doubling_back(bent, k)
    assert d.any()
    hit = np.flatnonzero(d)
    assert hit.min() >= 20 - 2 * k and hit.max() <= 21 + 2 * k
    assert not doubling_back(out, k).any()


@pytest.mark.parametrize("k", [2, 3, 5])
def test_tip_hooks_on_arcs_and_hooked_tips(k):
    # the chord from k nodes before node m-1-j and the chord from there to the tip meet at (k + j) ds / 2r
    # on an arc of radius r: at most k ds / r (j = k), the bound doubling_back uses
    from pipeline.track.strip import tip_hooks
    ds = 1.5
    bound = 2 * k * ds / np.pi
    u = np.arange(40) * ds / (1.05 * bound)
    arc = np.column_stack([1.05 * bound * np.sin(u), 1.05 * bound * (1 - np.cos(u))])
    arc = arc[u <= np.pi]    # a smooth wrap's bend up to half a turn
    assert tip_hooks(arc, k) == (0, 0)
    straight = np.column_stack([np.arange(30) * ds, np.zeros(30)])
    assert tip_hooks(straight, k) == (0, 0)
    # the last two nodes turned back down the arm (a hook 1.5 px across): both found, at that end only
    hooked = np.vstack([straight, [[straight[-1, 0] + 0.5 * ds, 1.0], [straight[-1, 0] - 0.2 * ds, 2.0]]])
    assert tip_hooks(hooked, k) == (0, 2)
    assert tip_hooks(hooked[::-1], k) == (2, 0)


def test_bridge_gaps_puts_a_kinked_run_back_on_the_strip_and_leaves_long_runs():
    """Three unobserved nodes kept 2 px off a gently curved strip (the prediction's kink) are put back on
    it (within 0.05 px); a run longer than ``max_run`` or without ``span`` observed nodes on a side is
    left as it is."""
    from pipeline.track.strip import bridge_gaps
    r = 200.0
    u = np.arange(60) * 1.5 / r
    truth = np.column_stack([r * np.sin(u), r * (1 - np.cos(u))])
    kinked = truth.copy()
    kinked[30:33, 1] -= 2.0
    obs = np.ones(60, bool)
    obs[30:33] = False
    fixed = bridge_gaps(kinked, obs, max_run=3, span=3)
    assert np.max(np.hypot(*(fixed - truth).T)) < 0.05
    assert np.array_equal(bridge_gaps(kinked, obs, max_run=2, span=3), kinked)
    short_side = obs.copy()
    short_side[28] = False   # a lone unobserved node two before the run: only 1 observed node between
    assert np.array_equal(bridge_gaps(kinked, short_side, max_run=3, span=3)[30:33], kinked[30:33])


def test_end_profile_averaged_across_the_strip_errs_less():
    """A flat strip (4 px, level 0.4) ending at columns 20.6 and 60.3 under noise 0.05 (front light with
    noise 4 %), its chain's end nodes 0.6 px off its axis (one frame's noise: the profile along the end
    tangent then runs obliquely across the end): the mean of three lines across the strip (END_ACROSS of
    the thickness either side) finds the ends within 0.05 px on average and with at least 1.2 times
    less RMS error than the single line over 40 noise draws."""
    from pipeline.track.strip import END_ACROSS, find_ends
    k = 8
    yy = (np.arange(60 * k) + 0.5) / k - 0.5
    xx = (np.arange(120 * k) + 0.5) / k - 0.5
    x0, x1, yc = 20.6, 60.3, 30.2
    fine = 0.4 * ((np.abs(yy - yc) < 2.0)[:, None] & ((xx > x0) & (xx < x1))[None, :])
    a = END_ACROSS * 4.0
    one, three = [], []
    for seed in range(40):
        F = _blurred(fine.astype(float), k, 0.6, 0.05, seed=seed)
        nodes = np.column_stack([np.linspace(x0 + 2, x1 - 2, 30), np.full(30, yc)])
        nodes[[0, -1], 1] += 0.6 if seed % 2 else -0.6
        one.extend(np.array(find_ends(F, nodes, 0.4, 6.0)) - 2.0)
        three.extend(np.array(find_ends(F, nodes, 0.4, 6.0, across=(a, a))) - 2.0)
    one, three = np.array(one), np.array(three)
    assert abs(three.mean()) < 0.05, three.mean()
    assert np.sqrt(np.mean(one ** 2)) > 1.2 * np.sqrt(np.mean(three ** 2)), (one, three)


def _smeared_end(seed: int, tilt: float, noise: float = 0.02) -> np.ndarray:
    """A 4 px strip (level 0.6) ending at column 100, moving 12 px across itself during the exposure
    (48 instants; ``tilt``: its end moving along it by that fraction of the motion across), defocused
    by 1.5 px, with noise."""
    k = 8
    yy = (np.arange(80 * k) + 0.5) / k - 0.5
    xx = (np.arange(160 * k) + 0.5) / k - 0.5
    acc = np.zeros((80 * k, 160 * k))
    for j in range(48):
        dy = -6.0 + 12.0 * (j + 0.5) / 48
        acc += (np.abs(yy - 40.0 - dy) <= 2.0)[:, None] & ((xx >= 0.0) & (xx <= 100.0 + tilt * dy))[None, :]
    return _blurred(0.6 * acc / 48, k, 1.5, noise, seed=seed)


def test_spread_end_profile_averaged_across_its_smear_errs_less():
    """The tip of a fast arm smeared 12 px across itself by its motion (its contrast spread to a third of
    the strip's level), defocused by 1.5 px, noise 2 %: the mean of five lines across the smear
    (SPREAD_ACROSS of its width apart) finds the end within 0.06 px on average and with at least 1.6
    times less scatter than the single line along the centreline, whose noise moves its crossing on
    the faint plateau by about 0.4 px (40 noise draws; the end moving along the arm too, tilting the
    smear's end, as well)."""
    from pipeline.track.strip import SPREAD_ACROSS, find_ends
    assert 0.0 < SPREAD_ACROSS <= 0.25
    clean = _smeared_end(0, 0.0, noise=0.0)
    peak = float(clean[:, 60].max())
    width = float(np.count_nonzero(clean[:, 60] > 0.5 * peak))
    assert peak < 0.4 * 0.6 and width > 10            # a spread end, as the tracker measures it
    nodes = np.column_stack([np.arange(98.0, 19.0, -2.0), np.full(40, 40.0)])   # its tip 2 px short
    for tilt in (0.0, 0.25):
        one, five = [], []
        for seed in range(40):
            F = _smeared_end(seed, tilt)
            one.append(find_ends(F, nodes, 0.6, 8.0, end_levels=(peak, peak))[0] - 2.0)
            five.append(find_ends(F, nodes, 0.6, 8.0, end_levels=(peak, peak),
                                  spread_across=(width, width))[0] - 2.0)
        one, five = np.array(one), np.array(five)
        assert abs(five.mean()) < 0.06, (tilt, five.mean())
        assert one.std() > 1.6 * five.std(), (tilt, one.std(), five.std())


def test_origin_is_the_left_end_averaged_along_the_strip_over_the_frames_at_rest():
    """The output's origin (the left end in the first frame): along the strip the mean of the left ends
    of the frames before impact, across it the first frame's rest line; frames from the impact on, and
    a strip moving before impact, are not averaged."""
    from pipeline.track.tracker import _rest_origin
    rng = np.random.default_rng(4)
    t = np.array([np.cos(0.02), np.sin(0.02)])            # a slightly tilted strip, left end at (40, 100)
    n_t = np.array([-t[1], t[0]])
    rest = np.array([40.0, 100.0]) + np.outer(np.linspace(0, 300, 201), t)
    along, across = rng.normal(0.0, 0.3, 12), rng.normal(0.0, 0.3, 12)
    frames = [rest + a * t + c * n_t for a, c in zip(along, across)]
    frames[0] = rest.copy()
    along[0] = across[0] = 0.0
    frames += [rest + 8.0 * t] * 5                          # after impact: the strip pulled along
    x, y = _rest_origin(frames, 0, 12.5, rest)
    d = np.array([x, y]) - rest[0]
    assert d @ t == pytest.approx(along[:12].mean(), abs=1e-9)   # frames 0-11: up to t_imp - 1
    assert d @ n_t == pytest.approx(0.0, abs=1e-9)
    # a strip sliding 1 px a frame before impact: the first frame's end is not among those lying together
    sliding = [rest + k * t for k in range(12)]
    assert _rest_origin(sliding, 0, 12.5, rest) == (40.0, 100.0)
    # too few frames before impact to average: the first frame's end
    assert _rest_origin(frames, 0, 2.5, rest) == (40.0, 100.0)


def test_fast_arm_keeps_the_larger_step_where_the_small_one_lost_an_end(monkeypatch):
    """A fast arm is tracked from its prediction capped to half the search window and, where that shows
    a lost part, to twice it; a small step whose length had to be held (an end lost) gives way to the
    larger step that kept its length while seeing nearly as much (within 0.01), even with no more
    nodes seen (the small step's tip had slid 6.8 px along a blurred wrapping arm)."""
    import pipeline.track.tracker as T
    from pipeline.track.settings import TrackSettings
    s = TrackSettings()
    line = np.column_stack([np.linspace(50, 350, 201), np.full(201, 100.0)])
    F = np.ones((200, 400), np.float32)                       # every node on the strip
    prev = line - np.array([0.0, 10.0])                         # 10 px a frame: faster than the window
    state = StripState(nodes=line, thickness=4.0, level=1.0, length=300.0, rest_length=300.0)

    def fake(F_, pred, *a, **k):
        step = float(np.max(np.hypot(*(pred.nodes - line).T)))
        small = step < 0.5 * s.search_px + 1e-6
        return StripState(nodes=pred.nodes, thickness=4.0, level=1.0, length=300.0, observed=0.96,
                          rest_length=300.0, held=small)
    monkeypatch.setattr(T, "update_strip", fake)
    new = T._follow_strip(F, state, prev, s, wet=None, floor=None, noise=0.01)
    assert not new.held and np.max(np.hypot(*(new.nodes - line).T)) > 0.5 * s.search_px


def _strip_before_a_sliver(bulge: float = 4.5, body: float = 0.6) -> np.ndarray:
    """Feature map of a vertical strip (level 1, 4 px, centre x = 100) in front of a grey body (the
    front-lit drop) that bulges ``bulge`` px past the strip's right edge over rows 60-140, then the
    background (0); rendered 4x finer and blurred (sigma 0.8 px)."""
    sub = 4
    ys, xs = (np.mgrid[0:200 * sub, 0:200 * sub] + 0.5) / sub - 0.5
    f = np.zeros(xs.shape)
    f[(xs < 102 + bulge) & (ys > 60) & (ys < 140)] = body
    f[(np.abs(xs - 100) < 2) & (ys > 20) & (ys < 180)] = 1.0
    return gaussian_filter(f.reshape(200, sub, 200, sub).mean(axis=(1, 3)), 0.8).astype(np.float32)


@pytest.mark.parametrize("off", [1.0, 2.0])
def test_strip_in_front_of_a_sliver_of_the_drop_keeps_to_its_own_edges(off, monkeypatch):
    """A front-lit arm lying along the drop's outline where the drop bulges 4.5 px past it: the level
    2.5-5 px beyond its outer edge is the background, so the half-way crossing on that side falls on
    the sliver's outer edge and the pair comes out 6-7 px wide (h = 4).  Predicted 1-2 px towards the
    sliver, the chain stays on the strip (its edges taken again against the body's level, sliver_pair)
    within 0.3 px; without that it walks out onto the sliver (3-4 px off)."""
    import pipeline.track.strip as S
    f = _strip_before_a_sliver()
    y = np.linspace(22, 178, 79)
    state = StripState(nodes=np.column_stack([np.full_like(y, 100 + off), y]), thickness=4.0, level=1.0,
                       length=156.0)
    mid = (y > 70) & (y < 130)
    r = update_strip(f, state, 3.0)
    assert np.abs(r.nodes[mid, 0] - 100).max() < 0.3
    monkeypatch.setattr(S, "SLIVER_LEVEL", -1.0)     # never a shelf
    r = update_strip(f, state, 3.0)
    assert np.abs(r.nodes[mid, 0] - 100).max() > 2.5


def test_bridge_from_a_free_tip_takes_the_axis_of_the_whole_seen_tip(monkeypatch):
    """An arm hidden over 90 px in front of the drop between its seen tip (40 px of nodes with 0.1 px
    of noise) and the wet zone: the parabola's tangent is the axis of up to three spans of the seen
    tip's nodes (a free end carries no bending moment: straight there).  Over 40 noise draws the
    bridge's worst node is off the arm's line by half as much or less than with one span's axis
    (0.12 against 0.31 px in the mean, 0.24 against 0.78 px at worst), and within 0.35 px in every
    draw."""
    import pipeline.track.strip as S
    truth = _arm(m=101)
    n = np.array([np.sin(0.3), np.cos(0.3)])
    rng = np.random.default_rng(5)
    observed = np.ones(len(truth), bool)
    observed[21:66] = False
    dry = np.arange(len(truth)) < 70
    worst = {1: [], 3: []}
    for _ in range(40):
        nodes = truth + rng.normal(0.0, 0.1, len(truth))[:, None] * n
        nodes[21:66] = truth[21:66] + 2.0 * n          # the hidden stretch where the prediction left it
        for spans in (1, 3):
            monkeypatch.setattr(S, "TANGENT_SPANS", spans)
            out = bridge_hidden(nodes, observed, dry, span=6)
            worst[spans].append(np.max(np.abs((out[21:66] - truth[21:66]) @ n)))
    assert np.mean(worst[3]) < 0.5 * np.mean(worst[1])
    assert np.max(worst[3]) < 0.35


def _strip_over_a_gap(gap: float, sigma: float, yc: float = 100.0, h: float = 4.0) -> tuple[np.ndarray, float]:
    """Feature map of a horizontal strip (level 1, h px, centre row ``yc``) lifted ``gap`` px off a
    dark support (level 0.8) with the background (0) between; 4x finer, blurred by ``sigma``.  Also
    the rest line (the centre row of the strip lying on the support)."""
    sub = 4
    ys, xs = (np.mgrid[0:200 * sub, 0:300 * sub] + 0.5) / sub - 0.5
    f = np.zeros(xs.shape)
    f[ys > yc + h / 2 + gap] = 0.8
    f[(np.abs(ys - yc) < h / 2) & (xs > 50) & (xs < 250)] = 1.0
    f = gaussian_filter(f.reshape(200, sub, 300, sub).mean(axis=(1, 3)), sigma).astype(np.float32)
    return f, yc + h + gap


@pytest.mark.parametrize("gap, sigma", [(1.0, 0.8), (2.0, 0.8), (3.0, 0.8), (1.0, 1.5), (3.0, 1.5)])
def test_pair_just_above_the_support_over_a_gap(gap, sigma):
    """A strip lifted 1-3 px off a dark support, blurred by 0.8-1.5 px: the level beyond its lower
    edge, 2.5-5 px out, lies on the support, so the pair's midpoint comes out 0.3-0.6 px high; with
    the gap seen under it (pair_over_gap: the crossing into a resolved gap, else the upper edge alone)
    the centre is within 0.1 px.  (A gap of 0.5 px does not show under this blur: its bias stays.)"""
    from pipeline.track.strip import edges_along_normals, pair_over_gap, tangents_normals
    f, rest = _strip_over_a_gap(gap, sigma)
    x = np.linspace(80, 220, 71)
    nodes = np.column_stack([x, np.full_like(x, 100.3)])
    _, q = tangents_normals(nodes)
    top, bot, _, _, _ = edges_along_normals(f, nodes, q, 2.0, 1.0, 3.0, spread=True)
    plain = np.median(100.3 - 0.5 * (top + bot)) - 100.0
    fin = np.isfinite(top) & np.isfinite(bot)
    bot2, over = pair_over_gap(f, nodes, q, top, bot, fin, np.full_like(x, rest), 2.0, 1.0, 0.01)
    assert over[fin].all()
    centre = np.where(np.isfinite(bot2), 0.5 * (top + bot2), top - 2.0)
    assert fin.mean() > 0.9 and plain < -0.3          # (y down: high is negative)
    assert np.all(np.abs(100.3 - centre[fin] - 100.0) < 0.1)


@pytest.mark.parametrize("seed", [3, 5, 7])
def test_rest_run_of_a_thick_strip_stops_at_its_ends(seed):
    """An 8 px strip resting on a dark support (the grid's scene at twice the magnification): beyond
    its ends the edge search, reaching h/2 + 4 px down, met the support's surface 4 px below the line
    and took the support's level for the line's on some columns.  On noise draw 7 the rest run reached
    21 and 78 px past the strip's ends (the tracker then took the support's step, and the wrapping
    fold lost its left end by 11-12 px over 10 frames).  The line's upper edge must lie above it."""
    from pipeline.bench.track import GRID_BASE, GRID_PRESETS
    from pipeline.synth import Optics, Scenario, render_frames
    from pipeline.track.strip import measure_rest
    sc = Scenario(**{**GRID_BASE, **GRID_PRESETS["fold-encapsulated"], "width_px": 768, "height_px": 384,
                     "mm_per_px": 0.01})
    f0 = next(iter(render_frames(sc, Optics(noise=0.02), seed)))
    F0 = make_normalizer(f0, 255, feature_px=0.6 * min(f0.shape))(f0)
    col0, _ = sc.origin_px
    for hint in (None, sc.strip_thickness_mm / sc.mm_per_px):
        rest = measure_rest(F0, thickness_hint=hint)
        assert rest is not None
        assert abs(rest.nodes[0, 0] - col0) < 1.0
        assert abs(rest.nodes[-1, 0] - (col0 + sc.strip_length_mm / sc.mm_per_px)) < 1.0
