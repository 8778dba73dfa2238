"""``pipeline bench stability``: hard scenes that must run to completion or be refused up front.

Each row of :data:`ROWS` is a scene (the TOML layout of contracts.md) and
the rules it must satisfy.  A row is *ok* when the run completes with
bounded constraint error (< ``MAX_CONSTRAINT``), bounded energy drift where
the energy is conserved (< ``MAX_DRIFT``), finite positions and no passage
of the strip through itself in any output frame; or when the scene is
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
               energy_drift=None, crossings=None, final_state=None, note="")
    try:
        scene = Scene.from_dict(row["scene"], name=row["name"])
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
    problems = []
    if not res.completed:
        problems.append("run did not complete")
    if not np.all(np.isfinite(x)):
        problems.append("non-finite positions")
    if not res.max_constraint_error < MAX_CONSTRAINT:
        problems.append(f"constraint error {res.max_constraint_error:.2e} >= {MAX_CONSTRAINT:g}")
    if row.get("conserves") and (res.energy_drift is None or not abs(res.energy_drift) < MAX_DRIFT):
        problems.append(f"energy drift {res.energy_drift} not below {MAX_DRIFT:g}")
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
        r["segments"] = row["scene"].get("strip", {}).get("segments")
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
             "| scene | outcome | steps | wall (s) | max constraint error | energy drift | final state | note |",
             "|---|---|---|---|---|---|---|---|"]
    f = lambda v, fmt: "" if v is None else format(v, fmt)
    for r in results:
        lines.append(f"| {r['name']} | {r['outcome']} | {f(r['steps'], 'd')} | {f(r['wall_s'], '.3g')} | "
                     f"{f(r['max_constraint_error'], '.2e')} | {f(r['energy_drift'], '.2e')} | "
                     f"{r['final_state'] or ''} | {r['note'].replace('|', '/')[:200]} |")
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
