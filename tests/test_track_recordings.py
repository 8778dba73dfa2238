"""Whole-recording accuracy on synthetic recordings with ground truth (pipeline.synth).

Targets (strip >= 3 px thick, R >= 25 px, noise 2 % of the range): R within
0.2 %, U within 0.5 %, impact time within 0.3 frame, contact lines within
1 px RMS over every frame after impact, spreading_max within 1 %,
centreline within 0.5 px RMS in every frame, length within 1 %, final
state right.
"""

from __future__ import annotations

import numpy as np
import pytest

from pipeline.synth import Optics, Scenario, render_frames, truth_centerline, truth_frames, truth_summary
from pipeline.track import track_frames

FOLD = dict(n_frames=60, fold="open", fold_start_s=0.5e-3, fold_duration_s=2.5e-3)

CASES = {
    "flat-backlit": (dict(n_frames=50), dict()),
    "open-fold-backlit": (FOLD, dict()),
    "open-fold-frontlit": (FOLD, dict(lighting="frontlit")),
    "open-fold-dust-vignetting-jpeg": (FOLD, dict(dust=8, vignetting=0.3, jpeg_quality=85)),
    "flat-no-scale-12bit-defocus": (dict(n_frames=40, scale_given=False, drop_radius_mm=0.6),
                                    dict(bit_depth=12, defocus_px=1.2)),
    # the strip wrapping the drop on a mirror, its thickness not given (none is, here): the strip and
    # its reflection one band at rest; the wet zone, 6 of the 8 mm, dark above (the drop) and below
    # (its reflection).  It was lost (130 px worst frame on noise draw 3, 4.5 px on this one)
    "wrap-shiny-support": (dict(fold="wrap", spreading_max_mm=6.0, spreading_relax=0.0),
                           dict(support="reflective")),
}


@pytest.fixture(scope="module", params=list(CASES))
def tracked(request):
    sc_kw, op_kw = CASES[request.param]
    sc, op = Scenario(**sc_kw), Optics(**op_kw)
    frames = list(render_frames(sc, op, seed=7))
    res = track_frames(frames, fps=sc.fps, strip_length_mm=sc.strip_length_mm,
                       mm_per_px=sc.mm_per_px if sc.scale_given else None, gravity_m_s2=sc.gravity_m_s2,
                       full_scale=op.full_scale)
    tf = truth_frames(sc)
    return sc, res, tf, truth_centerline(sc), truth_summary(sc, tf, op)


def test_drop_radius_speed_and_impact_time(tracked):
    sc, res, _, _, truth = tracked
    s = res.summary
    assert abs(s["drop_radius_mm"] / truth["drop_radius_mm"] - 1) < 0.002
    assert abs(s["impact_velocity_m_s"] / truth["impact_velocity_m_s"] - 1) < 0.005
    assert abs(s["impact_frame"] - truth["impact_frame"]) < 0.3
    assert abs(s["impact_time_s"] - truth["impact_time_s"]) < 0.3 / sc.fps
    if not sc.scale_given:
        assert abs(s["mm_per_px"] / sc.mm_per_px - 1) < 0.002
        assert any("mm_per_px not given" in w for w in s["warnings"])


def test_contact_lines_every_frame_after_impact(tracked):
    sc, res, tf, _, truth = tracked
    f, g = res.frames.set_index("frame"), tf.set_index("frame")
    after = g.contact_left_mm.notna()
    assert f.contact_left_mm[after].notna().all() and f.contact_right_mm[after].notna().all()
    assert f.contact_left_mm[~after].isna().all()
    err = np.r_[f.contact_left_mm[after] - g.contact_left_mm[after],
                f.contact_right_mm[after] - g.contact_right_mm[after]] / sc.mm_per_px
    assert np.sqrt(np.mean(err ** 2)) < 1.0
    assert abs(res.summary["spreading_max_mm"] / truth["spreading_max_mm"] - 1) < 0.01
    assert not any("no contact lines found" in w for w in res.summary["warnings"])
    assert abs(res.summary["impact_position_mm"] - truth["impact_position_mm"]) / sc.mm_per_px < 1.0


def test_frames_after_impact_without_contact_lines_are_warned_about(monkeypatch):
    """A frame after impact whose contact lines cannot be measured is named in a warning, and its
    contact columns are empty (not silently missing)."""
    import pipeline.track.tracker as tracker
    sc = Scenario(n_frames=40)
    frames = list(render_frames(sc, Optics(), seed=7))
    measure, calls = tracker.measure_contacts, []

    def failing_on_two_frames(*args, **kwargs):
        calls.append(None)
        return None if len(calls) in (6, 7) else measure(*args, **kwargs)

    monkeypatch.setattr(tracker, "measure_contacts", failing_on_two_frames)
    res = track_frames(frames, fps=sc.fps, strip_length_mm=sc.strip_length_mm, mm_per_px=sc.mm_per_px)
    f = res.frames.set_index("frame")
    empty = [int(k) for k in f.index[(f.phase == "contact") & f.contact_left_mm.isna()]]
    assert len(empty) == 2 and empty[1] == empty[0] + 1
    assert f.loc[empty, ["contact_right_mm", "spreading_mm"]].isna().all().all()
    said = [w for w in res.summary["warnings"] if "no contact lines found" in w]
    assert len(said) == 1 and f"frames: {empty[0]}, {empty[1]})" in said[0]


def test_centreline_every_frame_and_length(tracked):
    sc, res, _, tc, truth = tracked
    cl = res.centerline
    worst = 0.0
    for k, grp in tc.groupby("frame"):
        mine = cl[cl.frame == k]
        assert np.isclose(mine.s_mm.iloc[-1], sc.strip_length_mm)      # length held to L
        x = np.interp(grp.s_mm, mine.s_mm, mine.x_mm)
        z = np.interp(grp.s_mm, mine.s_mm, mine.z_mm)
        e = np.hypot(x - grp.x_mm, z - grp.z_mm) / sc.mm_per_px
        worst = max(worst, float(np.sqrt(np.mean(e ** 2))))
    assert worst < 0.5
    assert res.summary["strip_stretch_max"] < 0.01
    assert res.summary["final_state"] == truth["final_state"]


def _encapsulation_truth(sc) -> list[float]:
    """The shared measure (pipeline.geometry) on the ground truth of the last 3 frames: the wet part of
    the true centreline between the true contact lines, around the true liquid centroid."""
    from pipeline.geometry import encapsulation_of, wet_polyline

    tf, tc = truth_frames(sc), truth_centerline(sc)
    out = []
    for k in sorted(tf.frame)[-3:]:
        r = tf[tf.frame == k].iloc[0]
        c = tc[tc.frame == k]
        wet = wet_polyline(c[["x_mm", "z_mm"]].to_numpy(), r.contact_left_mm, r.contact_right_mm,
                           s_nodes=c.s_mm.to_numpy())
        out.append(encapsulation_of(wet, (r.liquid_x_mm, r.liquid_z_mm)))
    return out


@pytest.mark.parametrize("fold", ["none", "open", "closing"])
def test_final_state_by_the_shared_rule(fold):
    """Flat, open fold, and the fold whose dry arms close over the drop: the tracker's state and
    encapsulation (the simulator's measure, docs/track.md) match the ones computed on the truth.

    The synthetic "closing" fold closes the strip's dry arms over the drop while the wet zone stays
    at the bottom: by the shared rule (the wet strip's wrap) it is open."""
    from pipeline.geometry import classify

    kw = dict(n_frames=50) if fold == "none" else dict(n_frames=60, fold=fold, fold_start_s=0.5e-3,
                                                       fold_duration_s=2.5e-3)
    sc, op = Scenario(**kw), Optics()
    frames = list(render_frames(sc, op, seed=5))
    res = track_frames(frames, fps=sc.fps, strip_length_mm=sc.strip_length_mm, mm_per_px=sc.mm_per_px,
                       full_scale=op.full_scale)
    e_true = float(np.median(_encapsulation_truth(sc)))
    s = res.summary
    assert s["final_state"] == classify(e_true) == "open"
    if fold != "closing":
        # the strip is seen in every frame but for a few points next to the contact lines on the fold
        # (the meniscus there shades the strip's one edge left outside the wet zone), no warning
        assert s["strip_inferred_max"] < 0.05 and res.centerline["observed"].mean() > 0.98
        assert not any("not seen" in w for w in s["warnings"])
    # (the closing fold included: its arms in front of the drop's silhouette once spoilt the tracked wet
    # zone and the free-surface circle, 0.66 against 0.28)
    assert abs(s["encapsulation"] - e_true) < 0.03, (s["encapsulation"], e_true)
    assert len(s["origin_px"]) == 2
    if fold == "closing":
        truth = truth_summary(sc, truth_frames(sc), op)
        assert abs(s["drop_radius_mm"] / truth["drop_radius_mm"] - 1) < 0.002
        assert abs(s["impact_velocity_m_s"] / truth["impact_velocity_m_s"] - 1) < 0.005
        assert abs(s["spreading_max_mm"] / truth["spreading_max_mm"] - 1) < 0.01


def test_closing_arms_in_front_of_the_drop_are_followed():
    """The strip narrower than the drop, its dry arms closing over it (bench row "closing dry arms"):
    over the drop's silhouette the arms are dark on dark, and at the end their tips meet above it.
    The arms' tips stay observed against the background and the hidden stretch between them and the
    wet zone is bridged (a dry arm is nearly straight), and the free-surface rays pass the arms lying
    in front of the drop to its outline beyond: every frame's centreline stays within 1 px RMS of the
    truth (0.76 px measured) and the contact lines within 0.6 px RMS (0.30 px).  (Carried rigidly with
    the wet zone as a hidden end, the arms were lost: 41 px worst frame, contact lines 6.3 px RMS.)"""
    from pipeline.bench.track import _errors

    sc, op = Scenario(fold="closing"), Optics()
    frames = list(render_frames(sc, op, seed=11))
    res = track_frames(frames, fps=sc.fps, strip_length_mm=sc.strip_length_mm, mm_per_px=sc.mm_per_px,
                       strip_thickness_mm=sc.strip_thickness_mm, full_scale=op.full_scale)
    tf = truth_frames(sc)
    e = _errors(sc, op, res, tf, truth_centerline(sc), truth_summary(sc, tf, op))
    assert e["centerline_worst_rms_px"] < 1.0, e
    assert e["contact_rms_px"] < 0.6 and e["contact_missing"] == 0, e
    assert abs(e["length_err_pct"]) < 1.0 and e["final_state_ok"], e
    # the arms' stretches over the drop are inferred, not seen: flagged per point and in a warning
    cl = res.centerline
    assert set(cl["observed"].unique()) <= {0, 1}
    last = cl[cl.frame == cl.frame.max()]
    assert 0.15 < 1.0 - last["observed"].mean() < 0.6
    first = cl[cl.frame == cl.frame.min()]
    assert first["observed"].all()
    assert any("not seen over more than 15 %" in w for w in res.summary["warnings"])


@pytest.mark.parametrize("rid", ["r16_fast", "r16_mid"])
def test_demo_final_state_and_encapsulation(rid):
    """Demo recordings (simulated histories, data/demo): the tracker's state is the simulator's, and its
    encapsulation is the shared measure on the rendered true shape of the last 3 frames within 0.03.

    (The simulator's own value, truth.json, is 0.02-0.04 higher: it keeps the wet zone pinned where it
    was at maximal spreading, while the rendered contact lines recede a little afterwards.)"""
    import json
    from pathlib import Path

    import pandas as pd

    from pipeline.geometry import encapsulation_of, wet_polyline
    from pipeline.track import track_recording

    demo = Path(__file__).resolve().parents[1] / "data" / "demo"
    truth = json.loads((demo / "truth.json").read_text())["recordings"][rid]
    tf = pd.read_csv(demo / f"{rid}.truth_frames.csv")
    tc = pd.read_csv(demo / f"{rid}.truth_centerline.csv")
    e_true = []
    for k in sorted(tf.frame)[-3:]:
        r, c = tf[tf.frame == k].iloc[0], tc[tc.frame == k]
        wet = wet_polyline(c[["x_mm", "z_mm"]].to_numpy(), r.contact_left_mm, r.contact_right_mm,
                           s_nodes=c.s_mm.to_numpy())
        e_true.append(encapsulation_of(wet, (r.liquid_x_mm, r.liquid_z_mm)))
    res = track_recording(demo / f"{rid}.avi")
    assert res.summary["final_state"] == truth["final_state_true"]
    assert abs(res.summary["encapsulation"] - float(np.median(e_true))) < 0.03



@pytest.mark.parametrize("rid", ["r16_fast", "r16_faster"])
def test_demo_closing_fold_dry_ends_inside_the_drop(rid):
    """Demo closing folds (data/demo): in the last ~12 frames the strip's dry ends cross above the drop,
    inside the rendered liquid cap's dark silhouette (no edge of their own there). They are carried by
    continuity, not pulled onto the drop's outline: the centreline is within 5 px RMS of the truth in each
    of the last 12 frames (r16_fast was 33-61 px at the last frame when the ends followed the outline)."""
    from pathlib import Path

    import pandas as pd

    from pipeline.track import track_recording

    demo = Path(__file__).resolve().parents[1] / "data" / "demo"
    tc = pd.read_csv(demo / f"{rid}.truth_centerline.csv")
    res = track_recording(demo / f"{rid}.avi")
    px = res.summary["mm_per_px"]
    cl = res.centerline
    last = int(cl.frame.max())
    assert last == int(tc.frame.max())
    for k in range(last - 11, last + 1):
        c, t = cl[cl.frame == k], tc[tc.frame == k]
        xt = np.interp(c.s_mm, t.s_mm, t.x_mm)
        zt = np.interp(c.s_mm, t.s_mm, t.z_mm)
        rms = np.sqrt(np.mean((c.x_mm - xt) ** 2 + (c.z_mm - zt) ** 2)) / px
        assert rms < 5.0, (k, rms)


@pytest.mark.parametrize("rid, missing_before", [("r16_fast", 3), ("r16_faster", 7)])
def test_demo_closing_folds_have_contact_lines_in_every_frame(rid, missing_before):
    """Demo closing folds (data/demo): at the end the strip closes round the drop's lower part and the
    rest of it is a ball above the mouth of the wet zone.  From a seed in the body below, every ray
    meets the wet zone and the free surface is not seen: ``missing_before`` frames had no contact lines
    (the summary's encapsulation then came from older frames).  Rays cast again from the mouth of the
    wet zone (pipeline.track.contact.mouth_seed) see the ball: contact lines in every frame after
    impact, on the drop's outline where it meets the strip (their arc lengths carry the guessed length
    of the hidden dry ends).  The carried ends take up the difference between the rest length and the
    chain's: with a fixed node count they had drifted with the seen part, the chain 327.7 -> 340.3 px
    over r16_fast's last 8 frames (L 333 px), and the contact lines 1.05 and 1.22 px RMS (r16_fast,
    r16_faster); now within the 1 px target (0.60 and 0.58 px)."""
    from pathlib import Path

    import pandas as pd

    from pipeline.track import track_recording

    demo = Path(__file__).resolve().parents[1] / "data" / "demo"
    tf = pd.read_csv(demo / f"{rid}.truth_frames.csv").set_index("frame")
    res = track_recording(demo / f"{rid}.avi")
    f = res.frames.set_index("frame")
    after = tf.index[tf.contact_left_mm.notna()]
    assert f.contact_left_mm.reindex(after).notna().all() and f.contact_right_mm.reindex(after).notna().all()
    err = np.r_[f.contact_left_mm.reindex(after) - tf.contact_left_mm[after],
                f.contact_right_mm.reindex(after) - tf.contact_right_mm[after]] / res.summary["mm_per_px"]
    assert np.sqrt(np.mean(err ** 2)) < 1.0
    assert np.max(np.abs(err)) < 6.0
