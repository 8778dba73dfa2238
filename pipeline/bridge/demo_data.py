"""Generate the bundled demo recordings (data/demo/) from the simulator's own runs.

    python -m pipeline.bridge.demo_data [--out data/demo] [--workers N]

A PDMS-like strip on a rigid support, water drops of several radii and
speeds, some off-centre.  A *true* spreading law (its own prefactor and
Delta0 per radius, not the seed's) gives each drop's Delta; the scene is
built exactly as the bridge builds it (pipeline.bridge.scene) and simulated
with pipeline.sim; the simulated centrelines are rendered with
pipeline.synth, which keeps the truth files beside each video.  One
recording is deliberately bad (a truncated video).  Writes manifest.csv and
truth.json (the true law and parameters) beside the recordings.
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

from pipeline.bridge.model import StripModel
from pipeline.bridge.scene import BridgeSettings, scene_dict
from pipeline.outputs import write_json

REPO_ROOT = Path(__file__).resolve().parents[2]


@dataclass(frozen=True)
class DemoStrip:
    """The strip, liquid, camera of every demo recording (SI and mm)."""

    strip_length_mm: float = 10.0
    strip_thickness_mm: float = 0.12
    strip_width_mm: float = 1.5
    youngs_modulus_pa: float = 0.8e6
    strip_density_kg_m3: float = 1030.0
    liquid_density_kg_m3: float = 998.0
    surface_tension_n_m: float = 0.072
    gravity_m_s2: float = 9.81
    fps: float = 6000.0
    mm_per_px: float = 0.03
    width_px: int = 416
    height_px: int = 320
    frames_before_impact: float = 9.4
    duration_tau: float = 7.0
    spreading_rise_s: float = 0.5e-3
    spreading_relax: float = 0.04
    spreading_relax_s: float = 1.0e-3

    def meta(self) -> dict:
        keys = ("fps", "mm_per_px", "strip_length_mm", "strip_thickness_mm", "strip_width_mm", "youngs_modulus_pa",
                "strip_density_kg_m3", "liquid_density_kg_m3", "surface_tension_n_m", "gravity_m_s2")
        return {k: getattr(self, k) for k in keys}


#: the true law of the demo data: prefactor, exponent, Delta0 per radius (mm)
TRUE_PREFACTOR = 0.27
TRUE_EXPONENT = 0.5
TRUE_DELTA0_MM = {1.0: 1.6, 1.3: 2.0, 1.6: 2.5}

#: (id, radius mm, speed m/s, impact position offset from the middle, mm)
RECORDINGS = (
    ("r10_slow", 1.0, 0.45, 0.0),
    ("r10_mid", 1.0, 1.0, 0.6),
    ("r10_fast", 1.0, 1.6, -0.4),
    ("r13_slow", 1.3, 0.4, -0.5),
    ("r13_mid", 1.3, 0.9, 0.4),
    ("r13_fast", 1.3, 1.3, 0.0),
    ("r16_slow", 1.6, 0.35, 0.3),
    ("r16_mid", 1.6, 0.8, -0.5),
    ("r16_fast", 1.6, 1.45, 0.0),
    ("r16_faster", 1.6, 1.6, 0.0),
)
BAD_ID = "bad_truncated"


def true_spreading_mm(radius_mm: float, speed_m_s: float, strip: DemoStrip = DemoStrip()) -> float:
    """Delta = Delta0(R) + 2 R a We^n with the demo's true law."""
    we = strip.liquid_density_kg_m3 * speed_m_s ** 2 * radius_mm * 1e-3 / strip.surface_tension_n_m
    return TRUE_DELTA0_MM[radius_mm] + 2 * radius_mm * TRUE_PREFACTOR * we ** TRUE_EXPONENT


def _one(job: dict) -> dict:
    """Simulate and render one recording (worker side)."""
    from pipeline.bridge.simapi import Scene, simulate
    from pipeline.synth import Scenario, render_recording

    strip = DemoStrip(**job["strip"])
    model = StripModel.from_meta(strip.meta())
    lec, tau = model.l_ec_mm, model.tau
    R, U = job["radius_mm"], job["speed_m_s"]
    delta = true_spreading_mm(R, U, strip)
    center = strip.strip_length_mm / 2 + job["offset_mm"]
    t_imp = strip.frames_before_impact / strip.fps
    n_after = int(math.floor(strip.duration_tau * tau * strip.fps))
    settings = BridgeSettings(segments=job["segments"], n_output=max(2 * n_after, 20))
    scene, warns = scene_dict(model, R, delta, center, strip.duration_tau, settings, source=job["id"])
    res = simulate(Scene.from_dict(scene, name=job["id"]), progress=False)
    times = t_imp + np.asarray(res.t) * tau
    s_mm = np.asarray(res.s) * lec
    xz = np.asarray(res.x) * lec
    c = scene["drop"]["center"] * lec
    # the rendered wet zone grows from the impact point over spreading_rise_s and then recedes by
    # spreading_relax (as a real drop spreads and relaxes, so that Delta is a maximum); the simulation
    # starts from the full wet zone (the rise is short against tau) and keeps it pinned
    tp = np.clip((times - t_imp) / strip.spreading_rise_s, 0.0, 1.0)
    late = np.clip(times - t_imp - strip.spreading_rise_s, 0.0, None)
    relax = 1.0 - strip.spreading_relax * (1.0 - np.exp(-late / strip.spreading_relax_s))
    d_t = np.maximum(delta * np.sqrt(np.sin(0.5 * np.pi * tp)) * relax, 0.02)
    cl, cr = c - d_t / 2, c + d_t / 2
    n_frames = int(math.floor(times[-1] * strip.fps + 1e-9)) + 1
    scen = Scenario.from_centerlines(times, s_mm, xz, cl, cr, final_state=res.final_state, drop_radius_mm=R,
                                     impact_velocity_m_s=U, fps=strip.fps, impact_time_s=t_imp, n_frames=n_frames,
                                     width_px=strip.width_px, height_px=strip.height_px, mm_per_px=strip.mm_per_px,
                                     strip_thickness_mm=strip.strip_thickness_mm,
                                     strip_width_mm=strip.strip_width_mm,
                                     youngs_modulus_pa=strip.youngs_modulus_pa,
                                     strip_density_kg_m3=strip.strip_density_kg_m3,
                                     gravity_m_s2=strip.gravity_m_s2)
    out = Path(job["out"]) / f"{job['id']}.avi"
    paths = render_recording(scen, out, seed=job["seed"], show_progress=False, **job["writer"])
    return {"id": job["id"], "video": paths["video"].name, "radius_mm": R, "speed_m_s": U,
            "spreading_true_mm": delta, "impact_position_true_mm": c, "final_state_true": res.final_state,
            "encapsulation_true": float(res.encapsulation), "sim_events": list(res.events or []),
            "scene": scene, "scene_warnings": warns, "n_frames": n_frames}


def generate(out: str | Path = REPO_ROOT / "data" / "demo", strip: DemoStrip = DemoStrip(), segments: int = 40,
             workers: int | None = None, writer: dict | None = None, recordings=RECORDINGS) -> dict:
    """Write the demo recordings, their manifest and truth.json into ``out``. Returns the truth dict."""
    from pipeline.bridge.executors import make_executor
    from pipeline.bridge.manifest import write_manifest

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    writer = writer if writer is not None else {"codec": "mjpg", "quality": 92}
    jobs = [{"id": rid, "radius_mm": R, "speed_m_s": U, "offset_mm": off, "strip": asdict(strip),
             "segments": segments, "out": str(out), "seed": k + 1, "writer": writer}
            for k, (rid, R, U, off) in enumerate(recordings)]
    ex = make_executor(workers)
    done: dict[str, dict] = {}
    try:
        for i, res in ex.map_unordered(_one, jobs):
            if not res.ok:
                raise RuntimeError(f"demo recording {jobs[i]['id']} failed: {res.error}")
            done[jobs[i]["id"]] = res.value
            print(f"demo data: {len(done)}/{len(jobs)} {jobs[i]['id']}: {res.value['final_state_true']} "
                  f"(Delta {res.value['spreading_true_mm']:.2f} mm)", file=sys.stderr, flush=True)
    finally:
        ex.close()
    rows = []
    meta = strip.meta()
    for rid, *_ in recordings:
        d = done[rid]
        rows.append({"id": rid, "video": d["video"], "series": f"R{d['radius_mm']:.1f}", **meta,
                     "expected_status": "ok"})
    # the deliberately bad recording: the first 4 kB of a good video
    src = out / done[recordings[0][0]]["video"]
    bad = out / f"{BAD_ID}.avi"
    bad.write_bytes(src.read_bytes()[:4096])
    rows.append({"id": BAD_ID, "video": bad.name, "series": f"R{recordings[0][1]:.1f}", **meta,
                 "expected_status": "error: truncated video"})
    write_manifest(out / "manifest.csv", rows)
    model = StripModel.from_meta(meta)
    truth = {"law": {"prefactor": TRUE_PREFACTOR, "exponent": TRUE_EXPONENT,
                     "delta0_mm": {f"R{r:.1f}": v for r, v in TRUE_DELTA0_MM.items()}},
             "strip": asdict(strip), "model": model.to_dict(), "segments": segments,
             "recordings": {rid: {k: v for k, v in done[rid].items() if k != "scene"} | {"scene": done[rid]["scene"]}
                            for rid, *_ in recordings},
             "bad": {BAD_ID: "truncated copy of " + src.name},
             "generator": "python -m pipeline.bridge.demo_data"}
    write_json(out / "truth.json", truth)
    return truth


def scan(strip: DemoStrip = DemoStrip(), segments: int = 30, n: int = 7) -> list[dict]:
    """Simulated final state against Delta for each demo radius (to choose the demo's speeds)."""
    from pipeline.bridge.simapi import Scene, simulate
    model = StripModel.from_meta(strip.meta())
    rows = []
    for R in TRUE_DELTA0_MM:
        for delta in np.linspace(TRUE_DELTA0_MM[R] + 0.5, 0.9 * strip.strip_length_mm, n):
            scene, _ = scene_dict(model, R, float(delta), None, strip.duration_tau,
                                  BridgeSettings(segments=segments, n_output=5))
            res = simulate(Scene.from_dict(scene), progress=False)
            we = ((delta - TRUE_DELTA0_MM[R]) / (2 * R * TRUE_PREFACTOR)) ** (1 / TRUE_EXPONENT)
            u = math.sqrt(we * strip.surface_tension_n_m / (strip.liquid_density_kg_m3 * R * 1e-3))
            rows.append({"radius_mm": R, "delta_mm": float(delta), "speed_m_s": u, "final_state": res.final_state,
                         "encapsulation": float(res.encapsulation)})
            print(f"R {R} mm  Delta {delta:.2f} mm  U {u:.2f} m/s  -> {res.final_state} "
                  f"({res.encapsulation:.3f})", flush=True)
    return rows


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m pipeline.bridge.demo_data", description=__doc__.split("\n\n")[0])
    p.add_argument("--out", default=str(REPO_ROOT / "data" / "demo"), help="output folder (default data/demo)")
    p.add_argument("--workers", type=int, default=None, help="local processes (default: CPU count)")
    p.add_argument("--segments", type=int, default=40, help="strip segments of the simulations (default 40)")
    p.add_argument("--scan", action="store_true", help="only print the simulated final state against Delta")
    args = p.parse_args(argv)
    t0 = time.perf_counter()
    if args.scan:
        scan()
        return 0
    truth = generate(args.out, segments=args.segments, workers=args.workers)
    states = [r["final_state_true"] for r in truth["recordings"].values()]
    size = sum(f.stat().st_size for f in Path(args.out).iterdir() if f.is_file())
    print(f"{len(states)} recordings + 1 bad in {args.out}: {states.count('open')} open, "
          f"{states.count('encapsulated')} encapsulated; {size / 1e6:.1f} MB; {time.perf_counter() - t0:.0f} s")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
