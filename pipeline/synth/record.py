"""Ground truth of a scenario and the writing of a recording with its sidecars."""

from __future__ import annotations

import io as _io
import math
import os
from pathlib import Path

import numpy as np
import pandas as pd

from pipeline.errors import ParameterError
from pipeline.geometry import ENCAPSULATION_THRESHOLD
from pipeline.outputs import write_json, write_text
from pipeline.progress import progress
from pipeline.synth.optics import Optics
from pipeline.synth.render import Renderer
from pipeline.synth.scenario import Scenario

FRAME_COLUMNS = ["frame", "time_s", "phase", "drop_x_mm", "drop_z_mm", "drop_radius_mm", "contact_left_mm",
                 "contact_right_mm", "spreading_mm", "liquid_x_mm", "liquid_z_mm", "interface_radius_mm",
                 "fold_angle_deg"]


def truth_frames(scenario: Scenario) -> pd.DataFrame:
    """Per-frame truth at t = frame / fps (columns: :data:`FRAME_COLUMNS`, mm, s, deg).

    ``phase`` is "flight" before the impact instant and "contact" after;
    drop_x/z/radius are the falling disc's (empty after impact); liquid_x/z is
    the area centroid of the drop (disc or liquid region), interface_radius
    the radius of its circular interface.
    """
    sc = scenario
    rows = []
    for k in range(sc.n_frames):
        t = k / sc.fps
        s1, s2 = sc.contacts_mm(t)
        cap = sc.liquid(t, ds_mm=0.25 * sc.mm_per_px)
        if cap is None:
            c = sc.drop_center_mm(t)
            rows.append((k, t, "flight", c[0], c[1], sc.drop_radius_mm, np.nan, np.nan, np.nan, c[0], c[1],
                         sc.drop_radius_mm, 0.0))
        else:
            g = cap.centroid(max_step=0.01 * sc.mm_per_px)
            rows.append((k, t, "contact", np.nan, np.nan, np.nan, s1, s2, s2 - s1, g[0], g[1], cap.radius,
                         math.degrees(sc.fold_angle(t))))
    return pd.DataFrame(rows, columns=FRAME_COLUMNS)


def truth_centerline(scenario: Scenario) -> pd.DataFrame:
    """Truth centreline of every frame at ``n_truth_nodes`` evenly spaced arc lengths.

    Columns: frame, s_mm, x_mm, z_mm.
    """
    sc = scenario
    s = np.linspace(0.0, sc.strip_length_mm, sc.n_truth_nodes)
    parts = []
    for k in range(sc.n_frames):
        xz = sc.centerline_mm(k / sc.fps, s)
        parts.append(np.column_stack([np.full(len(s), k), s, xz]))
    a = np.vstack(parts)
    df = pd.DataFrame(a[:, 1:], columns=["s_mm", "x_mm", "z_mm"])
    df.insert(0, "frame", a[:, 0].astype(int))
    return df


def truth_summary(scenario: Scenario, frames: pd.DataFrame, optics: Optics | None = None,
                  seed: int | None = None) -> dict:
    """The truth summary (``<stem>.truth.json``): contracts.md summary keys plus extras."""
    sc = scenario
    spread = frames["spreading_mm"].to_numpy(dtype=float)
    if np.all(np.isnan(spread)):
        d_max, pos = math.nan, math.nan
    else:
        k = int(np.nanargmax(spread))
        d_max = float(spread[k])
        pos = float(0.5 * (frames["contact_left_mm"].iloc[k] + frames["contact_right_mm"].iloc[k]))
    col0, row0 = sc.origin_px
    out = {
        "drop_radius_mm": sc.drop_radius_mm,
        "impact_velocity_m_s": sc.impact_velocity_m_s,
        "impact_time_s": sc.impact_time_s,
        "impact_frame": sc.impact_frame,
        "spreading_max_mm": d_max,
        "impact_position_mm": pos,
        "final_state": sc.final_state_truth,
        "encapsulation": sc.final_encapsulation,
        "encapsulation_threshold": ENCAPSULATION_THRESHOLD,
        "mm_per_px": sc.mm_per_px,
        "strip_length_mm": sc.strip_length_mm,
        "strip_thickness_mm": sc.strip_thickness_mm,
        "strip_thickness_px": sc.strip_thickness_mm / sc.mm_per_px,
        "drop_radius_px": sc.drop_radius_mm / sc.mm_per_px,
        "weber": 998.0 * sc.impact_velocity_m_s ** 2 * sc.drop_radius_mm * 1e-3 / 0.072,
        "spreading_max_law_mm": sc.spreading_max_mm if sc.fold != "given" else d_max,
        "liquid_area_mm2": sc.area_mm2,
        "gravity_m_s2": sc.gravity_m_s2,
        "fps": sc.fps,
        "n_frames": sc.n_frames,
        "frame_size_px": [sc.width_px, sc.height_px],
        "fold": sc.fold,
        "origin_px": [col0, row0],
        "scale_given": sc.scale_given,
        "thickness_given": sc.thickness_given,
        "conventions": "x right, z up, mm; origin at the centreline's left end in frame 0 (image column "
                       "origin_px[0], row origin_px[1], pixel centres at integers); the flat strip's "
                       "centreline is h/2 above the support surface; truth at t = frame/fps, the middle "
                       "of the exposure",
    }
    if optics is not None:
        out["optics"] = {f: getattr(optics, f) for f in optics.__dataclass_fields__}
    if seed is not None:
        out["seed"] = int(seed)
    return out


def metadata(scenario: Scenario) -> dict:
    """The recording's metadata sidecar (contracts.md keys)."""
    sc = scenario
    meta = {"fps": sc.fps}
    if sc.scale_given:
        meta["mm_per_px"] = sc.mm_per_px
    meta["strip_length_mm"] = sc.strip_length_mm
    if sc.thickness_given:
        meta["strip_thickness_mm"] = sc.strip_thickness_mm
    meta.update(strip_width_mm=sc.strip_width_mm, youngs_modulus_pa=sc.youngs_modulus_pa,
                strip_density_kg_m3=sc.strip_density_kg_m3, liquid_density_kg_m3=998.0,
                surface_tension_n_m=0.072, gravity_m_s2=sc.gravity_m_s2)
    return meta


def sidecar_paths(out_path: str | os.PathLike) -> dict[str, Path]:
    """Where the metadata and truth files of a recording at ``out_path`` go."""
    raw = os.fspath(out_path)
    p = Path(raw.rstrip("/" + os.sep))
    folder = raw.endswith(("/", os.sep)) or not p.suffix
    stem = p.name if folder else p.stem
    base = p.parent / stem
    return {"meta": base.with_name(stem + ".json"), "truth": base.with_name(stem + ".truth.json"),
            "truth_frames": base.with_name(stem + ".truth_frames.csv"),
            "truth_centerline": base.with_name(stem + ".truth_centerline.csv")}


def _csv(df: pd.DataFrame) -> str:
    buf = _io.StringIO()
    df.to_csv(buf, index=False, float_format="%.9g")
    return buf.getvalue()


def render_recording(scenario: Scenario, out_path: str | os.PathLike, optics: Optics = Optics(), *, seed: int = 0,
                     fmt: str | None = None, show_progress: bool = True, **writer_options) -> dict[str, Path]:
    """Render a scenario and write the video, its metadata sidecar and the ground truth.

    Parameters
    ----------
    scenario : Scenario
    out_path : path-like
        The video (format by extension, see :func:`pipeline.io.write_recording`),
        or a folder of frames (a path ending in "/" or ``fmt``).
    optics : Optics
    seed : int
        Seed of the noise and dust.
    fmt : str, optional
        Passed to the writer ("png", "bmp", "tiff" folders).
    **writer_options
        Passed to the writer (e.g. ``codec="mjpg", quality=60`` for lossy AVI, ``crf`` for MP4).

    Returns
    -------
    dict
        Paths: "video", "meta" (``<stem>.json``), "truth" (``<stem>.truth.json``),
        "truth_frames" (``<stem>.truth_frames.csv``), "truth_centerline" (``<stem>.truth_centerline.csv``).
    """
    from pipeline.io import write_recording

    if optics.bit_depth != 8 and Path(os.fspath(out_path)).suffix.lower() in (".avi", ".mp4", ".mov"):
        raise ParameterError(f"{Path(out_path).suffix} holds 8-bit frames only; use bit_depth 8 or a "
                             ".tif/.mraw/.cine/folder output", source=os.fspath(out_path))
    paths = sidecar_paths(out_path)
    frames_df = truth_frames(scenario)
    centre_df = truth_centerline(scenario)
    summary = truth_summary(scenario, frames_df, optics, seed)
    renderer = Renderer(scenario, optics, seed)
    bar = progress(total=scenario.n_frames, desc=f"synth {Path(out_path).name}", unit="frame") \
        if show_progress else None

    def frames():
        for k in range(scenario.n_frames):
            yield renderer.frame(k)
            if bar is not None:
                bar.update(1)

    try:
        video = write_recording(out_path, frames(), scenario.fps, bit_depth=optics.bit_depth, fmt=fmt,
                                **writer_options)
    finally:
        if bar is not None:
            bar.close()
    write_json(paths["meta"], metadata(scenario))
    write_text(paths["truth_frames"], _csv(frames_df))
    write_text(paths["truth_centerline"], _csv(centre_df))
    write_json(paths["truth"], summary)
    return {"video": Path(video), **paths}
