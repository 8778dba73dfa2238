"""``pipeline bench stability``: hard scenes that must run to completion or be refused up front.

Each row of :data:`ROWS` is a scene (the TOML layout of contracts.md) and
the rules it must satisfy.  A row is *ok* when the run completes with
bounded constraint error (< ``MAX_CONSTRAINT``), bounded energy drift where
the energy is conserved (< ``MAX_DRIFT``), finite positions and no passage
of the strip through itself in any output frame, no rise of the energy
between output frames in a dissipative scene (< ``MAX_DRIFT`` relative) and,
for the wound soft strip, at least ``min_turns`` turns in every frame; or when the scene is
refused when built, with a :class:`pipeline.errors.PipelineError` (outcome
*refused*).  Anything else (a SimulationError mid-run, another exception, a
violated bound) is recorded as it happened.

The resolution rows (figure-5 scene, N = 100 ... 2000) also give the
growth exponents of the wall time and of the step count with N (least
squares on log-log), which must stay below about 1.5 and well below 2
(time steps shrinking like ds^2 would give 2 for the steps alone).
Writes ``reports/bench/stability.md`` and ``stability.csv``.
"""

from __future__ import annotations

import argparse
import math
import time
from pathlib import Path

import numpy as np

MAX_CONSTRAINT = 1e-6
MAX_DRIFT = 1e-3

FIG5 = {"strip": {"length": 4.6, "segments": 100}, "drop": {"area": 1.5, "spreading": 4.0},
        "forces": {"drag": 1.04}, "run": {"duration": 8.4}}


def _scene(**parts) -> dict:
    d = {k: dict(v) for k, v in FIG5.items()}
    for part, upd in parts.items():
        if upd is None:
            d.pop(part, None)
        else:
            d.setdefault(part, {}).update(upd)
    return d


SCENES = Path(__file__).resolve().parents[2] / "data" / "scenes"


def _scene_file(name: str):
    from pipeline.sim.scene import Scene
    return Scene.from_toml(SCENES / name)


WOUND_NAME = "soft strip L/l_ec = 20 (wraps many times; self-contact must hold)"


def wound_initial_shape(length: float = 20.0, segments: int = 200, inner_radius: float = 0.8,
                        gap: float = 0.1) -> np.ndarray:
    """A strip rolled into a spiral from its left end: nodes (segments+1, 2), exact segment lengths.

    The radius grows by ``gap`` per turn, r(s)^2 = inner_radius^2 + gap s / pi (curvature
    1 / r(s)); L = 20, inner radius 0.8, gap 0.1 give 3.3 turns.
    """
    ds = length / segments
    s = (np.arange(segments) + 0.5) * ds
    r = np.sqrt(inner_radius ** 2 + gap * s / math.pi)
    th = np.cumsum(ds / r) - 0.5 * ds / r
    return np.vstack([[0.0, 0.0], np.cumsum(ds * np.column_stack([np.cos(th), np.sin(th)]), axis=0)])


def wound_scene(length: float = 20.0, segments: int = 200, inner_radius: float = 0.8, gap: float = 0.1,
                drag: float = 0.3, duration: float = 10.0, n_output: int = 201, tolerance: float = 1e-4,
                wet_fraction: float = 0.97, cap_angle: float = 0.3):
    """The soft strip wound several turns around a drop, released at rest.

    The strip (L/l_ec = ``length``) starts rolled into a spiral (:func:`wound_initial_shape`);
    the drop wets the inner turn (S1 = 0, Delta = ``wet_fraction`` of the inner circumference,
    rounded to whole segments), its area is the area enclosed by the inner turn plus a cap of
    angle ``cap_angle`` on the chord, so the liquid starts close to its cap shape.  The outer,
    dry turns press on the inner ones as the roll springs open: multi-layer self-contact
    while the strip unwinds under the drag.
    """
    from pipeline.errors import ParameterError
    from pipeline.sim.drop import cap_area_ratio, drop_geometry
    from pipeline.sim.scene import Drop, Forces, Run, Scene, Strip
    ds = length / segments
    if not gap > 0.5 * ds:
        raise ParameterError(f"wound scene: the gap between turns ({gap:g}) must exceed the self-contact "
                             f"distance ds/2 = {0.5 * ds:g}")
    x0 = wound_initial_shape(length, segments, inner_radius, gap)
    delta = round(wet_fraction * 2 * math.pi * inner_radius / ds) * ds
    g = drop_geometry(x0, 0.0, delta, 1.0, ds=ds)
    area = g.A0 + g.c ** 2 * float(cap_area_ratio(cap_angle))
    return Scene(strip=Strip(length, segments), drop=Drop(area, delta, 0.5 * delta), forces=Forces(drag=drag),
                 run=Run(duration, tolerance=tolerance, n_output=n_output), initial_x=x0,
                 name=f"soft strip L={length:g} wound, N={segments}")


def turns(q: np.ndarray) -> float:
    """Total turning angle of the strip / (2 pi): tangent angle of the last segment minus the first's,
    unwrapped along the strip.  q: (N+1, 2)."""
    e = np.diff(np.asarray(q, float), axis=0)
    th = np.unwrap(np.arctan2(e[:, 1], e[:, 0]))
    return float((th[-1] - th[0]) / (2 * math.pi))


def winding(q: np.ndarray, center: np.ndarray) -> float:
    """Angle swept by the whole strip around ``center`` / (2 pi) (signed)."""
    from pipeline.sim.forces import angle_swept
    return angle_swept(np.asarray(q, float), np.asarray(center, float)) / (2 * math.pi)


#: the rows: name, scene dict, what is checked, and whether it is cheap (tests run the cheap ones)
ROWS = [
    dict(name="fig5 N=100", scene=_scene(), resolution=100, cheap=False),
    dict(name="fig5 N=200", scene=_scene(strip={"segments": 200}), resolution=200, cheap=False),
    dict(name="fig5 N=500", scene=_scene(strip={"segments": 500}), resolution=500, cheap=False),
    dict(name="fig5 N=1000", scene=_scene(strip={"segments": 1000}), resolution=1000, cheap=False),
    dict(name="fig5 N=2000", scene=_scene(strip={"segments": 2000}), resolution=2000, cheap=False),
    dict(name="stiff strip L=0.5", scene=_scene(strip={"length": 0.5, "segments": 40},
                                                drop={"area": 0.05, "spreading": 0.4}), cheap=False),
    dict(name="soft strip L=20", scene=_scene(strip={"length": 20.0, "segments": 200},
                                              drop={"area": 1.5, "spreading": 12.0}, run={"duration": 20.0}),
         cheap=False),
    dict(name="soft strip L=20 wrapping (Delta=19, drag 0.1)",
         scene=_scene(strip={"length": 20.0, "segments": 200}, drop={"area": 1.5, "spreading": 19.0},
                      forces={"drag": 0.1}, run={"duration": 20.0}), cheap=False),
    dict(name="soft strip L=20, drop at one end from rest (data/scenes/soft_strip_wrap.toml)",
         build=lambda: _scene_file("soft_strip_wrap.toml"), cheap=False),
    dict(name=WOUND_NAME, build=lambda: wound_scene(), cheap=False, min_turns=2.0),
    dict(name=WOUND_NAME + ", N=400", build=lambda: wound_scene(segments=400), cheap=False, min_turns=2.0),
    dict(name="Delta -> 0 (1e-3)", scene=_scene(strip={"segments": 40}, drop={"spreading": 1e-3}), cheap=True),
    dict(name="Delta = L (all wet)", scene=_scene(strip={"segments": 40}, drop={"spreading": 4.6}), cheap=True),
    dict(name="Delta = L - 1e-3", scene=_scene(strip={"segments": 40}, drop={"spreading": 4.6 - 1e-3}),
         cheap=True),
    dict(name="Delta > L (refused)", scene=_scene(strip={"segments": 40}, drop={"spreading": 5.0}), cheap=True,
         expect="refused"),
    dict(name="A -> 0 (1e-6)", scene=_scene(strip={"segments": 40}, drop={"area": 1e-6}), cheap=True),
    dict(name="A large (20, phi -> 2 pi)", scene=_scene(strip={"segments": 40}, drop={"area": 20.0, "spreading": 2.0}),
         cheap=True),
    dict(name="heavy strip G=100 on support", scene=_scene(strip={"segments": 60},
                                                          forces={"gravity": 100.0, "support": True}),
         cheap=False),
    dict(name="zero drag", scene=_scene(strip={"segments": 40}, forces={"drag": 0.0}, run={"duration": 4.0}),
         cheap=True, conserves=True),
    dict(name="very large drag (1e4)", scene=_scene(strip={"segments": 40}, forces={"drag": 1e4}), cheap=True),
    dict(name="drop off-centre (c=1.5)", scene=_scene(strip={"segments": 40}, drop={"spreading": 2.0, "center": 1.5}),
         cheap=True),
    dict(name="drop at one end (S1=0)", scene=_scene(strip={"segments": 40}, drop={"spreading": 2.0, "center": 1.0}),
         cheap=True),
    dict(name="negative area (refused)", scene=_scene(strip={"segments": 40}, drop={"area": -1.0}), cheap=True,
         expect="refused"),
]


def _crossing_frames(x: np.ndarray) -> int:
    from pipeline.sim.equilibria import self_crossing
    return int(sum(self_crossing(f) for f in x))


def run_row(row: dict) -> dict:
    """Run one row; returns outcome, steps, wall time, errors, drift, and a note."""
    from pipeline.errors import PipelineError, SimulationError
    from pipeline.sim.scene import Scene
    from pipeline.sim.simulate import simulate
    out = dict(name=row["name"], outcome="", steps=None, wall_s=None, max_constraint_error=None,
               energy_drift=None, energy_gain=None, crossings=None, final_state=None, turns_start=None,
               turns_min=None, turns_max=None, turns_end=None, winding_end=None, note="")
    try:
        scene = row["build"]() if "build" in row else Scene.from_dict(row["scene"], name=row["name"])
    except PipelineError as exc:
        out["outcome"] = "refused"
        out["note"] = str(exc)
        out["ok"] = True
        return out
    t0 = time.perf_counter()
    try:
        res = simulate(scene)
    except SimulationError as exc:
        out.update(outcome="failed", wall_s=time.perf_counter() - t0, note=str(exc), ok=False)
        return out
    except Exception as exc:                        # a bug: recorded, not hidden
        out.update(outcome="crashed", wall_s=time.perf_counter() - t0, note=f"{type(exc).__name__}: {exc}",
                   ok=False)
        return out
    x = np.asarray(res.x)
    out.update(steps=int(res.steps), wall_s=float(res.wall_time_s), max_constraint_error=float(res.max_constraint_error),
               energy_drift=None if res.energy_drift is None else float(res.energy_drift),
               final_state=res.final_state, crossings=_crossing_frames(x))
    tn = np.array([turns(f) for f in x])
    out.update(turns_start=float(tn[0]), turns_min=float(np.min(np.abs(tn))), turns_max=float(np.max(np.abs(tn))),
               turns_end=float(tn[-1]))
    if scene.drop is not None:
        from pipeline.sim.drop import liquid_centroid
        s1, s2 = scene.wet_zone()
        try:
            out["winding_end"] = winding(x[-1], liquid_centroid(x[-1], s1, s2, scene.drop.area,
                                                                 ds=scene.strip.ds))
        except (PipelineError, ValueError, FloatingPointError):   # no cap fits the final frame
            out["winding_end"] = math.nan
    problems = []
    if not res.completed:
        problems.append("run did not complete")
    if not np.all(np.isfinite(x)):
        problems.append("non-finite positions")
    if not res.max_constraint_error < MAX_CONSTRAINT:
        problems.append(f"constraint error {res.max_constraint_error:.2e} >= {MAX_CONSTRAINT:g}")
    if row.get("conserves") and (res.energy_drift is None or not abs(res.energy_drift) < MAX_DRIFT):
        problems.append(f"energy drift {res.energy_drift} not below {MAX_DRIFT:g}")
    E = np.asarray(res.energy, float)
    gain = float(np.max(np.diff(E))) / max(1.0, abs(E[0])) if E.size > 1 else 0.0
    out["energy_gain"] = gain
    if res.energy_drift is None and not gain <= MAX_DRIFT:
        problems.append(f"energy rose by {gain:.2e} (relative) between output frames")
    if row.get("min_turns") and not out["turns_min"] >= row["min_turns"]:
        problems.append(f"unwound to {out['turns_min']:.2f} turns (< {row['min_turns']})")
    if out["crossings"]:
        problems.append(f"strip crosses itself in {out['crossings']} output frames")
    if row.get("expect") == "refused":
        problems.append("should have been refused when built")
    if scene.forces.support and np.min(x[:, :, 1]) < -1e-6:
        problems.append(f"strip below the support (min z = {np.min(x[:, :, 1]):.2e})")
    out["outcome"] = "ok" if not problems else "violated"
    out["note"] = "; ".join(problems + [e for e in res.events[:2]])
    out["ok"] = not problems
    return out


def growth_exponent(n: np.ndarray, y: np.ndarray) -> float:
    """Least-squares slope of log y against log n."""
    n, y = np.asarray(n, float), np.asarray(y, float)
    ok = np.isfinite(y) & (y > 0)
    if ok.sum() < 2:
        return math.nan
    return float(np.polyfit(np.log(n[ok]), np.log(y[ok]), 1)[0])


def run_rows(rows=ROWS, log=print) -> tuple[list[dict], dict]:
    from pipeline.sim.scene import Scene
    from pipeline.sim.simulate import simulate
    # warm up the compiled kernels so that the first row's wall time is not compilation
    simulate(Scene.from_dict(_scene(strip={"segments": 20}, run={"duration": 0.2})))
    results = []
    for row in rows:
        r = run_row(row)
        r["segments"] = (row["scene"].get("strip", {}).get("segments") if "scene" in row
                         else None)
        results.append(r)
        log(f"  {r['name']:32s} {r['outcome']:9s} steps={r['steps']} wall={r['wall_s']} "
            f"cerr={r['max_constraint_error']} drift={r['energy_drift']} {r['note'][:120]}")
    res_rows = [(row["resolution"], r) for row, r in zip(rows, results) if row.get("resolution") and r["wall_s"]]
    fits = {}
    if len(res_rows) >= 2:
        n = np.array([a for a, _ in res_rows])
        fits["wall_exponent"] = growth_exponent(n, [r["wall_s"] for _, r in res_rows])
        fits["steps_exponent"] = growth_exponent(n, [r["steps"] or math.nan for _, r in res_rows])
        fits["n_range"] = (int(n.min()), int(n.max()))
    return results, fits


def _markdown(results, fits) -> str:
    lines = ["# Stability benchmark", "",
             f"A row is ok when it completes with constraint error < {MAX_CONSTRAINT:g}, energy drift < "
             f"{MAX_DRIFT:g} where conserved, finite positions and no self-crossing in any output frame, "
             "or when the scene is refused when built with a clear message.", "",
             "`turns`: total turning angle of the strip / 2 pi at t = 0, its smallest and largest |value| over "
             "the output frames, and at the end; `winding`: angle swept by the whole strip around the liquid's "
             "centroid / 2 pi at the end.", "",
             "| scene | outcome | steps | wall (s) | max constraint error | energy drift | final state | "
             "turns start / min / max / end | winding | note |",
             "|---|---|---|---|---|---|---|---|---|---|"]
    f = lambda v, fmt: "" if v is None or (isinstance(v, float) and not math.isfinite(v)) else format(v, fmt)
    for r in results:
        tcol = "" if r.get("turns_start") is None else \
            f"{r['turns_start']:.2f} / {r['turns_min']:.2f} / {r['turns_max']:.2f} / {r['turns_end']:.2f}"
        lines.append(f"| {r['name']} | {r['outcome']} | {f(r['steps'], 'd')} | {f(r['wall_s'], '.3g')} | "
                     f"{f(r['max_constraint_error'], '.2e')} | {f(r['energy_drift'], '.2e')} | "
                     f"{r['final_state'] or ''} | {tcol} | {f(r.get('winding_end'), '.2f')} | "
                     f"{r['note'].replace('|', '/')[:200]} |")
    if fits:
        lines += ["", f"Growth with N over N = {fits['n_range'][0]}..{fits['n_range'][1]} (figure-5 scene): "
                      f"wall time ~ N^{fits['wall_exponent']:.2f}, steps ~ N^{fits['steps_exponent']:.2f} "
                      "(target: wall exponent <= about 1.5; steps exponent well below 2)."]
    bad = [r["name"] for r in results if not r.get("ok")]
    lines += ["", "Failing rows: " + (", ".join(bad) if bad else "none")]
    return "\n".join(lines) + "\n"


def main(argv=None) -> int:
    import pandas as pd
    from pipeline.outputs import write_text
    ap = argparse.ArgumentParser(prog="pipeline bench stability")
    ap.add_argument("--out", default="reports/bench")
    ap.add_argument("--only", default=None, help="run only the rows whose name contains this text")
    ap.add_argument("--cheap", action="store_true", help="run only the cheap rows")
    a = ap.parse_args(argv)
    rows = [r for r in ROWS if (a.only is None or a.only in r["name"]) and (not a.cheap or r.get("cheap"))]
    results, fits = run_rows(rows)
    out = Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    pd.DataFrame(results).to_csv(out / "stability.csv", index=False)
    # the static solver's speed (no time stepping): heavy cantilever beta = 10
    from pipeline.sim.static import StaticProblem, solve_static
    extra = ["", "## Static solver speed", "", "| N | solve (ms) |", "|---|---|"]
    for n in (100, 1000, 10000):
        p = StaticProblem(segments=n, weight=10.0)
        solve_static(p)
        t0 = time.perf_counter()
        for _ in range(5):
            solve_static(p)
        extra.append(f"| {n} | {(time.perf_counter() - t0) / 5 * 1e3:.2f} |")
    extra.append("\nTarget: under 50 ms per solve.")
    md = _markdown(results, fits) + "\n".join(extra) + "\n"
    write_text(out / "stability.md", md)
    print(md)
    return 0 if all(r.get("ok") for r in results) else 1
