"""``pipeline synth --out PATH``: render one synthetic recording with its ground truth."""

from __future__ import annotations

import argparse

#: the names of pipeline.synth.scenario.PRESETS (kept here so that --help imports nothing heavy)
PRESET_NAMES = ("flat", "fold-open", "fold-encapsulated", "fold-closing")

#: command-line option -> Scenario field
_SCENARIO_OPTS = {
    "radius_mm": "drop_radius_mm", "velocity": "impact_velocity_m_s", "fps": "fps", "frames": "n_frames",
    "width": "width_px", "height": "height_px", "mm_per_px": "mm_per_px",
    "strip_length_mm": "strip_length_mm", "strip_thickness_mm": "strip_thickness_mm",
    "spreading_mm": "spreading_max_mm", "impact_frame": "impact_frame",
    "impact_position_mm": "impact_position_mm", "asymmetry": "contact_asymmetry",
    "fold_angle_deg": "fold_angle_deg", "gravity": "gravity_m_s2",
    "satellite": "satellite_radius", "satellite_gap": "satellite_gap",
}
#: command-line option -> Optics field
_OPTICS_OPTS = {
    "lighting": "lighting", "noise": "noise", "blur_px": "defocus_px", "exposure": "exposure",
    "bit_depth": "bit_depth", "support": "support", "dust": "dust", "vignetting": "vignetting",
    "jpeg_quality": "jpeg_quality", "gradient": "gradient_x", "drop_level": "drop_level",
    "rim_level": "rim_level", "rim_width": "rim_width", "spot_size": "spot_size", "sharpen": "sharpen",
    "texture": "texture",
}


def _run(args) -> int:
    from pipeline.synth import Optics, Scenario, render_recording

    sc_kw = {}
    for opt, name in _SCENARIO_OPTS.items():
        v = getattr(args, opt)
        if v is not None:
            sc_kw[name] = v
    if args.no_scale:
        sc_kw["scale_given"] = False
    if args.no_thickness:
        sc_kw["thickness_given"] = False
    op_kw = {name: getattr(args, opt) for opt, name in _OPTICS_OPTS.items() if getattr(args, opt) is not None}
    scenario = Scenario.preset(args.preset, **sc_kw)
    optics = Optics(**op_kw)
    writer = {k: getattr(args, k) for k in ("codec", "quality", "crf") if getattr(args, k) is not None}
    paths = render_recording(scenario, args.out, optics=optics, seed=args.seed, **writer)
    for key, p in paths.items():
        print(f"{key}: {p}")
    return 0


def register(sub) -> None:
    p = sub.add_parser("synth", help="render a synthetic recording with its ground truth",
                       description="Render a synthetic high-speed recording of a drop hitting a strip, with "
                                   "the metadata sidecar <stem>.json and the ground truth <stem>.truth.json, "
                                   "<stem>.truth_frames.csv, <stem>.truth_centerline.csv (see docs/synth.md).",
                       formatter_class=argparse.ArgumentDefaultsHelpFormatter)
    p.add_argument("--out", required=True, help="video path (.avi .mp4 .tif .mraw .cine) or a folder 'name/'")
    p.add_argument("--preset", choices=PRESET_NAMES, default="flat", help="strip history")
    p.add_argument("--seed", type=int, default=0, help="seed of noise and dust")
    g = p.add_argument_group("scenario (defaults: pipeline.synth.Scenario)")
    g.add_argument("--radius-mm", type=float, help="drop radius R")
    g.add_argument("--velocity", type=float, help="impact speed U, m/s")
    g.add_argument("--fps", type=float)
    g.add_argument("--frames", type=int, help="number of frames")
    g.add_argument("--width", type=int, help="image width, px")
    g.add_argument("--height", type=int, help="image height, px")
    g.add_argument("--mm-per-px", type=float, help="scale")
    g.add_argument("--strip-length-mm", type=float)
    g.add_argument("--strip-thickness-mm", type=float)
    g.add_argument("--spreading-mm", type=float, help="maximal spreading Delta_max")
    g.add_argument("--impact-frame", type=float, help="impact instant, fractional frame")
    g.add_argument("--impact-position-mm", type=float, help="arc length of the impact point")
    g.add_argument("--asymmetry", type=float, help="contact-line asymmetry in (-1, 1)")
    g.add_argument("--fold-angle-deg", type=float, help="final arm angle of a fold preset")
    g.add_argument("--satellite", type=float,
                   help="radius of a satellite droplet trailing the drop, fraction of R in [0, 1) (0: none)")
    g.add_argument("--satellite-gap", type=float,
                   help="centre distance of the satellite above the drop's centre, in R (default 2.5)")
    g.add_argument("--gravity", type=float, help="g, m/s^2")
    g.add_argument("--no-scale", action="store_true", help="leave mm_per_px out of the metadata sidecar")
    g.add_argument("--no-thickness", action="store_true",
                   help="leave strip_thickness_mm out of the metadata sidecar")
    o = p.add_argument_group("optics (defaults: pipeline.synth.Optics)")
    o.add_argument("--lighting", choices=["backlit", "frontlit"])
    o.add_argument("--noise", type=float, help="noise std on the background, fraction of the range")
    o.add_argument("--blur-px", type=float, help="defocus: Gaussian PSF sigma, px")
    o.add_argument("--exposure", type=float, help="exposure, fraction of the frame interval (motion blur)")
    o.add_argument("--bit-depth", type=int, choices=[8, 12, 16])
    o.add_argument("--support", choices=["dark", "reflective", "none"])
    o.add_argument("--dust", type=int, help="number of dust specks")
    o.add_argument("--vignetting", type=float, help="relative darkening at the corners")
    o.add_argument("--gradient", type=float, help="relative illumination change across the width")
    o.add_argument("--jpeg-quality", type=int, help="JPEG-compress every frame (1..100, 8 bit)")
    o.add_argument("--drop-level", type=float, help="grey level of the drop's body, fraction of the range")
    o.add_argument("--rim-level", type=float,
                   help="a bright rim along the drop's free surface at this level (a clear drop front-lit "
                        "against a dark background; use a low --drop-level)")
    o.add_argument("--rim-width", type=float, help="the rim's width, fraction of the drop's radius")
    o.add_argument("--sharpen", type=float, help="a camera's edge enhancement: unsharp-mask amount (0: none)")
    o.add_argument("--texture", type=float,
                   help="a static pattern on the backlight (grainy diffuser, specks on the optics): its relative "
                        "standard deviation, smoothed over 6 px")
    o.add_argument("--spot-size", type=float,
                   help="refraction spot (backlit) or highlight (front-lit) size, fraction of the radius")
    w = p.add_argument_group("writer options (see docs/io.md)")
    w.add_argument("--codec", help="AVI codec, e.g. mjpg (lossy)")
    w.add_argument("--quality", type=int, help="lossy quality of the writer")
    w.add_argument("--crf", type=int, help="MP4 constant rate factor")
    p.set_defaults(func=_run)
