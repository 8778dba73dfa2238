"""Tests of pipeline.synth: the rendered images agree with the ground truth written beside them."""

from __future__ import annotations

import math

import numpy as np
import pandas as pd
import pytest
from scipy.ndimage import map_coordinates
from scipy.optimize import brentq

from pipeline.errors import ParameterError
from pipeline.synth import Optics, Renderer, Scenario, render_frames, truth_centerline, truth_frames, truth_summary
from pipeline.synth.geometry import build_cap, cap_ratio, shoelace, solve_cap_angle

CLEAN = Optics(noise=0.0, defocus_px=0.0, exposure=0.0, gradient_x=0.0, gradient_y=0.0)


def darkness(img, bg):
    return (bg - img) / bg


# ------------------------------------------------------------------ geometry
def test_cap_ratio_reference_values():
    # physics.md section 7
    assert cap_ratio(np.pi / 2) == pytest.approx(0.142699, abs=1e-6)
    assert cap_ratio(np.pi) == pytest.approx(np.pi / 8, rel=1e-12)
    assert cap_ratio(1.5 * np.pi) == pytest.approx(1.428097, abs=1e-6)
    assert cap_ratio(-1.0) == pytest.approx(-cap_ratio(1.0))
    # continuity of the small-angle branch
    assert cap_ratio(1e-4 * (1 - 1e-9)) == pytest.approx(cap_ratio(1e-4 * (1 + 1e-9)), rel=1e-8)


@pytest.mark.parametrize("phi", [-5.5, -2.0, -1e-3, 1e-5, 0.7, np.pi, 5.0, 6.2])
def test_cap_angle_solve_inverts_the_ratio(phi):
    c = 0.37
    a1 = cap_ratio(phi) * c * c
    assert solve_cap_angle(a1, c) == pytest.approx(phi, rel=1e-9, abs=1e-12)


def test_cap_on_flat_surface_is_the_circular_segment():
    wet = np.column_stack([np.linspace(-1.0, 1.5, 50), np.full(50, 0.04)])
    area = 2.3
    cap = build_cap(wet, area)
    c = 2.5
    # independent solve of r^2 (phi - sin phi) / 2 = A with c = 2 r sin(phi / 2)
    phi = brentq(lambda p: (c / (2 * np.sin(p / 2))) ** 2 * (p - np.sin(p)) / 2 - area, 1e-6, 2 * np.pi - 1e-9)
    assert cap.phi == pytest.approx(phi, rel=1e-10)
    assert cap.radius == pytest.approx(c / (2 * np.sin(phi / 2)), rel=1e-10)
    # centre on the chord's bisector; both contact points on the circle
    assert cap.center[0] == pytest.approx(0.25, abs=1e-12)
    for p in (wet[0], wet[-1]):
        assert np.hypot(*(p - cap.center)) == pytest.approx(cap.radius, rel=1e-12)
    # the outline (dense arc) encloses the prescribed area
    assert shoelace(cap.polygon(max_step=1e-4)) == pytest.approx(area, rel=1e-6)


def test_cap_area_on_a_curved_wet_surface():
    th = np.linspace(-2.0, 2.0, 400)       # wet surface: an arc of radius 0.8, concave up
    wet = np.column_stack([0.8 * np.sin(th), 0.8 * (1 - np.cos(th))])
    a0 = shoelace(wet)
    assert a0 > 0
    for area in (0.5 * a0, 3.0):           # a cap bulging below (a1 < 0) or above the chord
        cap = build_cap(wet, area)
        assert (cap.phi < 0) == (area < a0)
        assert cap.area == pytest.approx(area, rel=1e-12)
        assert shoelace(cap.polygon(max_step=1e-4)) == pytest.approx(area, rel=1e-6)


# ------------------------------------------------------------------ kinematics
def test_flight_law_and_impact_instant():
    sc = Scenario(impact_frame=17.63, impact_velocity_m_s=1.3)
    ti = sc.impact_time_s
    assert ti == pytest.approx(17.63 / sc.fps)
    zc = sc.drop_center_mm(ti)[1]
    # the disc's bottom meets the strip's upper surface (centreline + h/2) at the impact point
    assert zc - sc.drop_radius_mm == pytest.approx(sc.strip_thickness_mm / 2, abs=1e-12)
    eps = 1e-7
    v = (sc.drop_center_mm(ti - eps)[1] - sc.drop_center_mm(ti)[1]) / eps * 1e-3
    assert v == pytest.approx(1.3, rel=1e-5)
    # uniform acceleration g before impact
    dt = 1e-4
    z = [sc.drop_center_mm(ti - k * dt)[1] for k in (1, 2, 3)]
    assert (z[0] - 2 * z[1] + z[2]) / dt ** 2 * 1e-3 == pytest.approx(-9.81, rel=1e-6)
    assert np.isnan(sc.contacts_mm(ti - 1e-9)[0]) and np.isfinite(sc.contacts_mm(ti + 1e-9)[0])


def test_spreading_history_and_contacts():
    sc = Scenario(contact_asymmetry=0.3, spreading_relax=0.2)
    tf = truth_frames(sc)
    wet = tf.phase == "contact"
    assert np.allclose(tf.spreading_mm[wet], tf.contact_right_mm[wet] - tf.contact_left_mm[wet], atol=1e-12)
    d = tf.spreading_mm[wet].to_numpy()
    k = int(np.argmax(d))
    assert np.all(np.diff(d[:k + 1]) > 0) and np.all(np.diff(d[k:]) < 0)      # rise, then relaxation
    assert d.max() == pytest.approx(sc.spreading_max_mm, rel=2e-3)
    assert d[-1] > (1 - sc.spreading_relax) * sc.spreading_max_mm
    # asymmetry: the right contact line travels (1 + a) / (1 - a) times as far as the left one
    sc_ = sc.impact_s_mm
    dl, dr = sc_ - tf.contact_left_mm[wet], tf.contact_right_mm[wet] - sc_
    assert np.allclose(dr / dl, 1.3 / 0.7)
    summ = truth_summary(sc, tf)
    assert summ["spreading_max_mm"] == pytest.approx(d.max())
    assert summ["impact_position_mm"] == pytest.approx(sc_ + 0.3 * d.max() / 2)


def _shared_rule_on_truth_files(sc):
    """The shared measure (pipeline.geometry) computed independently from the truth tables' last frame."""
    from pipeline.geometry import encapsulation_of, wet_polyline
    tf, tc = truth_frames(sc), truth_centerline(sc)
    r = tf.iloc[-1]
    c = tc[tc.frame == r.frame]
    wet = wet_polyline(c[["x_mm", "z_mm"]].to_numpy(), r.contact_left_mm, r.contact_right_mm,
                       s_nodes=c.s_mm.to_numpy())
    return encapsulation_of(wet, (r.liquid_x_mm, r.liquid_z_mm))


def test_fold_presets_final_state_by_construction():
    # the arms-closing fold ("closing"): the tips meet above the drop, but the short wet zone stays at
    # the bottom, so by the shared rule (the wet strip's wrap) the truth is open
    enc = Scenario(fold="closing", spreading_max_mm=3.4)
    t_end = (enc.n_frames - 1) / enc.fps
    assert enc.fold_angle(t_end) == pytest.approx(enc.final_fold_angle)
    ends = enc.centerline_mm(t_end, np.array([0.0, enc.strip_length_mm]))
    # the tips meet above the drop, side by side: one strip thickness apart (self-contact)
    assert ends[1, 0] - ends[0, 0] == pytest.approx(enc.strip_thickness_mm, rel=1e-6)
    assert ends[0, 1] == pytest.approx(ends[1, 1], abs=1e-9) and ends[0, 1] > 2 * enc.drop_radius_mm
    assert enc.final_encapsulation < 0.6 and enc.final_state_truth == "open"
    op = Scenario(fold="open")
    ends = op.centerline_mm(t_end, np.array([0.0, op.strip_length_mm]))
    assert ends[1, 0] - ends[0, 0] > 2 * op.drop_radius_mm and op.final_state_truth == "open"
    # the fold keeps the strip inextensible: arc length of the rendered centreline = L
    s = np.linspace(0, op.strip_length_mm, 4001)
    xz = op.centerline_mm(t_end, s)
    assert np.hypot(*np.diff(xz, axis=0).T).sum() == pytest.approx(op.strip_length_mm, rel=1e-6)
    # and its lowest point (the wet zone's middle) stays on the support line z = 0
    assert xz[:, 1].min() == pytest.approx(0.0, abs=1e-12)


def test_preset_truth_states_follow_the_shared_rule():
    from pipeline.geometry import ENCAPSULATION_THRESHOLD, classify
    want = {"flat": (0.0, 0.6), "fold-open": (0.0, 0.6), "fold-encapsulated": (0.85, 1.0),
            "fold-closing": (0.0, 0.6)}
    for name, (lo, hi) in want.items():
        sc = Scenario.preset(name, n_frames=90)
        e = _shared_rule_on_truth_files(sc)
        assert e == pytest.approx(sc.final_encapsulation, abs=1e-9), name
        assert lo <= e <= hi, (name, e)
        summ = truth_summary(sc, truth_frames(sc))
        assert summ["encapsulation"] == pytest.approx(e, abs=1e-9)
        assert summ["final_state"] == classify(e) == ("encapsulated" if e >= ENCAPSULATION_THRESHOLD else "open")
    assert Scenario.preset("fold-encapsulated").final_state_truth == "encapsulated"


def test_wrap_fold_wraps_the_wet_zone_around_the_drop():
    sc = Scenario.preset("fold-encapsulated", n_frames=90)
    assert sc.fold == "wrap"
    t_end = (sc.n_frames - 1) / sc.fps
    s1, s2 = sc.contacts_mm(t_end)
    # the contact lines rise with the strip: the wet zone's ends stand above the drop's centre
    cl = sc.centerline_mm(t_end, np.array([s1, s2]))
    cap = sc.liquid(t_end, ds_mm=0.005)
    g = cap.centroid(max_step=1e-4)
    assert np.all(cl[:, 1] > g[1] + 0.5 * sc.drop_radius_mm)
    # the truth stays self-consistent: inextensible strip, lowest point on the support, contact points on
    # the strip's surface and on the cap, cap area exact
    s = np.linspace(0, sc.strip_length_mm, 8001)
    xz = sc.centerline_mm(t_end, s)
    assert np.hypot(*np.diff(xz, axis=0).T).sum() == pytest.approx(sc.strip_length_mm, rel=1e-6)
    assert xz[:, 1].min() == pytest.approx(0.0, abs=1e-12)
    for p, c in zip((cap.wet[0], cap.wet[-1]), cl):
        assert np.hypot(*(p - c)) == pytest.approx(sc.strip_thickness_mm / 2, rel=1e-5)
        assert np.hypot(*(p - cap.center)) == pytest.approx(cap.radius, rel=1e-10)
    assert cap.area == pytest.approx(sc.area_mm2, rel=1e-12)
    assert shoelace(cap.polygon(max_step=1e-5)) == pytest.approx(sc.area_mm2, rel=1e-6)
    # the arms (beyond the contact lines) keep apart: no crossing of the strip with itself
    left, right = xz[s < s1], xz[s > s2]
    assert left[:, 0].max() + sc.strip_thickness_mm < right[:, 0].min()
    # the centreline stays smooth (tangent continuous) through the contact lines and the arm bends
    tan = np.arctan2(*np.diff(xz, axis=0).T[::-1])
    assert np.abs(np.diff(np.unwrap(tan))).max() < 0.01
    # validation: a wet zone too short to wrap the drop is refused, naming the shared rule
    with pytest.raises(ParameterError, match="too short to wrap"):
        Scenario.preset("fold-encapsulated", spreading_max_mm=3.0)
    with pytest.raises(ParameterError, match="leaves the strip open"):
        Scenario.preset("fold-encapsulated", fold_angle_deg=80.0)


def _between_the_arms(sc, op, k):
    """Scene levels half-way between the wrap's dry arms (pairs of nodes at s and L - s) where the
    gap between them is 3 px wide or more, down to 1 px short of the left contact line."""
    t = k / sc.fps
    s1, s2 = sc.contacts_mm(t)
    s = np.linspace(0.5 * sc.strip_thickness_mm, s1 - sc.mm_per_px, 80)
    a, b = sc.centerline_mm(t, s), sc.centerline_mm(t, sc.strip_length_mm - s)
    gap = np.hypot(*(b - a).T) - sc.strip_thickness_mm
    u, v = _to_px(sc, 0.5 * (a + b))
    lev = map_coordinates(Renderer(sc, op).levels(k), [v, u], order=1)
    return lev[gap >= 3 * sc.mm_per_px]


def test_a_wrap_whose_liquid_shows_between_its_dry_arms_is_refused(monkeypatch):
    # a thicker strip narrows the enclosure the wrap's wet zone makes: the liquid's cap, built on the
    # wet faces' chord, bulges out of the mouth, through the dry arms (painted over it) and shows in
    # the gap between them, above the contact lines the truth gives
    op = Optics(noise=0.0, defocus_px=0.0, support="none")
    kw = dict(n_frames=44, width_px=384, height_px=192, strip_length_mm=6.0, drop_radius_mm=0.7, fold="wrap",
              spreading_max_mm=4.4, spreading_relax=0.0, impact_frame=8.37, fold_start_s=0.4e-3,
              fold_duration_s=2.4e-3, strip_thickness_mm=0.2)
    with pytest.raises(ParameterError, match="inside the dry arms"):
        Scenario(**kw)
    import pipeline.synth.scenario as scenario_module
    monkeypatch.setattr(scenario_module, "WRAP_OVERLAP_PX", 1e9)
    bad = Scenario(**kw)
    k = bad.n_frames - 1
    assert bad.liquid_overlap_mm(k / bad.fps) > 2 * bad.mm_per_px
    lev = _between_the_arms(bad, op, k)
    assert lev.size >= 5 and np.all(lev < 0.5 * (op.background_level + op.drop_level))   # liquid
    monkeypatch.undo()
    # less liquid: it fits, and the gap between the arms shows the background down to the contact lines
    good = Scenario(**{**kw, "liquid_area_mm2": 0.9 * math.pi * 0.7 ** 2})
    assert good.liquid_overlap_mm(k / good.fps) == 0.0
    lev = _between_the_arms(good, op, k)
    assert lev.size >= 5 and np.all(lev > 0.95 * op.background_level)
    # a flat strip's cap never reaches its dry parts
    flat = Scenario(fold="none")
    assert flat.liquid_overlap_mm(30 / flat.fps) == 0.0


def test_contact_points_lie_on_strip_and_cap():
    sc = Scenario(fold="open")
    t = 60 / sc.fps
    s1, s2 = sc.contacts_mm(t)
    cap = sc.liquid(t, ds_mm=0.005)
    cl = sc.centerline_mm(t, np.array([s1, s2]))
    for p, c in zip((cap.wet[0], cap.wet[-1]), cl):
        assert np.hypot(*(p - c)) == pytest.approx(sc.strip_thickness_mm / 2, rel=1e-6)   # on the surface
        assert np.hypot(*(p - cap.center)) == pytest.approx(cap.radius, rel=1e-10)        # on the interface
    assert cap.area == pytest.approx(sc.area_mm2, rel=1e-12)
    assert shoelace(cap.polygon(max_step=1e-5)) == pytest.approx(sc.area_mm2, rel=1e-6)


def test_validation_names_the_problem():
    with pytest.raises(ParameterError, match="strip thickness"):
        Scenario(strip_thickness_mm=0.01)
    with pytest.raises(ParameterError, match="does not fit"):
        Scenario(strip_length_mm=20.0)
    with pytest.raises(ParameterError, match="impact_frame"):
        Scenario(impact_frame=500.0)
    with pytest.raises(ParameterError, match="wet zone"):
        Scenario(spreading_max_mm=8.1)
    with pytest.raises(ParameterError, match="closes the strip"):
        Scenario(fold="open", fold_angle_deg=150.0)
    with pytest.raises(ParameterError, match="leaves the strip open"):
        Scenario(fold="closing", fold_angle_deg=80.0)
    with pytest.raises(ParameterError, match="after the last frame"):
        Scenario(fold="open", n_frames=40)
    with pytest.raises(ParameterError, match="lighting"):
        Optics(lighting="side")
    with pytest.raises(ParameterError, match="jpeg_quality needs bit_depth 8"):
        Optics(jpeg_quality=50, bit_depth=12)
    with pytest.raises(ParameterError, match="bit_depth"):
        Optics(bit_depth=10)


# ------------------------------------------------------------------ rendering vs truth
def _to_px(sc, xz):
    col0, row0 = sc.origin_px
    return col0 + xz[..., 0] / sc.mm_per_px, row0 - xz[..., 1] / sc.mm_per_px


@pytest.mark.parametrize("spot", [False, True])
def test_disc_centre_and_radius_from_dark_pixels(spot):
    sc = Scenario(impact_frame=20.0, drop_radius_mm=0.6)
    op = CLEAN if spot else CLEAN.replace(spot_level=CLEAN.drop_level)
    r = Renderer(sc, op)
    tf = truth_frames(sc)
    for k in (0, 5, 9):
        img = r.ideal(k)
        cx, cy = _to_px(sc, tf.loc[k, ["drop_x_mm", "drop_z_mm"]].to_numpy(float))
        y0 = int(cy + sc.drop_radius_mm / sc.mm_per_px + 3)     # window above the strip
        d = darkness(img[:y0], op.background_level)
        yy, xx = np.mgrid[:y0, :img.shape[1]]
        w = d.sum()
        assert (xx * d).sum() / w == pytest.approx(cx, abs=0.05)
        assert (yy * d).sum() / w == pytest.approx(cy, abs=0.05)
        if not spot:
            radius = math.sqrt(w / (1 - op.drop_level / op.background_level) / math.pi)
            assert radius == pytest.approx(sc.drop_radius_mm / sc.mm_per_px, abs=0.05)


def test_motion_blur_keeps_the_centre_and_smears_along_the_fall():
    sc = Scenario(impact_frame=12.0, drop_radius_mm=0.6, impact_velocity_m_s=2.0, gravity_m_s2=0.0)
    op = CLEAN.replace(exposure=0.8, spot_level=CLEAN.drop_level)
    sharp, blurred = Renderer(sc, CLEAN.replace(spot_level=CLEAN.drop_level)).ideal(5), Renderer(sc, op).ideal(5)
    cx, cy = _to_px(sc, sc.drop_center_mm(5 / sc.fps))
    y0 = int(cy + 35)
    yy, xx = np.mgrid[:y0, :sharp.shape[1]]
    d = darkness(blurred[:y0], op.background_level)
    assert (yy * d).sum() / d.sum() == pytest.approx(cy, abs=0.05)
    assert (xx * d).sum() / d.sum() == pytest.approx(cx, abs=0.05)
    # the drop moves L = 0.8 * 2 m/s / fps = 8 px during the exposure: convolution with a box of
    # length L adds L^2 / 12 to the vertical variance of the silhouette and nothing to the horizontal one
    ds = darkness(sharp[:y0], op.background_level)

    def var(w, c):
        m = (w * c).sum() / w.sum()
        return (w * (c - m) ** 2).sum() / w.sum()

    L = 0.8 * 2.0e3 / sc.fps / sc.mm_per_px
    assert var(d, yy) - var(ds, yy) == pytest.approx(L ** 2 / 12, rel=0.02)
    assert var(d, xx) == pytest.approx(var(ds, xx), rel=1e-3)


@pytest.mark.parametrize("fold", ["none", "open"])
def test_strip_profile_is_centred_on_the_truth_centreline(fold):
    sc = Scenario(fold=fold, strip_thickness_mm=0.07)
    op = CLEAN.replace(support="none")
    k = 70
    img = Renderer(sc, op).ideal(k)
    cl = truth_centerline(sc)
    cl = cl[cl.frame == k]
    s = cl.s_mm.to_numpy()
    xz = cl[["x_mm", "z_mm"]].to_numpy()
    # stay clear of the drop and of the strip's ends
    s1, s2 = sc.contacts_mm(k / sc.fps)
    keep = ((s < s1 - 1.2) | (s > s2 + 1.2)) & (s > 0.3) & (s < sc.strip_length_mm - 0.3)
    tan = np.gradient(xz, s, axis=0)[keep]
    n_img = np.column_stack([-tan[:, 1], -tan[:, 0]])        # the normal q in image axes (x, y down)
    px, py = _to_px(sc, xz[keep])
    u = np.linspace(-6, 6, 241)
    xs = px[:, None] + u[None, :] * n_img[:, :1]
    ys = py[:, None] + u[None, :] * n_img[:, 1:]
    prof = darkness(map_coordinates(img, [ys, xs], order=1), op.background_level)
    prof /= 1 - op.strip_level / op.background_level
    offset = (prof * u).sum(1) / prof.sum(1)
    width = prof.sum(1) * (u[1] - u[0])
    h_px = sc.strip_thickness_mm / sc.mm_per_px
    assert keep.sum() > 50
    assert np.sqrt(np.mean(offset ** 2)) < 0.05
    assert np.all(np.abs(width - h_px) < 0.08)


def _crossing_history(phi_deg: float = 4.0) -> Scenario:
    """The closing fold with each dry arm turned a further ``phi_deg`` (scaled with the fold's progress)
    about its contact line, so that in the last frames the tips cross: a given history (a simulation
    without self-contact draws that)."""
    ref = Scenario(fold="closing")
    times = np.arange(ref.n_frames) / ref.fps
    s = np.linspace(0.0, ref.strip_length_mm, 401)
    xz, cl, cr = [], [], []
    for t in times:
        c = ref.centerline_mm(t, s)
        s1, s2 = ref.contacts_mm(t)
        if np.isfinite(s1):
            phi = math.radians(phi_deg) * ref.fold_angle(t) / ref.final_fold_angle
            for sel, s_c, sgn in ((s < s1, s1, -1.0), (s > s2, s2, 1.0)):
                p = np.array([np.interp(s_c, s, c[:, 0]), np.interp(s_c, s, c[:, 1])])
                a = sgn * phi   # the left arm turns clockwise (inward), the right one anticlockwise
                rot = np.array([[math.cos(a), -math.sin(a)], [math.sin(a), math.cos(a)]])
                c[sel] = p + (c[sel] - p) @ rot.T
        xz.append(c)
        cl.append(s1)
        cr.append(s2)
    return Scenario.from_centerlines(times, s, np.stack(xz), np.array(cl), np.array(cr), final_state="open",
                                     drop_radius_mm=ref.drop_radius_mm, impact_velocity_m_s=ref.impact_velocity_m_s,
                                     fps=ref.fps, impact_time_s=ref.impact_time_s)


def test_closing_arms_touch_and_stop():
    """Self-contact of the closing fold: its straight dry arms close until their centrelines come one
    strip thickness apart (their faces touch), and no further, in every frame; an asymmetric wet zone
    (one arm longer) stops where the shorter arm's tip meets the longer arm's face."""
    for sc in (Scenario(fold="closing"), Scenario(fold="closing", contact_asymmetry=0.3),
               Scenario(fold="closing", fold_angle_deg=150.0)):
        h = sc.strip_thickness_mm
        s = np.linspace(0.0, sc.strip_length_mm, 4001)
        gaps = []
        for k in [*range(0, sc.n_frames - 1, 3), sc.n_frames - 1]:
            t = k / sc.fps
            s1, s2 = sc.contacts_mm(t)
            if not np.isfinite(s1):
                continue
            xz = sc.centerline_mm(t, s)
            left, right = xz[s < s1 - 1e-9], xz[s > s2 + 1e-9]
            gaps.append(np.min(np.linalg.norm(left[:, None, :] - right[None, ::4, :], axis=2)))
        gaps = np.array(gaps)
        assert gaps.min() >= h - 2e-3            # never closer than a thickness (sampling: 2 um)
        assert gaps[-1] <= h + 2e-3              # in contact at the end
    # the tips of the symmetric fold: a thickness apart and at one height
    sc = Scenario(fold="closing", fold_angle_deg=150.0)   # asked past contact: it stops at contact
    t_end = (sc.n_frames - 1) / sc.fps
    assert math.degrees(sc.fold_angle(t_end)) < 110.0
    ends = sc.centerline_mm(t_end, np.array([0.0, sc.strip_length_mm]))
    assert np.hypot(*(ends[1] - ends[0])) == pytest.approx(sc.strip_thickness_mm, rel=1e-6)


def test_strip_parts_overlapping_in_the_view_are_opaque():
    """A given history whose arm tips cross over the drop (_crossing_history), so the two arms overlap
    there in the view.  The strip is painted as the union of its parts: the overlap is as dark as the
    strip (an even-odd fill of the one strip polygon leaves it empty, the background showing between
    the tips)."""
    sc = _crossing_history()
    op = CLEAN.replace(support="none")
    k = sc.n_frames - 1
    img = Renderer(sc, op).ideal(k)
    cl = truth_centerline(sc)
    g = cl[cl.frame == k]
    s, xz = g.s_mm.to_numpy(), g[["x_mm", "z_mm"]].to_numpy()
    # where the arms cross (the closest pair of points of the two arms, 1.5 thicknesses or more from
    # the tips, clear of the end caps) the point half-way between them lies inside both arms
    d = 1.5 * sc.strip_thickness_mm
    a_s = s[(s > d) & (s < 0.3 * s[-1])]
    b_s = s[(s < s[-1] - d) & (s > 0.7 * s[-1])]
    A = np.column_stack([np.interp(a_s, s, xz[:, 0]), np.interp(a_s, s, xz[:, 1])])
    B = np.column_stack([np.interp(b_s, s, xz[:, 0]), np.interp(b_s, s, xz[:, 1])])
    dist = np.linalg.norm(A[:, None, :] - B[None, :, :], axis=2)
    i, j = np.unravel_index(np.argmin(dist), dist.shape)
    assert dist[i, j] < 0.3 * sc.strip_thickness_mm
    px, py = _to_px(sc, 0.5 * (A[i] + B[j]))
    dark = darkness(map_coordinates(img, [[py], [px]], order=1)[0], op.background_level)
    full = 1 - op.strip_level / op.background_level
    assert dark == pytest.approx(full, abs=0.05 * full)


def test_strip_union_of_parts_equals_the_single_polygon_without_overlap():
    """Without overlap the union of the strip's two halves is the strip polygon's coverage exactly
    (the halves overlap along the strip, so no seam shows where they meet)."""
    from pipeline.synth.raster import polygon_patch

    sc = Scenario(fold="open")
    r = Renderer(sc, CLEAN)
    _, strip = r.shapes(60 / sc.fps)
    shape = (sc.height_px, sc.width_px)
    (i0, i1, j0, j1), cov_parts = strip.patch(shape, (0.0, 0.0))
    (a0, a1, b0, b1), cov_one = polygon_patch(strip.poly, shape)
    full_a, full_b = np.zeros(shape), np.zeros(shape)
    full_a[i0:i1, j0:j1] = cov_parts
    full_b[a0:a1, b0:b1] = cov_one
    assert cov_parts.max() == 1.0
    assert np.max(np.abs(full_a - full_b)) < 1e-12


def test_flat_strip_rests_on_the_support():
    sc = Scenario()
    r = Renderer(sc, CLEAN)
    col0, row0 = sc.origin_px
    assert r.y_support == pytest.approx(row0 + sc.strip_thickness_mm / sc.mm_per_px / 2)
    img = r.ideal(0)
    col = img[:, 30]                                   # away from the strip: background over support
    op = CLEAN
    frac = (op.background_level - col) / (op.background_level - op.support_level)
    # the edge of the support band (50 % level) sits at the strip's underside
    assert frac.sum() == pytest.approx(sc.height_px - r.y_support - 0.5, abs=0.02)


@pytest.mark.parametrize("support", ["dark", "reflective"])
def test_strip_meets_its_support_with_no_seam(support):
    """Strip and support share an edge: the pixel across it holds strip and support only, no background."""
    sc = Scenario(strip_row_px=150.4)          # support surface at row 152.4: pixel 152 is split 0.9 / 0.1
    op = CLEAN.replace(support=support)
    r = Renderer(sc, op)
    col = r.levels(0)[:, 256]                  # under the strip, away from the drop
    y_s = r.y_support
    i = int(np.floor(y_s + 0.5))
    c_strip = y_s - (i - 0.5)                  # the part of pixel i above the surface: the strip
    below = op.support_level if support == "dark" else op.reflectivity * op.strip_level
    assert col[i] == pytest.approx(c_strip * op.strip_level + (1 - c_strip) * below, abs=1e-9)
    # between the strip's upper edge and the support band: nothing as light as the background
    top = int(np.ceil(y_s - sc.strip_thickness_mm / sc.mm_per_px + 0.5))
    assert col[top:i + 3].max() < 0.5 * op.background_level


def test_noise_level_matches_request_on_flat_patches():
    sc = Scenario(n_frames=4, impact_frame=1.0)
    for depth in (8, 12, 16):
        op = Optics(noise=0.02, shot_fraction=0.5, gradient_x=0.0, gradient_y=0.0, bit_depth=depth)
        frames = list(render_frames(sc, op, seed=3))
        fs = 2 ** depth - 1
        assert frames[0].dtype == (np.uint8 if depth == 8 else np.uint16)
        bg = np.stack([f[5:35, 5:120] for f in frames]).astype(float) / fs
        sup = np.stack([f[-30:-5, 5:120] for f in frames]).astype(float) / fs
        assert bg.std() == pytest.approx(0.02, rel=0.04)
        assert bg.mean() == pytest.approx(op.background_level, abs=0.002)
        # shot-noise variance scales with the level, read noise does not
        expect = 0.02 ** 2 * (0.5 * op.support_level / op.background_level + 0.5)
        assert sup.var() == pytest.approx(expect, rel=0.08)


def test_bit_depth_range_and_saturation():
    sc = Scenario(n_frames=3, impact_frame=1.0)
    for depth in (8, 12, 16):
        op = Optics(background_level=1.1, bit_depth=depth)
        f = next(render_frames(sc, op))
        assert f.max() == 2 ** depth - 1            # clipped at full scale, never above
        assert (f == 2 ** depth - 1).mean() > 0.3
        assert f.min() < 0.2 * 2 ** depth


def test_reflection_is_the_mirror_image():
    sc = Scenario(height_px=512, strip_row_px=200.3, impact_frame=30.0, drop_radius_mm=0.8,
                  impact_velocity_m_s=0.5)
    op = CLEAN.replace(support="reflective")
    r = Renderer(sc, op)
    img = r.ideal(0)
    c = sc.drop_center_mm(0.0)
    cx, cy = _to_px(sc, c)
    ys = r.y_support
    top = darkness(img[:int(ys - 10)], op.background_level)
    lo = int(ys + sc.strip_thickness_mm / sc.mm_per_px + 3)
    band = (op.support_level - img[lo:]) / op.support_level
    yy, xx = np.mgrid[:img.shape[0], :img.shape[1]]
    for d, rows in ((top, yy[:int(ys - 10)]), (band, yy[lo:])):
        assert (d * xx[:len(d)]).sum() / d.sum() == pytest.approx(cx, abs=0.05)
    my = (band * yy[lo:]).sum() / band.sum()
    assert my == pytest.approx(2 * ys - cy, abs=0.05)
    # the same silhouette, scaled by the mirror's reflectance
    assert band.sum() == pytest.approx(top.sum(), rel=1e-3)


def test_frontlit_look():
    sc = Scenario(impact_frame=20.0)
    op = CLEAN.replace(lighting="frontlit")
    img = Renderer(sc, op).ideal(10)
    cx, cy = _to_px(sc, sc.drop_center_mm(10 / sc.fps))
    col0, row0 = sc.origin_px
    bg = img[5, 5]
    assert bg == pytest.approx(op.background_level)
    assert img[int(round(row0)), int(col0) + 20] > 3 * bg             # strip lighter than the background
    assert img[int(cy), int(cx)] > 2 * bg                             # grey drop
    win = img[int(cy) - 60:int(cy) + 60, int(cx) - 60:int(cx) + 60]
    iy, ix = np.unravel_index(np.argmax(win), win.shape)
    assert ix - 60 < -5 and iy - 60 < -5                              # highlight up and left


def test_textured_backlight_is_static_and_of_the_given_strength():
    """Optics.texture: a static pattern on the illumination, the same in every frame, its relative
    standard deviation the one given (over the background), smoothed over texture_px."""
    sc = Scenario(impact_frame=20.0)
    op = CLEAN.replace(texture=0.1, texture_px=6.0, gradient_x=0.0, gradient_y=0.0)
    r = Renderer(sc, op, seed=4)
    plain = Renderer(sc, CLEAN.replace(gradient_x=0.0, gradient_y=0.0), seed=4)
    a, b, p2, p3 = r.ideal(2), r.ideal(3), plain.ideal(2), plain.ideal(3)
    bg = (p2 == op.background_level) & (p3 == op.background_level)   # background in both frames
    assert bg.mean() > 0.5
    rel = a / p2 - 1.0
    assert np.std(rel[bg]) == pytest.approx(0.1, rel=0.25)
    assert np.allclose(a[bg], b[bg])                                 # static
    # smoothed: neighbouring pixels correlate (a 6 px Gaussian: about 0.99 one px apart)
    assert np.corrcoef(rel[:, :-1].ravel(), rel[:, 1:].ravel())[0, 1] > 0.95


def test_satellite_trails_the_drop_and_merges_into_the_liquid():
    """Scenario.satellite_radius: a disc of that radius, satellite_gap R above the drop's centre, in
    the falling frames and after impact until its bottom reaches the liquid's top (the quarter
    frame found by satellite_merge_s), gone from then on; the truth unchanged; impossible sizes
    refused."""
    base = Scenario(impact_frame=10.0, n_frames=60, height_px=400)
    sc = base.replace(satellite_radius=0.4, satellite_gap=2.2)
    r_px = 0.4 * sc.drop_radius_mm / sc.mm_per_px
    with_sat, plain = Renderer(sc, CLEAN), Renderer(base, CLEAN)
    for k in (0, 5):
        x, z = sc.drop_center_mm(k / sc.fps)
        cx, cy = _to_px(sc, np.array([x, z + 2.2 * sc.drop_radius_mm]))
        a, b = with_sat.ideal(k), plain.ideal(k)
        inside = (int(round(cy)), int(round(cx + 0.8 * r_px)))
        assert a[inside] < 0.3 < b[inside]                             # the satellite's dark body
        outside = (int(round(cy - 1.4 * r_px)), int(round(cx)))
        assert a[outside] == pytest.approx(b[outside])                # background beyond it
    t_m = sc.satellite_merge_s
    assert sc.impact_time_s < t_m < (sc.n_frames - 1) / sc.fps
    k_m = int(np.ceil(t_m * sc.fps))
    cap = sc.liquid(t_m, 0.01)
    x, z = sc.drop_center_mm(t_m)
    gap = np.max(cap.arc(max_step=0.01)[:, 1]) - (z + (2.2 - 0.4) * sc.drop_radius_mm)
    # touching by then, and not yet a quarter frame before (the two close at under U = 1 mm/ms)
    assert 0.0 <= gap <= 0.25 / sc.fps * 1e3 * sc.impact_velocity_m_s
    assert sc.satellite_mm(t_m - 0.5 / sc.fps) is not None and sc.satellite_mm(t_m) is None
    assert np.array_equal(with_sat.ideal(k_m + 3), plain.ideal(k_m + 3))   # merged: nothing left of it
    pd.testing.assert_frame_equal(truth_frames(sc), truth_frames(base))
    for bad in (dict(satellite_radius=1.0), dict(satellite_radius=-0.1), dict(satellite_radius=0.5, satellite_gap=1.4)):
        with pytest.raises(ParameterError, match="satellite"):
            base.replace(**bad)


def test_clear_drop_bright_rim_look():
    """A clear drop front-lit (rim_level): the rim's level within rim_width R of the free surface,
    the body's beyond it, the background outside, for the falling disc and for the liquid on the
    strip (its rim along the arc, not along the wetted strip)."""
    sc = Scenario(impact_frame=20.0, drop_radius_mm=1.0)
    op = CLEAN.replace(lighting="frontlit", drop_level=0.2, rim_level=0.7, rim_width=0.1, spot_size=0.1)
    r = Renderer(sc, op)
    img = r.ideal(10)
    cx, cy = _to_px(sc, sc.drop_center_mm(10 / sc.fps))
    R = sc.drop_radius_mm / sc.mm_per_px                          # 50 px: the rim is 5 px wide
    for ang in np.deg2rad([0.0, 60.0, 120.0, 180.0, 270.0]):     # (the highlight lies up-left, at 135)
        at = lambda rho: float(map_coordinates(img, [[cy + rho * math.sin(ang)], [cx + rho * math.cos(ang)]],
                                               order=1)[0])
        assert at(R - 2.5) == pytest.approx(0.7, abs=0.01)        # the rim
        assert at(R - 8.0) == pytest.approx(0.2, abs=0.01)        # the body
        assert at(R + 2.0) == pytest.approx(op.background_level, abs=0.01)
    # on the strip: the liquid's rim follows its free surface down to the contact lines
    k = 60
    drop, _ = r.shapes(k / sc.fps)
    arc = drop.outline
    lv = r.levels(k)
    c = np.mean(arc, axis=0)
    for p in arc[len(arc) // 8:: len(arc) // 4][:3]:              # points along the arc, off its ends
        inward = (c - p) / np.hypot(*(c - p))
        q = p + 0.5 * op.rim_width * drop.r_eq * inward
        assert lv[int(round(q[1])), int(round(q[0]))] == pytest.approx(0.7, abs=0.02)
    with pytest.raises(ParameterError, match="rim_width"):
        Optics(rim_width=0.0)
    with pytest.raises(ParameterError, match="rim_level"):
        Optics(rim_level=-0.1)


def test_edge_enhancement_over_and_undershoots_every_edge():
    """sharpen: an unsharp mask after the noise.  Noise-free, across the falling drop's side edge
    (backlit: dark drop, bright background) the level just inside dips below the drop's own and
    just outside rises above the background's, by the same amount (the mask's two sides); far from
    the edge both are unchanged, and the noise is amplified."""
    sc = Scenario(impact_frame=20.0)
    plain = CLEAN.replace(defocus_px=0.6)
    sharp = plain.replace(sharpen=1.0)
    a = Renderer(sc, plain).frame(10).astype(float) / 255
    b = Renderer(sc, sharp).frame(10).astype(float) / 255
    cx, cy = _to_px(sc, sc.drop_center_mm(10 / sc.fps))
    R = sc.drop_radius_mm / sc.mm_per_px
    row = int(round(cy))
    x_in, x_out = int(round(cx + R - 1.5)), int(round(cx + R + 1.5))
    over = a[row, x_in] - b[row, x_in]            # darker inside (the drop is dark)
    under = b[row, x_out] - a[row, x_out]         # lighter outside
    assert over > 0.03 and under > 0.03 and abs(over - under) < 0.5 * max(over, under)
    assert abs(b[row, int(round(cx + R + 12))] - a[row, int(round(cx + R + 12))]) < 2.5 / 255
    noisy = Renderer(sc, Optics(noise=0.02, sharpen=1.0)).frame(10).astype(float) / 255
    calm = Renderer(sc, Optics(noise=0.02)).frame(10).astype(float) / 255
    assert noisy[5:40, 5:120].std() > 1.3 * calm[5:40, 5:120].std()
    with pytest.raises(ParameterError, match="sharpen"):
        Optics(sharpen=-1.0)


def test_uneven_illumination_and_dust():
    sc = Scenario(n_frames=10, impact_frame=8.0)
    op = CLEAN.replace(vignetting=0.3)
    img = Renderer(sc, op).ideal(0)
    assert img[0, 0] / img[5, sc.width_px // 2] == pytest.approx(0.7 / (1 - 0.3 * 0.0 - 0.3 * (
        (sc.height_px / 2 - 5 - 0.5) ** 2 / ((sc.width_px - 1) ** 2 / 4 + (sc.height_px - 1) ** 2 / 4))), rel=1e-3)
    dusty = Renderer(sc, CLEAN.replace(dust=30), seed=5)
    clean = Renderer(sc, CLEAN)
    a, b = dusty.ideal(0), dusty.ideal(6)
    ratio = a / clean.ideal(0)
    assert ratio.max() <= 1 + 1e-12 and ratio.min() < 0.9           # specks darken
    far = slice(0, 30)                                                # rows the drop never crosses
    assert np.array_equal(a[far], b[far])                            # static


def test_lossy_compression_option():
    sc = Scenario(n_frames=3, impact_frame=1.0)
    base = Optics(noise=0.0)
    f0 = next(render_frames(sc, base)).astype(float)
    f1 = next(render_frames(sc, base.replace(jpeg_quality=20))).astype(float)
    err = f1 - f0
    assert np.sqrt(np.mean(err ** 2)) > 0.3 and abs(err.mean()) < 1.0


def test_determinism_with_a_seed():
    sc = Scenario(n_frames=15, impact_frame=5.0)
    op = Optics(dust=5)
    a = list(render_frames(sc, op, seed=11))
    b = list(render_frames(sc, op, seed=11))
    c = list(render_frames(sc, op, seed=12))
    assert all(np.array_equal(x, y) for x, y in zip(a, b))
    assert not np.array_equal(a[3], c[3])


def test_from_centerlines_follows_the_given_history():
    ref = Scenario(fold="open", n_frames=80)
    times = np.arange(0, 80, 4) / ref.fps
    s = np.linspace(0, ref.strip_length_mm, 41)
    xz = np.stack([ref.centerline_mm(t, s) for t in times])
    cl = np.array([ref.contacts_mm(t)[0] for t in times])
    cr = np.array([ref.contacts_mm(t)[1] for t in times])
    sc = Scenario.from_centerlines(times, s, xz, cl, cr, final_state="open", drop_radius_mm=1.0,
                                   impact_velocity_m_s=1.0, fps=ref.fps, impact_time_s=ref.impact_time_s)
    assert sc.n_frames == 77 and sc.final_state_truth == "open"
    tc = truth_centerline(sc)
    for k in (0, 40, 76):                     # at the sample instants the truth is the given nodes
        got = tc[tc.frame == k][["x_mm", "z_mm"]].to_numpy()
        want = np.stack([np.interp(np.linspace(0, 8, sc.n_truth_nodes), s, xz[k // 4, :, i]) for i in (0, 1)], 1)
        assert np.abs(got[::5] - want[::5]).max() < 2e-3   # spline vs linear between coarse nodes
        assert np.allclose(sc.centerline_mm(times[k // 4], s), xz[k // 4], atol=1e-12)
    tf = truth_frames(sc)
    t_first = times[np.isfinite(cl)][0]
    w = tf.time_s >= t_first
    assert np.allclose(tf.contact_left_mm[w], np.interp(tf.time_s[w], times, cl))
    # between the impact instant and the first sample with contacts the wet zone grows from the impact point
    early = (tf.phase == "contact") & ~w
    assert early.sum() == 3
    grow = tf.spreading_mm[early].to_numpy()
    assert np.all(np.diff(grow) > 0) and grow[-1] < cr[np.isfinite(cr)][0] - cl[np.isfinite(cl)][0]
    img = Renderer(sc, CLEAN).ideal(60)
    assert img.min() < 0.2
    with pytest.raises(ParameterError, match="xz_mm"):
        Scenario.from_centerlines(times, s, xz[:, :-1], cl, cr, final_state="open", drop_radius_mm=1.0,
                                  impact_velocity_m_s=1.0, fps=ref.fps)
    with pytest.raises(ParameterError, match="final_state"):
        Scenario.from_centerlines(times, s, xz, cl, cr, final_state="closed", drop_radius_mm=1.0,
                                  impact_velocity_m_s=1.0, fps=ref.fps)
    # a caller's state that contradicts the shared rule on the last frame's truth is refused
    assert sc.final_encapsulation == pytest.approx(_shared_rule_on_truth_files(sc), abs=1e-9)
    assert sc.final_encapsulation < 0.6
    with pytest.raises(ParameterError, match="contradicts the shared rule"):
        Scenario.from_centerlines(times, s, xz, cl, cr, final_state="encapsulated", drop_radius_mm=1.0,
                                  impact_velocity_m_s=1.0, fps=ref.fps, impact_time_s=ref.impact_time_s)


def test_from_centerlines_state_checked_against_the_shared_rule():
    """A wrapping history is accepted as encapsulated and refused as open; near the threshold a
    contradiction is kept with a warning."""
    ref = Scenario.preset("fold-encapsulated", n_frames=90)
    times = np.arange(0, 90, 6) / ref.fps
    s = np.linspace(0, ref.strip_length_mm, 161)
    xz = np.stack([ref.centerline_mm(t, s) for t in times])
    cl = np.array([ref.contacts_mm(t)[0] for t in times])
    cr = np.array([ref.contacts_mm(t)[1] for t in times])
    kw = dict(drop_radius_mm=1.0, impact_velocity_m_s=1.0, fps=ref.fps, impact_time_s=ref.impact_time_s)
    sc = Scenario.from_centerlines(times, s, xz, cl, cr, final_state="encapsulated", **kw)
    assert sc.final_encapsulation > 0.85 and sc.final_state_truth == "encapsulated"
    with pytest.raises(ParameterError, match="contradicts the shared rule"):
        Scenario.from_centerlines(times, s, xz, cl, cr, final_state="open", **kw)
    # more liquid (5.5 mm^2) bulges out of the wrap and puts the last frame just below the threshold (within
    # 0.05): the contradiction is warned about and the caller's state kept
    from pipeline.geometry import ENCAPSULATION_THRESHOLD
    with pytest.warns(UserWarning, match="contradicts the shared rule"):
        sc = Scenario.from_centerlines(times, s, xz, cl, cr, final_state="encapsulated", liquid_area_mm2=5.5,
                                       **kw)
    assert ENCAPSULATION_THRESHOLD - 0.05 < sc.final_encapsulation < ENCAPSULATION_THRESHOLD
    # a prescribed fold given a state against its truth is refused too
    with pytest.raises(ParameterError, match="contradicts the shared rule"):
        Scenario(fold="open", final_state="encapsulated")
    assert Scenario(fold="open", final_state="open").final_state_truth == "open"
    assert sc.final_state_truth == "encapsulated"


def test_conditions_grid_covers_every_combination():
    from pipeline.synth import conditions_grid
    pts = list(conditions_grid(mm_per_px=[0.02, 0.025], drop_radius_px=[25, 40], noise=[0.0, 0.02],
                               preset=["flat", "fold-encapsulated"]))
    assert len(pts) == 16
    for point, sc, op in pts:
        assert sc.drop_radius_mm / sc.mm_per_px == pytest.approx(point["drop_radius_px"])
        assert op.noise == point["noise"]
        assert sc.fold == ("none" if point["preset"] == "flat" else "wrap")
    with pytest.raises(ParameterError, match="unknown grid axis"):
        list(conditions_grid(colour=[1]))


def test_cap_agrees_with_the_simulator_drop_geometry():
    # two independent implementations of physics.md section 4 on the same discrete strip
    from pipeline.sim.drop import drop_shape
    n = 60
    s = np.linspace(0.0, 4.6, n + 1)
    th = 0.9 * np.sin(np.pi * (s - 2.3) / 4.6)            # a strip curling up on both sides
    X = np.zeros((n + 1, 2))
    ds = s[1] - s[0]
    X[1:, 0] = np.cumsum(np.cos(0.5 * (th[1:] + th[:-1]))) * ds
    X[1:, 1] = np.cumsum(np.sin(0.5 * (th[1:] + th[:-1]))) * ds
    for s1, s2, area in ((1.03, 3.41, 1.5), (0.55, 4.07, 0.4), (2.0, 2.6, 2.0)):
        inside = (s > s1) & (s < s2)
        wet = np.vstack([[np.interp(s1, s, X[:, 0]), np.interp(s1, s, X[:, 1])], X[inside],
                         [np.interp(s2, s, X[:, 0]), np.interp(s2, s, X[:, 1])]])
        mine = build_cap(wet, area)
        sim = drop_shape(X, s1, s2, area)
        assert mine.phi == pytest.approx(sim.phi, rel=1e-9)
        assert mine.radius == pytest.approx(abs(sim.r), rel=1e-9)
        assert np.allclose(mine.center, sim.center, atol=1e-9)


def test_custom_spreading_law_and_optics_replace():
    law = lambda tp: 2.0 * (1.0 - math.exp(-tp / 5e-4))  # noqa: E731
    sc = Scenario(spreading_law=law)
    tf = truth_frames(sc)
    w = tf.phase == "contact"
    assert np.allclose(tf.spreading_mm[w], [law(t - sc.impact_time_s) for t in tf.time_s[w]], rtol=1e-12)
    assert sc.spreading_max_mm == pytest.approx(tf.spreading_mm.max())
    with pytest.raises(ParameterError, match="finite values"):
        Scenario(spreading_law=lambda tp: -1.0)
    with pytest.raises(ParameterError, match="wet zone"):
        Scenario(spreading_law=lambda tp: 9.0)
    op = Optics().replace(lighting="frontlit")
    assert op.background_level == 0.08 and op.strip_level > op.background_level
    assert Optics(drop_level=0.2).replace(lighting="frontlit").drop_level == 0.2   # set by hand: kept


def test_old_fold_name_is_refused_with_the_new_one():
    """The arms-closing fold was renamed (its old name "encapsulated" did not say its state): the old
    name gets a clear error naming "closing" and "wrap", not a generic unknown-fold message."""
    with pytest.raises(ParameterError, match="now called 'closing'.*'wrap'"):
        Scenario(fold="encapsulated")
