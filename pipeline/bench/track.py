"""``pipeline bench track``: accuracy, throughput and work-precision of the tracker.

Renders synthetic recordings with ground truth (:mod:`pipeline.synth`), tracks
them, and compares with the truth; a simple baseline (Otsu threshold + largest
contour + ``cv2.minEnclosingCircle`` for the drop, a 5-frame straight line for
U, a threshold + skeleton centreline for the strip) is measured in the same
run.  Throughput is full tracking of 512x256 8-bit frames on one core, with
the decode-only rate of the same AVI beside it.  Writes
``reports/bench/track.md``, ``track.csv`` and ``track_work_precision.png``.
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import os
import tempfile
import time
from pathlib import Path

import numpy as np
import pandas as pd

SCENARIOS = {
    "flat backlit": (dict(n_frames=60), dict()),
    "open fold backlit": (dict(n_frames=60, fold="open", fold_start_s=0.5e-3, fold_duration_s=2.5e-3), dict()),
    "open fold front-lit": (dict(n_frames=60, fold="open", fold_start_s=0.5e-3, fold_duration_s=2.5e-3),
                            dict(lighting="frontlit")),
    "open fold dust+vignetting+jpeg": (dict(n_frames=60, fold="open", fold_start_s=0.5e-3,
                                            fold_duration_s=2.5e-3),
                                       dict(dust=8, vignetting=0.3, jpeg_quality=85)),
    "flat, no scale, 12 bit, defocus 1.2 px, R 30 px": (dict(n_frames=40, scale_given=False, drop_radius_mm=0.6),
                                                        dict(bit_depth=12, defocus_px=1.2)),
    "open fold, shiny support": (dict(n_frames=60, fold="open", fold_start_s=0.5e-3, fold_duration_s=2.5e-3),
                                 dict(support="reflective")),
    "flat, wide spreading (Delta = 6 R, high Weber number)": (dict(n_frames=60, spreading_max_mm=6.0), dict()),
    "encapsulating fold (strip wraps the drop)": (dict(fold="wrap", spreading_max_mm=6.0, spreading_relax=0.0),
                                                  dict()),
    "closing dry arms (strip passes in front of the drop)": (dict(fold="closing"), dict()),
}


#: the tracker's targets (docs/track.md): |error| below these
TARGETS = {"R_err_pct": 0.2, "U_err_pct": 0.5, "t_impact_err_frames": 0.3, "contact_rms_px": 1.0,
           "spreading_max_err_pct": 1.0, "centerline_worst_rms_px": 0.5, "length_err_pct": 1.0}
#: the throughput's runs of each kind (decode only, tracking), interleaved; the fastest of each is reported
THROUGHPUT_REPEATS = 7

#: base of the robustness grid: a small, short recording (fast), fold over 2.5 ms
GRID_BASE = dict(n_frames=44, width_px=384, height_px=192, strip_length_mm=6.0, drop_radius_mm=0.7,
                 spreading_max_mm=1.8, impact_frame=8.37, fold_start_s=0.4e-3, fold_duration_s=2.4e-3)
GRID_PRESETS = {"flat": dict(fold="none"), "fold-open": dict(fold="open"),
                "fold-encapsulated": dict(fold="wrap", spreading_max_mm=4.4, spreading_relax=0.0),
                # the strip narrower than the drop: its dry arms close over it, passing in front of its
                # silhouette, their tips meeting above it (open by the shared rule)
                "fold-closing": dict(fold="closing")}

#: the conditions, one at a time off the base (name -> (scenario changes, optics changes))
GRID_CONDITIONS = {
    "backlit": ({}, {}),
    "frontlit": ({}, dict(lighting="frontlit")),
    "frontlit + vignetting 0.4": ({}, dict(lighting="frontlit", vignetting=0.4)),
    "frontlit + noise 4 %": ({}, dict(lighting="frontlit", noise=0.04)),
    "frontlit + defocus 1.2 px": ({}, dict(lighting="frontlit", defocus_px=1.2)),
    # a clear drop front-lit against a dark background: a bright rim (the light its surface reflects
    # at grazing angles) round a body nearly as dark as the background, a small highlight
    "frontlit clear drop (bright rim)": ({}, dict(lighting="frontlit", drop_level=0.25, rim_level=0.7,
                                                  spot_size=0.15)),
    "reflective support": ({}, dict(support="reflective")),
    "no support": ({}, dict(support="none")),
    "noise 4 %": ({}, dict(noise=0.04)),
    "defocus 1.5 px + exposure 0.8": ({}, dict(defocus_px=1.5, exposure=0.8)),
    "dust 10": ({}, dict(dust=10)),
    "vignetting 0.4": ({}, dict(vignetting=0.4)),
    "jpeg 70": ({}, dict(jpeg_quality=70)),
    # a camera's edge enhancement (unsharp mask after the noise): overshoot inside every edge,
    # undershoot outside, the noise amplified
    "edge enhancement 0.7": ({}, dict(sharpen=0.7)),
    "reflective + dust + vignetting": ({}, dict(support="reflective", dust=8, vignetting=0.3)),
    # the strip and its mirror image one band, twice its thickness, which the metadata does not give
    "reflective, thickness not given": (dict(thickness_given=False), dict(support="reflective")),
    "no scale": (dict(scale_given=False), {}),
    "12 bit": ({}, dict(bit_depth=12)),
    "16 bit": ({}, dict(bit_depth=16)),
    "strip 3 px": (dict(strip_thickness_mm=0.06), {}),
    "strip 6 px": (dict(strip_thickness_mm=0.12), {}),
    # a strong magnification
    "strip 10 px": (dict(strip_thickness_mm=0.2), {}),
    # an opaque strip on an opaque support (backlit): one dark region, the strip only a step of its edge
    "strip as dark as its support": ({}, dict(strip_level=0.05, support_level=0.05)),
    "R 25 px": (dict(drop_radius_mm=0.5, spreading_max_mm=1.3), {}),
    "R 60 px, 512 px wide": (dict(drop_radius_mm=1.2, spreading_max_mm=2.8, width_px=512, height_px=256,
                                  strip_length_mm=8.0), {}),
    # the same scene at twice the magnification (0.01 mm/px): R 70 px, an 8 px strip, the drop 10 px a frame
    "magnification 2x (R 70 px, strip 8 px)": (dict(mm_per_px=0.01, width_px=768, height_px=384), {}),
    # two thirds of the frame rate (6667 frames/s): the drop 7.5 px a frame, the fold over 16 frames,
    # the arms' tips up to 24 px a frame
    "frame rate 2/3 (drop 7.5 px a frame)": (dict(fps=6667.0), {}),
    # the liquid spreading further one way (contact_asymmetry 0.2): the wrap's dry arms 62 and 18 px,
    # the frame 288 px tall so that the long arm stays in view
    "asymmetric spreading (dry arms 62 / 18 px)": (dict(contact_asymmetry=0.2, height_px=288), {}),
    # a static pattern on the backlight (a grainy diffuser, specks on the optics): 10 % over 6 px
    "textured backlight 10 %": ({}, dict(texture=0.1)),
}


#: the wrap where the condition's liquid would not fit inside the arms with the preset's wet zone
#: (Scenario refuses a wrap whose liquid shows between its dry arms): its liquid area (in the view)
#: lowered to this fraction of the drop's pi R^2 until it fits, the drop's radius kept
GRID_WRAP_LIQUID = {"strip 10 px": 0.90, "R 60 px, 512 px wide": 0.95}


def grid_point(condition: str, preset: str, seed: int = 3):
    """(Scenario, Optics) of one robustness-grid point (noise 2 %, 0.02 mm/px)."""
    from pipeline.synth import Optics, Scenario
    sc_kw, op_kw = GRID_CONDITIONS[condition]
    pre = dict(GRID_PRESETS[preset])
    if preset == "fold-encapsulated" and "spreading_max_mm" in sc_kw:
        pre["spreading_max_mm"] = 2.45 * sc_kw["spreading_max_mm"]
    if preset == "fold-encapsulated" and condition in GRID_WRAP_LIQUID:
        r = sc_kw.get("drop_radius_mm", GRID_BASE["drop_radius_mm"])
        pre["liquid_area_mm2"] = GRID_WRAP_LIQUID[condition] * math.pi * r ** 2
    sc = Scenario(**{**GRID_BASE, **pre, **{k: v for k, v in sc_kw.items() if k != "spreading_max_mm"
                                             or preset != "fold-encapsulated"}})
    return sc, Optics(**{"noise": 0.02, **op_kw})


def track_grid_point(condition: str, preset: str, seed: int = 3) -> dict:
    """Render, track and compare one grid point; the errors (``TARGETS`` keys and more)."""
    from pipeline.synth import render_frames
    sc, op = grid_point(condition, preset, seed)
    try:
        _, e = track_synthetic(sc, op, list(render_frames(sc, op, seed=seed)))
    except Exception as exc:  # a refusal is a failed point, reported as such
        return {"condition": condition, "preset": preset, "error": f"{type(exc).__name__}: {exc}"}
    e["ok"] = bool(all(abs(e[k]) < v for k, v in TARGETS.items()) and e["final_state_ok"]
                   and e["contact_missing"] == 0)
    return {"condition": condition, "preset": preset, **e}


def track_synthetic(sc, op, frames, skip=()) -> tuple:
    """Track a synthetic recording's frames as the grid does (the scale and the thickness given
    where the scenario says so) and compare with its truth: ``(TrackResult, errors)``.  Frames in
    ``skip`` (ones the tracker is meant to leave out) are left out of the comparison."""
    from pipeline.synth import truth_centerline, truth_frames, truth_summary
    from pipeline.track import track_frames
    tf, tc = truth_frames(sc), truth_centerline(sc)
    truth = truth_summary(sc, tf, op)
    res = track_frames(frames, fps=sc.fps, strip_length_mm=sc.strip_length_mm,
                       mm_per_px=sc.mm_per_px if sc.scale_given else None, gravity_m_s2=sc.gravity_m_s2,
                       strip_thickness_mm=sc.strip_thickness_mm if sc.thickness_given else None,
                       full_scale=op.full_scale)
    kept = res
    if len(skip):
        tf, tc = tf[~tf.frame.isin(skip)], tc[~tc.frame.isin(skip)]
        kept = dataclasses.replace(res, frames=res.frames[~res.frames.frame.isin(skip)])
    return res, _errors(sc, op, kept, tf, tc, truth)


def _errors(sc, op, res, tf, tc, truth) -> dict:
    s = res.summary
    mpp = sc.mm_per_px
    f, g = res.frames.set_index("frame"), tf.set_index("frame")
    after = g.contact_left_mm.notna()
    el = (f.contact_left_mm[after] - g.contact_left_mm[after]) / mpp
    er = (f.contact_right_mm[after] - g.contact_right_mm[after]) / mpp
    e = np.r_[el, er]
    worst = 0.0
    for k, grp in tc.groupby("frame"):
        mine = res.centerline[res.centerline.frame == k]
        x = np.interp(grp.s_mm, mine.s_mm, mine.x_mm)
        z = np.interp(grp.s_mm, mine.s_mm, mine.z_mm)
        d = np.hypot(x - grp.x_mm, z - grp.z_mm) / mpp
        worst = max(worst, float(np.sqrt(np.mean(d ** 2))))
    return {
        "R_err_pct": 100 * (s["drop_radius_mm"] / truth["drop_radius_mm"] - 1),
        "U_err_pct": 100 * (s["impact_velocity_m_s"] / truth["impact_velocity_m_s"] - 1),
        "t_impact_err_frames": s["impact_frame"] - truth["impact_frame"],
        "contact_rms_px": float(np.sqrt(np.nanmean(e ** 2))) if e.size else np.nan,
        "contact_missing": int(np.isnan(e).sum()),
        "spreading_max_err_pct": 100 * (s["spreading_max_mm"] / truth["spreading_max_mm"] - 1),
        "centerline_worst_rms_px": worst,
        "length_err_pct": 100 * s["strip_stretch_max"],
        "final_state_ok": s["final_state"] == truth["final_state"],
    }


def _baseline(frames, sc, op, tf, tc) -> dict:
    """Threshold + contour + minEnclosingCircle; 5-frame line for U; skeleton centreline."""
    import cv2
    from skimage.filters import threshold_otsu
    from skimage.morphology import skeletonize

    full = op.full_scale
    imgs = [f.astype(np.float32) / full for f in frames]
    if op.lighting == "frontlit":
        imgs = [1 - im for im in imgs]
    thr = threshold_otsu(imgs[0])
    g = tf.set_index("frame")
    pre = [k for k in g.index if np.isnan(g.contact_left_mm[k]) and g.time_s[k] * sc.fps < sc.impact_frame - 1]
    col0, row0 = sc.origin_px
    strip_row = row0 - sc.strip_thickness_mm / sc.mm_per_px
    radii, ys = [], []
    for k in pre:
        mask = ((imgs[k] < thr) & (np.arange(imgs[k].shape[0])[:, None] < strip_row - 2)).astype(np.uint8)
        cnts, _ = cv2.findContours(mask, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_NONE)
        if not cnts:
            continue
        c = max(cnts, key=cv2.contourArea)
        (x, y), r = cv2.minEnclosingCircle(c)
        radii.append(r)
        ys.append((k, y))
    R = float(np.median(radii)) * sc.mm_per_px
    kk, yy = np.array(ys).T
    v = np.polyfit(kk[-5:], yy[-5:], 1)[0] * sc.mm_per_px * sc.fps / 1000
    # skeleton centreline, every frame, against the truth (distance to the truth curve)
    from scipy.spatial import cKDTree
    worst = 0.0
    for k, grp in tc.groupby("frame"):
        if k % 5:
            continue
        mask = imgs[k] < thr
        sk = skeletonize(mask & (np.arange(mask.shape[0])[:, None] < row0 + 3))
        yx = np.argwhere(sk)
        truth = np.column_stack([col0 + grp.x_mm / sc.mm_per_px, row0 - grp.z_mm / sc.mm_per_px])
        fine = np.column_stack([np.interp(np.linspace(0, 1, 4000), np.linspace(0, 1, len(truth)), truth[:, i])
                                for i in range(2)])
        d, _ = cKDTree(np.column_stack([yx[:, 1], yx[:, 0]])).query(fine)
        worst = max(worst, float(np.sqrt(np.mean(d ** 2))))
    return {"R_err_pct": 100 * (R / sc.drop_radius_mm - 1), "U_err_pct": 100 * (v / sc.impact_velocity_m_s - 1),
            "centerline_worst_rms_px": worst}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="pipeline bench track", description=__doc__.splitlines()[0])
    ap.add_argument("--out", default="reports/bench", help="folder of the results (default reports/bench)")
    ap.add_argument("--quick", action="store_true", help="fewer scenarios and settings")
    args = ap.parse_args(argv)

    os.environ.setdefault("OMP_NUM_THREADS", "1")
    try:
        import cv2
        cv2.setNumThreads(1)
    except Exception:  # pragma: no cover
        pass
    try:  # one core
        os.sched_setaffinity(0, {min(os.sched_getaffinity(0))})
    except (AttributeError, OSError):  # pragma: no cover
        pass
    from pipeline.io import open_recording
    from pipeline.outputs import write_text
    from pipeline.synth import Optics, Scenario, render_frames, render_recording, truth_centerline, truth_frames
    from pipeline.synth import truth_summary
    from pipeline.track import TrackSettings, track_frames

    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    rows = []
    names = list(SCENARIOS)[:2] if args.quick else list(SCENARIOS)
    rendered = {}
    for name in names:
        sc_kw, op_kw = SCENARIOS[name]
        sc, op = Scenario(**sc_kw), Optics(**op_kw)
        frames = list(render_frames(sc, op, seed=11))
        tf, tc = truth_frames(sc), truth_centerline(sc)
        truth = truth_summary(sc, tf, op)
        rendered[name] = (sc, op, frames, tf, tc, truth)
        if not rows:   # warm the compiled kernels once (not timed)
            track_frames(frames, fps=sc.fps, strip_length_mm=sc.strip_length_mm, mm_per_px=sc.mm_per_px,
                         full_scale=op.full_scale)
        t0 = time.perf_counter()
        res = track_frames(frames, fps=sc.fps, strip_length_mm=sc.strip_length_mm,
                           mm_per_px=sc.mm_per_px if sc.scale_given else None, gravity_m_s2=sc.gravity_m_s2,
                           strip_thickness_mm=sc.strip_thickness_mm if sc.thickness_given else None,
                           full_scale=op.full_scale)
        dt = time.perf_counter() - t0
        rows.append({"scenario": name, "method": "pipeline", **_errors(sc, op, res, tf, tc, truth),
                     "frames_per_s": len(frames) / dt})
        try:
            b = _baseline(frames, sc, op, tf, tc)
        except Exception as exc:  # the baseline may fail on hard cases; say so
            b = {"note": f"baseline failed: {type(exc).__name__}"}
        rows.append({"scenario": name, "method": "baseline (threshold+contour+minEnclosingCircle, "
                                                 "5-frame line, skeleton)", **b})

    # throughput: 512x256 8-bit AVI, decode-only vs decode + full tracking, same run
    sc, op = Scenario(n_frames=200, fold="open", fold_start_s=0.5e-3, fold_duration_s=5e-3), Optics()
    with tempfile.TemporaryDirectory() as tmp:
        paths = render_recording(sc, Path(tmp) / "bench.avi", op, seed=1)
        # best of THROUGHPUT_REPEATS of each (the machine may be shared: a run's speed drifts by 30 % and
        # more between minutes), interleaved so that both rates see the same spells
        t_decode = t_track = np.inf
        track_frames_warm = False
        for _ in range(THROUGHPUT_REPEATS):
            t0 = time.perf_counter()
            with open_recording(paths["video"]) as rec:
                frames = [np.asarray(f) for f in rec.iter_frames()]
            t_decode = min(t_decode, time.perf_counter() - t0)
            if not track_frames_warm:   # compile / warm the caches once
                track_frames(frames[:40], fps=sc.fps, strip_length_mm=sc.strip_length_mm, mm_per_px=sc.mm_per_px)
                track_frames_warm = True
            t0 = time.perf_counter()
            track_frames(frames, fps=sc.fps, strip_length_mm=sc.strip_length_mm, mm_per_px=sc.mm_per_px)
            t_track = min(t_track, time.perf_counter() - t0)
    n = len(frames)
    decode_fps = n / t_decode
    track_fps = n / t_track
    total_fps = n / (t_decode + t_track)

    # work-precision: settings vs error and run time
    sc, op, frames, tf, tc, truth = rendered[names[1] if len(names) > 1 else names[0]]
    settings = [
        ("rays 32, 1 round, 1 strip iteration, 4 px nodes", TrackSettings(n_rays=32, circle_iterations=1,
                                                                          strip_iterations=1, node_spacing_px=4.0)),
        ("rays 64, 1 round, 1 strip iteration, 3 px nodes", TrackSettings(n_rays=64, circle_iterations=1,
                                                                          strip_iterations=1, node_spacing_px=3.0)),
        ("default (128 rays, 2 rounds, 2 iterations, 2 px nodes)", TrackSettings()),
        ("rays 256, 3 rounds, 3 iterations, 1 px nodes", TrackSettings(n_rays=256, circle_iterations=3,
                                                                       strip_iterations=3, node_spacing_px=1.0)),
    ]
    if args.quick:
        settings = settings[1:3]
    wp = []
    for label, st in settings:
        t0 = time.perf_counter()
        res = track_frames(frames, fps=sc.fps, strip_length_mm=sc.strip_length_mm, mm_per_px=sc.mm_per_px,
                           full_scale=op.full_scale, settings=st)
        dt = time.perf_counter() - t0
        wp.append({"settings": label, "ms_per_frame": 1000 * dt / len(frames), **_errors(sc, op, res, tf, tc, truth)})
    wpd = pd.DataFrame(wp).sort_values("ms_per_frame").reset_index(drop=True)

    # robustness grid: every condition x preset, small recordings
    grid = []
    conds = list(GRID_CONDITIONS)[:3] if args.quick else list(GRID_CONDITIONS)
    for cond in conds:
        for pre in GRID_PRESETS:
            grid.append(track_grid_point(cond, pre))
    gdf = pd.DataFrame(grid)
    gdf.to_csv(out / "track_grid.csv", index=False, float_format="%.5g")

    df = pd.DataFrame(rows)
    df.to_csv(out / "track.csv", index=False, float_format="%.5g")
    wpd.to_csv(out / "track_work_precision.csv", index=False, float_format="%.5g")

    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig, axes = plt.subplots(1, 3, figsize=(12, 3.6))
    for ax, col, lab in zip(axes, ["R_err_pct", "contact_rms_px", "centerline_worst_rms_px"],
                            ["|R error| (%)", "contact lines RMS (px)", "worst-frame centreline RMS (px)"]):
        ax.loglog(wpd.ms_per_frame, np.abs(wpd[col]) + 1e-6, "o-")
        for _, r in wpd.iterrows():
            ax.annotate(r.settings.split(",")[0], (r.ms_per_frame, abs(r[col]) + 1e-6), fontsize=7)
        ax.set_xlabel("run time (ms / frame)")
        ax.set_ylabel(lab)
        ax.grid(True, which="both", alpha=0.3)
    fig.suptitle("tracker work-precision (open fold, backlit)")
    fig.tight_layout()
    fig.savefig(out / "track_work_precision.png", dpi=120)
    plt.close(fig)

    def fmt(v):
        if isinstance(v, (bool, np.bool_)):
            return "yes" if v else "NO"
        if isinstance(v, float):
            return "" if np.isnan(v) else f"{v:.3g}"
        return str(v)

    cols = ["scenario", "method", "R_err_pct", "U_err_pct", "t_impact_err_frames", "contact_rms_px",
            "spreading_max_err_pct", "centerline_worst_rms_px", "length_err_pct", "final_state_ok", "frames_per_s"]
    lines = ["# Tracker benchmark (`pipeline bench track`)", "",
             "Synthetic recordings with ground truth (pipeline.synth, 512x256, noise 2 %, strip 4 px, "
             "R 50 px unless said).  Targets: R 0.2 %, U 0.5 %, impact 0.3 frame, contact lines 1 px RMS, "
             "spreading_max 1 %, centreline 0.5 px RMS in every frame, length 1 %, final state right.", "",
             "| " + " | ".join(cols) + " |", "|" + "---|" * len(cols)]
    for _, r in df.iterrows():
        lines.append("| " + " | ".join(fmt(r.get(c, np.nan)) if c in r else "" for c in cols) + " |")
    try:
        load = "load average %.1f %.1f %.1f on %d cores" % (*os.getloadavg(), os.cpu_count() or 0)
    except OSError:  # pragma: no cover
        load = "load unknown"
    lines += ["", f"## Throughput (one core, 512x256 8-bit AVI, open fold, 200 frames, best of {THROUGHPUT_REPEATS})", "",
              f"Machine: {load} at the end of the run.", "",
              f"* decode only (baseline): {decode_fps:.0f} frames/s",
              f"* full tracking (after decoding): {track_fps:.0f} frames/s",
              f"* decode + tracking: {total_fps:.0f} frames/s", "",
              "## Work-precision (settings vs error and time)", "",
              "| settings | ms/frame | R err % | contact RMS px | worst centreline RMS px |", "|---|---|---|---|---|"]
    for _, r in wpd.iterrows():
        lines.append(f"| {r.settings} | {r.ms_per_frame:.2f} | {r.R_err_pct:.3f} | {r.contact_rms_px:.3f} | "
                     f"{r.centerline_worst_rms_px:.3f} |")
    lines += ["", "![work-precision](track_work_precision.png)", "",
              "## Robustness grid (384x192 px, 44 frames, 0.02 mm/px, noise 2 %, strip 4 px, R 35 px unless said)",
              "", "One condition at a time off the base; `ok`: every target met.  The metadata gives "
              "strip_thickness_mm, as the synthetic sidecar does, except where the condition says not.", "",
              "| condition | preset | ok | R % | U % | t_impact frames | contact RMS px | spreading_max % | "
              "worst centreline px | length % | final state |", "|---|---|---|---|---|---|---|---|---|---|---|"]
    gcols = ["R_err_pct", "U_err_pct", "t_impact_err_frames", "contact_rms_px", "spreading_max_err_pct",
             "centerline_worst_rms_px", "length_err_pct", "final_state_ok"]
    for _, r in gdf.iterrows():
        if isinstance(r.get("error"), str):
            lines.append(f"| {r.condition} | {r.preset} | NO | {r.error} |" + " |" * 7)
            continue
        lines.append(f"| {r.condition} | {r.preset} | {fmt(bool(r.ok))} | " +
                     " | ".join(fmt(r[c] if c != "final_state_ok" else bool(r[c])) for c in gcols) + " |")
    n_ok = int(gdf.get("ok", pd.Series(dtype=bool)).fillna(False).astype(bool).sum())
    lines += ["", f"{n_ok} of {len(gdf)} grid points meet every target.", ""]
    write_text(out / "track.md", "\n".join(lines))
    print("\n".join(lines))
    return 0
