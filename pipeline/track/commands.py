"""``pipeline track VIDEO --out DIR [--meta FILE] [--fps F] [--mm-per-px S]``."""

from __future__ import annotations

import math


def _positive(text: str) -> float:
    import argparse

    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a number: {text!r}") from None
    if not (math.isfinite(v) and v > 0):
        raise argparse.ArgumentTypeError(f"must be positive and finite, got {text!r}")
    return v


def _track(args) -> int:
    from pipeline.track import track_recording

    overrides = {}
    if args.fps is not None:
        overrides["fps"] = args.fps
    if args.mm_per_px is not None:
        overrides["mm_per_px"] = args.mm_per_px
    res = track_recording(args.video, meta=args.meta, overrides=overrides or None, progress=True)
    res.write(args.out)
    s = res.summary
    print(f"{args.video}: R = {s['drop_radius_mm']:.4g} mm, U = {s['impact_velocity_m_s']:.4g} m/s, "
          f"impact at frame {s['impact_frame']:.2f}, Delta_max = {s['spreading_max_mm']:.4g} mm, "
          f"final state {s['final_state']} (encapsulation {s['encapsulation']:.3f}); written to {args.out}")
    for w in s["warnings"]:
        print(f"warning: {w}")
    return 0


def register(sub) -> None:
    p = sub.add_parser("track", help="measure a recording: drop, contact lines, strip centreline",
                       description="Track a drop impact recording; writes summary.json, frames.csv and "
                                   "centerline.csv into --out (see docs/track.md).")
    p.add_argument("video", help="recording (AVI/MP4/MOV, TIFF, frame folder, MRAW, CINE)")
    p.add_argument("--out", required=True, help="output folder (replaced atomically)")
    p.add_argument("--meta", default=None, help="metadata sidecar (default: <video stem>.json beside it)")
    p.add_argument("--fps", type=_positive, default=None, help="frames per second (overrides the sidecar)")
    p.add_argument("--mm-per-px", dest="mm_per_px", type=_positive, default=None,
                   help="scale in mm per pixel (overrides the sidecar)")
    p.set_defaults(func=_track)
