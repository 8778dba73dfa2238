"""Tracker accuracy over a grid of imaging conditions (pipeline.bench.track grid, synthetic truth).

A handful of grid points (small 384 x 192 recordings, 44 frames): every
target is checked against the truth files at each.  The whole grid (every
condition x flat / open fold / encapsulating fold / closing arms) is run by
``pipeline bench track`` (reports/bench/track.md).  Targets: R 0.2 %, U 0.5 %, impact time
0.3 frame, contact lines 1 px RMS after impact, spreading_max 1 %,
centreline 0.5 px RMS in every frame, length 1 %, final state right.
"""

from __future__ import annotations

import pytest

from pipeline.bench.track import GRID_CONDITIONS, TARGETS, grid_point, track_grid_point

POINTS = [
    ("backlit", "fold-open"),
    ("frontlit", "fold-open"),
    ("frontlit + vignetting 0.4", "fold-open"),
    # 11 % of the strip's level a pixel: the rest line placed with the thickness had broken off
    ("frontlit + noise 4 %", "fold-open"),
    # a clear drop seen as a bright rim round a dim body: R had been +0.52 % (the rim's half-level
    # crossing, on a peak the blur lowers, lies outside the outline), and the wrap lost its contact
    # lines in 26 frames (rays through the dim body into the wet zone were taken to have left the liquid)
    # front light with a 1.2 px defocus: the strip, brighter than the drop, blurred past the contact lines
    ("frontlit + defocus 1.2 px", "fold-open"),
    ("frontlit clear drop (bright rim)", "flat"),
    ("frontlit clear drop (bright rim)", "fold-open"),
    ("frontlit clear drop (bright rim)", "fold-encapsulated"),
    # a static pattern on the backlight, 10 % over 6 px: "no drop found" in every frame (Otsu's
    # threshold between the spread background and the drop fell short of five of its sigmas)
    ("textured backlight 10 %", "fold-closing"),
    ("no support", "fold-open"),
    ("dust 10", "fold-open"),
    ("vignetting 0.4", "flat"),
    ("jpeg 70", "fold-open"),
    ("no scale", "fold-open"),
    ("16 bit", "flat"),
    ("strip 3 px", "fold-open"),
    # a strong magnification: the rest line had been taken 0.7-0.9 px high
    ("strip 10 px", "fold-open"),
    # an opaque strip on an opaque support: found as the step of the support's edge (was: no strip found)
    ("strip as dark as its support", "fold-open"),
    ("strip as dark as its support", "fold-closing"),
    # its wrap: three nodes without an edge at the lift-off under the drop kept the prediction's kink
    # (0.53-0.59 px worst frame); bridged by a smooth curve (pipeline.track.strip.bridge_gaps)
    ("strip as dark as its support", "fold-encapsulated"),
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
    # no strip_thickness_mm: the strip over its mirror image is told from a strip twice as thick
    ("reflective, thickness not given", "fold-open"),
    ("reflective, thickness not given", "fold-encapsulated"),
    # a camera's edge enhancement: the overshoot inside the outline raised the rim level
    ("edge enhancement 0.7", "fold-encapsulated"),
    ("edge enhancement 0.7", "fold-closing"),
    # dry arms closing over the drop, in front of its silhouette
    ("backlit", "fold-closing"),
    ("jpeg 70", "fold-closing"),
    ("no scale", "fold-closing"),
]


@pytest.mark.parametrize("condition,preset", POINTS)
def test_every_target_at_grid_point(condition, preset):
    r = track_grid_point(condition, preset)
    assert "error" not in r, r.get("error")
    for key, limit in TARGETS.items():
        assert abs(r[key]) < limit, f"{key} = {r[key]:.3g} (target {limit})"
    assert r["contact_missing"] == 0
    assert r["final_state_ok"]


def test_wrap_fold_thin_strip_other_noise_seed():
    """The wrapping fold with a 3 px strip under another noise draw (seed 7): the wet zone turns up
    faster than its prediction and a stretch of it is left in the air beside the strip, where only its
    outer edge shows, 3 px away.  That lone edge is the strip's (a node in the air has no drop's
    outline next to it), so it is taken beyond the 1.5 px a lone edge is otherwise allowed: every
    target is met (it was lost: 24 px worst frame, the final state wrong)."""
    r = track_grid_point("strip 3 px", "fold-encapsulated", seed=7)
    assert "error" not in r, r.get("error")
    for key, limit in TARGETS.items():
        assert abs(r[key]) < limit, f"{key} = {r[key]:.3g} (target {limit})"
    assert r["final_state_ok"]


def test_grid_points_are_what_they_say():
    """The grid's conditions reach the renderer (a mislabelled point would test nothing)."""
    sc, op = grid_point("reflective, thickness not given", "fold-open")
    assert op.support == "reflective" and not sc.thickness_given
    from pipeline.synth.record import metadata
    assert "strip_thickness_mm" not in metadata(sc) and "strip_thickness_mm" in metadata(grid_point("backlit", "flat")[0])
    sc, op = grid_point("strip 3 px", "fold-open")
    assert sc.strip_thickness_mm / sc.mm_per_px == pytest.approx(3.0) and sc.fold == "open"
    sc, op = grid_point("R 25 px", "flat")
    assert sc.drop_radius_mm / sc.mm_per_px == pytest.approx(25.0) and op.noise == 0.02
    sc, op = grid_point("reflective + dust + vignetting", "fold-encapsulated")
    assert (op.support, op.dust, op.vignetting, sc.fold) == ("reflective", 8, 0.3, "wrap")
    assert sc.final_state_truth == "encapsulated"
    sc, op = grid_point("no scale", "flat")
    assert not sc.scale_given
    sc, op = grid_point("magnification 2x (R 70 px, strip 8 px)", "fold-closing")
    assert sc.drop_radius_mm / sc.mm_per_px == pytest.approx(70.0) and sc.strip_thickness_mm / sc.mm_per_px == \
        pytest.approx(8.0) and sc.width_px == 768
    sc, op = grid_point("frontlit clear drop (bright rim)", "fold-open")
    assert (op.lighting, op.rim_level, op.drop_level) == ("frontlit", 0.7, 0.25)
    sc, op = grid_point("frame rate 2/3 (drop 7.5 px a frame)", "flat")
    assert sc.fps == pytest.approx(6667.0) and sc.n_frames == 44
    assert set(c for c, _ in POINTS) <= set(GRID_CONDITIONS)


def _assert_every_target(e: dict) -> None:
    """Every target of the grid (TARGETS) met by the errors ``e`` of one run, no contact line missing,
    the final state right."""
    for key, limit in TARGETS.items():
        assert abs(e[key]) < limit, f"{key} = {e[key]:.3g} (target {limit})"
    assert e["contact_missing"] == 0 and e["final_state_ok"]

@pytest.mark.parametrize("preset,seed", [("fold-encapsulated", 3), ("fold-encapsulated", 7), ("fold-closing", 7)])
def test_folds_at_twice_the_magnification(preset, seed):
    """The grid's folds at 0.01 mm/px (R 70 px, an 8 px strip, 768 x 384 frames, the drop 10 px a
    frame).  The wrap on draw 3 (2.44 px worst frame): the contact lines move out up to 19 px a
    frame, so the liquid lay over the dry nodes beyond the last frame's contact line, dark on both
    sides, and the whole dry end was taken for hidden in the drop's silhouette and carried 5-8 px
    into the support; nodes within the wet zone's last outward move no longer count as hidden.  The
    wrap and the closing arms on draw 7 (1.13, 1.58 px: an end lost for a frame): the strip's
    search, 6 px, now reaches at least the drop's last move a frame.  Every target is met."""
    from pipeline.synth import Optics, Scenario, render_frames
    from pipeline.bench.track import GRID_BASE, GRID_PRESETS, track_synthetic
    sc = Scenario(**{**GRID_BASE, **GRID_PRESETS[preset], "width_px": 768, "height_px": 384, "mm_per_px": 0.01})
    op = Optics(noise=0.02)
    _, e = track_synthetic(sc, op, list(render_frames(sc, op, seed=seed)))
    _assert_every_target(e)


@pytest.mark.parametrize("seed", [3, 5])
def test_closing_arms_at_two_thirds_the_frame_rate(seed):
    """The grid's closing arms at 6667 frames/s (the drop 7.5 px a frame, the arms' tips up to 24 px).
    The tips stop within two frames at the end of the fold; predicted with the last motion damped
    they ran on 2.5 px each, and one arm's tip crossed the 7 px between the arms onto the other (4.1
    and 87 px worst frame).  Where the result shows a lost part, the prediction with the motion's last
    change added follows them; every target is met."""
    from pipeline.synth import render_frames
    from pipeline.bench.track import track_synthetic
    sc, op = grid_point("frame rate 2/3 (drop 7.5 px a frame)", "fold-closing", seed)
    assert sc.fps == pytest.approx(6667.0)
    _, e = track_synthetic(sc, op, list(render_frames(sc, op, seed=seed)))
    _assert_every_target(e)


def test_wrap_at_two_thirds_the_frame_rate():
    """The grid's wrap at 6667 frames/s, draw 11: the wet strip lifting off under the drop was
    predicted 2-2.4 px off; its lone lower edge (the upper face is under the liquid) lay beyond the
    1.5 px a lone edge may move, the stretch was left to the interpolation and kinked 3.3 px (1.0 px
    worst frame, length 1.2 % off).  Inside the wet zone the edge may now lie half the node's
    predicted move away: every target is met."""
    from pipeline.synth import render_frames
    from pipeline.bench.track import track_synthetic
    sc, op = grid_point("frame rate 2/3 (drop 7.5 px a frame)", "fold-encapsulated", 11)
    _, e = track_synthetic(sc, op, list(render_frames(sc, op, seed=11)))
    _assert_every_target(e)


@pytest.mark.parametrize("seed", [3, 5, 7, 11])
def test_clear_drop_closing_arms_beside_its_highlight(seed):
    """The clear drop's closing arms (front light, a bright rim round a dim body): in front of the
    body an arm passes its highlight and the rim, brighter than the strip; the side facing them
    was taken for a liquid cap hiding the strip, the arm's own lone edge there dropped and the
    stretch left to the prediction, which drifted 0.4 -> 2 px over four frames (draws 5 and 11:
    0.60 and 0.87 px worst frame); and where an arm passes the rim, the rim's own edges drew it
    along the rim for a frame or two (draws 3 and 7: 1.10 and 0.72 px).  With the drop a dim body,
    a side brighter than the strip is the rim or the highlight, and that edge is kept; a profile
    peaking well above the strip's level (an opaque strip lit alike all along) is the rim, and its
    edges are not taken: every target is met."""
    from pipeline.synth import render_frames
    from pipeline.bench.track import track_synthetic
    sc, op = grid_point("frontlit clear drop (bright rim)", "fold-closing", seed)
    _, e = track_synthetic(sc, op, list(render_frames(sc, op, seed=seed)))
    _assert_every_target(e)


@pytest.mark.parametrize("seed", [3, 5])
def test_wrap_with_a_satellite_droplet_above_the_drop(seed):
    """A satellite droplet (0.6 R) trailing the drop 2.5 R above its centre, merging into the liquid
    at frame 21 while the strip wraps it: the free-surface rays ran on past the liquid's top into
    the satellite and took its outline for the free surface (no circle in two frames, contact lines
    from the dark run's ends beyond the strip's end, then held 7-17 px off: 3.8 and 4.4 px RMS).
    The rays now see only what touches the strip; every target is met."""
    from pipeline.synth import render_frames
    from pipeline.bench.track import track_synthetic
    sc0, op = grid_point("backlit", "fold-encapsulated", seed)
    sc = sc0.replace(height_px=288, satellite_radius=0.6, satellite_gap=2.5)
    assert sc.impact_time_s < sc.satellite_merge_s < (sc.n_frames - 1) / sc.fps
    _, e = track_synthetic(sc, op, list(render_frames(sc, op, seed=seed)))
    _assert_every_target(e)


@pytest.mark.parametrize("seed", [3, 11])
def test_wrap_with_a_short_dry_arm(seed):
    """The liquid spreading further one way: the wrap's dry arms 62 and 18 px.  The short arm turns
    8 px a frame; the small step's tip was bent across it (its nodes next to the contact line,
    darkened by the meniscus, kept the tip off the arm's axis) and its end found short, and the chain
    stayed 3 % short to the end (5.0-5.1 px worst frame).  The tip now goes on the axis of the clean
    nodes next to it, and a larger step whose length is nearer the rest length is taken: every
    target is met."""
    from pipeline.synth import render_frames
    from pipeline.bench.track import track_synthetic
    sc, op = grid_point("asymmetric spreading (dry arms 62 / 18 px)", "fold-encapsulated", seed)
    assert sc.contact_asymmetry == pytest.approx(0.2)
    _, e = track_synthetic(sc, op, list(render_frames(sc, op, seed=seed)))
    _assert_every_target(e)


@pytest.mark.parametrize("seed", [3, 5])
def test_contact_lines_of_a_wrap_at_half_the_frame_rate(seed):
    """The wrap at 5000 frames/s (the drop 10 px a frame): where the chain doubles back and is cut,
    the last contact lines are carried onto the new chain, and the hold had measured each new line
    against that carried one: lines measured within 1.5 px of the truth were held 9-18 px off for 6
    frames (draw 3: contact lines 10.8 px RMS, spreading_max -4.1 %).  On draw 5 the lines were then
    taken 8 px up the arms after such a cut (5.4 px RMS), until the wet strip's lone lower edge could
    lie half its predicted move from the prediction.  The contact lines now meet their targets; the
    centreline does not (1.3-1.6 px in 2-3 frames of the fast fold, docs/track.md)."""
    from pipeline.synth import render_frames
    from pipeline.bench.track import track_synthetic
    sc0, op = grid_point("backlit", "fold-encapsulated", seed)
    sc = sc0.replace(fps=5000.0, n_frames=30, impact_frame=6.37)
    _, e = track_synthetic(sc, op, list(render_frames(sc, op, seed=seed)))
    assert e["contact_rms_px"] < TARGETS["contact_rms_px"] and e["contact_missing"] == 0
    assert abs(e["spreading_max_err_pct"]) < TARGETS["spreading_max_err_pct"]
    assert e["final_state_ok"]


@pytest.mark.parametrize("seed", [5, 7])
def test_no_contact_line_motion_from_lines_carried_onto_a_cut_chain(seed):
    """The wrap at 5000 frames/s over the grid's 44 frames (the fold closes completely): after a cut
    of a doubled-back stretch the last contact lines are carried onto the new chain by projection,
    which the arms' own fast motion puts 8 px off; the motion taken from the carried lines to the
    next frame's (5 px a frame) carried the prediction onto the free-surface circle's crossings 8 px
    up the arms, which then agreed with it frame after frame (contact lines 6.3 px RMS to the end,
    spreading_max +7 %).  No motion is now taken from carried lines: the contact targets are met
    (the centreline's are not at this frame rate, docs/track.md)."""
    from pipeline.synth import render_frames
    from pipeline.bench.track import track_synthetic
    sc0, op = grid_point("backlit", "fold-encapsulated", seed)
    sc = sc0.replace(fps=5000.0)
    assert (sc.n_frames, sc.impact_frame) == (44, 8.37)
    _, e = track_synthetic(sc, op, list(render_frames(sc, op, seed=seed)))
    assert e["contact_rms_px"] < TARGETS["contact_rms_px"] and e["contact_missing"] == 0
    assert abs(e["spreading_max_err_pct"]) < TARGETS["spreading_max_err_pct"]
    assert e["final_state_ok"]


@pytest.mark.parametrize("preset,seed", [("fold-open", 7), ("fold-encapsulated", 5), ("fold-closing", 5)])
def test_frontlit_defocused_ends_found_on_three_lines(preset, seed):
    """Front light with a 1.2 px defocus: the strip's level is under 20 noise sigmas, and a lifted
    end found on a single line along the strip moved by +-0.5 px frame to frame; the chain slid along
    itself by that (0.62-0.63 px worst frame on the open fold and the closing arms, spreading_max
    +1.18 % on the wrap).  Any end standing clear is now found on the mean of three lines across it
    where the noise is that high: every target is met."""
    from pipeline.synth import render_frames
    from pipeline.bench.track import track_synthetic
    sc, op = grid_point("frontlit + defocus 1.2 px", preset, seed)
    _, e = track_synthetic(sc, op, list(render_frames(sc, op, seed=seed)))
    _assert_every_target(e)


@pytest.mark.parametrize("seed", [5, 7])
def test_frontlit_defocused_wrap_spreading(seed):
    """Front light, defocus 0.9 px, the wrapping fold: while the free surface is flat the contact
    lines come from the dark run above the face, and the strip, brighter than the drop, adds its
    blurred face's level to that run past the contact lines (more at the smaller offsets, which the
    extrapolation to the face amplifies): spreading_max had been +1.32 / +1.44 % (draws 5 / 7).
    With each end taken half-way to the level beyond it, every target is met."""
    from pipeline.synth import render_frames
    from pipeline.bench.track import track_synthetic
    sc, op = grid_point("frontlit", "fold-encapsulated", seed)
    op = op.replace(defocus_px=0.9)
    _, e = track_synthetic(sc, op, list(render_frames(sc, op, seed=seed)))
    _assert_every_target(e)


@pytest.mark.parametrize("lighting", ["backlit", "frontlit"])
def test_drop_radius_under_a_strong_edge_enhancement(lighting):
    """An unsharp mask of amount 1.2 after the noise (Optics.sharpen): the overshoot inside the
    outline raised the rim level and the half-way crossing moved in (R -0.18 % backlit, -0.33 %
    front-lit); with the undershoot outside measured as the rim is and added to it, R is within
    0.1 % (+0.07, -0.08 %)."""
    from pipeline.synth import render_frames
    from pipeline.bench.track import track_synthetic
    sc, op = grid_point("frontlit" if lighting == "frontlit" else "backlit", "flat")
    op = op.replace(sharpen=1.2)
    _, e = track_synthetic(sc, op, list(render_frames(sc, op, seed=3)))
    assert abs(e["R_err_pct"]) < 0.1
    assert abs(e["U_err_pct"]) < TARGETS["U_err_pct"] and e["contact_rms_px"] < TARGETS["contact_rms_px"]


@pytest.mark.parametrize("fold", ["none", "open"])
def test_every_target_with_wide_spreading(fold):
    """A fast impact spreads the drop to Delta = 6 R (Delta/2R = 3, high Weber number): the free surface
    near the contact lines lies ~3 R from the drop's centre, beyond the falling drop's size; the outline
    rays must reach it (with rays of 1.9 R the circle, fitted to the middle of the arc only, came out too
    flat: contact lines 1.3 px RMS, spreading_max +1.3 to +1.6 %)."""
    from pipeline.bench.track import GRID_BASE, _errors
    from pipeline.synth import Optics, Scenario, render_frames, truth_centerline, truth_frames, truth_summary
    from pipeline.track import track_frames

    sc = Scenario(**{**GRID_BASE, "spreading_max_mm": 4.2, "fold": fold})
    op = Optics(noise=0.02)
    frames = list(render_frames(sc, op, seed=3))
    tf, tc = truth_frames(sc), truth_centerline(sc)
    res = track_frames(frames, fps=sc.fps, strip_length_mm=sc.strip_length_mm, mm_per_px=sc.mm_per_px,
                       gravity_m_s2=sc.gravity_m_s2, strip_thickness_mm=sc.strip_thickness_mm,
                       full_scale=op.full_scale)
    r = _errors(sc, op, res, tf, tc, truth_summary(sc, tf, op))
    for key, limit in TARGETS.items():
        assert abs(r[key]) < limit, f"{key} = {r[key]:.3g} (target {limit})"
    assert r["contact_missing"] == 0 and r["final_state_ok"]


def test_closing_arm_left_on_the_background_is_found_again():
    """Closing arms on a shiny support with dust and vignetting, under noise draw 11: an arm turning
    over the drop faster than its prediction is left behind on the background, where no edge pulls it
    back, and stayed lost (worst frame 55.6 px).  Turned about its contact line back onto the dark line
    the image shows (pipeline.track.strip.reacquire_end), it is followed again: worst frame 3.7 px (the
    contact creep of the closing fold, docs/track.md, is what is left).  The final state stays right."""
    r = track_grid_point("reflective + dust + vignetting", "fold-closing", seed=11)
    assert "error" not in r, r.get("error")
    assert r["centerline_worst_rms_px"] < 5.0
    assert r["contact_missing"] == 0 and r["final_state_ok"]
    assert abs(r["R_err_pct"]) < TARGETS["R_err_pct"] and abs(r["U_err_pct"]) < TARGETS["U_err_pct"]


def test_arm_beyond_the_image_is_not_cut():
    """An impact off the centre (0.42 L) drives a closing arm out of the image's top: its nodes there
    have no edges, and the chain can turn back on itself beyond the border.  Cut there as a loop drawn
    by edges would be (doubling_back), the end was pulled back into view and the part in view lost:
    95 px worst frame.  A stretch out of view is not cut: 31 px, as without the cut (an end out of
    view is a limit: docs/track.md), the warning given, the final state right, the contact lines
    within 1 px in every frame until the end leaves the view, and the frames left without contact
    lines named in a warning (after the end left, the chain slid some 30 px along itself)."""
    import dataclasses
    import re

    import numpy as np

    from pipeline.bench.track import track_synthetic
    from pipeline.synth import render_frames, truth_frames
    sc, op = grid_point("backlit", "fold-closing")
    sc = dataclasses.replace(sc, impact_position_mm=0.42 * sc.strip_length_mm)
    res, e = track_synthetic(sc, op, list(render_frames(sc, op, seed=3)))
    out = [w for w in res.summary["warnings"] if "out of view" in w and "strip end" in w]
    assert len(out) == 1
    first_out = int(re.search(r"first: (\d+)", out[0]).group(1))
    assert e["centerline_worst_rms_px"] < 40.0
    assert e["final_state_ok"]
    tf = truth_frames(sc).set_index("frame")
    f = res.frames.set_index("frame")
    before = [k for k in tf.index[tf.contact_left_mm.notna()] if k < first_out]
    for side in ("contact_left_mm", "contact_right_mm"):
        err = (f.loc[before, side] - tf.loc[before, side]).abs() / sc.mm_per_px
        assert err.max() < 1.0, err.max()
    missing = sorted(int(k) for k in f.index[f.contact_left_mm.isna()] if k in tf.index[tf.contact_left_mm.notna()])
    if missing:
        named = [w for w in res.summary["warnings"] if w.startswith("no contact lines found")]
        assert len(named) == 1 and all(re.search(rf"\b{k}\b", named[0]) for k in missing), named


@pytest.mark.parametrize("condition, seed, before", [("strip 3 px", 7, 0.64), ("R 60 px, 512 px wide", 5, 0.86)])
def test_arm_just_hidden_in_front_of_the_drop_is_carried_with_its_motion(condition, seed, before):
    """Closing arms sweeping over the backlit drop are, for a frame or a few, wholly hidden in front of
    it, and carried: turned rigidly with the wet zone's chord next to the contact line.  Carried from
    the last frame's shape, an end just hidden lagged by its last turn (the chord rotates less than the
    arm): the tips 1.5 px off, worst frame ``before`` px.  From the prediction's shape (the last
    motion, damped) every target is met.  (An end hidden for longer keeps its last shape: the demo's
    closing drops, test_track_recordings, hold their limits.)"""
    r = track_grid_point(condition, "fold-closing", seed=seed)
    assert "error" not in r, r.get("error")
    for key, limit in TARGETS.items():
        assert abs(r[key]) < limit, f"{key} = {r[key]:.3g} (target {limit})"
    assert TARGETS["centerline_worst_rms_px"] < before
    assert r["contact_missing"] == 0 and r["final_state_ok"]


def test_fast_blurred_closing_arm_keeps_its_tip():
    """Closing arms blurred by defocus (1.5 px) and their motion (exposure 0.8) near the image's top,
    noise draw 7: an arm's last two nodes hooked 3 px back down it, the end's search and the next
    frame's prediction followed the hook, and the strip was lost from the next frame to the end (worst
    frame 106 px, with the short gaps under the drop bridged and without the hook check).  A tip turning
    back on its arm is cut (pipeline.track.strip.tip_hooks): worst frame under 0.8 px, contact lines
    and the final state right."""
    r = track_grid_point("defocus 1.5 px + exposure 0.8", "fold-closing", seed=7)
    assert "error" not in r, r.get("error")
    assert r["centerline_worst_rms_px"] < 0.8
    assert r["contact_rms_px"] < TARGETS["contact_rms_px"]
    assert r["contact_missing"] == 0 and r["final_state_ok"]


@pytest.mark.parametrize("seed, before", [(3, 1.00), (11, 5.61)])
def test_thick_closing_arm_hidden_in_front_of_the_drop(seed, before):
    """A 10 px strip's closing arm in front of the backlit drop is dark on dark; a node or two amid the
    hidden stretch showed edges (the refraction spot's, the outline's), which split the stretch, so it
    was not bridged and the arm followed the outline (worst frame ``before`` px).  In front of a drop
    as dark as the strip such islands are bridged over: every target met (0.36-0.37 px over four noise
    draws)."""
    r = track_grid_point("strip 10 px", "fold-closing", seed=seed)
    assert "error" not in r, r.get("error")
    for key, limit in TARGETS.items():
        assert abs(r[key]) < limit, f"{key} = {r[key]:.3g} (target {limit})"
    assert TARGETS["centerline_worst_rms_px"] < before
    assert r["contact_missing"] == 0 and r["final_state_ok"]


@pytest.mark.parametrize("condition, seed, before", [("frontlit + noise 4 %", 3, 12.7),
                                                     ("frontlit + noise 4 %", 5, 15.7),
                                                     ("frontlit + vignetting 0.4", 7, 8.0), ("frontlit", 11, 2.9)])
def test_closing_arm_does_not_loop_at_the_drops_outline(condition, seed, before):
    """Front-lit, a closing arm meets the drop's grey outline where the drop bulges past it: the
    outline's edge pulled a few nodes out, frame after frame, until the chain made a loop a few px
    across (the arm then a loop's length short at its tip: worst frame ``before`` px, length off by
    2-3 %).  A chain doubling back within 1.5 thicknesses is cut (pipeline.track.strip.doubling_back)
    and the contact lines are placed on the new chain: worst frame under 1.6 px, contact lines within
    1 px RMS where the noise is 2 %, the final state right."""
    r = track_grid_point(condition, "fold-closing", seed=seed)
    assert "error" not in r, r.get("error")
    assert r["centerline_worst_rms_px"] < 1.6 < before
    if "noise" not in condition:
        assert r["contact_rms_px"] < TARGETS["contact_rms_px"]
    assert r["contact_missing"] == 0 and r["final_state_ok"]


@pytest.mark.parametrize("condition, before", [("frontlit", (3.47, 0.84)), ("strip 3 px", (3.81, 6.48)),
                                               ("defocus 1.5 px + exposure 0.8", (4.23, 7.74))])
def test_closing_contact_lines_at_a_grazing_crossing(condition, before):
    """An arm closing over the drop meets the free-surface circle at a grazing angle: the wet face lies
    within 0.3 px of the circle over 20 px of strip, and the crossing is not located by the image (it
    crept 5-9 px up or down the arm: contact lines ``before[0]`` px RMS, spreading_max ``before[1]`` %
    off).  Weighed against the prediction by the crossing's slope (pipeline.track.contact.
    fuse_with_prediction), the contact lines meet their 1 px target.  At that angle a wet face offset
    by 0.17 px moves the crossing by about 2 px: the face lies half the known thickness from the
    centreline, not half the width a defocus shows (4.33 px for 4; the defocused arms' spreading_max
    was +1.25 % with it), and spreading_max stays within its 1 % target."""
    r = track_grid_point(condition, "fold-closing")
    assert "error" not in r, r.get("error")
    assert r["contact_rms_px"] < TARGETS["contact_rms_px"] < before[0]
    assert r["contact_missing"] == 0 and r["final_state_ok"]
    assert abs(r["spreading_max_err_pct"]) < TARGETS["spreading_max_err_pct"]


def _tilted(condition, preset, degrees, seed=3):
    """A grid point's recording as seen by a camera tilted by ``degrees`` (the frames rotated about
    the image centre, bilinear), its truth centreline in the rotated image's px, and the tracking."""
    import cv2
    import numpy as np

    from pipeline.synth import render_frames, truth_centerline, truth_frames, truth_summary
    from pipeline.synth.render import Renderer
    from pipeline.track import track_frames

    sc, op = grid_point(condition, preset, seed)
    frames = list(render_frames(sc, op, seed=seed))
    h, w = frames[0].shape
    M = cv2.getRotationMatrix2D(((w - 1) / 2, (h - 1) / 2), degrees, 1.0)
    rot = [cv2.warpAffine(f.astype(np.float32), M, (w, h), flags=cv2.INTER_LINEAR,
                          borderMode=cv2.BORDER_REPLICATE).astype(f.dtype) for f in frames]
    res = track_frames(rot, fps=sc.fps, strip_length_mm=sc.strip_length_mm, mm_per_px=sc.mm_per_px,
                       gravity_m_s2=sc.gravity_m_s2, strip_thickness_mm=sc.strip_thickness_mm,
                       full_scale=op.full_scale)
    rd = Renderer(sc, op, seed)
    tc = truth_centerline(sc)
    c0, r0 = res.summary["origin_px"]
    worst = 0.0
    for k, grp in tc.groupby("frame"):
        p = rd.to_px(np.c_[grp.x_mm, grp.z_mm]) @ M[:, :2].T + M[:, 2]
        mine = res.centerline[res.centerline.frame == k]
        u = c0 + np.interp(grp.s_mm, mine.s_mm, mine.x_mm) / sc.mm_per_px
        v = r0 - np.interp(grp.s_mm, mine.s_mm, mine.z_mm) / sc.mm_per_px
        worst = max(worst, float(np.sqrt(np.mean((u - p[:, 0]) ** 2 + (v - p[:, 1]) ** 2))))
    tf = truth_frames(sc)
    return res, worst, truth_summary(sc, tf, op)


@pytest.mark.parametrize("condition, preset, degrees", [("backlit", "flat", -2.0), ("backlit", "fold-open", 3.0),
                                                       ("frontlit", "fold-open", -3.0),
                                                       ("reflective support", "fold-open", 2.0)])
def test_tilted_camera(condition, preset, degrees):
    """A camera tilted by 2-3 degrees (the strip at rest 10-16 px higher at one end than the other):
    the rest detection follows the strip along the line fitted to a first pass (it had found only the
    180 px of the 300 px strip lying within its search of the row it started from, and the whole
    recording was lost: 16-32 px worst frame at 1-3 degrees), and a resting end's tip follows the
    axis of the strip next to it (the support stops the strip only from below: the tip's noise,
    clipped there, walked it 2 px up, 0.99 px worst frame at -2 degrees).  The tilt itself is found
    first, as the shear of the rows under which the strip's band is darkest (front light, no support
    and a shiny support tilted by 3 degrees were not found at all, or lost: 80-110 px).  Centreline
    within 0.5 px RMS of the rotated truth in every frame, in the image's axes; R, U, impact and the
    state as untilted; the summary's strip_rest_angle_deg is the tilt."""
    res, worst, truth = _tilted(condition, preset, degrees)
    s = res.summary
    assert worst < TARGETS["centerline_worst_rms_px"], worst
    assert abs(s["drop_radius_mm"] / truth["drop_radius_mm"] - 1) * 100 < TARGETS["R_err_pct"]
    assert abs(s["impact_velocity_m_s"] / truth["impact_velocity_m_s"] - 1) * 100 < TARGETS["U_err_pct"]
    assert abs(s["spreading_max_mm"] / truth["spreading_max_mm"] - 1) * 100 < TARGETS["spreading_max_err_pct"]
    assert s["final_state"] == truth["final_state"]
    assert abs(s["strip_stretch_max"]) < 0.01
    assert s["strip_rest_angle_deg"] == pytest.approx(degrees, abs=0.05)


@pytest.mark.parametrize("condition", ["backlit", "frontlit", "no support"])
def test_thick_strip_at_rest(condition):
    """A 10 px strip (a strong magnification), flat: the levels beyond its edges had been taken inside
    it (2.5-5 px beyond a guessed 1.5 px half thickness) and the line found from a first pass kept:
    the whole strip 0.92, 0.74 and 0.57 px high in every frame."""
    import dataclasses

    from pipeline.bench.track import track_synthetic
    from pipeline.synth import render_frames

    sc, op = grid_point(condition, "flat")
    sc = dataclasses.replace(sc, strip_thickness_mm=10 * sc.mm_per_px)
    res, e = track_synthetic(sc, op, list(render_frames(sc, op, seed=3)))
    assert e["centerline_worst_rms_px"] < 0.25
    assert abs(res.summary["strip_thickness_px"] - 10.0) < 0.3


def test_strip_paler_than_its_support_is_a_clear_error():
    """A translucent strip (grey level 0.5 of the range against a 0.8 background) on a support darker
    than it: the rest detection takes the support's top for the upper-most band and finds no line
    darker than what lies on both sides.  A MeasurementError naming the frame, not a traceback (it was
    a ValueError from an empty run of columns)."""
    from pipeline.errors import MeasurementError
    from pipeline.synth import Optics, render_frames
    from pipeline.track import track_frames

    sc, _ = grid_point("backlit", "flat")
    op = Optics(noise=0.02, strip_level=0.5)
    frames = list(render_frames(sc, op, seed=3))
    with pytest.raises(MeasurementError, match="no strip found in frame 0"):
        track_frames(frames, fps=sc.fps, strip_length_mm=sc.strip_length_mm, mm_per_px=sc.mm_per_px,
                     full_scale=op.full_scale)


def test_strip_blurred_into_its_support_is_a_clear_error():
    """A 4 px strip under a 2.5 px (sigma) defocus on a grey support: its profile is a bump of 0.06 over
    the support's edge.  Without the known thickness the rest detection took that edge for a strip
    0.6 px thick and, its ends extrapolated along the flat row, spanning columns 2968-3797 of a
    384 px wide frame; the recording then failed with "the drop misses the strip".  Now the rest
    ends stay in the frame, and a line far off the known thickness is refused at frame 0."""
    from pipeline.errors import MeasurementError
    from pipeline.synth import Optics, render_frames
    from pipeline.track import track_frames
    from pipeline.track.image import make_normalizer
    from pipeline.track.strip import measure_rest

    sc, _ = grid_point("backlit", "flat")
    op = Optics(noise=0.0, defocus_px=2.5)
    frames = list(render_frames(sc, op, seed=3))
    f0 = make_normalizer(frames[0], op.full_scale, feature_px=0.6 * min(frames[0].shape))(frames[0])
    st = measure_rest(f0)
    assert st is not None
    assert st.nodes[:, 0].min() >= -1.0 and st.nodes[:, 0].max() <= f0.shape[1]
    with pytest.raises(MeasurementError, match="no strip found in frame 0.*0.6 px thick.*4.0 px"):
        track_frames(frames, fps=sc.fps, strip_length_mm=sc.strip_length_mm, mm_per_px=sc.mm_per_px,
                     strip_thickness_mm=sc.strip_thickness_mm, full_scale=op.full_scale)


@pytest.mark.parametrize("preset", ["flat", "fold-open", "fold-encapsulated"])
def test_strip_on_a_black_support(preset, monkeypatch):
    """A black support (0.05 of the range against the strip's 0.12 and the background's 0.8): strip
    and support are one dark band from the strip's top down, darkest in the support.  With the
    strip's thickness known, the strip at rest is the band's top h (the darkest row, the support's,
    had been taken for it, and no strip was found: MeasurementError); every target is then met.
    (At 0.03 the open fold comes to 0.58 px worst frame; the closing arms miss at both, docs/track.)"""
    import pipeline.bench.track as B
    monkeypatch.setitem(B.GRID_CONDITIONS, "black support", ({}, dict(support_level=0.05)))
    r = track_grid_point("black support", preset)
    assert "error" not in r, r.get("error")
    for key, limit in TARGETS.items():
        assert abs(r[key]) < limit, f"{key} = {r[key]:.3g} (target {limit})"
    assert r["contact_missing"] == 0 and r["final_state_ok"]


@pytest.mark.parametrize("name, optics", [("noise 6 %", dict(noise=0.06)),
                                          ("dim background 0.3", dict(background_level=0.3))])
def test_noisy_and_dim_recordings(name, optics, monkeypatch):
    """Noise of 6 % of the range, or a dim recording (background at 0.3 of the range, noise 2 %: 6.7 %
    of the background in the feature map): the background's per-pixel spread reached the rough drop
    threshold's significance limit, and no drop was found in any frame (MeasurementError).  The rough
    position is taken on the feature map smoothed over ~2 px (ROUGH_SMOOTH_PX): every target met."""
    import pipeline.bench.track as B
    monkeypatch.setitem(B.GRID_CONDITIONS, name, ({}, optics))
    r = track_grid_point(name, "fold-open")
    assert "error" not in r, r.get("error")
    for key, limit in TARGETS.items():
        assert abs(r[key]) < limit, f"{key} = {r[key]:.3g} (target {limit})"
    assert r["contact_missing"] == 0 and r["final_state_ok"]


@pytest.mark.parametrize("lighting, amplitude, jitter", [("backlit", 0.15, 0.0), ("backlit", 0.0, 0.1),
                                                         ("frontlit", 0.1, 0.0)])
def test_lamp_flicker_and_exposure_jitter(lighting, amplitude, jitter):
    """Mains-powered lamps flicker at 100 Hz and a high-speed camera's exposure jitters: every frame's
    gain is 1 + A sin(2 pi 100 Hz t) + N(0, jitter) (A 10-15 %, jitter 10 %), the background estimated
    from the first frame only.  Every target holds on the open fold: the edges are half-way crossings
    between levels measured locally in each frame, not fixed thresholds."""
    import numpy as np

    from pipeline.bench.track import _errors
    from pipeline.synth import render_frames, truth_centerline, truth_frames, truth_summary
    from pipeline.track import track_frames

    sc, op = grid_point("backlit" if lighting == "backlit" else "frontlit", "fold-open", 3)
    rng = np.random.default_rng(0)
    frames = []
    for i, f in enumerate(render_frames(sc, op, seed=3)):
        g = 1 + amplitude * np.sin(2 * np.pi * 100.0 * i / sc.fps + 0.7) + jitter * rng.normal()
        frames.append(np.clip(np.rint(f.astype(float) * g), 0, op.full_scale).astype(f.dtype))
    tf = truth_frames(sc)
    res = track_frames(frames, fps=sc.fps, strip_length_mm=sc.strip_length_mm, mm_per_px=sc.mm_per_px,
                       gravity_m_s2=sc.gravity_m_s2, strip_thickness_mm=sc.strip_thickness_mm,
                       full_scale=op.full_scale)
    e = _errors(sc, op, res, tf, truth_centerline(sc), truth_summary(sc, tf, op))
    _assert_every_target(e)
    # a frame's gain is no corruption (the first frame's check rescales the raw frames to their range)
    assert not [w for w in res.summary["warnings"] if "corrupt" in w]


@pytest.mark.parametrize("condition, preset, gamma", [("backlit", "fold-open", 0.45),
                                                      ("defocus 1.5 px + exposure 0.8", "flat", 0.45),
                                                      ("frontlit", "fold-open", 1.5)])
def test_tone_curve_given_in_the_metadata(condition, preset, gamma):
    """A recording stored through a tone curve (stored = linear ** gamma, as some camera exports): the
    half-way edges move with it (R off by 0.4-1.5 %, beyond its 0.2 % target, checked here on the
    raw frames), and with ``intensity_gamma`` the frames are linearised first and every target holds."""
    import numpy as np

    from pipeline.bench.track import _errors
    from pipeline.synth import render_frames, truth_centerline, truth_frames, truth_summary
    from pipeline.track import track_frames

    sc, op = grid_point(condition, preset, 3)
    fs = op.full_scale
    frames = [np.clip(np.rint(fs * (f.astype(float) / fs) ** gamma), 0, fs).astype(f.dtype)
              for f in render_frames(sc, op, seed=3)]
    tf = truth_frames(sc)
    truth = truth_summary(sc, tf, op)
    kw = dict(fps=sc.fps, strip_length_mm=sc.strip_length_mm, mm_per_px=sc.mm_per_px, gravity_m_s2=sc.gravity_m_s2,
              strip_thickness_mm=sc.strip_thickness_mm, full_scale=fs)
    raw = track_frames(frames, **kw)
    assert abs(raw.summary["drop_radius_mm"] / truth["drop_radius_mm"] - 1) * 100 > TARGETS["R_err_pct"]
    res = track_frames(frames, intensity_gamma=gamma, **kw)
    assert res.summary["intensity_gamma"] == gamma
    e = _errors(sc, op, res, tf, truth_centerline(sc), truth)
    _assert_every_target(e)


@pytest.mark.parametrize("value", ["saturated", "dead"])
def test_stuck_sensor_column_through_the_contact_line(value):
    """A sensor column stuck saturated or dead in every frame, through the wrapping fold's right contact
    line (column 250): without its repair the strip was thrown 21 px off and the contact lines 49 px
    RMS (saturated), or 6 px RMS (dead).  Found in the first frame, repaired in every frame and
    warned about: every target is met."""
    from pipeline.synth import render_frames
    from pipeline.bench.track import track_synthetic
    sc, op = grid_point("backlit", "fold-encapsulated", 3)
    frames = list(render_frames(sc, op, seed=3))
    for f in frames:
        f[:, 250] = op.full_scale if value == "saturated" else 0
    res, e = track_synthetic(sc, op, frames)
    _assert_every_target(e)
    assert any("stuck sensor column" in w and "column 250" in w for w in res.summary["warnings"])


@pytest.mark.parametrize("preset", ["fold-encapsulated", "fold-closing"])
def test_hot_pixels(preset):
    """300 saturated sensor pixels (0.4 % of a 384 x 192 frame) at fixed places in every frame: found
    in the first frame (a single pixel above all 8 neighbours) and repaired in every frame, every target
    holds (without the repair the wrapping fold's contact lines were 3.7 px RMS and spreading_max 4 %
    off, the closing arms' centreline 1.2 px), and the summary counts them."""
    import numpy as np

    from pipeline.bench.track import _errors
    from pipeline.synth import render_frames, truth_centerline, truth_frames, truth_summary
    from pipeline.track import track_frames

    sc, op = grid_point("backlit", preset, 3)
    frames = list(render_frames(sc, op, seed=3))
    rng = np.random.default_rng(1)
    h, w = frames[0].shape
    ys, xs = rng.integers(0, h, 300), rng.integers(0, w, 300)
    for f in frames:
        f[ys, xs] = op.full_scale
    tf = truth_frames(sc)
    res = track_frames(frames, fps=sc.fps, strip_length_mm=sc.strip_length_mm, mm_per_px=sc.mm_per_px,
                       gravity_m_s2=sc.gravity_m_s2, strip_thickness_mm=sc.strip_thickness_mm,
                       full_scale=op.full_scale)
    assert 100 < res.summary["stuck_pixels"] <= 300
    assert any("stuck pixel" in w for w in res.summary["warnings"])
    e = _errors(sc, op, res, tf, truth_centerline(sc), truth_summary(sc, tf, op))
    _assert_every_target(e)


def _with_bar(frames, full_scale, where, rows=14):
    """Frames with a camera's information bar burnt in: ``rows`` black rows at the top or bottom with
    the frame number, rate and exposure in white text."""
    import cv2
    import numpy as np
    out = []
    for i, f in enumerate(frames):
        g = np.asarray(f).copy()
        h = g.shape[0]
        sl = slice(0, rows) if where == "top" else slice(h - rows, h)
        g[sl] = 0
        y = rows - 3 if where == "top" else h - 3
        cv2.putText(g, f"Frame {i:05d}  10000 fps  1/20000 s", (4, y), cv2.FONT_HERSHEY_PLAIN, 0.8, int(full_scale), 1)
        out.append(g)
    return out


@pytest.mark.parametrize("preset, where", [("fold-open", "top"), ("fold-encapsulated", "top"),
                                           ("fold-open", "bottom")])
def test_burnt_in_information_bar(preset, where):
    """A black bar with white text (frame number, rate, exposure) burnt into the top or bottom rows, as
    camera software exports it: left out of the measurement (it had been taken for the strip at rest at
    the bottom, "no strip found", and at the top it hid the drop, "no drop found"), with a warning; every
    target holds and origin_px is where it is without the bar (the full frame's rows)."""
    from pipeline.bench.track import _errors
    from pipeline.synth import render_frames, truth_centerline, truth_frames, truth_summary
    from pipeline.track import track_frames

    sc, op = grid_point("backlit", preset, 3)
    clean = list(render_frames(sc, op, seed=3))
    kw = dict(fps=sc.fps, strip_length_mm=sc.strip_length_mm, mm_per_px=sc.mm_per_px, gravity_m_s2=sc.gravity_m_s2,
              strip_thickness_mm=sc.strip_thickness_mm, full_scale=op.full_scale)
    res = track_frames(_with_bar(clean, op.full_scale, where), **kw)
    assert any("overlay bar" in w for w in res.summary["warnings"])
    ref = track_frames(clean, **kw)
    assert max(abs(a - b) for a, b in zip(res.summary["origin_px"], ref.summary["origin_px"])) < 0.05
    tf = truth_frames(sc)
    e = _errors(sc, op, res, tf, truth_centerline(sc), truth_summary(sc, tf, op))
    _assert_every_target(e)


def test_wrapped_strip_where_it_leaves_the_support():
    """The wrapped strip leaves the support at the drop's foot through a wedge-shaped gap.  Its lone
    lower edge faces that gap, and the level beyond it was taken 2.5-5 px out, on the support: the
    crossing lay on the strip's side of the gap, the centre up to 0.8 px high over 10-20 px either
    side of the foot (0.48 px RMS where the centre is 0.3 px to 2 h above its rest row).  The gap's
    own level, where the gap is resolved, brings that to 0.33 px (noise-free frames, so that the bias
    is what is measured; where the gap is narrower than the blur, under 1 px, the bias stays)."""
    import numpy as np

    from pipeline.synth import Optics, render_frames, truth_centerline
    from pipeline.synth.render import Renderer
    from pipeline.track import track_frames

    sc, _ = grid_point("backlit", "fold-encapsulated")
    op = Optics(noise=0.0)
    frames = list(render_frames(sc, op, seed=3))
    res = track_frames(frames, fps=sc.fps, strip_length_mm=sc.strip_length_mm, mm_per_px=sc.mm_per_px,
                       strip_thickness_mm=sc.strip_thickness_mm, full_scale=op.full_scale)
    k = sc.n_frames - 1
    tc = truth_centerline(sc)
    t = tc[tc.frame == k]
    mine = res.centerline[res.centerline.frame == k]
    rd = Renderer(sc, op, seed=3)
    truth = rd.to_px(np.c_[t.x_mm, t.z_mm])
    got = rd.to_px(np.c_[np.interp(t.s_mm, mine.s_mm, mine.x_mm), np.interp(t.s_mm, mine.s_mm, mine.z_mm)])
    h = sc.strip_thickness_mm / sc.mm_per_px
    lift = sc.origin_px[1] - truth[:, 1]            # height of the centre above its rest row, px
    wedge = (lift > 0.3) & (lift < 2 * h)
    assert wedge.sum() >= 10
    err = np.hypot(*(got - truth).T)
    assert np.sqrt(np.mean(err[wedge] ** 2)) < 0.4
